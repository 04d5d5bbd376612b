# Two commands: `make demo` and `make test`. Each sets up .venv when missing.
# `make test-cluster`: the SLURM test on a single-node SLURM from Debian's packages (cluster-setup installs them).
SHELL := /bin/bash
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

export PREFECT_SERVER_ANALYTICS_ENABLED := false
export HF_HUB_OFFLINE := 1
export TRANSFORMERS_OFFLINE := 1
export NUMBA_CACHE_DIR := $(CURDIR)/.cache/numba

.PHONY: setup browser demo test clean cluster-setup test-cluster

setup: $(STAMP)

$(STAMP): requirements.txt requirements-nodeps.txt pyproject.toml
	@if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then \
	  (apt-get update -qq && apt-get install -y -qq libusb-1.0-0) || echo "warning: could not install libusb-1.0-0 (open3d needs it)"; fi
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -r requirements.txt
	# open-clip-torch and segment-anything without deps: their torchvision/timm have no wheel for this CPU torch
	$(BIN)/pip install -q --no-deps -r requirements-nodeps.txt
	$(BIN)/python -c "import pycut_pursuit, grid_graph" 2>/dev/null || \
	  $(BIN)/pip install -q --no-build-isolation --no-binary pycut-pursuit,pygrid-graph --no-deps \
	    pycut-pursuit==0.1.3 pygrid-graph==0.0.3
	$(BIN)/pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

# Debian's chromium for tests/viz/test_browser.py (the report and a scene page in a real browser)
browser:
	@command -v chromium >/dev/null || (apt-get update -qq && apt-get install -y -qq chromium) || \
	  echo "warning: could not install chromium: tests/viz/test_browser.py will be skipped"

demo: setup
	$(BIN)/relags demo

test: setup browser
	$(BIN)/python -m pytest -m "not gpu and not slow and not cluster" $(PYTEST_ARGS)

cluster-setup:
	@for t in munged slurmctld slurmd sbatch sacct; do command -v $$t >/dev/null || test -x /usr/sbin/$$t || missing=1; done; \
	if [ -n "$$missing" ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends slurm-wlm munge; fi

test-cluster: setup cluster-setup
	$(BIN)/python -m pytest -m cluster tests/cluster $(PYTEST_ARGS)

clean:
	rm -rf $(VENV) .cache
