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


# Sections that belong to no stage of their own, and the stage that reads them.
READ_BY = {"refine": "evaluate"}


def test_every_param_of_a_stage_section_is_declared_by_that_stage():
    for section, values in PARAMS.items():
        stage = READ_BY.get(section, section)
        assert stage in STAGES, f"params.yaml section {section!r} has no stage"
        declared = set(STAGES[stage].get("params", []))
        missing = set(_leaves(values, section)) - declared
        assert not missing, f"stage {section} does not declare {sorted(missing)}"
