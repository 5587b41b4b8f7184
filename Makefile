# Two commands on a fresh machine:  `make train`  and  `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

# The venv's own pip (Python 3.10+ ships one that installs editable pyproject packages); --no-compile skips
# byte-compiling every installed file (Python compiles the modules it imports, once, on first use).
$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --no-compile -e '.[test]'
	touch $(STAMP)

.PHONY: install train test test-all lint format bench anchors
install: $(STAMP)

train: $(STAMP)
	$(BIN)/python train.py $(ARGS)

# The quick suite (no `slow` end-to-end runs), one pytest worker per core, compiled at XLA's optimisation
# level 0 (tests/conftest.py); `make test-all` is what CI runs: everything but `heavy`, at XLA's own level.
# Timings: docs/performance.md.
test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --dist loadfile --no-loadscope-reorder $(ARGS)

test-all: $(STAMP)
	MJX_STARTS_TEST_XLA_OPT=default $(BIN)/python -m pytest -q -n auto --dist loadfile --no-loadscope-reorder -m 'not heavy' $(ARGS)

lint: $(STAMP)
	$(BIN)/ruff format --check .
	$(BIN)/ruff check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

# SB3 reference anchors (benchmarks/anchors/): their own venv, since gymnasium-robotics' Fetch needs mujoco 3.3.7.
ANCHORS := .venv-anchors
$(ANCHORS)/.installed: benchmarks/anchors/requirements.txt
	$(PY) -m venv $(ANCHORS)
	$(ANCHORS)/bin/pip install -q --upgrade pip
	$(ANCHORS)/bin/pip install -q -r benchmarks/anchors/requirements.txt
	touch $(ANCHORS)/.installed

anchors: $(ANCHORS)/.installed
