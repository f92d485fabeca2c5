"""The one config mechanism: frozen dataclasses read by `from_params`, defaults equal to params.yaml."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from drwlc.capture.config import CaptureConfig
from drwlc.core.config import from_params, knob
from drwlc.core.errors import InputError
from drwlc.detr.config import LearnConfig
from drwlc.pipeline.params_yaml import user_values
from drwlc.pipeline.sections import SECTIONS as CLASSES
from drwlc.pipeline.sections import section_class
from drwlc.sim.backgrounds import BackgroundsConfig
from drwlc.sim.effects import CameraEffects

ROOT = Path(__file__).resolve().parents[1]
PARAMS = yaml.safe_load((ROOT / "params.yaml").read_text())
SECTIONS = {name: section_class(name) for name in CLASSES}
# Where a default differs from params.yaml on purpose: none today.
DIFFERENT_ON_PURPOSE: dict[str, object] = {}


def _leaves(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def test_every_section_has_a_config_class():
    assert set(PARAMS) == set(SECTIONS)


@pytest.mark.parametrize("name", sorted(SECTIONS))
def test_dataclass_defaults_equal_params_yaml_key_for_key(name):
    defaults = dict(_leaves(user_values(SECTIONS[name]())))
    params = dict(_leaves(PARAMS[name]))
    assert set(defaults) == set(params), f"{name}: keys differ {set(defaults) ^ set(params)}"
    for key, value in params.items():
        if f"{name}.{key}" in DIFFERENT_ON_PURPOSE:
            continue
        assert defaults[key] == value, f"{name}.{key}: default {defaults[key]!r}, params.yaml {value!r}"


@pytest.mark.parametrize("name", sorted(SECTIONS))
def test_params_yaml_passes_its_own_checks(name):
    assert from_params(SECTIONS[name], PARAMS[name], name, strict=True) == SECTIONS[name]()


@dataclasses.dataclass(frozen=True)
class Inner:
    a: float = knob(1.0, 0.0, 2.0)
    b: list = knob([1, 2], length=2, items=(0, 10))


@dataclasses.dataclass(frozen=True)
class Outer:
    n: int = knob(3, 1, 5)
    mode: str = knob("x", choices=("x", "y"))
    maybe: float | None = knob(None, 0.0, 1.0)
    flag: bool = knob(True)
    inner: Inner = knob(Inner(a=0.5))

    def validate(self, where):
        if self.n == 4:
            raise where.error(".n=4 is unlucky")


@pytest.mark.parametrize("section, message", [
    ({"m": 1}, "params.yaml: toy.m is not a known parameter (known: n, mode, maybe, flag, inner)"),
    ({"n": 0}, "params.yaml: toy.n=0 must be an integer in [1, 5]"),
    ({"n": 2.5}, "params.yaml: toy.n=2.5 must be an integer in [1, 5]"),
    ({"n": True}, "params.yaml: toy.n=True must be an integer in [1, 5]"),
    ({"mode": "z"}, "params.yaml: toy.mode='z' must be one of x, y"),
    ({"maybe": 2.0}, "params.yaml: toy.maybe=2.0 must be a number in [0, 1] or null"),
    ({"flag": "yes"}, "params.yaml: toy.flag='yes' must be true or false"),
    ({"inner": {"a": 3}}, "params.yaml: toy.inner.a=3 must be a number in [0, 2]"),
    ({"inner": {"b": [1]}}, "params.yaml: toy.inner.b=[1] must be a list of 2 numbers in [0, 10]"),
    ({"inner": {"c": 1}}, "params.yaml: toy.inner.c is not a known parameter (known: a, b)"),
    ({"inner": 5}, "params.yaml: toy.inner must be a mapping of parameters (got 5)"),
    ({"n": 4}, "params.yaml: toy.n=4 is unlucky"),
])
def test_bad_values_get_one_line_naming_key_and_section(section, message):
    with pytest.raises(InputError) as e:
        from_params(Outer, section, "toy")
    assert str(e.value) == message


def test_missing_keys_take_the_parents_defaults_and_configs_are_frozen():
    cfg = from_params(Outer, {"inner": {"b": [3, 4]}, "maybe": None}, "toy")
    assert cfg.inner == Inner(a=0.5, b=[3, 4]) and cfg.n == 3 and cfg.maybe is None
    assert from_params(Outer, None, "toy") == Outer()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.n = 5
    # Mutable defaults are not shared between instances.
    assert Outer().inner.b is not Outer().inner.b


def test_shared_dataclasses_keep_each_sections_defaults():
    # CameraEffects is the capture's, the backgrounds', the test sets' and learn's: four defaults.
    assert CaptureConfig().effects == CameraEffects()
    assert BackgroundsConfig().effects.exposure_jitter == PARAMS["backgrounds"]["effects"]["exposure_jitter"]
    assert LearnConfig().augment.effects.noise_std == PARAMS["learn"]["augment"]["effects"]["noise_std"]
    partial = from_params(LearnConfig, {"augment": {"effects": {"blur_sigma": 0.0}}}, "learn")
    assert partial.augment.effects.noise_std == LearnConfig().augment.effects.noise_std
