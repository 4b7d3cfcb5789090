# boom_slope: every target builds what it needs from a fresh machine, and is quick when nothing changed.
#   make demo    the whole node graph against the simulator on hill_drive: a recorded bag and a report
#   make commission-demo  commissioning in one run on a simulated machine that differs from its preset
#   make test    the test suite (lint included)
#   make bench   every benchmark under bench/, printing `name: value` lines
#   make colcon  the ROS 2 install path: colcon build of both packages on top of the venv's ROS wheels
#   make ros2-check  the real `ros2` tools (run, launch, param, lifecycle, service, topic) against the
#                colcon install, from the upstream sources in ../shared/upstream (or $BOOM_SLOPE_UPSTREAM);
#                skipped with one line saying why where they are absent
# Variables: PYTHON (interpreter for the venv), VENV (its folder), NUMPY (pinned numpy version),
#            PYTEST_ARGS (extra pytest arguments).

PYTHON ?= python3
BOOTSTRAP := python3 tools/bootstrap.py
VENV ?= .venv
NUMPY ?= 2.4.6
PYTEST_ARGS ?=

VPY := $(VENV)/bin/python
STAMP_DEPS := $(VENV)/.stamp-deps
STAMP_MSGS := $(VENV)/.stamp-msgs
STAMP_PKG := $(VENV)/.stamp-package
MSG_FILES := $(wildcard msg_defs/msg/*.msg msg_defs/srv/*.srv) msg_defs/CMakeLists.txt msg_defs/package.xml

.PHONY: setup test test-acceptance demo commission-demo bench lint colcon ros2-check clean

setup: $(STAMP_PKG)

$(STAMP_DEPS): requirements.txt tools/bootstrap.py
	@$(BOOTSTRAP) check --python $(PYTHON)
	@$(BOOTSTRAP) deps $(VENV) --python $(PYTHON) --numpy $(NUMPY)
	@touch $@

$(STAMP_MSGS): $(STAMP_DEPS) $(MSG_FILES)
	@$(BOOTSTRAP) msgs $(VENV)
	@touch $@

$(STAMP_PKG): $(STAMP_MSGS) setup.py setup.cfg pyproject.toml package.xml
	@$(BOOTSTRAP) package $(VENV)
	@touch $@

test: $(STAMP_PKG)
	$(VPY) -m pytest $(PYTEST_ARGS)

# the long end-to-end acceptance runs (commissioning a running graph), left out of `make test`
test-acceptance: $(STAMP_PKG)
	$(VPY) -m pytest -m acceptance $(PYTEST_ARGS)

lint: $(STAMP_PKG)
	$(VENV)/bin/ruff check boom_slope test bench tools
	$(VENV)/bin/mypy --cache-dir $(VENV)/.mypy_cache

# hill_drive is 180 s of field; at twice real time the graph runs it, records and analyses it in
# well under 2 minutes. Each demo starts afresh in runs/demo/.
demo: $(STAMP_PKG)
	@rm -rf runs/demo
	$(VENV)/bin/boom-slope sim --scenario hill_drive --preset lab_cable --rate-factor 2 --record runs/demo/bag --report runs/demo/report

# Commissioning in one run (issue 20) on the in-process simulator of a lab_cable whose resonance is
# 20 % lower and damping 20 % higher than its preset says: checks, excitation, identification,
# robust design, before/after, switch-over, report in runs/commission/index.html.
commission-demo: $(STAMP_PKG)
	@rm -rf runs/commission
	$(VENV)/bin/boom-slope commission --preset lab_cable --sim --truth-resonance 0.8 --truth-damping 1.2 -o runs/commission --yes

bench: $(STAMP_PKG)
	$(VPY) bench/run_all.py

colcon: $(STAMP_PKG)
	bash tools/colcon_check.sh $(VENV)

# tools/ros2_install.py exits 3 (with its one line) when there are no upstream archives.
ros2-check: $(STAMP_PKG)
	@$(VPY) tools/ros2_install.py $(VENV); code=$$?; \
	if [ $$code = 3 ]; then exit 0; fi; \
	[ $$code = 0 ] || exit $$code; \
	BOOM_SLOPE_ROS2_ENV=$(abspath $(VENV))-ros2/env.json $(VPY) -m pytest test/ros2 -p no:cacheprovider -v $(PYTEST_ARGS)

clean:
	rm -rf $(VENV) $(VENV)-ros2 build install log runs .pytest_cache
