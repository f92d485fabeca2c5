"""Do the machine's cores run compute side by side as fast as alone? One process, then two at once.

    python benchmarks/cores.py [--repeats 3]

Each kernel (a 256 x 256 float product 3000 times, a 3 x 3 convolution of 16 x 32 x 32 x 32
150 times, a pure-Python loop), on one torch thread, timed in one process alone and then in two
processes started together; the ratio is the pair's mean over the single's (1.0: two real cores;
about 2.0: the two share one core's units, as hyper-threads of one core would). The run's
stages are these kernels at larger scale, so the ratio says what a second process beside a stage
costs it.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

KERNELS = ("product", "convolution", "python")


def run_kernel(kind: str) -> float:
    """Seconds one kernel takes in this process."""
    import torch

    torch.set_num_threads(1)
    start = time.perf_counter()
    if kind == "product":
        a, b = torch.rand(256, 256), torch.rand(256, 256)
        for _ in range(3000):
            a @ b
    elif kind == "convolution":
        x, w = torch.rand(16, 32, 32, 32), torch.rand(32, 32, 3, 3)
        for _ in range(150):
            torch.nn.functional.conv2d(x, w, padding=1)
    else:
        total = 0
        for i in range(20_000_000):
            total += i
    return time.perf_counter() - start


def timed(kind: str, processes: int) -> list[float]:
    """Each of `processes` processes' seconds for `kind`, started together."""
    cmd = [sys.executable, __file__, "--kernel", kind]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) for _ in range(processes)]
    return [float(p.communicate()[0]) for p in procs]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="alone / pair measurements a kernel (median)")
    ap.add_argument("--kernel", choices=KERNELS, help=argparse.SUPPRESS)  # one timing, in a child
    args = ap.parse_args(argv)
    if args.kernel:
        print(run_kernel(args.kernel))
        return
    if args.repeats < 1:
        sys.exit("error: --repeats must be at least 1")
    print(f"{'kernel':<12} {'alone s':>8} {'pair s':>8} {'ratio':>6}")
    for kind in KERNELS:
        alone = statistics.median(timed(kind, 1)[0] for _ in range(args.repeats))
        pair = statistics.median(statistics.mean(timed(kind, 2)) for _ in range(args.repeats))
        print(f"{kind:<12} {alone:8.2f} {pair:8.2f} {pair / alone:6.2f}")


if __name__ == "__main__":
    main()
