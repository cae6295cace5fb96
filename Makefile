# One venv per checkout; `make run` and `make test` create it when missing.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
# The CPU build of torch: small, and on this project's machines it lies on disk.
# Elsewhere, `make TORCH=torch test` takes whatever build pip finds.
TORCH   ?= torch==2.13.0

.PHONY: setup run test lint bench pictures reproduce compare clean

setup: $(STAMP)

$(STAMP): pyproject.toml setup.py
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q "$(TORCH)"
	$(BIN)/pip install -q -e ".[dev,study,cluster,rl]"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/python -m neffer

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_settle.py --odeint-adjoint
	$(BIN)/python benchmarks/bench_world.py
	$(BIN)/python benchmarks/bench_loop.py
	$(BIN)/python benchmarks/bench_tuning.py
	$(BIN)/python benchmarks/bench_env.py

pictures: $(STAMP)
	$(BIN)/python experiments/pictures.py --arena training --steps 300 --seed 0 --out outputs/pictures

reproduce: $(STAMP)
	$(BIN)/python experiments/reproduce.py --seeds 10 --jobs 2 --doc docs/reproduction.md

compare: $(STAMP)
	$(BIN)/python experiments/rl_baseline.py --seeds 10 --jobs 2
	$(BIN)/python experiments/compare.py --seeds 10 --jobs 2 --doc docs/comparison.md

clean:
	rm -rf $(VENV) outputs multirun .pytest_cache .ruff_cache *.egg-info
