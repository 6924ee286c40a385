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

.PHONY: venv demo test bench clean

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

test: venv
	$(PY) -m pytest -q test

bench: venv
	$(VENV)/bin/packing bench-kernels

clean:
	rm -rf $(VENV) build
