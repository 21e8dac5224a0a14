# Two commands do all set-up: `make demo` and `make test` (see README.md).
SHELL := bash
.SHELLFLAGS := -o pipefail -c
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export RERUN_ANALYTICS := 0
export MPLBACKEND := Agg

.PHONY: setup demo test test-acceptance test-slow test-latest upgrade lint bench acceptance clean

LOCK := requirements.lock
# the CPU torch wheel lies on these machines' disk (/opt/wheels); pip finds it there by its exact version
FIND_LINKS := $(if $(wildcard /opt/wheels),--find-links /opt/wheels,)

# The set-up installs the lock exactly (every transitive package, exact versions, hashes), then the
# project itself without touching the dependency set. `make upgrade` refreshes the lock.
$(STAMP): pyproject.toml $(LOCK)
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	@$(BIN)/python -m pip --version >/dev/null 2>&1 || $(BIN)/python -m ensurepip >/dev/null  # a venv made without pip (uv)
	$(BIN)/python -m pip install -q $(FIND_LINKS) --require-hashes --no-deps -r $(LOCK) 2>&1 | { grep -v 'is ignored: it is neither a file nor a directory' || true; }
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
	$(BIN)/python -m pip check
	$(BIN)/rerun analytics disable >/dev/null 2>&1 || true
	@touch $(STAMP)

# Re-resolve the lock to the newest versions pyproject.toml allows (torch stays on requirements-pins.txt).
upgrade: $(STAMP)
	$(BIN)/uv pip compile pyproject.toml --extra dev -c requirements-pins.txt $(FIND_LINKS) --generate-hashes \
		--python-version 3.11 --upgrade -q -o $(LOCK)
	@echo "lock refreshed: review 'git diff $(LOCK)', then 'make test' (the set-up reinstalls from it)"

# The suite against the newest allowed versions, in a scratch environment: see an upstream break before users do.
LATEST := $(or $(TMPDIR),/tmp)/rina-logs-latest
test-latest: $(STAMP)
	rm -rf $(LATEST) && mkdir -p $(LATEST)
	$(BIN)/uv pip compile pyproject.toml --extra dev -c requirements-pins.txt $(FIND_LINKS) --python-version 3.11 \
		--upgrade -q -o $(LATEST)/latest.txt
	$(BIN)/uv venv -q -p $(BIN)/python $(LATEST)/venv
	VIRTUAL_ENV=$(LATEST)/venv $(BIN)/uv pip install -q $(FIND_LINKS) -r $(LATEST)/latest.txt
	VIRTUAL_ENV=$(LATEST)/venv $(BIN)/uv pip install -q --no-deps -e .
	@$(BIN)/python scripts/lock_diff.py $(LOCK) $(LATEST)/latest.txt
	$(LATEST)/venv/bin/python -m pytest -q -x

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/rina-logs demo --out outputs/demo

# tiers (pyproject.toml, tests/conftest.py): unit + integration here; acceptance and slow apart
test: $(STAMP)
	$(BIN)/python -m pytest -q

test-acceptance: $(STAMP)
	$(BIN)/python -m pytest -q -m "acceptance and not slow"

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/ruff check rina_logs importers replay tests benchmarks scripts
	$(BIN)/ruff format --check rina_logs importers replay tests benchmarks scripts
	$(BIN)/mypy
	$(BIN)/python scripts/check_layers.py  # the architecture contract ([tool.importlinter] in pyproject.toml)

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
