"""benchmarks/check_variants.py: the stage commands it runs and the params it writes."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import check_variants as cv  # noqa: E402


def test_commands_are_dvc_yamls_with_the_variant_paths(tmp_path):
    cmd = cv.stage_command("check", {"--out": "v/check", "--reports": "v/rep"}, tmp_path / "p.yaml")
    assert cmd[0] == sys.executable and cmd[1] == "stages/check.py"
    assert cmd[cmd.index("--out") + 1] == "v/check" and cmd[cmd.index("--reports") + 1] == "v/rep"
    assert cmd[cmd.index("--model") + 1] == "data/learn/model.pt"  # the pipeline's own learn model
    assert cmd[-3:] == ["--params", str(tmp_path / "p.yaml"), "--no-progress"]
    ev = cv.stage_command("evaluate", {"--models": "check=v/model.pt"}, tmp_path / "p.yaml")
    assert ev[ev.index("--models") + 1] == "check=v/model.pt"


def test_overrides_change_only_check_and_evaluate():
    params = cv.variant_params(["check.shared_lr_scale=0.3", "check.loss.code=5"], refined=False)
    assert params["check"]["shared_lr_scale"] == 0.3 and params["check"]["loss"]["code"] == 5
    assert params["evaluate"]["refine_model"] is None
    assert cv.variant_params([], refined=True)["evaluate"]["refine_model"] == "check"
    with pytest.raises(SystemExit, match="only check"):
        cv.variant_params(["learn.steps=3"], refined=False)


def test_table_rows():
    s = {"name": "v", "overrides": ["check.ema=0.9"], "sets": {"clean": {"map": 0.8, "theta_mean_deg": 2.5}}}
    text = cv.table([s])
    assert "| v | check.ema=0.9 | 0.800 | 2.50 | - |" in text
