# Two entry points: `make sitl` (run the simulator) and `make test` (lint, type-check, tests).
# Both create .venv on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: sitl test lint typecheck bench clean

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	$(BIN)/python -m sav_offboard.control.acados_env --check || $(BIN)/pip install --quiet --force-reinstall --no-deps casadi
	touch $(STAMP)

sitl: $(STAMP)
	$(BIN)/sav-sitl

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy sav_offboard sitl

test: lint
	$(BIN)/pytest -q

bench: $(STAMP)
	$(BIN)/python -m bench.solve_time --json
	$(BIN)/python -m bench.observer_step --json
	$(BIN)/python -m bench.sim_speed --json

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache
