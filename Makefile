# Two commands do all set-up: `make demo` and `make test` (see README.md).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export RERUN_ANALYTICS := 0
export MPLBACKEND := Agg

.PHONY: setup demo test test-slow lint bench acceptance clean

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch: the CPU wheel that lies on this machine's disk; the library itself only asks torch>=2.2
	$(BIN)/python -m pip install -q "torch==2.13.0"
	$(BIN)/python -m pip install -q -e ".[dev]"
	$(BIN)/rerun analytics disable >/dev/null 2>&1 || true
	@touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/rina-logs demo --out outputs/demo

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/ruff check rina_logs importers replay tests benchmarks scripts
	$(BIN)/mypy

# speed figures (each script prints JSON); minutes, not seconds
bench: $(STAMP)
	@for b in benchmarks/*_speed.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

# the long acceptance runs behind the README's figures (tens of minutes on 2 cores)
acceptance: $(STAMP)
	$(BIN)/python -m pytest -q -m slow
	$(BIN)/python benchmarks/controller_speed.py --table
	$(BIN)/python benchmarks/diagnose_acceptance.py --all --closed-loop
	$(BIN)/python benchmarks/train_speed.py --out outputs/bench_train --twin
	$(BIN)/python benchmarks/replay_acceptance.py --work outputs/replay_acceptance

clean:
	rm -rf $(VENV) outputs
