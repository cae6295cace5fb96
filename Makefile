# One venv per checkout, installed by need: each target installs the extras it uses (a stamp
# file per set of extras, newer than pyproject.toml and setup.py once installed).
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
# The CPU build of torch: small, and on this project's machines it lies on disk.
# Elsewhere, `make TORCH=torch test` takes whatever build pip finds.
TORCH   ?= torch==2.13.0

# core: the default run (`make run`, `make pictures`); experiments: the study scripts and the
# benchmarks (statistics, Optuna, the joblib launcher, the RL baseline, torchdeq); tests: everything the
# test suite touches (dev tools, the cluster launchers, TensorBoard too)
CORE        := $(VENV)/.installed-core
EXPERIMENTS := $(VENV)/.installed-experiments
TESTS       := $(VENV)/.installed-tests
EXPERIMENT_EXTRAS := study,rl,bench
TEST_EXTRAS       := dev,study,cluster,rl,tb,bench

.PHONY: setup run test lint bench pictures reproduce compare rl ablations layer sensors clean

# $(call install,<extras>): the venv, torch, and neffer (editable) with those extras
define install
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q "$(TORCH)"
	$(BIN)/pip install -q -e ".$(1)"
endef

# a larger set of extras holds the smaller ones: their stamps are touched too, so that
# `make run` after `make test` installs nothing
$(CORE): pyproject.toml setup.py
	$(call install,)
	touch $@

$(EXPERIMENTS): pyproject.toml setup.py
	$(call install,[$(EXPERIMENT_EXTRAS)])
	touch $@ $(CORE)

$(TESTS): pyproject.toml setup.py
	$(call install,[$(TEST_EXTRAS)])
	touch $@ $(EXPERIMENTS) $(CORE)

setup: $(TESTS)

run: $(CORE)
	$(BIN)/python -m neffer

# the tests in as many processes as there are cores (pytest-xdist): each runs one torch thread;
# a file's tests in one process, so that its module fixtures (a tiny study) run once; the
# longest files first, in the order tests/conftest.py gives (not xdist's most-tests-first)
test: $(TESTS)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n auto --dist loadfile --no-loadscope-reorder

lint: $(TESTS)
	$(BIN)/ruff check .

bench: $(EXPERIMENTS)
	$(BIN)/python benchmarks/bench_settle.py --odeint-adjoint
	$(BIN)/python benchmarks/bench_world.py
	$(BIN)/python benchmarks/bench_loop.py
	$(BIN)/python benchmarks/bench_tuning.py
	$(BIN)/python benchmarks/bench_evolution.py
	$(BIN)/python benchmarks/bench_lockstep.py
	$(BIN)/python benchmarks/bench_env.py
	$(BIN)/python benchmarks/bench_layer.py
	$(BIN)/python benchmarks/bench_eval.py
	$(BIN)/python benchmarks/bench_winner.py
	$(BIN)/python benchmarks/bench_paths.py

pictures: $(CORE)
	$(BIN)/python experiments/pictures.py --arena training --steps 300 --seed 0 --out outputs/pictures

reproduce: $(EXPERIMENTS)
	$(BIN)/python experiments/reproduce.py --seeds 20 --study-seeds 10 --jobs 2 --doc docs/reproduction.md

# the RL arms of docs/comparison.md: both observations at the paper's budget, CS at 10x on the
# training arena and on random layouts (the pattern observation at 10x is in the plan, not run).
# Hours on 2 cores, and they do not depend on the templates: `make rl` runs them, and `make
# compare` puts whatever of them outputs/rl holds into the doc
RL_ARMS = ppo_cs_1x,dqn_cs_1x,ppo_pattern_1x,dqn_pattern_1x,random_cs_1x,ppo_cs_10x,dqn_cs_10x,ppo_cs_10x_random_layouts,dqn_cs_10x_random_layouts

rl: $(EXPERIMENTS)
	$(BIN)/python experiments/rl_baseline.py --arms $(RL_ARMS) --seeds 5 --long-seeds 3 --jobs 2 --suite full

compare: $(EXPERIMENTS)
	$(BIN)/python experiments/compare.py --seeds 20 --secondary-seeds 10 --jobs 2 --doc docs/comparison.md

ablations: $(EXPERIMENTS)
	$(BIN)/python experiments/ablations.py --seeds 20 --jobs 2 --doc docs/ablations.md

layer: $(EXPERIMENTS)
	$(BIN)/python experiments/layer_example.py --seeds 3 --epochs 15 --doc docs/layer.md

sensors: $(EXPERIMENTS)
	$(BIN)/python experiments/sensors.py --seeds 20 --jobs 2 --doc docs/sensors.md

clean:
	rm -rf $(VENV) outputs multirun .pytest_cache .ruff_cache *.egg-info
