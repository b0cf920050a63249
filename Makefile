# halfev_ros: set-up, run, test and benchmark in a local Python venv.
#
#   make run     simulate the paper_2022 scenario over ROS 2, record and report
#                (replaces the log RUN_BAG=bags/<scenario>_run of the previous run)
#   make test    run the test suite against the current source tree
#   make bench   run the benchmarks
#   make venv    only create/update .venv (done by the targets above)
#   make lock    rewrite constraints.txt from what .venv holds
#   make clean   remove .venv, build outputs, run logs and reports
#
# Every target runs with DDS discovery limited to this host (unless
# ROS_AUTOMATIC_DISCOVERY_RANGE is already set) and with the venv first on
# PATH and AMENT_PREFIX_PATH, so the package is found like a sourced ROS install.

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV ?= .venv
VENV_ABS := $(abspath $(VENV))
BIN := $(VENV_ABS)/bin
PIP := $(BIN)/python -m pip
PIP_FLAGS ?= --quiet --progress-bar off --no-input

SCENARIO ?= paper_2022
RUN_BAG ?= bags/$(SCENARIO)_run
REPORT_DIR ?= report
TEST_TIMEOUT ?= 300
# pytest-xdist workers of `make test` (each runs whole test files, in a ROS domain of its
# own); 0, the default, runs the tests in the pytest process itself: on 2 cores two workers
# take 13 instead of 22 minutes, but the load makes timing-bound graph tests flaky
TEST_WORKERS ?= 0
PYTEST_ARGS ?=
BENCH_ARGS ?=

export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
# The ROS distribution of the pinned wheels (ros2 doctor, launch files and rosdep read it);
# `make venv` writes it into .venv/bin/activate too.
export ROS_DISTRO ?= kilted
export AMENT_PREFIX_PATH := $(VENV_ABS)$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))
export PATH := $(BIN):$(PATH)
export PIP_DISABLE_PIP_VERSION_CHECK := 1
# Only the venv's packages: no user site-packages leaking into tests.
export PYTHONNOUSERSITE := 1

REQ_STAMP := $(VENV)/.halfev-requirements.stamp
PKG_STAMP := $(VENV)/.halfev-package.stamp
# Everything that ends up in the installed package; run outputs are not part of it.
PKG_SOURCES := setup.py setup.cfg package.xml resource/halfev_ros \
	$(shell find halfev_ros config launch bags \( -name __pycache__ -o -path 'bags/*_run*' \) -prune \
	        -o -type f ! -name '*.pyc' -print 2>/dev/null)

# Non-editable reinstall of the source tree (dependencies are already there).
# setuptools builds in build/ and never deletes from it, so stale copies of
# removed modules are cleared first.
define install_package
	rm -rf build/lib build/bdist.* build/halfev_ros_node_launchers halfev_ros.egg-info
	$(PIP) install $(PIP_FLAGS) --no-deps --no-build-isolation --force-reinstall .
endef

# An activated venv is a ROS $(ROS_DISTRO) environment like a sourced install (once).
define ros_distro_in_activate
	grep -q '^export ROS_DISTRO=' $(BIN)/activate || \
	  printf '\n# ROS distribution of the pinned ROS 2 wheels (added by make venv)\nexport ROS_DISTRO=%s\n' \
	    '$(ROS_DISTRO)' >> $(BIN)/activate
endef

.PHONY: help venv run test bench lock clean

help:
	@sed -n 's/^#   make/make/p' $(firstword $(MAKEFILE_LIST))

$(BIN)/python:
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null || \
	  { echo "error: '$(PYTHON)' must be Python 3.11 (the pinned ROS wheels are built for it); set PYTHON=/path/to/python3.11" >&2; exit 1; }
	$(PYTHON) -m venv $(VENV)

$(REQ_STAMP): requirements.txt constraints.txt | $(BIN)/python
	$(PIP) install $(PIP_FLAGS) -r requirements.txt -c constraints.txt
	touch $@

$(PKG_STAMP): $(REQ_STAMP) $(PKG_SOURCES)
	$(install_package)
	$(ros_distro_in_activate)
	touch $@

venv: $(PKG_STAMP)

run: $(PKG_STAMP)
	@# a run's log is regenerated, never appended to: say so before deleting the old one
	@if [ -e "$(RUN_BAG)" ]; then echo "make run: deleting the previous log $(RUN_BAG) (set RUN_BAG=DIR to keep it)"; fi
	rm -rf $(RUN_BAG)
	halfev-launch --scenario $(SCENARIO) --record $(RUN_BAG)
	halfev-report $(RUN_BAG) --out $(REPORT_DIR)/

# Always reinstalls, so the tests see the current tree even after files were
# removed or only timestamps are unchanged. The venv's pytest script (not
# `python -m pytest`) keeps the source tree off sys.path: tests import the
# installed package, as users and `ros2 run` do.
test: $(REQ_STAMP)
	$(install_package)
	$(ros_distro_in_activate)
	touch $(PKG_STAMP)
	ros_home=$$(mktemp -d "$${TMPDIR:-/tmp}/halfev_ros_test.XXXXXX"); \
	trap 'rm -rf "$$ros_home"' EXIT; \
	ROS_HOME="$$ros_home" ROS_LOG_DIR="$$ros_home/log" \
	  $(BIN)/pytest -q -p no:cacheprovider --timeout=$(TEST_TIMEOUT) \
	    -n $(TEST_WORKERS) --dist loadfile --durations=20 test/ $(PYTEST_ARGS)

bench: $(PKG_STAMP)
	halfev-bench $(BENCH_ARGS)

lock: $(REQ_STAMP)
	{ echo "# Full pinned set behind requirements.txt (make lock rewrites it from .venv)."; \
	  $(PIP) freeze --exclude halfev_ros --exclude halfev-ros; } > constraints.txt

clean:
	rm -rf $(VENV) build halfev_ros.egg-info .pytest_cache $(REPORT_DIR) bags/*_run*
	find . -name __pycache__ -type d -prune -not -path './.git/*' -exec rm -rf {} +
