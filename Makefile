# `make run`  : create .venv, install, and run the whole pipeline (dvc repro).
# `make test` : create .venv, install, lint (ruff) and run the test suite on both cores (pytest-xdist).
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
export PATH := $(abspath $(BIN)):$(PATH)

.PHONY: install run test clean-venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed: requirements.txt pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -r requirements.txt
	$(BIN)/pip install --quiet --no-deps -e .
	touch $@

install: $(VENV)/.installed

run: install
	$(BIN)/dvc repro
	$(BIN)/drwlc summary

test: install
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n 2 --dist loadfile  # both cores; a file's tests on one worker (module fixtures built once)

clean-venv:
	rm -rf $(VENV)
