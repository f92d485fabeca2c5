"""Machine settings come from the environment or machine.yaml, never from params.yaml."""

from __future__ import annotations

import pytest

from drwlc.core.errors import InputError
from drwlc.core.machine import Machine, cores, machine


def test_defaults_are_this_machines_cores_and_auto_prefetch(tmp_path, monkeypatch):
    monkeypatch.delenv("DRWLC_WORKERS", raising=False)
    monkeypatch.delenv("DRWLC_PREFETCH", raising=False)
    assert machine(tmp_path) == Machine(workers=cores(), prefetch="auto")


def test_the_environment_wins_over_the_file(tmp_path, monkeypatch):
    (tmp_path / "machine.yaml").write_text("workers: 3\nprefetch: off\n")
    monkeypatch.delenv("DRWLC_PREFETCH", raising=False)
    monkeypatch.setenv("DRWLC_WORKERS", "5")
    assert machine(tmp_path) == Machine(workers=5, prefetch="off")


def test_auto_prefetch_only_where_a_core_is_left():
    auto = Machine(workers=1)
    assert auto.prefetch_for(1) == (cores() > 1)
    assert not auto.prefetch_for(cores())
    assert Machine(1, "on").prefetch_for(cores()) and not Machine(1, "off").prefetch_for(1)


@pytest.mark.parametrize("env,value,message", [
    ("DRWLC_WORKERS", "0", "DRWLC_WORKERS='0' must be an integer in"),
    ("DRWLC_WORKERS", "two", "DRWLC_WORKERS='two' must be an integer"),
    ("DRWLC_PREFETCH", "maybe", "DRWLC_PREFETCH='maybe' must be one of auto, on, off"),
])
def test_a_bad_value_is_one_line_naming_it(tmp_path, monkeypatch, env, value, message):
    monkeypatch.setenv(env, value)
    with pytest.raises(InputError, match=message):
        machine(tmp_path)


def test_a_bad_file_is_one_line_naming_it(tmp_path, monkeypatch):
    monkeypatch.delenv("DRWLC_WORKERS", raising=False)
    (tmp_path / "machine.yaml").write_text("threads: 4\n")
    with pytest.raises(InputError, match="machine.yaml: must be a mapping of workers and prefetch"):
        machine(tmp_path)
