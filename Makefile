# Set-up and everyday commands. `make demo` and `make test` work on a fresh machine.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: demo test test-quick lint format bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	sh scripts/system-deps.sh
	$(BIN)/pip install --quiet -e '.[test,vizdoom,ray,rllib,sb3]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/hpsp demo --out runs/demo

# The suite on TEST_WORKERS processes (pytest-xdist; 0 runs it in this one). Tests sharing the
# session's Ray cluster are kept on one worker (tests/conftest.py).
TEST_WORKERS ?= 2
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup

# The inner loop: every test not marked slow (under 5 minutes here). `make test` runs them all.
test-quick: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: $(STAMP)
	$(BIN)/pip install --quiet -e '.[bench]'
	for b in world combat sound fsm env video train; do $(BIN)/python benchmarks/$$b.py --out benchmarks/$$b.json || exit 1; done

clean:
	rm -rf $(VENV) runs build *.egg-info
