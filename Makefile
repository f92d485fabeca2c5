# `make run`  : create .venv, install, and run the whole pipeline (dvc repro).
# `make test` : create .venv, install, lint (ruff) and run the test suite on both cores (pytest-xdist).
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
export PATH := $(abspath $(BIN)):$(PATH)

.PHONY: install run test clean-venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

# uv installs the pinned requirements in a minute where pip took two (it unpacks and compiles the
# bytecode on both cores); it is given pip's own wheel folders and indexes (the CPU torch wheel on
# this disk), every index weighed as pip weighs them; pip does the install where uv cannot.
UV_SOURCES = $(foreach f,$(sort $(PIP_FIND_LINKS) $(shell $(PYTHON) -m pip config get global.find-links 2>/dev/null)),--find-links $(f)) \
             $(foreach i,$(shell $(PYTHON) -m pip config get global.extra-index-url 2>/dev/null),--extra-index-url $(i))

$(VENV)/.installed: requirements.txt pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet uv==0.9.0
	$(BIN)/uv pip install --quiet --compile-bytecode --index-strategy unsafe-best-match --python $(BIN)/python $(UV_SOURCES) -r requirements.txt \
	  || $(BIN)/pip install --quiet -r requirements.txt
	$(BIN)/pip install --quiet --no-deps -e .
	touch $@

install: $(VENV)/.installed

# `drwlc repro` is `dvc repro` with the independent stages side by side on both cores (check beside
# crop_pose, testsets beside nerf_fit); the same stages, outputs and dvc.lock.
run: install
	$(BIN)/drwlc repro
	$(BIN)/drwlc summary

test: install
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n 2 --dist loadfile  # both cores; a file's tests on one worker (module fixtures built once)

clean-venv:
	rm -rf $(VENV)
