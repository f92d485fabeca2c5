"""DETR-DR inference throughput: images per second at a given input size and batch.

    python benchmarks/detr_inference.py [--size 128] [--batch 32] [--batches 5] [--threads N]

Builds the default model (`drwlc.detr.config.ModelConfig`, random weights: speed
does not depend on them) at the requested input size, runs `--batches` timed
batches after one warm-up batch under `torch.inference_mode`, and prints one JSON
line: {"benchmark", "input_size", "batch", "params", "threads", "images_per_s",
"ms_per_batch"}. `--end-to-end` times `drwlc.detr.inference.predict` on uint8
images instead (letterbox resize and result decoding included).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np
import torch

from drwlc.detr.inference import predict
from drwlc.detr.model import DETRDR, count_parameters
from drwlc.detr.config import ModelConfig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--batches", type=int, default=5)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--end-to-end", action="store_true")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = DETRDR(dataclasses.replace(ModelConfig(), input_size=args.size)).eval()
    rng = np.random.default_rng(0)
    if args.end_to_end:
        images = [(rng.uniform(size=(args.size, args.size, 3)) * 255).astype(np.uint8) for _ in range(args.batch)]
        run = lambda: predict(model, images, score_threshold=0.0, top_k=8, batch_size=args.batch)  # noqa: E731
    else:
        x = torch.rand(args.batch, 3, args.size, args.size)

        def run():
            with torch.inference_mode():
                model(x)
    run()  # warm-up
    times = []
    for _ in range(args.batches):
        t = time.perf_counter()
        run()
        times.append(time.perf_counter() - t)
    per_batch = float(np.median(times))
    print(json.dumps({"benchmark": "detr_inference" + ("_end_to_end" if args.end_to_end else ""),
                      "input_size": args.size, "batch": args.batch, "params": count_parameters(model),
                      "threads": torch.get_num_threads(), "images_per_s": round(args.batch / per_batch, 1),
                      "ms_per_batch": round(per_batch * 1000, 1)}))


if __name__ == "__main__":
    main()
