# hemosph: two commands from a fresh machine (Python 3.11, pip, gcc, make):
#   make run   - create .venv if missing, install, run the main job on the default scene
#   make test  - same install, then the test suite
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export NUMBA_CACHE_DIR ?= $(CURDIR)/.venv/numba-cache

.PHONY: install run test validate validate-lv validate-fv resolution bench bench-pysph notebooks lint clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

run: install
	$(BIN)/python -m hemosph.app.mainjob

test: install
	$(BIN)/ruff check hemosph geometries analysis tests benchmarks validation
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -q tests

validate: install
	$(BIN)/python validation/cavity_ghia.py

validate-lv: install
	$(BIN)/python validation/lv_simplified_sph.py --dx 0.001 0.0005 0.00035 --t-end 0.6 --tag shift-pb0-tic-total-adami- --field-maps
	# the scene default since 2026-12-17 (p_b = 0 with the tensile control, Fickian shifting, the total pressure
	# where fluid comes back in, Adami wall particles), tagged by what it changed; 0.25 mm (about 80,000 fluid
	# particles, 41,000 steps, about an hour on one core) to t = 0.3 s only
	$(BIN)/python validation/lv_simplified_sph.py --dx 0.00025 --t-end 0.3 --tag shift-pb0-tic-total-adami- --field-maps

# the finite-volume reference (OpenFOAM pimpleFoam, three meshes), installing Debian's openfoam if missing,
# then the SPH comparison against it from the finished SPH runs (validate-lv makes those)
validate-fv: install
	@if ! command -v pimpleFoam >/dev/null 2>&1 && [ ! -f /usr/share/openfoam/etc/bashrc ]; then \
	  echo "OpenFOAM missing: apt-get install -y openfoam"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update && $$SUDO apt-get install -y openfoam || \
	  { echo "make validate-fv: could not install OpenFOAM (Debian package openfoam; needs root and the network)"; exit 2; }; \
	fi
	$(BIN)/python validation/lv_simplified_fv.py --cells 50 100 200 --t-end 0.6
	$(BIN)/python validation/lv_simplified_sph.py --skip-run --dx 0.001 0.0005 0.00035 --tag shift-pb0-tic-total-adami-

# the main job's metrics at three resolutions with their grid-convergence uncertainty (issue 25): 1, 0.7 and
# 0.5 mm for four cycles each, several hours on one core; validation/resolution/ holds the committed study
resolution: install
	$(BIN)/python validation/resolution_study.py --dx 0.001 0.0007 0.0005 --cycles 4

bench-pysph: install
	$(BIN)/python benchmarks/pysph_cavity.py --nx 40 60 --tf 30

bench: install
	$(BIN)/python benchmarks/throughput.py
	$(BIN)/python benchmarks/throughput.py --dx 80 --steps 600 --formulation scene-gather
	$(BIN)/python benchmarks/throughput.py --dx 80 --steps 600 --formulation scene
	$(BIN)/python benchmarks/neighbor_search.py --threads 1
	# what a user runs against the benchmark's loop (issue 27), and where a step's time goes
	$(BIN)/python benchmarks/end_to_end.py --threads 1 --rounds 3
	$(BIN)/python benchmarks/end_to_end.py --threads 2 --rounds 3
	$(BIN)/python benchmarks/step_profile.py --dx 80 160

# every notebook in full mode, rendered into notebooks/gallery/NAME.md (prose, code, printed output, figures);
# the two studies read the main job's store (running `make run`'s job if missing), or NOTEBOOK_STORE=RUN
notebooks: install
	$(BIN)/python notebooks/render.py 01_quickstart 03_store_at_scale
	$(BIN)/python notebooks/render.py residence_time_study shear_history_study $(if $(NOTEBOOK_STORE),--store $(NOTEBOOK_STORE))

lint: install
	$(BIN)/ruff check .

clean:
	rm -rf runs .pytest_cache build *.egg-info
