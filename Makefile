# Two commands do all the set-up on a fresh machine:
#   make demo   run the main job on the embedded defaults
#   make test   run the test suite
# Both create .venv on demand and install the project into it with the extras they need
# (decoder: Pinocchio and the CAN stack; view: viser; plots: matplotlib; test).
# `make test` also builds the controller-only venv (.venv-controller: `pip install
# gesture-bridge`, no extras) that tests/test_install_split.py drives a decoder from;
# `make camera-venv` builds the MediaPipe one (numpy < 2, so never beside Pinocchio) that
# tests/test_camera.py uses (its tests skip, saying so, where it is absent).

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CONTROLLER_VENV := .venv-controller
CAMERA_VENV := .venv-camera

.PHONY: demo test test-fast lint bench clean controller-venv camera-venv

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[decoder,view,plots,test]'
	touch $(STAMP)

# a fresh venv (not --system-site-packages: it must not see Pinocchio) with the controller
# side alone, as `pip install gesture-bridge` gives it
controller-venv: $(CONTROLLER_VENV)/.installed
$(CONTROLLER_VENV)/.installed: pyproject.toml
	test -x $(CONTROLLER_VENV)/bin/python || $(PYTHON) -m venv $(CONTROLLER_VENV)
	$(CONTROLLER_VENV)/bin/python -m pip install --quiet -e .
	touch $@

# the controller side with the camera extra (MediaPipe), and scikit-image for the sample
# photo the camera test runs on
camera-venv: $(CAMERA_VENV)/.installed
$(CAMERA_VENV)/.installed: pyproject.toml
	test -x $(CAMERA_VENV)/bin/python || $(PYTHON) -m venv $(CAMERA_VENV)
	$(CAMERA_VENV)/bin/python -m pip install --quiet -e '.[camera]' scikit-image
	touch $@

demo: $(STAMP)
	$(BIN)/gesture-bridge demo

# the whole suite (what .ci/run runs), after the linter
test: lint $(CONTROLLER_VENV)/.installed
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
	rm -rf $(VENV) $(CONTROLLER_VENV) $(CAMERA_VENV) build *.egg-info
