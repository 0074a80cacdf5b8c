# The two commands of the quick start are `make demo` and `make test`; each sets up .venv first.
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
VPY := $(VENV)/bin/python
# The demo needs the runtime requirements only; the tests add the dev ones on top.
RUNTIME_STAMP := $(VENV)/.installed-runtime
STAMP := $(VENV)/.installed
PACKAGES := $(wildcard ros_ws/src/*/setup.py)
REAL_SCANS ?= ../shared/data/real_scans
PYTEST_ARGS ?=
# Test processes (pytest-xdist): two fit these two-core machines; a file's tests stay on
# one worker, which keeps its module fixtures whole. TEST_WORKERS=0 runs in this process.
TEST_WORKERS ?= 2
DEMO_ARGS ?=

# DDS stays on this machine unless the caller chose otherwise (on a robot they will).
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
# One thread per process: these machines have two cores and BLAS oversubscribes them.
export OMP_NUM_THREADS ?= 1
export OPENBLAS_NUM_THREADS ?= 1

.PHONY: tuning nine-tasks baselines-tuned appendix venv test test-slow demo demo-real sample-bag bench lint colcon clean mutation coverage

venv: $(STAMP)

$(RUNTIME_STAMP): requirements.txt $(PACKAGES)
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' || \
	  { echo "reff needs Python 3.11 (found $$($(PYTHON) --version)); set PYTHON=..." >&2; exit 1; }
	@test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(VPY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
	  $(foreach p,$(PACKAGES),-e $(dir $(p)))
	@touch $(RUNTIME_STAMP)

$(STAMP): $(RUNTIME_STAMP) requirements-dev.txt
	$(VPY) -m pip install --quiet --disable-pip-version-check -r requirements-dev.txt
	@touch $(STAMP)

test: $(STAMP)
	$(VPY) -m pytest -n $(TEST_WORKERS) --dist loadfile $(PYTEST_ARGS)

# The tests marked slow, left out of `make test` (docs/testing.md lists them).
test-slow: $(STAMP)
	$(VPY) -m pytest -n $(TEST_WORKERS) --dist loadfile -m slow $(PYTEST_ARGS)

demo: $(RUNTIME_STAMP)
	$(VENV)/bin/reff_demo $(DEMO_ARGS)

# The reward core over a real robot's LiDAR recording (no simulator, no ROS graph).
demo-real: $(RUNTIME_STAMP)
	@test -d $(REAL_SCANS)/ccny_scan_tools_demo_ros2 || \
	  { echo "make demo-real: the real recording is missing at $(REAL_SCANS); set REAL_SCANS=..." >&2; exit 1; }
	$(VENV)/bin/reff_scan_trace $(REAL_SCANS)/ccny_scan_tools_demo_ros2 --every 20

# Regenerates bags/sample_navigation1 (used by the tests and docs/bags.md).
sample-bag: $(RUNTIME_STAMP)
	rm -rf bags/sample_navigation1
	$(VENV)/bin/reff_demo --episodes 2 --seed 1 --bag bags/sample_navigation1 \
	  --output reports/sample_navigation1

# One tuning budget for every method (docs/training.md): the same grid of bonus weights on
# navigation1, 2 seeds x 1.5M steps (where PPO's training success rises with the cost in
# full), in the paper's setting; a best on the grid's edge extends it a step (x4), twice at
# most. Resumable.
TUNING = results/tuning_cost1_1.5M
tuning: $(STAMP)
	$(VENV)/bin/reff_tune --task navigation1 --seeds 1 2 --total-steps 1500000 --output $(TUNING)

# The paper's nine tasks (docs/training.md): ppo, ppo_ent and reff on all nine, then the six
# other baselines on the level-2 tasks, then all nine there with the paper's 5 seeds (seeds 4
# and 5 added; the later --seeds wins); each method at its value from `make tuning` (refused
# until that has finished). Resumable: finished runs (committed ones included) are skipped,
# and a run trained with other settings stops the grid. Level 2 first, where the paper's
# margins are largest. (results/nine_2M holds the grid's start with the cost at 0.1.)
NINE_TASKS = navigation2 building2 fading2 navigation0 building0 fading0 navigation1 building1 fading1
GRID = results/nine_cost1_2M
NINE_ARGS = --seeds 1 2 3 --tuned $(TUNING)/best.json --runs $(GRID)/runs
nine-tasks: $(STAMP)
	$(VENV)/bin/reff_benchmark --tasks $(NINE_TASKS) --methods ppo ppo_ent reff $(NINE_ARGS) \
	  --output $(GRID)
	$(VENV)/bin/reff_benchmark --tasks navigation2 building2 fading2 --methods ppo ppo_ent reff \
	  srl_std srl_diff ngu aim mega gcpo $(NINE_ARGS) --output $(GRID)/level2
	$(VENV)/bin/reff_benchmark --tasks navigation2 building2 fading2 --methods ppo ppo_ent reff \
	  srl_std srl_diff ngu aim mega gcpo $(NINE_ARGS) --seeds 1 2 3 4 5 \
	  --output $(GRID)/level2_5seeds

# The appendix experiments in the same protocol (docs/training.md), each option set in a runs
# folder of its own: A.9's tau sweep and A.12's ablation (Figure 23) on one task per family at
# level 1, 2 seeds; A.14's dense reward (K = 1) on levels 0 and 2, 3 seeds; each beside the
# nine-task grid's own reff runs (tau 0.10, sparse) and the paper. Resumable.
APPENDIX = results/appendix_cost1_2M
appendix: $(STAMP)
	$(VENV)/bin/reff_appendix --tuned $(TUNING)/best.json --grid $(GRID)/runs --output $(APPENDIX)

# The six baselines on navigation1 at their tuned values, beside ppo, ppo_ent and reff (the
# nine-task grid's own navigation1 runs).
baselines-tuned: $(STAMP)
	$(VENV)/bin/reff_benchmark --tasks navigation1 --methods ppo ppo_ent reff srl_std srl_diff \
	  ngu aim mega gcpo $(NINE_ARGS) --output results/baselines_tuned_cost1_2M

bench: $(STAMP)
	$(VPY) -m pip install --quiet --disable-pip-version-check -r requirements-bench.txt
	$(VPY) bench/bench_reward_core.py
	$(VPY) bench/bench_sim.py
	$(VPY) bench/bench_vector_env.py
	$(VPY) bench/bench_point_dynamics.py
	$(VPY) bench/bench_nodes.py
	$(VPY) bench/bench_bags.py
	$(VPY) bench/bench_online.py
	$(VPY) bench/bench_train.py
	$(VPY) bench/bench_baselines.py
	$(VPY) bench/bench_ppo_peer.py
	$(VPY) bench/bench_train_peer.py

# Mutation testing (mutmut) of the reward core, PPO's maths and the trainer's bootstrap / GAE,
# the pseudo-LiDAR and the task reward rules (targets in tools/mutmut.cfg), on a copy of HEAD
# in $(MUTATION_WORK), one process, pure-Python kernels (NUMBA_DISABLE_JIT=1); prints the
# survivors and per-target counts. Not part of `make test` or CI (tens of minutes on one
# core): see docs/testing.md. MUTATION_ARGS e.g. `ppo lidar` (some targets) or
# `--revision worktree` (the uncommitted tree).
MUTATION_WORK ?= /tmp/reff-mutation
MUTATION_ARGS ?=
mutation: $(STAMP)
	$(VPY) -m pip install --quiet --disable-pip-version-check -r requirements-mutation.txt
	nice -n 10 $(VPY) tools/mutation.py --work $(MUTATION_WORK) $(MUTATION_ARGS)

# Branch coverage (pytest-cov) of the same modules from their tests, in the working tree.
COVERAGE_TESTS := $(addprefix tests/,test_ppo.py test_trainer_maths.py test_intrinsic_reward.py \
  test_intrinsic_reward_wrapper.py test_scan_model.py test_sim_world.py test_point_env.py \
  test_effective_resistance.py test_effective_resistance_reward.py test_graph.py \
  test_segmentation.py) tests/test_baselines.py::test_behaviour_goal_in_the_env \
  $(wildcard tests/test_*_mutants.py)
coverage: $(STAMP)
	$(VPY) -m pip install --quiet --disable-pip-version-check -r requirements-mutation.txt
	NUMBA_DISABLE_JIT=1 COVERAGE_FILE=$${TMPDIR:-/tmp}/reff-coverage.data $(VPY) -m pytest -q \
	  -p no:cacheprovider --cov --cov-config=tools/coverage.cfg --cov-report=term-missing \
	  $(COVERAGE_TESTS)

lint: $(STAMP)
	$(VPY) -m flake8

colcon: $(STAMP)
	d=$$(mktemp -d) && PATH=$(CURDIR)/$(VENV)/bin:$$PATH $(VENV)/bin/colcon --log-base $$d/log \
	  build --base-paths ros_ws/src --build-base $$d/build --install-base $$d/install && \
	  echo "installed into $$d/install"

# Also removes kernels Numba cached beside the sources before reff_reward.kernel_cache (unused
# now); the keyed cache itself is in ~/.cache/reff/numba (see docs/development.md).
clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
	find ros_ws/src -path '*/__pycache__/*' \( -name '*.nbi' -o -name '*.nbc' \) -delete
