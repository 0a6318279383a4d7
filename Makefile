# One venv for everything; every target sets it up first.
VENV ?= .venv
PY := $(VENV)/bin/python
BIN := $(VENV)/bin
SPEEDUP ?= 20

.PHONY: setup demo test lint bench clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml scripts/install-system-deps.sh
	./scripts/install-system-deps.sh
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

# Plan, check and fly the demo scene in the simulator; results under out/.
demo: setup
	$(BIN)/plan-mission --config configs/demo.yaml --out out/plan --plot
	$(BIN)/check-mission out/plan/path.csv --config configs/demo.yaml --cloud out/scene/church.ply \
	    --box 7.8 -0.45 2.3 16.2 -0.15 11.7 0
	$(BIN)/fly-mission out/plan/path.csv --config configs/demo.yaml --dry-run --autopilot ardupilot --speedup $(SPEEDUP) --log-dir out/flight --plot
	$(BIN)/render-images out/flight --config configs/demo.yaml
	$(BIN)/stitch-mosaic out/flight/images --plan out/plan/plan.json --flight out/flight/flight.jsonl -o out/mosaic

test: setup
	$(PY) -m pytest -q

lint: setup
	$(BIN)/ruff check .

# The benchmarks that need nothing but the repo; those that fly a given path on a given
# vehicle (the SITLs, two cores pinned) take it on their command line: docs/benchmarks.md.
BENCH_BY_HAND := bench_sitl bench_tracking bench_capture_margins bench_idle_core

bench: setup
	for b in benchmarks/bench_*.py; do \
	    case " $(BENCH_BY_HAND) " in *" $$(basename $$b .py) "*) echo "skip $$b (by hand)"; continue;; esac; \
	    $(PY) $$b || exit 1; done

clean:
	rm -rf out .pytest_cache
