"""The paper's Table 2: Learning against Checking for each watching strategy, as DVC experiments.

    python benchmarks/table2.py run [--profile reduced] [--seeds 0] [--jobs 2]   # queue, run, write the table
    python benchmarks/table2.py table [--profile reduced] [--out reports/table2.md]

The paper's setting: every strategy at theta step 2 / phi step 5 deg (`drwlc.watch`:
180 azimuths x 19 elevations = 3420 views) and Checking with R = 5000 random NerfTree views.
`run` queues one experiment a strategy (and seed) with those overrides and the profile's;
the whole pipeline after the NeRF runs in it, and evaluate scores both models, so one
experiment gives a strategy's Learning row (the learn model) and its Checking row (the check
model). `table` writes reports/table2.md: every cell beside the paper's (`drwlc.evaluation.paper`),
on the paper protocol, on exact ground truth (`clean`) and in clutter (`scenes`), with which
profile produced it, each stage's ranking (claimed only beyond the seeds' spread) and what
Checking changed for each strategy.

Profiles (the box audit and refinement are off: Table 2 reports neither):

* ``reduced`` (the default; fits 90 minutes on 2 cores with ``--jobs 2``): the paper's
  3420 views and R = 5000, but ``learn.epochs=20`` (2138 learn steps, where the paper trained
  1000 epochs) and 1800 paper-protocol renders instead of 5400. One experiment on one core,
  measured or scaled from measurements on this machine: watch renders the compiled NerfTree at
  19 ms CPU / 51 ms wall a 128 px view on the busy 2 cores (3420 views: 1-3 min), label_boxes
  1-2 min, learn 2138 steps x 0.26 s = 9 min, check 800 steps about 7 min plus the 3000 views
  R = 5000 renders beyond the default's 2000 (1-2.5 min), evaluate 1800 renders and three sets
  for two models about 3 min: about 27 min. Two run at once (x 1.47 for sharing the cores, as
  measured for Table 1) and the third alone: about 40 + 30 = 70-75 min.
* ``paper``: also the paper's budget, 1000 epochs (106 875 learn steps a strategy, about 7.7 h on
  one CPU thread at 0.26 s a step: a GPU's job) and 5400 evaluation renders.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.experiments import beside, cli, matches, newest, ranking, seed_overrides, spread  # noqa: E402
from drwlc.evaluation import paper  # noqa: E402

STRATEGIES = paper.STRATEGIES
NAME_PREFIX = "t2-"
SETTING = [f"watch.theta_step={paper.TABLE2_THETA_STEP}", f"watch.phi_step={paper.TABLE2_PHI_STEP}",
           f"check.R={paper.TABLE2_R}"]
_REPORTED = ["evaluate.sets=[paper,clean,scenes]", "evaluate.refine_model=null", "label_boxes.audit=false"]
REDUCED_EPOCHS = 20
PROFILES = {
    "reduced": [*SETTING, f"learn.epochs={REDUCED_EPOCHS}", "evaluate.paper_count=1800", *_REPORTED],
    "paper": [*SETTING, f"learn.epochs={paper.TRAIN_EPOCHS}", f"evaluate.paper_count={paper.TABLE2_EVAL_IMAGES}",
              *_REPORTED],
}
SETS = ("paper", "clean", "scenes")
STAGE_TITLES = {"learn": "Learning", "check": "Checking"}
# (our metric, label, digits): the paper's four columns, then two of ours it has no number for.
COLUMNS = (("map", "mAP", 3), ("theta_mean_deg", "theta err (deg)", 2), ("phi_mean_deg", "phi err (deg)", 2),
           ("gamma_abs_err", "gamma err (scene units)", 3), ("ap50", "AP50", 3), ("gamma_rel_err", "gamma rel", 3))
HIGHER_IS_BETTER = {"map", "ap50"}


def plan(profile: str, seeds, strategies=STRATEGIES) -> list[tuple[str, list[str]]]:
    """(experiment name, overrides) of each strategy at each seed."""
    return [(f"{NAME_PREFIX}{profile}-{s}-s{seed}", [f"watch.strategy={s}", *seed_overrides(seed), *PROFILES[profile]])
            for s in strategies for seed in seeds]


def run_key(exp):
    """(strategy, seed) of a Table 2 experiment, or None for another."""
    strategy = exp.param("watch.strategy")
    if not exp.name.startswith(NAME_PREFIX) or strategy not in STRATEGIES:
        return None
    return strategy, exp.param("learn.seed")


def table(exps, profile: str) -> str:
    """reports/table2.md from the experiments (`benchmarks.experiments.Experiment`) of `profile`."""
    runs = newest([e for e in exps if matches(e, PROFILES[profile])], run_key)
    seeds = sorted({seed for _, seed in runs}, key=str)
    by_strategy = {}
    for (s, seed), exp in runs.items():
        by_strategy.setdefault(s, {})[seed] = exp

    def values(stage, s, set_name, metric):
        return spread(e.metric("evaluate", stage, set_name, metric) for e in by_strategy.get(s, {}).values())

    budget = sorted({(e.param("watch.strategy"), e.metric("learn", "n_train_images"), e.metric("learn", "steps"),
                      e.metric("learn", "train_epochs"), e.metric("check", "step"), e.metric("check", "rendered_views"))
                     for e in runs.values()}, key=str)
    lines = ["# Table 2: after Learning and after Checking, beside the paper's", "",
             f"Profile `{profile}` of benchmarks/table2.py: {' '.join(PROFILES[profile])}."
             + (" A reduced profile: fewer learn epochs and evaluation renders than the paper's, the same views and R."
                if profile != "paper" else ""),
             f"The paper's setting: theta {paper.TABLE2_THETA_STEP} / phi {paper.TABLE2_PHI_STEP} deg "
             f"({paper.TABLE2_VIEWS} views), R = {paper.TABLE2_R}, {paper.TRAIN_EPOCHS} epochs, "
             f"{paper.TABLE2_EVAL_IMAGES} E-NeRF renders to evaluate.",
             f"Seeds: {', '.join(map(str, seeds)) or 'none run yet'} (learn.seed, check.seed, watch.seed). "
             "Over several seeds a cell reads mean ± half the range; `ours (paper's)` where the paper has a number "
             "(its own protocol only: the like-for-like rows are set `paper`).",
             paper.UNITS_NOTE, "",
             "Runs (strategy: views, learn steps, passes over the views, check steps, check's rendered views R): "
             + ("; ".join(f"{s}: {_int(v)} views, {_int(st)} steps, {ep if ep is not None else '?'} epochs, "
                          f"check {_int(cs)} steps, R = {_int(r)}" for s, v, st, ep, cs, r in budget) or "-") + ".", "",
             "| after | strategy | set | " + " | ".join(label for _, label, _ in COLUMNS) + " |",
             "|---|---|---|" + "---|" * len(COLUMNS)]
    for stage in ("learn", "check"):
        for s in STRATEGIES:
            ref = paper.TABLE2[(stage, s)]
            for set_name in SETS:
                cells = [beside(values(stage, s, set_name, metric), paper.paper_value(ref, metric), digits)
                         for metric, _, digits in COLUMNS]
                lines.append(f"| {STAGE_TITLES[stage]} | {s} | {set_name} | " + " | ".join(cells) + " |")
    lines += ["", "Rankings on the paper protocol (`>`: ahead by more than the two spreads together; `~`: not "
                  "separated), beside the paper's:", ""]
    for stage in ("learn", "check"):
        for metric, label, digits in COLUMNS[:4]:
            ours = ranking({s: values(stage, s, "paper", metric) for s in STRATEGIES}, metric in HIGHER_IS_BETTER,
                           digits)
            lines.append(f"- after {STAGE_TITLES[stage]}, {label}: ours {ours}; paper (no spread published) "
                         f"{_paper_ranking(stage, metric)}")
    lines += ["", "What Checking changed (after Checking minus after Learning, paper protocol; the paper's in "
                  "parentheses):", "", "| strategy | " + " | ".join(label for _, label, _ in COLUMNS[:4]) + " |",
              "|---|" + "---|" * 4]
    for s in STRATEGIES:
        cells = []
        for metric, _, digits in COLUMNS[:4]:
            deltas = spread(_delta(e, metric) for e in by_strategy.get(s, {}).values())
            theirs = (paper.paper_value(paper.TABLE2[("check", s)], metric)
                      - paper.paper_value(paper.TABLE2[("learn", s)], metric))
            cells.append(beside(deltas, theirs, digits))
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _delta(exp, metric: str) -> float | None:
    after, before = (exp.metric("evaluate", stage, "paper", metric) for stage in ("check", "learn"))
    return None if after is None or before is None else after - before


def _int(v) -> str:
    return "?" if v is None else str(int(v))


def _paper_ranking(stage: str, metric: str) -> str:
    order = sorted(STRATEGIES, key=lambda s: paper.paper_value(paper.TABLE2[(stage, s)], metric),
                   reverse=metric in HIGHER_IS_BETTER)
    return " > ".join(f"{s} {paper.paper_value(paper.TABLE2[(stage, s)], metric):.3f}" for s in order)


def main(argv=None) -> None:
    cli(__doc__, PROFILES, "reduced", "reports/table2.md", plan, table, argv,
        choices={"strategies": (STRATEGIES, "a part of the table (the rest stays empty until run)")})


if __name__ == "__main__":
    main()
