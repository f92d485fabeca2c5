"""The paper's Table 1: the three watching strategies x the four step settings, as DVC experiments.

    python benchmarks/table1.py run --profile fair --seeds 0 1 [--jobs 2]   # queue the grid at each seed, run it
    python benchmarks/table1.py table --profile fair [--out reports/table1.md]  # the table from `dvc exp show`

`run` queues one experiment a (strategy, theta_step, phi_step, seed) with
``dvc exp run --queue -S watch.strategy=... -S watch.theta_step=... -S watch.phi_step=...``,
the seed overrides (learn.seed, check.seed and watch.seed, which draws the random strategy's
views) and the profile's, starts the queue with ``dvc queue start -j <jobs>`` and waits for
it; a cell already run on this commit is not run again. The NeRF and the test sets come from
the run cache, so only watch .. evaluate run per experiment. `table` reads ``dvc exp show
--json --all-commits`` and writes every cell beside the paper's (`drwlc.evaluation.paper`) on the paper
protocol and on exact ground truth, each strategy's global average over the four settings as
the paper does, and a ranking that is claimed only where it is larger than the seeds' spread.

Profiles (every one skips what Table 1 does not report: the Checking stage runs one step,
refinement and the box audit are off, the paper and clean sets only):

* ``fair``: every cell trains the same number of passes over its views, ``learn.epochs=180``
  (steps = ceil(180 x views / 32): 810, 1620, 1418 and 2835 steps for 144, 288, 252 and 504
  views, 6683 a strategy, 20 049 for the grid), scored on 500 paper-protocol renders. Cost,
  from the reduced profile's measurements (about 0.26 s a learn step on one thread at batch
  32; 100-120 s an experiment for watch + label_boxes + evaluate + the one-step check; its
  12-cell grid took 52.9 min where those give 36 min on two cores, a factor 1.47 for sharing
  them): (0.26 x 20 049 + 12 x 120) / 2 cores x 1.47 = 81 min a seed with ``--jobs 2``, so
  ``--seeds 0 1`` takes about 2 h 45 min. The longest cells are queued first so the two
  workers finish together. At a fixed 1000 steps (``reduced``) the 288- and 504-view loop
  cells never took off (AP50 0.02-0.03); 180 epochs give them 1620 and 2835 steps, and the
  144-view cells 810 (1000 sufficed for all three strategies there).
* ``reduced``: the earlier fixed-budget grid, ``learn.steps=1000`` for every cell (about 53 min).
* ``paper``: the paper's budget, 1000 epochs (lr stays ours) and 1800 evaluation renders:
  111 375 learn steps for the grid, hours on a GPU, not a CPU.
* ``default``: params.yaml as it is (1500 steps, the full check; a bigger machine).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.experiments import beside, cli, matches, newest, ranking, seed_overrides, spread  # noqa: E402
from drwlc.evaluation import paper  # noqa: E402

STRATEGIES = paper.STRATEGIES
STEPS = paper.TABLE1_STEPS
NAME_PREFIX = "t1-"
# What Table 1 does not report, off in every profile: Checking (one step), refinement, the audit.
_AFTER_LEARNING_ONLY = ["check.steps=1", "check.R=64", "check.log_every=1", "evaluate.sets=[paper,clean]",
                        "evaluate.refine_model=null", "label_boxes.audit=false"]
FAIR_EPOCHS = 180
PROFILES = {
    "fair": [f"learn.epochs={FAIR_EPOCHS}", "evaluate.paper_count=500", *_AFTER_LEARNING_ONLY],
    "reduced": ["learn.steps=1000", "evaluate.paper_count=200", *_AFTER_LEARNING_ONLY],
    "paper": [f"learn.epochs={paper.TRAIN_EPOCHS}", f"evaluate.paper_count={paper.TABLE1_EVAL_IMAGES}",
              *_AFTER_LEARNING_ONLY],
    "default": [],
}
# (set, our metric, label, digits); the paper has a number for the first four of each set.
COLUMNS = {
    "paper": (("map", "mAP", 3), ("theta_mean_deg", "theta err (deg)", 2), ("phi_mean_deg", "phi err (deg)", 2),
              ("gamma_abs_err", "gamma err (scene units)", 3)),
    "clean": (("map", "mAP", 3), ("ap50", "AP50", 3), ("theta_mean_deg", "theta err (deg)", 2),
              ("phi_mean_deg", "phi err (deg)", 2), ("gamma_abs_err", "gamma err (scene units)", 3)),
}
SET_TITLES = {"paper": "the paper's protocol (NerfTree renders boxed by label_boxes, as the paper's 1800)",
              "clean": "exact ground truth (`clean`: renders of the true object, data/test)"}
HIGHER_IS_BETTER = {"map", "ap50"}


def plan(profile: str, seeds, strategies=STRATEGIES) -> list[tuple[str, list[str]]]:
    """(experiment name, overrides) of every cell at every seed, the most views first (the
    longest experiments first, so the queue's workers finish together)."""
    cells = sorted(((s, t, p) for s in strategies for t, p in STEPS), key=lambda c: -paper.TABLE1_VIEWS[c[1:]])
    return [(f"{NAME_PREFIX}{profile}-{s}-{t}-{p}-s{seed}",
             [f"watch.strategy={s}", f"watch.theta_step={t}", f"watch.phi_step={p}", *seed_overrides(seed),
              *PROFILES[profile]])
            for s, t, p in cells for seed in seeds]


def cell_key(exp):
    """(strategy, theta_step, phi_step, seed) of a Table 1 experiment, or None for another."""
    if not exp.name.startswith(NAME_PREFIX):
        return None
    key = (exp.param("watch.strategy"), exp.param("watch.theta_step"), exp.param("watch.phi_step"))
    if key[0] not in STRATEGIES or key[1:] not in STEPS:
        return None
    return (*key, exp.param("learn.seed"))


def table(exps, profile: str) -> str:
    """reports/table1.md from the experiments (`benchmarks.experiments.Experiment`) of `profile`."""
    runs = newest([e for e in exps if matches(e, PROFILES[profile])], cell_key)
    seeds = sorted({k[3] for k in runs}, key=str)
    by_cell = {}
    for (s, t, p, seed), exp in runs.items():
        by_cell.setdefault((s, t, p), {})[seed] = exp
    budget = sorted({(e.metric("learn", "n_train_images"), e.metric("learn", "steps"),
                      e.metric("learn", "train_epochs"))
                     for e in runs.values()}, key=lambda b: tuple(x or 0 for x in b))
    lines = ["# Table 1: watching strategies, beside the paper's", "",
             f"Profile `{profile}` of benchmarks/table1.py: {' '.join(PROFILES[profile]) or 'params.yaml as is'}.",
             f"Seeds: {', '.join(map(str, seeds)) or 'none run yet'} (learn.seed, check.seed, watch.seed). "
             "Over several seeds a cell reads mean ± half the range.",
             "A cell reads `ours (paper's)`; the paper's numbers are its Table 1 after Learning "
             f"({paper.TRAIN_EPOCHS} epochs, lr {paper.TRAIN_LR}, {paper.TABLE1_EVAL_IMAGES} E-NeRF renders).",
             paper.UNITS_NOTE, "",
             "Training budget per run (views, learn steps, passes over the views): "
             + ("; ".join(f"{int(v) if v else '?'} views: {int(st) if st else '?'} steps, {ep if ep else '?'} epochs"
                          for v, st, ep in budget) or "-") + "."]
    for set_name, columns in COLUMNS.items():
        lines += ["", f"## After Learning, on {SET_TITLES[set_name]}", "",
                  "| strategy | angle steps (theta, phi) deg | views | " + " | ".join(c[1] for c in columns) + " |",
                  "|---|---|---|" + "---|" * len(columns)]
        averages = {}
        for s in STRATEGIES:
            for t, p in STEPS:
                seeds_of = by_cell.get((s, t, p), {})
                cells = [beside(spread(e.metric("evaluate", "learn", set_name, metric) for e in seeds_of.values()),
                                paper.paper_value(paper.TABLE1.get((s, t, p)), metric), digits)
                         for metric, _, digits in columns]
                lines.append(f"| {s} | ({t}, {p}) | {paper.TABLE1_VIEWS[(t, p)]} | " + " | ".join(cells) + " |")
            averages[s] = {metric: global_average(by_cell, s, set_name, metric) for metric, _, _ in columns}
            cells = [beside(averages[s][metric], paper.paper_value(paper.TABLE1_GLOBAL[s], metric), digits)
                     for metric, _, digits in columns]
            lines.append(f"| **{s} global average** | | | " + " | ".join(cells) + " |")
        lines += ["", "Ranking over the seeds (`>`: ahead by more than the two spreads together; `~`: not "
                      "separated), beside the paper's global averages:", ""]
        for metric, label, digits in columns:
            ours = ranking({s: averages[s][metric] for s in STRATEGIES}, metric in HIGHER_IS_BETTER, digits)
            theirs = _paper_ranking(metric)
            lines.append(f"- {label}: ours {ours}" + (f"; paper (no spread published) {theirs}" if theirs else ""))
    return "\n".join(lines) + "\n"


def global_average(by_cell: dict, strategy: str, set_name: str, metric: str):
    """The strategy's average over the four settings, one value a seed that ran all four, as a Spread."""
    per_seed = {}
    for t, p in STEPS:
        for seed, exp in by_cell.get((strategy, t, p), {}).items():
            per_seed.setdefault(seed, []).append(exp.metric("evaluate", "learn", set_name, metric))
    return spread(sum(v) / len(v) for v in per_seed.values() if len(v) == len(STEPS) and None not in v)


def _paper_ranking(metric: str) -> str:
    column = next((c for c, ours in paper.OUR_METRIC.items() if ours == metric), None)
    if column is None:
        return ""
    order = sorted(STRATEGIES, key=lambda s: getattr(paper.TABLE1_GLOBAL[s], column),
                   reverse=metric in HIGHER_IS_BETTER)
    return " > ".join(f"{s} {getattr(paper.TABLE1_GLOBAL[s], column):.3f}" for s in order)


def main(argv=None) -> None:
    cli(__doc__, PROFILES, "fair", "reports/table1.md", plan, table, argv,
        choices={"strategies": (STRATEGIES, "a part of the grid (the rest of the table stays empty until run)")})


if __name__ == "__main__":
    main()
