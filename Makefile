# The two commands of the README: `make run` (the main job) and `make test` (the tests).
# Both create or reuse one virtual environment from requirements.txt; idempotent.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

# DDS discovery stays on this machine; never multicast out of the network interface.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export HOME ?= /tmp
export MPLBACKEND := Agg

.PHONY: run test bench experiment venv clean

# transfer_alignment.compile_kernels compiles the numba kernels into their on-disk cache.
venv: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@$(BIN)/python -m pip install --quiet --disable-pip-version-check --upgrade pip 2>&1 | grep -v '^WARNING: Location' || true
	@$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.txt 2>&1 | grep -v '^WARNING: Location' || true
	@$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps -e . 2>&1 | grep -vE 'WARNING: Location|BuildBackendWarning|warnings.warn|^\s*$$|\*\*\*|!!|Please be careful|name as your package|with strategy' || true
	@$(BIN)/python -c "import rclpy, numpy, scipy, rosbags" && $(BIN)/python -m transfer_alignment.compile_kernels && touch $(STAMP)

run: $(STAMP)
	$(BIN)/transfer-alignment demo

test: $(STAMP)
	$(BIN)/python -m pytest -q test

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

experiment: $(STAMP)
	$(BIN)/transfer-alignment experiment --scenario paper --groups 7

clean:
	rm -rf $(VENV) build install log .pytest_cache
