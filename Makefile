# One-step set-up, build, test and run of the PHEV discharge-strategy workspace.
#   make test   create .venv, colcon build, colcon test (the whole pytest suite) and colcon test-result
#   make test-fast  the suite without its end-to-end modules, for a quick loop
#   make run    the main job: the strategy comparison on the default scenario (SCENARIO=...)
# Every target re-uses what is already done: a second call with nothing changed is quick.

SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
VENV_STAMP := $(VENV)/.requirements-installed
BUILD_STAMP := install/.colcon-built
PACKAGES := phev_msgs phev_core phev_planner phev_ecms phev_plant_sim phev_comparison phev_bringup phev_fleet
PACKAGE_SOURCES := $(shell find $(PACKAGES) -type f -not -path '*/__pycache__/*' -not -name '*.pyc' 2>/dev/null) \
	tests/package.xml tests/setup.py

# The environment a ROS 2 user gets from `source install/setup.bash`, on top of the venv
# whose prefix holds the ROS 2 Jazzy wheels (share/ament_index, lib/, ...).
ROS_ENV := source $(VENV)/bin/activate && export AMENT_PREFIX_PATH="$$VIRTUAL_ENV" CMAKE_PREFIX_PATH="$$VIRTUAL_ENV" && \
	export ROS_AUTOMATIC_DISCOVERY_RANGE=$${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST} && \
	source install/setup.bash

.PHONY: all venv build test test-fast run bags bench lock clean

all: build

venv: $(VENV_STAMP)

$(VENV_STAMP): requirements.txt
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --disable-pip-version-check -q -r requirements.txt
	@touch $@

build: $(BUILD_STAMP)

$(BUILD_STAMP): $(VENV_STAMP) $(PACKAGE_SOURCES)
	source $(VENV)/bin/activate && export AMENT_PREFIX_PATH="$$VIRTUAL_ENV" CMAKE_PREFIX_PATH="$$VIRTUAL_ENV" && \
	  colcon build --symlink-install --event-handlers console_cohesion- summary+ \
	  --cmake-args -DBUILD_TESTING=OFF -Wno-dev
	@touch $@

# The suite is the test-only package phev_tests (tests/): `colcon test` runs its pytest (the
# output shown as it comes, pytest's summary line last), `colcon test-result` then fails
# the target if any test failed or errored (colcon test itself exits 0 then).
# PYTEST_ARGS='-x -k bags' reaches pytest (each word passed on with colcon's leading space).
# TEST_WORKERS pytest-xdist workers run the test files side by side (one file per worker at
# a time, so a module's fixtures are built once; a test marked serial runs alone); 1: none.
TEST_WORKERS ?= 2
TEST_PARALLEL = $(if $(filter-out 0 1,$(TEST_WORKERS)),-n $(TEST_WORKERS) --dist loadfile)
test: build
	$(ROS_ENV) && colcon test --packages-select phev_tests --event-handlers console_direct+ summary- \
	  $(if $(strip $(TEST_PARALLEL) $(PYTEST_ARGS)),--pytest-args \
	    $(foreach arg,$(TEST_PARALLEL) $(PYTEST_ARGS),' $(arg)')) && \
	  colcon test-result --test-result-base build/phev_tests --verbose

# The developer's loop: the suite without the end-to-end modules (pytest marker end_to_end),
# straight through pytest; `make test` (what CI runs) runs them all.
test-fast: build
	$(ROS_ENV) && python -m pytest -q -m 'not end_to_end' $(TEST_PARALLEL) $(PYTEST_ARGS)

bags: build
	$(ROS_ENV) && bash bags/import_motives.sh && \
	  { test -e bags/gothenburg_commute || python tools/ros2run.py phev_core synth_trips --out bags/gothenburg_commute; }

SCENARIO ?= bags/gothenburg_commute/scenario.yaml
RUN_OUT ?= out/$(notdir $(patsubst %/,%,$(dir $(SCENARIO))))

run: bags
	$(ROS_ENV) && python tools/ros2run.py phev_core trip_summary bags && \
	  python tools/ros2run.py phev_bringup commute --scenario $(SCENARIO) --out $(RUN_OUT) --force

# pipefail: a benchmark that fails fails the target (the filter of the nodes' log lines
# would hide its status otherwise)
BENCH_REPEAT ?= 3
bench: build
	set -o pipefail && $(ROS_ENV) && python bench/all.py --repeat $(BENCH_REPEAT) --write docs/benchmarks.md 2>&1 | \
	  grep -v '^\[INFO\]\|^\[WARN\]'

# Re-resolve requirements.txt from requirements.in in a scratch venv.
lock:
	rm -rf .venv-lock && $(PYTHON) -m venv .venv-lock && .venv-lock/bin/pip install -q -r requirements.in && \
	  { echo "# Pinned from requirements.in (pip freeze of a fresh venv, $$($(PYTHON) --version), $$(date +%Y-%m-%d))."; \
	    echo "setuptools==65.5.0"; .venv-lock/bin/python tools/freeze_requirements.py; } > requirements.txt && rm -rf .venv-lock

clean:
	rm -rf build install log
