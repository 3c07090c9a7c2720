# sirl: set-up, tests, lint, reproduction. Everything installs from this repo's own files.
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PROFILE ?= quick
FIND_LINKS := $(if $(wildcard /opt/wheels),--find-links /opt/wheels,)
export PYGAME_HIDE_SUPPORT_PROMPT := 1

.PHONY: setup test test-all lint format bench experts-table first-episode quickstart reproduce lock clean

setup: $(STAMP)

$(STAMP): environment.lock pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet $(FIND_LINKS) -r environment.lock
	$(BIN)/pip install --quiet --no-deps --no-build-isolation -e .
	@touch $(STAMP)

# pytest exits 5 when it collects no tests: that is a broken suite, so it fails loudly.
test: setup
	@$(BIN)/python -m pytest -q -n 2 tests; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests" >&2; exit 1; fi; exit $$rc

test-all: setup
	$(BIN)/python -m pytest -q -n 2 -m "slow or not slow" tests

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: setup
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

bench: setup
	$(BIN)/python bench/env_speed.py
	$(BIN)/python bench/expert_cost.py

# The experts on every route (20 seeds, dense traffic) and on 50 random routes: data/experts/, README table.
# Cached per episode: an interrupted run resumes.
experts-table: setup
	$(BIN)/python -m sirl.evaluation experts --seeds 20 --random-routes 50 --out data/experts \
		--figure figures/expert_deviation.png

# The paper's Table 3 on route00: every method's first training episode, 3 seeds (about 15 min on 2 cores).
first-episode: setup
	for m in sirl sac residual kl; do for s in 0 1 2; do \
		$(BIN)/sirl train --method $$m --route route00 --steps 3600 --seed $$s --out runs/first_episode/$${m}_s$$s \
			--no-progress || exit 1; done; done
	$(BIN)/python -m sirl.training first-episode runs/first_episode --out data/first_episode_route00.csv

# The main job. Until the notebooks land, `reproduce` runs the quickstart: the town map, the experts driving, a GIF.
quickstart: setup
	$(BIN)/python -m sirl.plots town-map --out figures/town_routes.png
	$(BIN)/sirl drive --route route00 --driver dense-expert --traffic dense --episodes 2 --seed 0
	$(BIN)/sirl drive --route route00 --driver sparse-expert --traffic dense --episodes 2 --seed 0
	$(BIN)/sirl render --route route00 --driver dense-expert --traffic dense --seed 0 --seconds 60 --every 3 \
		--size 360 --out figures/route00_dense_expert.gif

reproduce: quickstart

lock:
	$(BIN)/pip freeze --exclude-editable | grep -v '^sirl' | sed 's/^torch==2.13.0+cpu$$/torch==2.13.0/' \
		| { echo "# Exact pins of everything the project installs (made with: make lock). torch stays at 2.13.0 (CPU build)."; cat; } > environment.lock

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
