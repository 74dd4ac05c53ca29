# Two entry points on a fresh machine: `make demo` (the main job) and `make test` (the test suite).
# Both create the Python 3.12 virtual environment themselves.
PYTHON ?= $(shell command -v python3.12 || echo /root/.pyenv/versions/3.12.1/bin/python3.12)
VENV := .venv
BIN := $(VENV)/bin
export HF_HUB_OFFLINE := 1
export MUJOCO_GL := egl

.PHONY: install test test-fast demo lint bench-latency

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -e ".[sim,test]"
	# torchcodec cannot load without system FFmpeg; removing it makes LeRobot use pyav with one line
	# of warning instead of pages of tracebacks on every dataset load.
	$(BIN)/pip uninstall -y -q torchcodec
	touch $@

install: $(BIN)/.installed

test: install
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

test-fast: install
	$(BIN)/python -m pytest -q -m "not slow"

demo: install
	$(BIN)/latentfb-bench --preset=demo

lint: install
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

bench-latency: install
	$(BIN)/pip install -q -e ".[bench]"
	$(BIN)/python benchmarks/latency.py
