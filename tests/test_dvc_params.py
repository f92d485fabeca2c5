"""dvc.yaml declares every knob of params.yaml, leaf by leaf (see the note in dvc.yaml)."""

from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
PARAMS = yaml.safe_load((ROOT / "params.yaml").read_text())
STAGES = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]


def _leaves(d, prefix):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, f"{prefix}.{k}")
        else:
            yield f"{prefix}.{k}"


def _lookup(dotted):
    node = PARAMS
    for part in dotted.split("."):
        node = node[part]
    return node


def test_every_declared_param_exists_and_is_a_leaf():
    for name, stage in STAGES.items():
        for entry in stage.get("params", []):
            assert isinstance(entry, str), f"{name}: only params.yaml entries are used"
            assert not isinstance(_lookup(entry), dict), f"{name}: {entry} is a section; list its leaves"


# Sections whose knobs several stages share out, leaf by leaf: the stages that read them.
READ_BY = {"evaluate": ("paper_set", "detect", "refine", "evaluate")}


def test_every_param_of_a_stage_section_is_declared_by_that_stage():
    for section, values in PARAMS.items():
        stages = READ_BY.get(section, (section,))
        assert all(s in STAGES for s in stages), f"params.yaml section {section!r} has no stage"
        declared = {p for s in stages for p in STAGES[s].get("params", [])}
        missing = set(_leaves(values, section)) - declared
        assert not missing, f"stages {', '.join(stages)} do not declare {sorted(missing)}"


def test_a_refine_or_bootstrap_knob_reruns_no_detection():
    # Detections are a cached output of their own: a refinement or scoring knob leaves them be.
    assert not [p for p in STAGES["detect"]["params"] if p.startswith("refine.")]
    assert "evaluate.bootstrap" not in STAGES["detect"]["params"] + STAGES["refine"]["params"]
