"""The table benchmarks (benchmarks/table1.py, table2.py) built from a `dvc exp show --json` payload.

The payload has the layout DVC 3.67 writes (read from a real repository with finished, queued
and failed experiments): the workspace and each baseline commit, each baseline's experiments
under ``experiments[].revs[]`` with ``data.params``, ``data.metrics`` and the queue's
``executor.state``.
"""

from __future__ import annotations

import pytest
from exp_show_payload import evaluate_metrics, group, params_of, payload, rev  # puts the repository on sys.path

from benchmarks import experiments as ex
from benchmarks import table1, table2
from drwlc.evaluation import paper

EVALUATE = ex.METRICS_FILES["evaluate"]
LEARN = ex.METRICS_FILES["learn"]
CHECK = ex.METRICS_FILES["check"]


# Table 1: mAP on the paper set by strategy, seed 1 higher by 0.02 (spread 0.01); theta errors
# whose seed intervals overlap for loop and helix.
T1_MAP = {"loop": 0.30, "helix": 0.60, "random": 0.80}
T1_THETA = {"loop": 10.0, "helix": 10.3, "random": 3.0}


def table1_groups(profile="fair", seeds=(0, 1)) -> list[dict]:
    groups = []
    for name, overrides in table1.plan(profile, seeds):
        p = params_of(overrides)
        s, seed, views = p["watch"]["strategy"], p["learn"]["seed"], paper.TABLE1_VIEWS[
            (p["watch"]["theta_step"], p["watch"]["phi_step"])]
        values = {("learn", "paper", "map"): T1_MAP[s] + 0.02 * seed,
                  ("learn", "paper", "theta_mean_deg"): T1_THETA[s] + (2.0 if s == "helix" else 0.5) * seed,
                  ("learn", "paper", "phi_mean_deg"): 4.0, ("learn", "paper", "gamma_abs_err"): 0.03,
                  ("learn", "clean", "map"): 0.5, ("learn", "clean", "ap50"): 1.0,
                  ("learn", "clean", "theta_mean_deg"): 5.0, ("learn", "clean", "phi_mean_deg"): 5.0,
                  ("learn", "clean", "gamma_abs_err"): 0.04}
        steps = -(-180 * views // 32)
        metrics = {EVALUATE: evaluate_metrics(values),
                   LEARN: {"steps": steps, "n_train_images": views, "train_epochs": round(steps * 32 / views, 3)}}
        groups.append(group(rev(name, p, metrics, f"2026-12-14T12:{seed:02d}:00"), "success"))
    return groups


def test_experiments_read_state_params_and_metrics():
    groups = table1_groups()[:2]
    groups.append(group(rev("t1-fair-loop-5-15-s7", params_of(table1.plan("fair", [7])[0][1]), {}, "2026-12-14T13:00"),
                        "queued"))
    failed = rev("t1-fair-loop-10-30-s8", params_of(table1.plan("fair", [8])[0][1]),
                 {EVALUATE: {"learn": {"paper": {"map": 0.9}}}}, "2026-12-14T13:00",
                 error={"msg": "Experiment run failed", "type": ""})
    groups.append(group(failed, "failed"))
    exps = ex.experiments(payload(groups, {EVALUATE: {"learn": {"paper": {"map": 0.1}}}}))
    assert [e.name for e in exps] == [g["name"] for g in groups]  # experiments only: no workspace, no baseline
    assert [e.finished for e in exps] == [True, True, False, False]
    assert exps[0].param("learn.epochs") == 180 and exps[0].param("evaluate.sets") == ["paper", "clean"]
    assert exps[0].param("evaluate.refine_model") is None and exps[0].metric("learn", "steps") == 2835
    assert exps[3].error == "Experiment run failed" and exps[3].metric("evaluate", "learn", "paper", "map") == 0.9
    assert ex.matches(exps[0], table1.PROFILES["fair"]) and not ex.matches(exps[0], table1.PROFILES["reduced"])
    # Of two finished runs of a key the newest counts; unfinished ones never do.
    newer = ex.Experiment("b", "r2", {}, {"learn": {"steps": 2}}, timestamp="2026-12-15T00:00:00")
    older = ex.Experiment("a", "r1", {}, {"learn": {"steps": 1}}, timestamp="2026-12-14T00:00:00")
    queued = ex.Experiment("c", "r3", {}, {}, timestamp="2026-12-16T00:00:00", state="queued")
    assert ex.newest([newer, older, queued], lambda e: "k") == {"k": newer}


def test_parse_override_reads_values_as_dvc_does():
    assert ex.parse_override("evaluate.sets=[paper,clean]") == (("evaluate", "sets"), ["paper", "clean"])
    assert ex.parse_override("evaluate.refine_model=null") == (("evaluate", "refine_model"), None)
    assert ex.parse_override("learn.epochs=2.5") == (("learn", "epochs"), 2.5)
    with pytest.raises(ValueError):
        ex.parse_override("learn.epochs")


def test_spread_and_ranking_claim_only_beyond_the_spread():
    a, b, c = ex.spread([0.80, 0.82]), ex.spread([0.60, 0.62]), ex.spread([0.59, 0.65])
    assert a.mean == pytest.approx(0.81) and a.half_range == pytest.approx(0.01) and a.text() == "0.810 ± 0.010"
    assert ex.spread([0.5, None]).text() == "0.500" and ex.spread([]).text() == "-"
    assert ex.ranking({"b": b, "a": a, "c": c}, higher_is_better=True) == \
        "a 0.810 ± 0.010 > c 0.620 ± 0.030 ~ b 0.610 ± 0.010"
    assert ex.ranking({"a": ex.spread([1.0, 1.2]), "b": ex.spread([3.0, 3.2])}, higher_is_better=False) == \
        "a 1.100 ± 0.100 > b 3.100 ± 0.100"
    assert ex.ranking({"a": ex.spread([0.8]), "b": ex.spread([0.6])}, True).startswith("one seed: no spread")


def test_table1_plan_puts_the_longest_cells_first_and_seeds_every_cell():
    runs = table1.plan("fair", [0, 1])
    assert len(runs) == 24 and len({name for name, _ in runs}) == 24
    name, overrides = runs[0]
    assert name.endswith("-5-15-s0") and "learn.epochs=180" in overrides
    assert {"learn.seed=1", "check.seed=1", "watch.seed=1"} <= set(runs[1][1])
    views = [paper.TABLE1_VIEWS[(params_of(o)["watch"]["theta_step"], params_of(o)["watch"]["phi_step"])]
             for _, o in runs]
    assert views == sorted(views, reverse=True)


def test_table1_cells_beside_the_paper_with_the_seeds_spread():
    groups = table1_groups()
    # Another profile's run of a cell, newer, must not leak into the fair table.
    other = table1.plan("reduced", [0])[0]
    groups.append(group(rev(other[0], params_of(other[1]), {EVALUATE: evaluate_metrics(
        {("learn", "paper", "map"): 0.0123})}, "2026-12-14T23:00:00"), "success"))
    text = table1.table(ex.experiments(payload(groups, {})), "fair")
    # loop (10, 30): ours 0.30 / 0.32 -> 0.310 ± 0.010, the paper's 0.558 beside it.
    assert "| loop | (10, 30) | 144 | 0.310 ± 0.010 (0.558) | 10.25 ± 0.25 (37.445) | 4.00 ± 0.00 (6.177) |" in text
    assert "| **random global average** | | | 0.810 ± 0.010 (0.551) | 3.25 ± 0.25 (17.988) |" in text
    assert "0.012" not in text
    assert "- mAP: ours random 0.810 ± 0.010 > helix 0.610 ± 0.010 > loop 0.310 ± 0.010; " \
           "paper (no spread published) helix 0.559 > random 0.551 > loop 0.518" in text
    # theta: loop 10.25 ± 0.25 and helix 11.3 ± 1.0 overlap -> not ranked against each other.
    assert "- theta err (deg): ours random 3.25 ± 0.25 > loop 10.25 ± 0.25 ~ helix 11.30 ± 1.00" in text
    assert "144 views: 810 steps, 180.0 epochs" in text
    # The clean table has the paper's numbers too, and AP50 (which the paper has not) alone.
    assert "| loop | (10, 30) | 144 | 0.500 ± 0.000 (0.558) | 1.000 ± 0.000 | 5.00 ± 0.00 (37.445) |" in text


def test_table1_one_seed_and_missing_cells():
    groups = [g for g in table1_groups(seeds=(0,)) if "-helix-" not in g["name"]]
    text = table1.table(ex.experiments(payload(groups, {})), "fair")
    assert "| helix | (10, 30) | 144 | - (0.577) |" in text          # not run: ours empty, paper's there
    assert "| **helix global average** | | | - (0.559) |" in text
    assert "| loop | (10, 30) | 144 | 0.300 (0.558) |" in text
    assert "one seed: no spread, no ranking claimed" in text


def table2_groups(profile="reduced", seeds=(0, 1)) -> list[dict]:
    groups = []
    for name, overrides in table2.plan(profile, seeds):
        p = params_of(overrides)
        s, seed = p["watch"]["strategy"], p["learn"]["seed"]
        values = {}
        for set_name in table2.SETS:
            for stage, base in (("learn", 0.70), ("check", 0.80)):
                values[(stage, set_name, "map")] = base + {"loop": 0.0, "helix": 0.05, "random": 0.1}[s] + 0.01 * seed
                values[(stage, set_name, "theta_mean_deg")] = (5.0 if stage == "learn" else 3.0) + seed
                values[(stage, set_name, "phi_mean_deg")] = 2.0
                values[(stage, set_name, "gamma_abs_err")] = 0.03
                values[(stage, set_name, "ap50")] = 1.0
                values[(stage, set_name, "gamma_rel_err")] = 0.02
        metrics = {EVALUATE: evaluate_metrics(values),
                   LEARN: {"steps": 2138, "n_train_images": 3420, "train_epochs": 20.005},
                   CHECK: {"step": 800, "rendered_views": 5000}}
        groups.append(group(rev(name, p, metrics, f"2026-12-14T12:0{seed}:00"), None))
    return groups


def test_table2_rows_beside_the_paper_and_what_checking_changed():
    text = table2.table(ex.experiments(payload(table2_groups(), {})), "reduced")
    assert "Profile `reduced`" in text and "A reduced profile" in text
    assert "random: 3420 views, 2138 steps, 20.005 epochs, check 800 steps, R = 5000" in text
    assert "| Learning | loop | paper | 0.705 ± 0.005 (0.772) | 5.50 ± 0.50 (9.676) | 2.00 ± 0.00 (3.222) | " \
           "0.030 ± 0.000 (0.582) | 1.000 ± 0.000 | 0.020 ± 0.000 |" in text
    assert "| Checking | random | scenes | 0.905 ± 0.005 (0.850) |" in text
    assert "- after Checking, mAP: ours random 0.905 ± 0.005 > helix 0.855 ± 0.005 > loop 0.805 ± 0.005; " \
           "paper (no spread published) random 0.850 > helix 0.843 > loop 0.798" in text
    # Checking minus Learning: +0.100 mAP and -2 deg theta for every strategy; the paper's loop: +0.026, -3.717.
    assert "| loop | 0.100 ± 0.000 (0.026) | -2.00 ± 0.00 (-3.717) |" in text
    assert table2.plan("reduced", [0])[0][1][:2] == ["watch.strategy=loop", "learn.seed=0"]
    assert {"watch.theta_step=2", "watch.phi_step=5", "check.R=5000"} <= set(table2.PROFILES["paper"])
    # A paper-profile run is not this profile's.
    assert "0.705" not in table2.table(ex.experiments(payload(table2_groups("paper"), {})), "reduced")


def test_table2_setting_gives_the_papers_view_count():
    from drwlc.watch.strategies import view_counts

    n, m = view_counts(paper.TABLE2_THETA_STEP, paper.TABLE2_PHI_STEP)
    assert n * m == paper.TABLE2_VIEWS == 3420
    for (t, p), views in paper.TABLE1_VIEWS.items():
        n, m = view_counts(t, p)
        assert n * m == views


def test_dvc_retries_a_failing_read_and_then_gives_up(monkeypatch):
    # `dvc queue status` failed once mid-run (the queue's state half-written) and ended a benchmark.
    calls = []

    def flaky(cmd, **kw):
        calls.append(cmd)
        ok = len(calls) >= 3
        return ex.subprocess.CompletedProcess(cmd, 0 if ok else 255, "Running\n" if ok else "",
                                              "" if ok else "bad json")

    monkeypatch.setattr(ex.subprocess, "run", flaky)
    monkeypatch.setattr(ex, "POLL_SECONDS", 0)
    assert ex.dvc("queue", "status", capture=True, tries=3) == "Running\n" and len(calls) == 3
    calls.clear()
    with pytest.raises(SystemExit, match="queue status failed: bad json"):
        ex.dvc("queue", "status", capture=True, tries=2)
    assert len(calls) == 2


def test_dvc_puts_this_interpreters_dvc_first_on_path(monkeypatch):
    # The queue's workers start `dvc` by name: run as .venv/bin/python without the venv
    # activated, a benchmark's workers died at once with "No such file or directory: 'dvc'".
    seen = {}

    def record(cmd, **kw):
        seen.update(kw)
        return ex.subprocess.CompletedProcess(cmd, 0, "", "")

    monkeypatch.setattr(ex.subprocess, "run", record)
    monkeypatch.setenv("PATH", "/usr/bin")
    ex.dvc("queue", "start", "-j", "2")
    assert seen["env"]["PATH"].split(ex.os.pathsep)[0] == str(ex.Path(ex.sys.executable).parent)
    assert seen["env"]["PATH"].endswith("/usr/bin")


def test_run_plan_starts_the_queue_for_experiments_queued_before(monkeypatch):
    # A run stopped after queueing left its experiments queued; the next run queued none and
    # returned without starting the queue, so they never ran.
    calls = []
    states = iter(["Queued\n", ""])

    def fake_dvc(*args, capture=False, tries=1):
        calls.append(args[:2])
        return next(states) if args[:2] == ("queue", "status") else ""

    monkeypatch.setattr(ex, "require_committed", lambda *files: None)
    monkeypatch.setattr(ex, "show", lambda all_commits=True: [ex.Experiment("a", "r1", {}, state="queued")])
    monkeypatch.setattr(ex, "dvc", fake_dvc)
    monkeypatch.setattr(ex, "POLL_SECONDS", 0)
    ex.run_plan([("a", ["learn.steps=1"])], jobs=2)
    assert ("queue", "start") in calls and ("exp", "run") not in calls
    # Queued tasks and fewer workers than jobs (DVC's workers exited after one task each): more.
    calls.clear()
    one_left = "a  Queued\nb  Running\n\nWorker status: 1 active, 0 idle\n"
    states = iter([one_left, "a  Running\nb  Running\n\nWorker status: 2 active, 0 idle\n", one_left, one_left, ""])
    ex.run_plan([("a", ["learn.steps=1"])], jobs=2)
    assert calls.count(("queue", "start")) == 2    # one short poll is not enough, two are
    calls.clear()
    monkeypatch.setattr(ex, "show", lambda all_commits=True: [ex.Experiment("a", "r1", {"x": 1}, {"learn": {"s": 1}},
                                                                            state="success")])
    ex.run_plan([("a", ["learn.steps=1"])], jobs=2)
    assert calls == []
