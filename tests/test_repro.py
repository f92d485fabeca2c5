"""`drwlc repro`: the schedule on the pipeline's own graph, and a real run of a toy DVC repository."""

import json
import os
import subprocess
import sys

import pytest
import yaml

from drwlc.cli.parser import main
from drwlc.cli.repro import Graph, next_stages, parse_dot, stage_weights
from tests.tiny_pipeline import ROOT, dvc, run

# Minutes each stage took in a make run (docs/experiments.md, "The 15-minute run").
MINUTES = {"capture": 0.4, "backgrounds": 0.2, "testsets": 0.9, "nerf_fit": 7.8, "watch": 1.2, "label_boxes": 0.9,
           "learn": 8.5, "check": 6.1, "crop_pose": 6.5,
           # evaluate's 8.7 before it was split (paper_set, detect and refine were its parts)
           "paper_set": 0.4, "detect": 2.8, "refine": 4.3, "evaluate": 1.2}


def simulate(g: Graph, weight: dict, jobs: int) -> tuple[float, dict]:
    """(makespan, {stage: (start, end)}) of next_stages's schedule with the MINUTES durations."""
    clock, done, running, spans = 0.0, set(), {}, {}
    while len(done) < len(g.before):
        for s in next_stages(g, done, running, weight, jobs):
            running[s] = min(weight.get(s, 1), jobs)
            spans[s] = (clock, clock + MINUTES[s])
        assert running, f"nothing runs, nothing starts: {sorted(set(g.before) - done)}"
        clock = min(spans[s][1] for s in running)
        for s in [s for s in running if spans[s][1] == clock]:
            del running[s]
            done.add(s)
    return clock, spans


@pytest.fixture(scope="module")
def pipeline() -> Graph:
    return parse_dot(dvc(ROOT, "dag", "--dot"))


def test_the_pipelines_graph_is_read_whole(pipeline):
    assert set(pipeline.before) == set(MINUTES)
    assert pipeline.before["check"] == {"learn", "nerf_fit", "watch", "backgrounds"}
    assert pipeline.chain("capture") == 9 and pipeline.chain("evaluate") == 1
    assert pipeline.before["refine"] == {"detect", "crop_pose", "paper_set", "nerf_fit", "watch", "testsets"}
    assert pipeline.before["evaluate"] >= {"detect", "refine"} and "crop_pose" not in pipeline.before["evaluate"]


def test_independent_stages_share_the_cores_and_learn_runs_alone(pipeline):
    weight = stage_weights(ROOT / "params.yaml", pipeline.before)
    assert weight["learn"] == 2 and weight["check"] == 1
    one, _ = simulate(pipeline, weight, 1)
    two, spans = simulate(pipeline, weight, 2)
    assert one == pytest.approx(sum(MINUTES.values()))
    # Side by side after learn: check, and crop_pose once the short paper_set (which waited for
    # learn's two cores) has ended; the detections beside crop_pose, refinement after both.
    assert spans["check"][0] == spans["paper_set"][0] == spans["learn"][1]
    assert spans["crop_pose"][0] == spans["paper_set"][1]
    assert spans["detect"][0] == spans["check"][1] < spans["crop_pose"][1]
    assert spans["refine"][0] == max(spans["detect"][1], spans["crop_pose"][1])
    assert spans["backgrounds"][0] == spans["nerf_fit"][0]  # the capture's branches at once
    assert all(not (a < spans["learn"][1] and spans["learn"][0] < b) for s, (a, b) in spans.items() if s != "learn")
    assert two <= one - 7.0


def test_a_stage_waits_rather_than_hold_the_core_a_longer_chain_needs():
    g = parse_dot('"a" -> "b";\n"b" -> "wide";\n"wide" -> "end";\n"a" -> "side";')
    weight = {"wide": 2}
    assert next_stages(g, {"a"}, {}, weight, 2) == ["b"]  # side would hold a core when wide is ready
    assert next_stages(g, {"a", "b"}, {}, weight, 2) == ["wide"]
    assert next_stages(g, {"a", "b", "wide"}, {}, weight, 2) == ["end", "side"]
    assert next_stages(g, {"a"}, {}, weight, 1) == ["b"]  # one core: the chain first, side after it
    assert next_stages(g, {"a"}, {"b": 1}, weight, 1) == []


TOY = """\
stages:
  first:
    cmd: python -c "open('first.txt', 'w').write('1')"
    outs: [first.txt]
  left:
    cmd: python log.py left
    deps: [first.txt, log.py]
    outs: [left.txt]
  right:
    cmd: python log.py right
    deps: [first.txt, log.py]
    outs: [right.txt]
  last:
    cmd: python -c "open('last.txt', 'w').write(open('left.txt').read() + open('right.txt').read())"
    deps: [left.txt, right.txt]
    outs: [last.txt]
"""

LOG = """\
import json, sys, time
start = time.time()
time.sleep(2)
if open("fail.txt").read().strip() == sys.argv[1]:
    sys.exit(3)
open(sys.argv[1] + ".txt", "w").write(json.dumps([start, time.time()]))
"""


@pytest.fixture
def toy(tmp_path):
    subprocess.run(["git", "init", "-q"], cwd=tmp_path, check=True)
    dvc(tmp_path, "init", "-q")
    (tmp_path / "dvc.yaml").write_text(TOY)
    (tmp_path / "log.py").write_text(LOG)
    (tmp_path / "fail.txt").write_text("none")
    return tmp_path


def repro(cwd, *args):
    return run([sys.executable, "-c", "import sys; from drwlc.cli.parser import main; sys.exit(main())",
                "repro", *args], cwd)


def test_independent_stages_run_at_once_and_dvc_records_every_one(toy):
    proc = repro(toy, "--jobs", "2")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (a0, a1), (b0, b1) = (json.loads((toy / f"{s}.txt").read_text()) for s in ("left", "right"))
    assert a0 < b1 and b0 < a1, "left and right ran one after the other"
    assert "[left] Running stage 'left'" in proc.stdout
    assert set(yaml.safe_load((toy / "dvc.lock").read_text())["stages"]) == {"first", "left", "right", "last"}
    assert "up to date" in dvc(toy, "status")
    assert "left " in proc.stdout.split("stage  start  minutes")[1]  # the timeline at the end
    again = repro(toy, "--jobs", "2")
    assert again.returncode == 0 and "Running stage" not in again.stdout, again.stdout
    assert "[first]" not in again.stdout  # up to date by `dvc status`: no dvc repro of its own
    (toy / "log.py").write_text(LOG + "# changed\n")
    third = repro(toy, "--jobs", "2")
    ran = {s for s in ("first", "left", "right", "last") if f"Running stage '{s}'" in third.stdout}
    assert third.returncode == 0 and ran == {"left", "right", "last"}, third.stdout  # new times: last again
    assert "[first]" not in third.stdout


def test_a_failed_stage_stops_the_run_with_one_line_and_nothing_after_it(toy):
    (toy / "fail.txt").write_text("left")
    proc = repro(toy, "--jobs", "2")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("error: dvc repro: stage left (exit")
    assert (toy / "right.txt").is_file() and not (toy / "last.txt").exists()  # the running one ended


def test_bad_arguments_are_one_line(toy, capsys):
    here = os.getcwd()
    os.chdir(toy)
    try:
        assert main(["repro", "nosuch"]) == 2
        assert "no stage nosuch in dvc.yaml" in capsys.readouterr().err
        assert main(["repro", "--jobs", "0"]) == 2
    finally:
        os.chdir(here)
