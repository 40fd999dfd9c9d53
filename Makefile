# pearl-fluid: the two commands of the README, and their set-up.
#
#   make run     set everything up, then a short CPU meta-training run on BallLift
#   make test    set everything up, then the test suite
#
# Set-up creates .venv with $(PYTHON), installs torch first (so the package's unpinned
# `torch` requirement is already satisfied and pip never pulls a second build), then the
# package in editable mode with the dev and bench extras.
#
# Torch build: TORCH_SPEC (default torch==2.13.0, which this project's CI machine holds on
# disk as a CPU build). On a GPU machine, `make run TORCH_INDEX_URL=https://download.pytorch.org/whl/cu128`
# installs the CUDA build of the same release; any pip index or spec works.

PYTHON ?= python3.11
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
TORCH_INDEX_URL ?=
PYTEST_ARGS ?=

BIN := $(VENV)/bin
STAMP := $(VENV)/.pearl-fluid-installed
TORCH_INDEX_FLAG := $(if $(TORCH_INDEX_URL),--index-url $(TORCH_INDEX_URL),)

.PHONY: setup run test test-fast test-readme lint format bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found; install Python 3.11 or pass PYTHON=/path/to/python3.11" >&2; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet $(TORCH_INDEX_FLAG) "$(TORCH_SPEC)"
	$(BIN)/python -m pip install --quiet -e ".[dev,bench,study]"
	@touch $(STAMP)

run: setup
	$(BIN)/pearl-fluid-train experiment=quickstart

test: setup
	$(BIN)/python -m pytest $(PYTEST_ARGS)

test-fast: setup
	$(BIN)/python -m pytest -m "not slow" $(PYTEST_ARGS)

test-readme: setup
	$(BIN)/python -m pytest -m readme tests/test_readme.py $(PYTEST_ARGS)

lint: setup
	$(BIN)/ruff check pearl_fluid tests experiments
	$(BIN)/ruff format --check pearl_fluid tests experiments

format: setup
	$(BIN)/ruff format pearl_fluid tests experiments
	$(BIN)/ruff check --fix pearl_fluid tests experiments

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .ruff_cache
