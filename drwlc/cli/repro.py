"""`drwlc repro`: `dvc repro` with the pipeline's independent stages on the machine's cores at once.

DVC runs one stage at a time; its documented way to run independent branches together is one
`dvc repro` process a branch, each waiting for the repository's lock while another writes
dvc.lock (`dvc --wait-for-lock repro --single-item STAGE`). This schedules those processes from
the graph `dvc dag` gives: a stage starts once every stage before it has ended, at most `jobs`
cores busy (a stage takes its params.yaml section's `nproc`, one torch thread a process), the stage with the
longest chain of stages after it first. A stage also waits rather than take the core a longer
chain's next stage needs the moment its running predecessors end. A stage's cores are its own:
learn's two processes step together and two torch threads wait on each other at every operation,
so a third busy process beside them stalls both. A section's forked `workers` (testsets, watch,
label_boxes, evaluate, refine: detect, refine and evaluate's pools) are not counted: they share
independent items and make do with what is free.
A plain `dvc repro` ends the run, so the outcome is `dvc repro`'s: the stages `dvc status` finds up
to date (nor after a changed one) are skipped, and it has nothing left to do.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from drwlc.core.errors import InputError

EDGE = re.compile(r'^"(?P<a>[^"]+)" -> "(?P<b>[^"]+)";$')
NODE = re.compile(r'^"(?P<a>[^"]+)";$')
PROGRESS_EVERY_S = 10.0  # a running stage's progress bar, one line this often


@dataclass
class Graph:
    """The stages and, for each, the stages it depends on."""

    before: dict[str, set[str]] = field(default_factory=dict)

    def after(self, stage: str) -> set[str]:
        return {s for s, deps in self.before.items() if stage in deps}

    def chain(self, stage: str, _memo: dict | None = None) -> int:
        """The stage and the longest run of stages that depend on it, counted."""
        memo = {} if _memo is None else _memo
        if stage not in memo:
            memo[stage] = 1 + max((self.chain(s, memo) for s in self.after(stage)), default=0)
        return memo[stage]

    def reach(self, stages, step) -> set[str]:
        """The stages and every stage `step` (a stage -> its neighbours) leads to from them."""
        seen, todo = set(), list(stages)
        while todo:
            s = todo.pop()
            if s not in seen:
                seen.add(s)
                todo += step(s)
        return seen

    def upstream(self, targets: list[str]) -> "Graph":
        """The targets and every stage they depend on."""
        keep = self.reach(targets, self.before.__getitem__)
        return Graph({s: self.before[s] & keep for s in keep})


def parse_dot(text: str) -> Graph:
    """The graph of `dvc dag --dot`'s output."""
    g = Graph()
    for line in text.splitlines():
        line = line.strip()
        if m := EDGE.match(line):
            g.before.setdefault(m["a"], set())
            g.before.setdefault(m["b"], set()).add(m["a"])
        elif m := NODE.match(line):
            g.before.setdefault(m["a"], set())
    return g


def next_stages(g: Graph, done: set[str], running: dict[str, int], weight: dict[str, int], jobs: int) -> list[str]:
    """The stages to start now, given those `done` and those `running` ({stage: cores})."""
    free = jobs - sum(running.values())
    pending = [s for s in g.before if s not in done and s not in running]
    ready = sorted((s for s in pending if g.before[s] <= done), key=lambda s: (-g.chain(s), s))
    start = []
    for s in ready:
        w = min(weight.get(s, 1), jobs)
        if w > free:
            break  # no narrower stage slips in front of a wider one that waits for cores
        # A longer chain's next stage, once its running predecessors end, must find its cores free.
        imminent = [h for h in pending if h not in running and not g.before[h] <= done
                    and all(d in done or d in running for d in g.before[h])]
        if any(g.chain(h) > g.chain(s) and
               free - w + sum(running.get(d, 0) for d in g.before[h]) < min(weight.get(h, 1), jobs)
               for h in imminent):
            continue
        start.append(s)
        running = {**running, s: w}
        free -= w
    return start


def stage_weights(params: Path, stages) -> dict[str, int]:
    """Cores a stage takes: its params.yaml section's `nproc` (processes of one torch thread each,
    `drwlc.core.machine.STAGE_THREADS`), one where the section has none."""
    import yaml

    sections = yaml.safe_load(params.read_text()) if params.is_file() else {}

    def count(section, key: str) -> int:
        value = section.get(key, 1) if isinstance(section, dict) else 1
        return value if isinstance(value, int) and value > 0 else 1

    return {s: count((sections or {}).get(s.split("@")[0]), "nproc") for s in stages}


def _relay(stage: str, stream, out) -> None:
    """A stage's output, each line prefixed with its name; a progress bar's redraws (carriage
    returns) a line every PROGRESS_EVERY_S seconds, its last state always."""
    buf, last, pending = b"", 0.0, None
    while chunk := stream.read1(4096):
        buf += chunk
        while (cut := re.search(rb"[\r\n]", buf)) is not None:
            line, sep, buf = buf[:cut.start()], buf[cut.start():cut.end()], buf[cut.end():]
            text = line.decode(errors="replace").rstrip()
            if sep == b"\n":
                if text:
                    out(f"[{stage}] {text}")
                pending = None
            elif text:
                pending = text
                if time.monotonic() - last >= PROGRESS_EVERY_S:
                    out(f"[{stage}] {text}")
                    last, pending = time.monotonic(), None
    for text in (pending, buf.decode(errors="replace").strip()):
        if text:
            out(f"[{stage}] {text}")


def stale_stages(g: Graph, dvc: list[str]) -> set[str]:
    """The stages `dvc status` calls changed and every stage after them: the others are up to date,
    and skipping them here saves a `dvc repro` process each (seconds apiece). Where `dvc status`
    fails, every stage (each `dvc repro` then decides)."""
    import json

    proc = subprocess.run([*dvc, "status", "--json"], capture_output=True, text=True)
    try:
        changed = set(json.loads(proc.stdout or "null")) if proc.returncode == 0 else None
    except (ValueError, TypeError):
        changed = None
    if changed is None:
        return set(g.before)
    return g.reach([s for s in changed if s in g.before], g.after)


def run_stages(g: Graph, weight: dict[str, int], jobs: int, dvc: list[str],
               up_to_date: set[str] = frozenset()) -> dict[str, tuple[float, float]]:
    """Every stage of `g` but those `up_to_date` by `dvc repro --single-item`, as `next_stages`
    schedules them; returns {stage: (start, end)}, seconds from the first start. A failed stage
    lets the running ones end, starts no other and raises InputError."""
    lock = threading.Lock()
    t0 = time.perf_counter()
    spans: dict[str, tuple[float, float]] = {}

    def out(line: str) -> None:
        with lock:
            print(line, flush=True)

    done, running, procs, failed = set(up_to_date), {}, {}, []
    while len(done) < len(g.before):
        if not failed:
            for s in next_stages(g, done, running, weight, jobs):
                proc = subprocess.Popen([*dvc, "--wait-for-lock", "repro", "--single-item", s],
                                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
                relay = threading.Thread(target=_relay, args=(s, proc.stdout, out), daemon=True)
                relay.start()
                procs[s], running[s] = (proc, relay), min(weight.get(s, 1), jobs)
                spans[s] = (time.perf_counter() - t0, 0.0)
        if not procs:
            break
        time.sleep(0.2)
        for s, (proc, relay) in list(procs.items()):
            if proc.poll() is None:
                continue
            relay.join()
            del procs[s], running[s]
            spans[s] = (spans[s][0], time.perf_counter() - t0)
            done.add(s)
            if proc.returncode != 0:
                failed.append(f"{s} (exit {proc.returncode})")
    if failed:
        raise InputError(f"dvc repro: stage {', '.join(failed)} failed; its output is above, prefixed [stage]")
    return spans


def timeline(spans: dict[str, tuple[float, float]]) -> str:
    """A line a stage: when it started and how long it took, minutes (a stage DVC skipped takes seconds)."""
    rows = sorted(spans.items(), key=lambda kv: kv[1])
    width = max((len(s) for s in spans), default=5)
    return "\n".join([f"{'stage':<{width}}  start  minutes"] +
                     [f"{s:<{width}}  {a / 60:5.1f}  {(b - a) / 60:7.1f}" for s, (a, b) in rows])


def repro(args) -> int:
    """`drwlc repro [TARGETS] [--jobs N]`: the stages scheduled on the cores, then `dvc repro`."""
    dvc = [str(Path(sys.executable).with_name("dvc"))]
    if not Path(dvc[0]).is_file():
        dvc = [sys.executable, "-m", "dvc"]
    jobs = args.jobs if args.jobs is not None else os.cpu_count() or 1
    if jobs < 1:
        raise InputError(f"--jobs={args.jobs}: must be at least 1")
    dag = subprocess.run([*dvc, "dag", "--dot"], capture_output=True, text=True)
    if dag.returncode != 0:
        raise InputError(f"dvc dag: {dag.stderr.strip() or 'failed'} (run drwlc repro in the repository)")
    g = parse_dot(dag.stdout)
    unknown = [t for t in args.targets if t not in g.before]
    if unknown:
        raise InputError(f"drwlc repro: no stage {', '.join(unknown)} in dvc.yaml (stages: {', '.join(g.before)})")
    if args.targets:
        g = g.upstream(args.targets)
    start = time.perf_counter()
    up_to_date = set(g.before) - stale_stages(g, dvc)
    spans = run_stages(g, stage_weights(Path(args.params), g.before), jobs, dvc, up_to_date)
    final = subprocess.run([*dvc, "repro", *args.targets])
    print(timeline(spans))
    print(f"drwlc repro: {len(g.before)} stages on {jobs} cores in {(time.perf_counter() - start) / 60:.1f} min")
    return final.returncode
