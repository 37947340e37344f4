# StageGym developer commands. `make test` and `make run` work on a fresh Debian 12 machine:
# they create .venv and install the project (`make test` with every simulator and their
# system packages, root or sudo; `make run` on a built-in task what the agent needs).
PY ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin
# `make run`: the built-in task with freshly generated demos and a CPU-sized DEMO3 run (the
# `cpu` preset: state observations, a small world model and planner; about 10 minutes on 2
# idle cores). TASK=,
# DEMOS=, RUN_STEPS= and RUN_ARGS= change it (RUN_ARGS="" gives the agent's paper-sized defaults);
# RUN_THREADS=1 on a machine busy with other work (2 torch threads slow badly on a shared core).
TASK ?= ToyPickPlace
DEMOS ?= 10
RUN_STEPS ?= 6000
RUN_DIR ?= runs/quickstart
RUN_THREADS ?= 2
RUN_ARGS ?= --preset cpu --eval-every 1000 --eval-episodes 10 --threads $(RUN_THREADS)
JOBS ?= 2

.PHONY: setup system-deps test test-fast lint format bench run demos clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# CPU torch first: a bare `torch` requirement would pull a multi-GB CUDA build.
$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q "torch==2.13.0"
	$(BIN)/pip install -q "torch==2.13.0" -e ".[all,dev,cluster]"
	# robomimic's loader for the export tests, without its torchvision (see pyproject.toml)
	$(BIN)/pip install -q --no-deps "robomimic==0.3.0" "termcolor>=2"
	touch $@ $(VENV)/.installed-agent

# DEMO3 on a built-in task needs torch and the agent's extra only: no simulator, no system
# package (a third of `setup`'s time on a fresh machine)
$(VENV)/.installed-agent: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q "torch==2.13.0"
	$(BIN)/pip install -q "torch==2.13.0" -e ".[agent]"
	touch $@

system-deps:
	bash .ci/system-deps.sh

setup: system-deps $(VENV)/.installed

# The README's test command: every simulator installed, every marked test run.
test: setup
	STAGEGYM_REQUIRE_ALL=1 OMP_NUM_THREADS=1 $(BIN)/python -m pytest -n $(JOBS) --durations=15

# Only the fast tests (built-in task, no simulator).
test-fast: $(VENV)/.installed
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -n $(JOBS) -m "not maniskill and not metaworld and not robosuite and not robotics and not slow"

lint: $(VENV)/.installed
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(VENV)/.installed
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: setup
	@for b in benchmarks/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

demos: setup
	$(BIN)/stagegym demos ship

# The README's main job: generate demos with the task's scripted expert, then train DEMO3 on
# them (phase 1 BC, phase 2 interaction with the learned stage reward); on a built-in task it
# installs the agent alone, on a simulator's task everything `setup` does. A second `make run`
# resumes an interrupted run. Results: $(RUN_DIR)/<task>-demo3-s1/{success.png,results.json,
# videos/,learned_reward_*.png} (+ TensorBoard logs).
BUILTIN_TASKS := ToyPickPlace ToyStack
RUN_SETUP := $(if $(filter $(TASK),$(BUILTIN_TASKS)),$(VENV)/.installed-agent,setup)

$(RUN_DIR)/demos/$(TASK).hdf5: | $(RUN_SETUP)
	$(BIN)/stagegym demos generate $(TASK) -n $(DEMOS) --compact --out $@

run: $(RUN_SETUP) $(RUN_DIR)/demos/$(TASK).hdf5
	$(BIN)/python -m demo3_agent.train --task $(TASK) --demos $(RUN_DIR)/demos/$(TASK).hdf5 \
		--steps $(RUN_STEPS) --run-dir $(RUN_DIR) --checkpoint-every 1000 --resume $(RUN_ARGS)

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache runs
