# fsi-knot: every target sets itself up (make setup is idempotent and quick when done).
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
FSI := $(VENV)/bin/fsi-knot
RESULTS ?= results
APT_PKGS := python3-dolfinx python3-gmsh python3-petsc4py python3-mpi4py python3-h5py \
            python3-pytest python3-scipy python3-matplotlib python3-tqdm python3-venv hdf5-tools \
            libopenblas0-pthread chromium chromium-driver
# Open MPI refuses to run as root without these; harmless otherwise.
export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1
export OMPI_MCA_rmaps_base_oversubscribe := 1
export MPLBACKEND := Agg
# MPI ranks share out the runs of a study; one BLAS thread per rank on 2 cores
export OPENBLAS_NUM_THREADS := 1
# a target that runs one process (too big for two ranks) gives its BLAS every core: the LU
# factorisations that dominate level 2 run 1.4x faster on 2 threads (bench/bench_ns_lu.py)
ALONE := OPENBLAS_NUM_THREADS=$(shell nproc)
NP ?= 2
MPIRUN := mpirun -n $(NP) --oversubscribe
RESUME ?=
STUDY_FLAGS := $(if $(RESUME),--resume,--force)
STUDY_FILES := $(basename $(notdir $(shell grep -l '^\[study\]' studies/*.toml)))

# dev tools from PyPI into the venv (pinned; `make setup` installs them): lint, parallel tests, the docs
# site (MkDocs, Material, mkdocstrings), and Playwright, which drives Debian's chromium in the report's
# browser test (it never downloads a browser of its own)
DEV_PKGS := ruff==0.8.4 pytest-xdist==3.6.1 mkdocs==1.6.1 mkdocs-material==9.8.1 mkdocstrings==1.0.8 \
            mkdocstrings-python==2.0.11 playwright==1.65.2
# the fast suite runs on both cores
TEST_WORKERS ?= 2

.PHONY: setup lint format test test-slow test-all docs report front-figure study calibrate browse paper-figures reduced-study tradeoff regimes tradeoff-quick tradeoff-ns-l2 inertia inertia-l1 ns-level2 membrane-law walls knots experiments calibrations extremes soft-membrane \
        bench clean help $(addprefix study-,$(STUDY_FILES))

help:
	@echo "make setup          install the Debian FEniCSx stack if missing, create $(VENV), pip install -e ."
	@echo "make study          main study: [12] conforming + rectangular, reduced/lubrication/stokes, 0-40 kPa;"
	@echo "                    then calibrate L_eff and plot (results in $(RESULTS)/; RESUME=1 continues one)"
	@echo "                    and write the HTML report $(RESULTS)/report/index.html"
	@echo "make report         the HTML report of every results file in $(RESULTS)/ -> $(RESULTS)/report/"
	@echo "make docs           the measured-results page from archive/*.h5, then the docs site (MkDocs, --strict)"
	@echo "                    -> docs/generated/measured.md, build/site/index.html"
	@echo "make front-figure   the README's figure (a lubrication study, ~30 s) -> docs/assets/front.png"
	@echo "make calibrate      fit the reduced model to the main study's curves"
	@echo "make browse         list the main study's runs"
	@echo "make paper-figures  the paper's figures from the reduced model and the first-principles runs"
	@echo "make soft-membrane  the soft membrane (E = 0.2 MPa): lubrication L0/L1, Stokes L0/L1 -> results/soft_membrane.*"
	@echo "make tradeoff       speed/accuracy ladder (levels 0..3, ~3 h) -> results/tradeoff.h5, .png"
	@echo "make tradeoff-quick the ladder at levels 0..2, Navier-Stokes at 0..1 (1 h 23 min on 2 cores) -> results/tradeoff_quick.h5, .png"
	@echo "make tradeoff-ns-l2 the Navier-Stokes rung at level 2 beside tradeoff-quick's (one process, 16.6 GB; hours; RESUME=1, archive/) -> results/tradeoff_ns_l2.h5"
	@echo "make regimes        the flow regime of every archived top-rung point (seconds) -> fsi_knot/data/flow_regimes.json, read by auto"
	@echo "make inertia        Stokes vs Navier-Stokes, level 0, both scenes -> results/inertia.h5, .png, inertia_flow.png"
	@echo "make inertia-l1     the same at level 1 (4-30 kPa, + the ladder's 2/10/40 kPa) -> results/inertia_l1.h5, .png"
	@echo "make ns-level2      Navier-Stokes at level 2, 10 kPa, both scenes (one process, 16.6 GB, ~1 h) -> results/ns_level2.h5"
	@echo "make membrane-law   FvK vs neo-Hookean membrane, lubrication/Stokes L0, both scenes -> results/membrane_law.h5"
	@echo "make walls          rigid vs compliant PDMS walls, lubrication/Stokes L0, both scenes -> results/walls.h5"
	@echo "make knots          all 13 Table 1 knots: lubrication L0 direct, Stokes L0 direct (N <= 2), junction-law"
	@echo "                    network, reduced model -> results/knots.h5, knots.png (~20 min)"
	@echo "make experiments    every quoted value predicted on the top rung auto picks (stated E), then with E fitted to the"
	@echo "                    rectifier's printed Q-; beside lubrication/FvK L0 and the reduced model (hours; resumable:"
	@echo "                    run it again) -> results/experiments.h5, experiments_lub.h5, experiments.md, experiments.png"
	@echo "make calibrations   E fitted to the rectifier's printed Q- on each single-correction rung and the top rung"
	@echo "                    (which physics moves it; resumable) -> results/calibration_*.h5, calibrations.md"
	@echo "make extremes       stability at the extremes -> results/extremes.h5 + summary"
	@echo "make bench          performance ratios (bench/)"
	@echo "make study-NAME     run any study file studies/NAME.toml: $(STUDY_FILES)"
	@echo "make lint           ruff: lint and format check (what CI runs first)"
	@echo "make format         ruff: fix imports and format the code"
	@echo "make test           fast test suite (what CI runs)"
	@echo "make test-slow      slow tests only"

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml scripts/system-deps.sh Makefile
	@scripts/system-deps.sh $(APT_PKGS)
	@test -x $(PY) || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	@$(PY) -m pip install -q --no-build-isolation --no-deps -e .
	@$(PY) -m pip install -q $(DEV_PKGS)
	@$(PY) -c "import fsi_knot, numpy, scipy, h5py, matplotlib, tqdm, xdist, mkdocs, playwright"
	@touch $@

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: setup
	$(VENV)/bin/ruff check --fix --select I .
	$(VENV)/bin/ruff format .

test: setup
	$(PY) -m pytest -q -m "not slow" -n $(TEST_WORKERS) --durations=15

test-slow: setup
	$(PY) -m pytest -q -m slow

test-all: setup
	$(PY) -m pytest -q

# the docs site: docs/ with the API reference from the docstrings; --strict turns every warning
# (a broken link or anchor, a page missing from the navigation) into an error
# docs/generated/measured.md is generated from archive/*.h5 first (committed: tests/report/test_measured.py
# fails when it is not what the archive gives)
docs: setup
	$(PY) scripts/measured_page.py archive -o docs/generated/measured.md
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --quiet --site-dir build/site

# the HTML report of every results file there is (make study writes it for the main study)
report: setup
	$(FSI) report $(sort $(wildcard $(RESULTS)/*.h5)) -o $(RESULTS)/report

# the README's figure: the paper's [12] on the reduced model and lubrication L0, from the report
FRONT := $(RESULTS)/front
front-figure: setup
	@mkdir -p $(FRONT)
	$(FSI) study studies/front.toml -o $(FRONT)/front.h5 --force --no-progress
	$(FSI) report $(FRONT)/front.h5 -o $(FRONT)/report
	cp $(FRONT)/report/fig-curves-f0-runs-paper_conforming-k12.png docs/assets/front.png

study: setup
	@mkdir -p $(RESULTS)
	$(MPIRUN) $(FSI) study studies/default.toml -o $(RESULTS)/default.h5 $(STUDY_FLAGS)
	$(FSI) calibrate $(RESULTS)/default.h5 --store --plot $(RESULTS)/default_calibration.png
	$(FSI) browse $(RESULTS)/default.h5 runs/paper_conforming/k12 --plot $(RESULTS)/default_conforming.png
	$(FSI) browse $(RESULTS)/default.h5 runs/paper_rectangular/k12 --plot $(RESULTS)/default_rectangular.png
	$(FSI) browse $(RESULTS)/default.h5 runs/paper_conforming/k12/stokes_L0 --point -1 --plot $(RESULTS)/default_conforming_maps.png
	$(FSI) browse $(RESULTS)/default.h5
	$(FSI) report $(RESULTS)/default.h5 -o $(RESULTS)/report

calibrate: setup
	@test -f $(RESULTS)/default.h5 || $(MAKE) study
	$(FSI) calibrate $(RESULTS)/default.h5 --store --plot $(RESULTS)/default_calibration.png

browse: setup
	@test -f $(RESULTS)/default.h5 || $(MAKE) study
	$(FSI) browse $(RESULTS)/default.h5

reduced-study: setup
	@mkdir -p $(RESULTS)
	$(FSI) reduced-study -o $(RESULTS)/reduced_table1.h5 --plot $(RESULTS)/reduced_table1.png --force

paper-figures: setup reduced-study
	$(MPIRUN) $(FSI) study studies/paper_figures.toml -o $(RESULTS)/paper_figures.h5 $(STUDY_FLAGS)
	$(PY) scripts/paper_figures.py $(RESULTS)/paper_figures.h5 $(RESULTS)

$(addprefix study-,$(STUDY_FILES)): study-%: setup
	@mkdir -p $(RESULTS)
	$(MPIRUN) $(FSI) study studies/$*.toml -o $(RESULTS)/$*.h5 $(STUDY_FLAGS)

SOFT_RUN := runs/paper_conforming__membrane.E=200000/k12
soft-membrane: setup
	@mkdir -p $(RESULTS)
	$(MPIRUN) $(FSI) study studies/soft_membrane.toml -o $(RESULTS)/soft_membrane.h5 $(STUDY_FLAGS)
	$(FSI) browse $(RESULTS)/soft_membrane.h5 $(SOFT_RUN) --plot $(RESULTS)/soft_membrane.png
	$(FSI) browse $(RESULTS)/soft_membrane.h5

tradeoff: setup
	@mkdir -p $(RESULTS)
	@# one process: the two level-3 Stokes runs at once would need more than 24 GB
	$(ALONE) $(FSI) study studies/tradeoff.toml -o $(RESULTS)/tradeoff.h5 $(STUDY_FLAGS)
	$(PY) scripts/tradeoff.py $(RESULTS)/tradeoff.h5 --plot $(RESULTS)/tradeoff.png --summary fsi_knot/data/tradeoff_summary.json

# the flow regime (steady, unsteady, failed) of every archived top-rung point, which `auto` reads
regimes: setup
	$(PY) scripts/flow_regimes.py $(sort $(wildcard archive/top_rung*.h5)) --out fsi_knot/data/flow_regimes.json

tradeoff-quick: setup
	@mkdir -p $(RESULTS)
	$(MPIRUN) $(FSI) study studies/tradeoff_quick.toml -o $(RESULTS)/tradeoff_quick.h5 $(STUDY_FLAGS)
	$(PY) scripts/tradeoff.py $(RESULTS)/tradeoff_quick.h5 --plot $(RESULTS)/tradeoff_quick.png --summary $(RESULTS)/tradeoff_quick_summary.json

membrane-law: setup
	@mkdir -p $(RESULTS)
	$(MPIRUN) $(FSI) study studies/membrane_law.toml -o $(RESULTS)/membrane_law.h5 $(STUDY_FLAGS)
	$(FSI) browse $(RESULTS)/membrane_law.h5

inertia: setup
	@mkdir -p $(RESULTS)
	$(MPIRUN) $(FSI) study studies/inertia.toml -o $(RESULTS)/inertia.h5 $(STUDY_FLAGS)
	$(PY) scripts/inertia.py $(RESULTS)/inertia.h5 --plot $(RESULTS)/inertia.png
	$(PY) scripts/ns_flow_figure.py -o $(RESULTS)/inertia_flow.png
	$(PY) scripts/ns_flow_figure.py --shape rectangular --dp 4,8,14,20,25,30,40 -o $(RESULTS)/inertia_flow_rect40.png

inertia-l1: setup
	@mkdir -p $(RESULTS)
	$(MPIRUN) $(FSI) study studies/inertia_l1.toml -o $(RESULTS)/inertia_l1.h5 $(STUDY_FLAGS)
	@# the level-1 Stokes and Navier-Stokes runs at 2, 10, 40 kPa of the trade-off ladder, when it exists
	$(PY) scripts/inertia.py $(RESULTS)/inertia_l1.h5 $(wildcard $(RESULTS)/tradeoff_quick.h5) --plot $(RESULTS)/inertia_l1.png

tradeoff-ns-l2: setup
	@mkdir -p $(RESULTS)
	@# one process, the junctions one after the other: each channel keeps its LU factors at level 2
	@# (16.6 GB at the peak; two junctions on two ranks would not fit); hours: resume it with RESUME=1
	$(ALONE) $(FSI) study studies/tradeoff_ns_l2.toml -o $(RESULTS)/tradeoff_ns_l2.h5 $(STUDY_FLAGS)
	@# joined to the quick ladder when its file exists (this target does not write it)
	$(if $(wildcard $(RESULTS)/tradeoff_quick.h5),$(PY) scripts/tradeoff.py $(RESULTS)/tradeoff_quick.h5 --with $(RESULTS)/tradeoff_ns_l2.h5 --plot $(RESULTS)/tradeoff_ns_l2.png --summary $(RESULTS)/tradeoff_ns_l2_summary.json,@echo "tradeoff-ns-l2: no $(RESULTS)/tradeoff_quick.h5 to join the rung to: make tradeoff-quick, then make tradeoff-ns-l2 RESUME=1")

ns-level2: setup
	@mkdir -p $(RESULTS)
	@# one process: it holds up to 16.6 GB at level 2 (both channels' LU factors kept)
	$(ALONE) $(FSI) study studies/ns_level2.toml -o $(RESULTS)/ns_level2.h5 $(STUDY_FLAGS)
	$(PY) scripts/inertia.py $(RESULTS)/ns_level2.h5 $(wildcard $(RESULTS)/tradeoff_quick.h5) $(wildcard $(RESULTS)/inertia_l1.h5) --plot $(RESULTS)/ns_level2.png

walls: setup
	@mkdir -p $(RESULTS)
	$(MPIRUN) $(FSI) study studies/walls.toml -o $(RESULTS)/walls.h5 $(STUDY_FLAGS)
	$(PY) scripts/walls_table.py
	$(PY) scripts/structure_rungs.py $(RESULTS)/walls.h5 --membrane-law $(RESULTS)/membrane_law.h5 --plot $(RESULTS)/structure_rungs.png

knots: setup
	@mkdir -p $(RESULTS)
	$(MPIRUN) $(FSI) study studies/knots.toml -o $(RESULTS)/knots.h5 $(STUDY_FLAGS)
	$(FSI) law paper_conforming --fidelity lubrication -o $(RESULTS)/law_conforming_lubrication_L0.h5 --force --no-progress
	$(PY) scripts/knots.py $(RESULTS)/knots.h5 --law $(RESULTS)/law_conforming_lubrication_L0.h5 --plot $(RESULTS)/knots.png

experiments: setup
	@mkdir -p $(RESULTS)
	$(FSI) compare-experiments --fidelity lubrication --membrane fvk --walls rigid --level 0 -o $(RESULTS)/experiments_lub.h5 --resume --no-progress
	$(FSI) compare-experiments -o $(RESULTS)/experiments.h5 --resume
	$(PY) scripts/experiments.py $(RESULTS)/experiments.h5 --also $(RESULTS)/experiments_lub.h5 --table $(RESULTS)/experiments.md --plot $(RESULTS)/experiments.png

# the constant fitted on rungs one correction apart: lubrication, + 3D flow, + inertia, + finite
# strain, + compliant walls, the top rung (docs/experiments.md, "Which physics moves the constant")
CAL = compare-experiments --level 0 --calibrate-only --resume --no-progress
CAL_FILES = lubrication_fvk_rigid stokes_fvk_rigid navier-stokes_fvk_rigid stokes_neo-hookean_rigid \
            stokes_fvk_compliant navier-stokes_neo-hookean_compliant
calibrations: setup
	@mkdir -p $(RESULTS)
	$(FSI) $(CAL) --fidelity lubrication --membrane fvk --walls rigid -o $(RESULTS)/calibration_lubrication_fvk_rigid.h5
	$(FSI) $(CAL) --fidelity stokes --membrane fvk --walls rigid -o $(RESULTS)/calibration_stokes_fvk_rigid.h5
	$(FSI) $(CAL) --fidelity navier-stokes --membrane fvk --walls rigid -o $(RESULTS)/calibration_navier-stokes_fvk_rigid.h5
	$(FSI) $(CAL) --fidelity stokes --membrane neo-hookean --walls rigid -o $(RESULTS)/calibration_stokes_neo-hookean_rigid.h5
	$(FSI) $(CAL) --fidelity stokes --membrane fvk --walls compliant -o $(RESULTS)/calibration_stokes_fvk_compliant.h5
	$(FSI) $(CAL) --fidelity navier-stokes --membrane neo-hookean --walls compliant -o $(RESULTS)/calibration_navier-stokes_neo-hookean_compliant.h5
	$(PY) scripts/calibrations.py $(patsubst %,$(RESULTS)/calibration_%.h5,$(CAL_FILES)) --table $(RESULTS)/calibrations.md

extremes: setup
	@mkdir -p $(RESULTS)
	$(MPIRUN) $(FSI) study studies/extremes.toml -o $(RESULTS)/extremes.h5 $(STUDY_FLAGS)
	$(MPIRUN) $(FSI) study studies/extremes_stokes.toml -o $(RESULTS)/extremes_stokes.h5 $(STUDY_FLAGS)
	$(PY) scripts/extremes.py $(RESULTS)/extremes.h5 $(RESULTS)/extremes_stokes.h5

bench: setup
	cd bench && ../$(PY) bench_reduced.py
	cd bench && ../$(PY) bench_knot_curve.py
	cd bench && ../$(PY) bench_coupling.py --fidelity lubrication
	cd bench && ../$(PY) bench_coupling.py --fidelity stokes
	cd bench && ../$(PY) bench_point_cost.py
	cd bench && ../$(PY) bench_scaling.py
	cd bench && ../$(PY) stokes_layers.py
	cd bench && ../$(PY) bench_ns_point.py
	cd bench && ../$(PY) bench_knot_point.py
	cd bench && ../$(PY) bench_law_curve.py
	cd bench && ../$(PY) bench_walls.py
	cd bench && ../$(PY) bench_combined.py

clean:
	rm -rf $(VENV) *.egg-info .pytest_cache
