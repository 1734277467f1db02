# cheetah-adapt: every target creates .venv and installs the project on first use.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: setup test bench soak demo watch walk-check models experiments report tables suite clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,cluster]'
	$(PY) -m tools.operate.warm_caches
	touch $(STAMP)

## The main job: robot, adapter and timeline over LCM (lockstep), forward 0.5, then 1.0 (2-8 s), then 0.5 m/s,
## the Figure 6 lateral kicks at 5, 10, 15, 20 s (3 of 4 at 0.5 m/s), without and with adaptation;
## out/demo.mp4 (side by side), out/demo.png (lateral error) and the post-kick error cut. See docs/demo.md.
demo: setup
	$(PY) -m tools.paper.demo --duration 24

## In-process scripted walk with tracking summary, plot and offscreen render.
watch: setup
	$(PY) -m tools.operate.watch --plot out/watch.png --render out/watch_render.png

## The default test run (unit, contract and short closed-loop tests; a few minutes on 2 cores).
test: setup
	$(PY) -m pytest -q -n auto --maxprocesses 4 --dist loadgroup tests

## Benchmarks: print figures, write bench/results.json and bench/runs/, and the table of docs/performance.md.
bench: setup
	$(PY) -m tools.bench.run --out bench/results.json
	$(PY) -m tools.bench.bench_table

## Soak: 60 minutes of robot time, lockstep, mpc+finetune, the paper's disturbances; results/soak.json and .png.
soak: setup
	$(PY) -m tools.faults.soak --minutes 60

walk-check: setup
	$(PY) -m tools.pipeline.walk_check --episodes 100 --seed 0

## Regenerate the shipped models: 12,000 paper-distribution episodes (resumable shards under data/), the H = 10 MLP,
## the DMDc fit, and adapter/models/manifest.json written by the run (about an hour of both cores here).
## make models MODELS_ARGS="--distribution clipped --episodes 1000" builds the earlier clipped recipe.
models: setup
	$(PY) -m tools.pipeline.build_models $(MODELS_ARGS)

## Every figure over 3 seeds (tools/paper/figures.py): results/<figure>.json with claims and panels, then the report.
experiments: setup
	$(PY) -m tools.paper.experiments all --seeds 0 1 2

## results/REPORT.md and README's results section, rebuilt from results/*.json alone.
report: setup
	$(PY) -m tools.paper.report

## Tables 1 and 2 (paper distribution, 3 seeds): collects what is missing, resuming from data/shards/.
## make tables TABLES_ARGS=--quick uses the data already on disk only; rows without data are marked missing.
tables: setup
	$(PY) -m tools.paper.paper_tables $(TABLES_ARGS)

## Disturbance suite (config/suite.yaml: tuning and validation cases), guard on and off: results/suite.json and .png;
## then each case's floor (the MLP's own error against the disturbance's part): results/suite_floor.json.
suite: setup
	nice -n 10 $(PY) -m tools.paper.disturbance_suite.cli --workers 2
	nice -n 10 $(PY) -m tools.paper.disturbance_suite.floor --workers 2

clean:
	rm -rf $(VENV) build out .pytest_cache
