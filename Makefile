# hemosph: two commands from a fresh machine (Python 3.11, pip, gcc, make):
#   make run   - create .venv if missing, install, run the main job on the default scene
#   make test  - same install, then the test suite
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export NUMBA_CACHE_DIR ?= $(CURDIR)/.venv/numba-cache

.PHONY: install run test validate bench lint clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

run: install
	$(BIN)/python -m hemosph.mainjob

test: install
	$(BIN)/ruff check hemosph geometries analysis tests benchmarks validation
	$(BIN)/python -m pytest -q tests

validate: install
	$(BIN)/python validation/cavity_ghia.py

bench: install
	$(BIN)/python benchmarks/throughput.py
	$(BIN)/python benchmarks/neighbor_search.py --threads 1

lint: install
	$(BIN)/ruff check .

clean:
	rm -rf runs .pytest_cache build *.egg-info
