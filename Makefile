# sirl: set-up, tests, lint, reproduction. Everything installs from this repo's own files.
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PROFILE ?= quick
FIND_LINKS := $(if $(wildcard /opt/wheels),--find-links /opt/wheels,)
export PYGAME_HIDE_SUPPORT_PROMPT := 1
# The venv is installed with its bytecode compiled (uv --compile-bytecode, and compileall for sirl itself), so every
# command starts as fast whatever PYTHONDONTWRITEBYTECODE says: where it is set (some machines set it) and no .pyc
# exists, every process recompiles torch (about 10 s a command). It is unset here too, for modules compiled later.
unexport PYTHONDONTWRITEBYTECODE

.PHONY: setup test test-all lint format bench experts-table models quickstart reproduce readme lock clean lab tables verify \
	reproduce-table1 reproduce-table2 reproduce-table3 reproduce-table4 reproduce-fig5 reproduce-fig6 \
	beyond-target-entropy beyond-fusion-space ablation safe-sirl safe-sirl-confirm ship-safe-sirl beyond-grid

setup: $(STAMP)

# uv (pinned in environment.lock, installed by pip) installs the lock: about 20 s instead of pip's 5 minutes.
$(STAMP): environment.lock pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet $(FIND_LINKS) "$$(grep '^uv==' environment.lock)"
	$(BIN)/uv pip install --quiet --compile-bytecode --python $(BIN)/python $(FIND_LINKS) -r environment.lock
	$(BIN)/uv pip install --quiet --python $(BIN)/python --no-deps --no-build-isolation -e .
	$(BIN)/python -m compileall -q -j 0 sirl
	@touch $(STAMP)

# pytest exits 5 when it collects no tests: that is a broken suite, so it fails loudly.
test: setup
	@$(BIN)/python -m pytest -q -n 2 --dist loadgroup tests; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests" >&2; exit 1; fi; exit $$rc

test-all: setup
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup -m "slow or not slow" tests

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: setup
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

bench: setup
	$(BIN)/python bench/env_speed.py
	$(BIN)/python bench/expert_cost.py

# The trained models shipped under models/ (the actor weights alone, about 1 MB each): SIRL and SAC on route00,
# seed 0, at the quick profile's budget (Table 1's runs). `sirl evaluate models/route00_sirl_s0` and
# `sirl render --run models/route00_sirl_s0` drive them; the quickstart does.
MODEL_STEPS ?= 3600
models: setup
	for m in sirl sac; do \
		$(BIN)/sirl train --method $$m --route route00 --steps $(MODEL_STEPS) --seed 0 --no-progress --resume \
			--out runs/models/route00_$${m}_s0 && \
		$(BIN)/sirl export runs/models/route00_$${m}_s0 --out models/route00_$${m}_s0 || exit 1; \
	done

# The experts on every route (20 seeds, dense traffic) and on 50 random routes: data/experts/, README table.
# Cached per episode: an interrupted run resumes.
experts-table: setup
	$(BIN)/python -m sirl.evaluation experts --seeds 20 --random-routes 50 --out data/experts \
		--figure figures/expert_deviation.png

# The notebooks, one per paper element: jupytext turns notebooks/NAME.py into a notebook, papermill runs it
# with PROFILE (smoke | quick | paper: configs/profiles.yaml; each study's runs: configs/studies/*.yaml) and
# keeps the executed copy in notebooks/executed/PROFILE/NAME.ipynb
# (renamed into place when complete; sirl.experiments.execute, the kernel on IPC sockets, not TCP). Tables go to data/PROFILE/, figures to figures/PROFILE/, runs are
# cached in runs/PROFILE/: a rerun, or a run after an interruption, computes only the missing runs.
# BACKEND=ray (RAY_ADDRESS=host:port for a cluster) and WORKERS=n are passed on when set; COMPUTE=False (the
# ablation's, the safe-SIRL and the fusion-space notebooks: the studies of `make beyond-grid`) tabulates the runs
# already cached or kept in data/PROFILE/runs/, without computing the others.
NB_OUT = notebooks/executed/$(PROFILE)
NB_PARAMS = -p profile $(PROFILE) $(if $(BACKEND),-p backend $(BACKEND)) $(if $(WORKERS),-p workers $(WORKERS)) \
	$(if $(RAY_ADDRESS),-r ray_address $(RAY_ADDRESS)) $(if $(COMPUTE),-p compute $(COMPUTE))
define notebook
	$(BIN)/python -m sirl.experiments.execute $(1) $(NB_OUT)/$(1).ipynb $(NB_PARAMS)
	@echo "executed notebook: $(NB_OUT)/$(1).ipynb"
endef

reproduce-table1 reproduce-fig5: setup
	$(call notebook,table1_driving_performance)
reproduce-table2: setup
	$(call notebook,table2_sigma_study)
reproduce-table3 reproduce-fig6: setup
	$(call notebook,table3_first_episode)
reproduce-table4: setup
	$(call notebook,table4_generalisation)
quickstart: setup
	$(call notebook,quickstart)
# Beyond the paper (not part of reproduce): SIRL with lower entropy targets for its SAC learners.
beyond-target-entropy: setup
	$(call notebook,beyond_target_entropy)
# Beyond the paper: SIRL fused in action space, its learners with TD3+BC's cloning term (quick: 12 runs of 30k steps, 6 of them the ablation's; about 65 min on 2 cores on an Intel Xeon).
beyond-fusion-space: setup
	$(call notebook,beyond_fusion_space)

# The ablation on route00 (not part of reproduce): the paper's SIRL and one change at a time, at the long budget
# (30k steps), 5 seeds, 20 evaluation episodes per run: about 10 x 5 runs of 20-40 min each on one core, so hours
# on 2 cores (spread it over a Ray cluster, or screen with VARIANTS). data/PROFILE/ablation_route00.csv.
ablation: setup
	$(call notebook,ablation_route00)

# Beyond the paper (not part of reproduce): a SIRL better than its prior and no less safe, its ablations, and the
# final design on route01-03 and test (quick: 45 runs of 30k steps, 10 of them the ablation's, 5 seeds, 20
# evaluation episodes; hours on 2 cores). data/PROFILE/safe_sirl.csv and safe_sirl_routes.csv.
safe-sirl: setup
	$(call notebook,safe_sirl)

# The confirmed safe SIRL shipped: the actor weights of the confirmation's route00 runs (seeds 5-9) from the runs
# cache where they were computed (the archive keeps no model), as models/route00_safe_sirl_final_sS/, and a GIF of
# seed 5's beside the sparse expert on one episode (env seed 3, outside every evaluation range).
ship-safe-sirl: setup
	$(BIN)/python -m sirl.experiments.ship safe_sirl_confirm --profile paper --route route00 --runs-dir $(or $(RUNS_DIR),runs) \
		--variant "safe sirl (final)" --out models --gif figures/route00_safe_sirl_beside_sparse_expert.gif --seed 3

# The safe-SIRL confirmation (configs/studies/safe_sirl_confirm.yaml, fixed before its runs): 60 runs at the paper's
# scale, always in the paper profile (its grid: python -m sirl.experiments safe_sirl_confirm --profile paper);
# data/paper/safe_sirl_confirm.csv.
safe-sirl-confirm: PROFILE = paper
safe-sirl-confirm: setup
	$(call notebook,safe_sirl_confirm)

# The runs of the ablation, the safe-SIRL study and the fusion-space study (they share some), every seed 0 before
# any seed 1, so a grid cut short covers every configuration: then `make ablation safe-sirl beyond-fusion-space`
# tabulates them.
beyond-grid: setup
	$(BIN)/python -m sirl.experiments ablation_route00 safe_sirl beyond_fusion_space --profile $(PROFILE) $(if $(WORKERS),--workers $(WORKERS))

# Every table (data/PROFILE/*.csv) and figure (figures/PROFILE/*.png) of every notebook, from the archived runs alone
# (data/PROFILE/runs/, restored into runs/PROFILE/): nothing is trained, and a run the archive lacks is an error that
# names it. The executed copies go to a scratch folder, so a clean tree stays clean when the archive is complete.
# TABLES_PROFILES: the profiles whose notebooks' runs are archived (paper: its grids are under way, see
# data/paper/runs/); TABLES: the notebooks whose runs are all archived.
# TABLES_PENDING: those whose runs are not all archived yet (`make tables TABLES=NAME` names the missing runs):
# the paper's tables in quick (34 of Table 1's 72 runs archived), the target-entropy study (none) and the
# fusion-space study (two variants' seed 0 were computed before the archive).
TABLES_PROFILES ?= quick
TABLES ?= ablation_route00 safe_sirl
TABLES_PENDING := table1_driving_performance table2_sigma_study table3_first_episode table4_generalisation \
	quickstart beyond_target_entropy beyond_fusion_space safe_sirl_confirm
tables: setup
	@echo "tables: not rebuilt, their runs not all archived yet: $(filter-out $(TABLES),$(TABLES_PENDING))"
	@start=$$(date +%s); scratch=$$(mktemp -d); trap 'rm -rf "$$scratch"' EXIT; \
	for p in $(TABLES_PROFILES); do for nb in $(TABLES); do \
		echo "tables: $$p $$nb"; \
		$(BIN)/python -m sirl.experiments.execute $$nb $$scratch/$$nb.ipynb -p profile $$p -p compute archive \
			|| { echo "tables: $$p $$nb failed" >&2; exit 1; }; \
	done; done; echo "make tables took $$(( $$(date +%s) - start )) s"

# The generated blocks of the README (results, claims, experts table) and of the study pages (the ablation, the
# safe-SIRL tables): the paper's tables from data/README_PROFILE (quick until the paper-scale archive is complete),
# the studies beyond the paper from data/quick, the experts from data/experts.
README_PROFILE ?= quick
readme: setup
	$(BIN)/python -m sirl.experiments.report README.md docs/results.md docs/beyond/safe-sirl.md \
		--data data/$(README_PROFILE) --beyond data/quick

# The main job: every table and figure of the paper in PROFILE (default quick), then the quickstart tour.
reproduce: setup
	@start=$$(date +%s); \
	$(MAKE) --no-print-directory reproduce-table1 reproduce-table2 reproduce-table3 reproduce-table4 quickstart \
		|| exit 1; echo "make reproduce (PROFILE=$(PROFILE)) took $$(( $$(date +%s) - start )) s"

# The reproduction's check: a few of Table 1's runs (RUNS, default one SIRL and one SAC run: sirl:route00:0
# sac:route00:0) recomputed from scratch on this machine into runs/verify/PROFILE/, each number (TR, RC,
# collisions, red lights, driving score per evaluation route) printed beside the archived seeds' spread (a 95%
# interval for a new seed); exit 1 where one lies outside it, 2 where the archive lacks the cell's seeds.
verify: setup
	$(BIN)/python -m sirl.experiments.verify table1 --profile $(PROFILE) $(if $(RUNS),--runs $(RUNS)) \
		--out runs/verify/$(PROFILE)/verify.csv

# JupyterLab on the notebooks, .py and .ipynb kept in sync by jupytext (notebooks/jupytext.toml pairs them).
lab: setup
	$(BIN)/pip install --quiet $(FIND_LINKS) -r requirements-lab.txt
	$(BIN)/jupytext --quiet --sync notebooks/*.py
	$(BIN)/jupyter lab notebooks

lock:
	$(BIN)/pip freeze --exclude-editable | grep -v '^sirl' | sed 's/^torch==2.13.0+cpu$$/torch==2.13.0/' \
		| { echo "# Exact pins of everything the project installs (made with: make lock). torch stays at 2.13.0 (CPU build)."; cat; } > environment.lock

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
