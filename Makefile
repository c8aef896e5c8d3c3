# lvnav: every target bootstraps what it needs (a .venv with pinned versions, then a
# colcon build of the three ament_python packages). A second run reinstalls nothing.
SHELL := /bin/bash
.DEFAULT_GOAL := help
PYTHON_BOOT ?= python3
VENV := .venv
VENV_STAMP := $(VENV)/.lvnav-deps
BUILD_STAMP := ros_ws/install/.lvnav-build
# tf2_msgs built from ifaces/ (PyPI has none), or the system's on a real ROS install.
IFACE_STAMP := ros_ws/install/.lvnav-ifaces
IFACE_SRC := $(wildcard ifaces/requirements.txt ifaces/*/package.xml ifaces/*/CMakeLists.txt ifaces/*/msg/*.msg)
ENV := source tools/ros_env.sh &&
PKG_META := $(wildcard src/*/package.xml src/*/setup.py src/*/setup.cfg src/*/resource/*)
PKG_DATA := $(wildcard src/*/config/*.yaml src/*/*/config/*.yaml src/*/*/config/presets/*.yaml src/*/maps/*)
SCENARIO ?= default
PYTEST_ARGS ?=

.PHONY: help setup build demo test test-fast bench lint clean regression-refresh

help:
	@echo "make demo       run the main job (simulate, fuse, map-match, record, analyse)"
	@echo "make test       ruff + the whole test suite (Monte Carlo and end-to-end too)"
	@echo "make test-fast  ruff + the tests not marked slow"
	@echo "make bench      benchmarks: table on stdout, bench/results.json"
	@echo "make regression-refresh  rewrite the stored replay outputs (a deliberate behaviour change only)"
	@echo "make setup      only the .venv and the colcon build"

$(VENV_STAMP): requirements.txt constraints.txt
	test -x $(VENV)/bin/python || $(PYTHON_BOOT) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check \
	    -c constraints.txt -r requirements.txt > $(VENV)/pip-install.log 2>&1 \
	    || { grep -v "is ignored: it is neither" $(VENV)/pip-install.log; exit 1; }
	$(VENV)/bin/python -c "import rclpy, numpy, filterpy, mcap, rosbags, shapely"  # fail loudly
	touch $@

$(IFACE_STAMP): $(VENV_STAMP) tools/build_ifaces.sh $(IFACE_SRC)
	tools/build_ifaces.sh
	mkdir -p $(@D)
	touch $@

$(BUILD_STAMP): $(VENV_STAMP) $(IFACE_STAMP) $(PKG_META) $(PKG_DATA)
	$(ENV) cd ros_ws && colcon --log-base log build --symlink-install \
	    --event-handlers console_cohesion- summary+ 
	# numba's disk cache of the EKF's, the node's outputs' and the budget's kernels
	# (docs/fusion.md, docs/budget.md)
	$(ENV) $(VENV)/bin/python -c "from lvnav_fusion.estimator import ekf_kernels; \
	    from lvnav_fusion.ros import odometry_values; \
	    from lvnav_fusion.analysis.sensitivity import kernels; ekf_kernels.warm(); \
	    odometry_values.warm(); kernels.warm()"
	printf '#!/usr/bin/env bash\n# lvnav command (written by make): the ROS environment, then the CLI.\nsource "%s/tools/ros_env.sh"\nexec "%s/$(VENV)/bin/python" -m lvnav_sim.cli "$$@"\n' \
	    "$(CURDIR)" "$(CURDIR)" > $(VENV)/bin/lvnav
	chmod +x $(VENV)/bin/lvnav
	touch $@

setup build: $(BUILD_STAMP)

lint: $(VENV_STAMP)
	$(VENV)/bin/ruff check src tests bench tools conftest.py

test: $(BUILD_STAMP) lint
	$(ENV) tools/run_tests.sh $(PYTEST_ARGS)

test-fast: $(BUILD_STAMP) lint
	$(ENV) tools/run_tests.sh -m "not slow" $(PYTEST_ARGS)

# The replay regression's stored outputs (src/lvnav_fusion/test/regression/), rewritten from
# fresh runs: only after a deliberate behaviour change; review the diff, say why in the commit.
regression-refresh: $(BUILD_STAMP)
	$(ENV) python src/lvnav_fusion/test/regression_outputs.py --refresh

bench: $(BUILD_STAMP)
	$(ENV) tools/in_netns.sh python bench/run.py

demo: $(BUILD_STAMP)
	$(ENV) tools/in_netns.sh tools/demo.sh $(SCENARIO)

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log bench/results.json
