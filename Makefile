# Quick start: `make demo` (set up + train PIP briefly) and `make test` (set up + run the tests but the slow ones).
# `make test-all` runs the whole suite, the tests marked slow included: what .ci/run runs.
# Everything installs into $(VENV). TORCH_SPEC selects the torch build installed first: the default is
# the CPU build of torch 2.13.0; on a CUDA machine use e.g. `make test TORCH_SPEC=torch`. tests/test_wheel.py
# installs the same build into its fresh environment.
PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
export TORCH_SPEC
PY := $(VENV)/bin/python
STAMP := $(VENV)/.sb3-pip-installed
# tests in TEST_WORKERS processes (pytest-xdist); the tests of one xdist_group (tests/test_wheel.py) share a process
TEST_WORKERS ?= 2
PYTEST := $(PY) -m pytest -q -ra -n $(TEST_WORKERS) --dist loadgroup

.PHONY: install demo test test-all lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH_SPEC)"
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(PY) -m sb3_pip.demo

test: $(STAMP)
	$(PYTEST) -m "not slow"

test-all: $(STAMP)
	$(PYTEST)

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

clean:
	rm -rf $(VENV) build dist *.egg-info
