# Two commands for a newcomer: `make demo` and `make test`. Both set themselves up.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-$(shell cksum pyproject.toml | cut -d' ' -f1)
# walas12 runs in demo/learn.sh at WALAS12_SCALE (paper: the seed's counts, ~4 min)
PRESETS ?= gait-grid bounce5 hybrid5
WALAS12_SCALE ?= paper
BOUNCE_FEATURES ?= --extractor bounce

.PHONY: demo test lint fixtures bench clean

# every terrainctl call of the demo goes through demo/timed.sh, which logs its wall time
DEMO_TIMES ?= demo-out/step-times.tsv
TIMED := demo/timed.sh
export DEMO_TIMES
export TERRAINCTL_BIN := $(BIN)/terrainctl

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	rm -f $(VENV)/.installed-*
	touch $(STAMP)

## demo: the fixture dataset and every simulated world through every stage that exists, then
## train / evaluate / fuse: seed 000 Tables 1-4 (walas12, paper counts) and seed 002 Table 2,
## then synth-controller / simulate: the gait supervisor, a route, the locomotion chart
demo: $(STAMP)
	mkdir -p demo-out && : > $(DEMO_TIMES)
	$(TIMED) ingest fixtures/dataset -o demo-out/fixtures/captures --force
	for preset in $(PRESETS); do \
	  $(TIMED) synth-dataset -o demo-out/$$preset/logs --preset $$preset --scale small && \
	  $(TIMED) ingest demo-out/$$preset/logs -o demo-out/$$preset/captures && \
	  $(TIMED) features demo-out/$$preset/captures -o demo-out/$$preset/features \
	    $$(case $$preset in gait-grid) echo --extractor accel-trial;; \
	                        bounce5) echo $(BOUNCE_FEATURES);; esac) \
	    || exit 1; \
	done
	WALAS12_SCALE=$(WALAS12_SCALE) TERRAINCTL=$(TIMED) PYTHON=$(BIN)/python demo/learn.sh
	WALAS12_SCALE=$(WALAS12_SCALE) TERRAINCTL=$(TIMED) demo/control.sh
	$(BIN)/python demo/step_times.py $(DEMO_TIMES)

## test: lint, type-check, and run every test (the real-file corpus too when ../shared/realbags exists)
test: $(STAMP) lint
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks fixtures demo
	$(BIN)/ruff format --check src tests benchmarks fixtures demo
	$(BIN)/mypy

## fixtures: regenerate fixtures/dataset with the real writers
fixtures: $(STAMP)
	$(BIN)/python fixtures/make_fixtures.py

## bench: every row of docs/speed.md's speed table, baseline and terrainctl interleaved in one
## run (benchmarks/bench_all.py), then the training benchmark
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_all.py
	$(BIN)/python benchmarks/bench_train.py

clean:
	rm -rf $(VENV) demo-out benchmarks/out .pytest_cache .mypy_cache .ruff_cache
