# StageGym developer commands. `make test` and `make run` work on a fresh Debian 12 machine:
# they install the system packages (root or sudo), create .venv and install the project.
PY ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin
TASK ?= StageGym/PickPlace-v0
JOBS ?= 2

.PHONY: setup system-deps test test-fast lint format bench run demos clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# CPU torch first: a bare `torch` requirement would pull a multi-GB CUDA build.
$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q "torch==2.13.0"
	$(BIN)/pip install -q "torch==2.13.0" -e ".[all,dev]"
	touch $@

system-deps:
	bash .ci/system-deps.sh

setup: system-deps $(VENV)/.installed

# The README's test command: every simulator installed, every marked test run.
test: setup
	STAGEGYM_REQUIRE_ALL=1 OMP_NUM_THREADS=1 $(BIN)/python -m pytest -n $(JOBS) --durations=15

# Only the fast tests (built-in task, no simulator).
test-fast: $(VENV)/.installed
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -n $(JOBS) -m "not maniskill and not metaworld and not robosuite and not slow"

lint: $(VENV)/.installed
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(VENV)/.installed
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: setup
	@for b in benchmarks/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

# The README's main job: a scripted expert on a real task, with a video to watch.
demos: setup
	$(BIN)/stagegym demos ship

run: setup
	$(BIN)/stagegym rollout $(TASK) --policy expert --episodes 2 --out runs/rollout.mp4

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache runs
