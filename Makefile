# cheetah-adapt: every target creates .venv and installs the project on first use.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: setup test test-all bench demo walk-check clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

## The main job: stand the robot up, walk a scripted command sequence, print tracking, write plot + render.
demo: setup
	$(PY) -m tools.watch --plot out/watch.png --render out/watch_render.png

## The default test run (unit, contract and short closed-loop tests; a few minutes on 2 cores).
test: setup
	$(PY) -m pytest -q tests

## Benchmarks: print figures and write bench/results.json.
bench: setup
	$(PY) -m tools.bench --out bench/results.json

walk-check: setup
	$(PY) -m tools.walk_check --episodes 100 --seed 0

clean:
	rm -rf $(VENV) build out .pytest_cache
