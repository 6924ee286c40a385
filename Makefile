# Two entry points: `make demo` (plan the bundled default objects) and `make test`.
# Both create .venv and install whatever is missing; both are idempotent.
PYTHON ?= python3.11
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
export AMENT_PREFIX_PATH := $(abspath $(VENV))
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

PKG_SOURCES := $(shell find src/packing_sim src/packing_planner src/packing_msgs_py \
                 -name '*.py' -o -name 'package.xml' -o -name 'setup.cfg' 2>/dev/null) \
               $(wildcard config/*.yaml)
MSG_SOURCES := $(shell find src/packing_msgs -type f 2>/dev/null)

DEPS_STAMP := $(VENV)/.deps-installed
MSGS_STAMP := $(VENV)/.msgs-installed
PKGS_STAMP := $(VENV)/.pkgs-installed

# The engine tests (no ROS, no torch) also run on the oldest library versions supported: those of
# Ubuntu 24.04, the ros:jazzy image (requirements-oldest.txt). The golden-plan test is left out
# there: near-tie choices move with qhull's and OpenCV's last digits, so its plans are pinned to
# requirements.txt's versions.
OLDEST       := .venv-oldest
OLDEST_STAMP := $(OLDEST)/.deps-installed
OLDEST_TESTS := test/test_bottom_levels.py test/test_box_scan.py test/test_case_spec.py test/test_config.py \
                test/test_landing.py test/test_metrics.py test/test_object_heightmaps.py \
                test/test_object_library.py test/test_orientations.py test/test_physics_teachers.py \
                test/test_policies.py test/test_pose_math.py test/test_sequence_teacher.py \
                test/test_simulator.py test/test_episode.py test/test_benchmark.py

.PHONY: venv demo test test-oldest bench clean

venv: $(PKGS_STAMP)

$(DEPS_STAMP): requirements.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -r requirements.txt
	@touch $@

$(MSGS_STAMP): $(DEPS_STAMP) $(MSG_SOURCES) scripts/build_interfaces.sh
	scripts/build_interfaces.sh $(VENV)
	@touch $@

$(PKGS_STAMP): $(DEPS_STAMP) $(MSGS_STAMP) $(PKG_SOURCES)
	$(PIP) install -q --no-deps --no-build-isolation --force-reinstall \
	    ./src/packing_sim ./src/packing_planner ./src/packing_msgs_py
	@touch $@

demo: venv
	$(VENV)/bin/packing demo

test: venv test-oldest
	$(PY) -m pytest -q test

$(OLDEST_STAMP): requirements-oldest.txt
	@test -x $(OLDEST)/bin/python || $(PYTHON) -m venv $(OLDEST)
	$(OLDEST)/bin/python -m pip install -q -r requirements-oldest.txt
	@touch $@

test-oldest: $(OLDEST_STAMP)
	$(OLDEST)/bin/python -m pytest -q -p no:cacheprovider $(OLDEST_TESTS) -k "not unchanged_by_the_policy_seam"

bench: venv
	$(VENV)/bin/packing bench-kernels

clean:
	rm -rf $(VENV) $(OLDEST) build
