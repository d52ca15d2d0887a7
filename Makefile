# fsi-knot: every target sets itself up (make setup is idempotent and quick when done).
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
FSI := $(VENV)/bin/fsi-knot
RESULTS ?= results
APT_PKGS := python3-dolfinx python3-gmsh python3-petsc4py python3-mpi4py python3-h5py \
            python3-pytest python3-scipy python3-matplotlib python3-tqdm python3-venv hdf5-tools \
            libopenblas0-pthread
# Open MPI refuses to run as root without these; harmless otherwise.
export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1
export OMPI_MCA_rmaps_base_oversubscribe := 1
export MPLBACKEND := Agg

.PHONY: setup test test-slow test-all study clean help

help:
	@echo "make setup      install the Debian FEniCSx stack if missing, create $(VENV), pip install -e ."
	@echo "make study      run the main study (results in $(RESULTS)/)"
	@echo "make test       fast test suite (what CI runs)"
	@echo "make test-slow  slow tests only"

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml scripts/system-deps.sh
	@scripts/system-deps.sh $(APT_PKGS)
	@test -x $(PY) || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	@$(PY) -m pip install -q --no-build-isolation --no-deps -e .
	@$(PY) -c "import fsi_knot, numpy, scipy, h5py, matplotlib, tqdm"
	@touch $@

test: setup
	$(PY) -m pytest -q -m "not slow"

test-slow: setup
	$(PY) -m pytest -q -m slow

test-all: setup
	$(PY) -m pytest -q

study: setup
	@mkdir -p $(RESULTS)
	$(FSI) reduced-study -o $(RESULTS)/reduced_table1.h5 --plot $(RESULTS)/reduced_table1.png --force

clean:
	rm -rf $(VENV) *.egg-info .pytest_cache
