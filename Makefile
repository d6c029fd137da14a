# Two commands do all the set-up on a fresh machine:
#   make demo   run the main job on the embedded defaults
#   make test   run the test suite
# Both create .venv on demand and install the project (with its test extra) into it.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/gesture-bridge demo

# the whole suite (what .ci/run runs), after the linter
test: lint
	$(BIN)/python -m pytest -q

# the pure layers only, without the end-to-end and slow tests (under a minute): the
# developer's loop; `make test` stays the gate
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not e2e and not slow"

lint: $(STAMP)
	$(BIN)/ruff check .

# The four benchmarks, each against the deployed shape (drives in their own process) and,
# where it has one, the in-process mode; `make bench BENCH_ARGS=--quick` for a smoke run.
BENCH_ARGS ?=
bench: $(STAMP)
	$(BIN)/python tools/bench_latency.py $(BENCH_ARGS)
	$(BIN)/python tools/bench_gesture_motion.py $(BENCH_ARGS)
	$(BIN)/python tools/bench_primitives.py $(BENCH_ARGS)
	$(BIN)/python tools/bench_scale.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) build *.egg-info
