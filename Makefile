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
	$(BIN)/terrainctl ingest fixtures/dataset -o demo-out/fixtures/captures --force
	for preset in $(PRESETS); do \
	  $(BIN)/terrainctl synth-dataset demo-out/$$preset/logs --preset $$preset --scale small && \
	  $(BIN)/terrainctl ingest demo-out/$$preset/logs -o demo-out/$$preset/captures && \
	  $(BIN)/terrainctl features demo-out/$$preset/captures -o demo-out/$$preset/features \
	    $$(case $$preset in gait-grid) echo --extractor accel-trial;; \
	                        bounce5) echo $(BOUNCE_FEATURES);; esac) \
	    || exit 1; \
	done
	WALAS12_SCALE=$(WALAS12_SCALE) TERRAINCTL=$(BIN)/terrainctl PYTHON=$(BIN)/python demo/learn.sh
	WALAS12_SCALE=$(WALAS12_SCALE) TERRAINCTL=$(BIN)/terrainctl demo/control.sh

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

## bench: the ingest and training benchmarks (side by side with plain rosbags / mcap / sklearn)
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_ingest.py
	$(BIN)/python benchmarks/bench_train.py

clean:
	rm -rf $(VENV) demo-out benchmarks/out .pytest_cache .mypy_cache .ruff_cache
