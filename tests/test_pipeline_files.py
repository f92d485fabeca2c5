"""params.yaml and dvc.yaml are what their one source writes (`drwlc params`, `drwlc dvc-yaml`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from drwlc.cli.parser import main
from drwlc.core.config import from_params, knob
from drwlc.core.errors import InputError
from drwlc.pipeline import dvc_yaml, params_yaml
from drwlc.pipeline.sections import SECTIONS, section_class
from drwlc.pipeline.stages import STAGES

ROOT = Path(__file__).resolve().parents[1]
MACHINE_WORDS = ("threads", "workers", "prefetch", "num_workers")


def test_dvc_yaml_is_what_the_registry_writes(capsys):
    assert main(["dvc-yaml", "--check", "--root", str(ROOT)]) == 0, capsys.readouterr().out


def test_params_yaml_is_what_the_dataclasses_write(capsys):
    assert main(["params", "--check", "--defaults", "--file", str(ROOT / "params.yaml")]) == 0, \
        capsys.readouterr().out


def test_every_stage_script_is_registered_and_every_registered_one_exists():
    scripts = {p.name for p in (ROOT / "stages").glob("*.py")}
    assert scripts == {f"{s.name}.py" for s in STAGES}


def test_params_yaml_is_short_and_holds_no_machine_setting():
    text = (ROOT / "params.yaml").read_text()
    assert len(text.splitlines()) <= 220
    leaves = params_yaml.all_leaves()
    assert not [k for k in leaves if k.split(".")[-1] in MACHINE_WORDS]


def test_every_setting_has_a_meaning():
    missing = []
    for name in SECTIONS:
        for f in params_yaml.user_fields(section_class(name)):
            if not f.metadata.get("help"):
                missing.append(f"{name}.{f.name}")
    assert not missing, f"knob(..., help=...) missing: {missing}"


def test_render_keeps_a_users_values_and_rejects_unknown_keys(tmp_path):
    values = yaml.safe_load((ROOT / "params.yaml").read_text())
    values["watch"]["theta_step"] = 10
    text = params_yaml.render(values)
    assert yaml.safe_load(text)["watch"]["theta_step"] == 10
    assert yaml.safe_load(text) == values
    values["watch"]["no_such_knob"] = 1
    with pytest.raises(InputError, match="watch.no_such_knob"):
        params_yaml.render(values)


def test_a_changed_file_fails_the_check(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text(params_yaml.render().replace("theta_step: 2  #", "theta_step: 10  #"))
    assert params_yaml.check(path, defaults=True)  # not the defaults
    assert not params_yaml.check(path)  # but as written for its own values
    path.write_text(path.read_text().replace("theta_step: 10  #", "theta_step: 10 #"))
    assert params_yaml.check(path)
    written = (ROOT / "dvc.yaml").read_text()
    assert not dvc_yaml.check(ROOT, written)
    assert dvc_yaml.check(ROOT, written.replace("      - drwlc/core/io.py\n", "", 1))  # a dep dropped by hand
    (tmp_path / "stages").mkdir()
    (tmp_path / "params.yaml").write_text((ROOT / "params.yaml").read_text())
    with pytest.raises(InputError, match="stages/capture.py: the script of the registered stage capture is missing"):
        dvc_yaml.render(tmp_path)


@dataclasses.dataclass(frozen=True)
class Toy:
    steps: int = knob(3, 1, 10, help="optimizer steps")
    near: float = knob(0.05, 0.0, 1.0, help="nothing nearer the camera", fixed=True)


def test_a_fixed_setting_is_refused_in_a_params_file_in_one_line():
    assert from_params(Toy, {"steps": 4}, "toy").steps == 4
    with pytest.raises(InputError, match=r"^params.yaml: toy.near is fixed in .*test_pipeline_files.py, not a param"):
        from_params(Toy, {"near": 0.1}, "toy", strict=True)
    assert Toy(near=0.1).near == 0.1  # code may still set it
    assert from_params(Toy, {"near": 0.1}, "toy").near == 0.1  # and a config read back from a checkpoint


def test_param_leaves_name_a_missing_setting():
    with pytest.raises(InputError, match="capture.nothing is missing"):
        dvc_yaml.param_leaves({"capture": {}}, ("capture.nothing",))
