# ldog: `make demo` and `make test` set everything up from nothing first.
PYTHON ?= python3.11
VENV   ?= .venv
PY     := $(VENV)/bin/python
BUILD  := build/msg_defs
# Each run gets its own DDS domain and stays on this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

MSG_SOURCES := msg_defs/CMakeLists.txt msg_defs/package.xml msg_defs/pypi_include_fix.cmake $(wildcard msg_defs/msg/*.msg)
TF2_SOURCE  := msg_defs/fallback/tf2_msgs
TF2_BUILD   := build/tf2_msgs
TF2_SOURCES := $(TF2_SOURCE)/CMakeLists.txt $(TF2_SOURCE)/package.xml msg_defs/pypi_include_fix.cmake \
               $(wildcard $(TF2_SOURCE)/msg/*.msg)

.PHONY: tf2-msgs-fallback setup demo test test-fast bench lint clean reliability

setup: $(VENV)/.ldog-installed

$(VENV)/.deps-installed: requirements.lock
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade "pip==26.3"
	$(PY) -m pip install --quiet -r requirements.lock
	touch $@

# $(call build_interfaces,SOURCE_DIR,BUILD_DIR): build an interface package with CMake and install
# it into the venv (the PyPI ROS wheels are its ament prefix).
define build_interfaces
	mkdir -p $(2)
	AMENT_PREFIX_PATH=$(abspath $(VENV)) CMAKE_PREFIX_PATH=$(abspath $(VENV)) PATH=$(abspath $(VENV))/bin:$$PATH \
	  cmake -S $(1) -B $(2) -DCMAKE_INSTALL_PREFIX=$(abspath $(VENV)) \
	    -DPython3_EXECUTABLE=$(abspath $(PY)) -DBUILD_TESTING=OFF > $(2).configure.log 2>&1 \
	  || (cat $(2).configure.log; exit 1)
	PATH=$(abspath $(VENV))/bin:$$PATH cmake --build $(2) -j2 > $(2).build.log 2>&1 || (tail -50 $(2).build.log; exit 1)
	cmake --install $(2) > $(2).install.log 2>&1 || (cat $(2).install.log; exit 1)
endef

$(VENV)/.msgs-installed: $(VENV)/.deps-installed $(MSG_SOURCES)
	$(call build_interfaces,msg_defs,$(BUILD))
	touch $@

# PyPI has no tf2_msgs wheel: build the stand-in (TFMessage only) when the venv has no tf2_msgs,
# or again when the one installed is the stand-in and its sources changed.
$(VENV)/.tf2-msgs-installed: $(VENV)/.deps-installed $(TF2_SOURCES)
	if [ -f $(TF2_BUILD)/install_manifest.txt ] || ! $(PY) -c "import tf2_msgs" 2>/dev/null; then \
	  $(MAKE) --no-print-directory tf2-msgs-fallback; fi
	touch $@

tf2-msgs-fallback:
	$(call build_interfaces,$(TF2_SOURCE),$(TF2_BUILD))

$(VENV)/.ldog-installed: $(VENV)/.msgs-installed $(VENV)/.tf2-msgs-installed setup.py setup.cfg package.xml
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $@

# The demo walk; override e.g. `make demo COURSE=round_rocks OBSTACLE=0.02 CONTROLLER=HG-PD SERVO=host`.
COURSE     ?= logs
OBSTACLE   ?= 0.01
CONTROLLER ?= LG-F/ID
SERVO      ?= onboard
DEMO_TIME  ?= 90

# A walk that falls or runs out of time is a result (exit 1 of ldog_walk), not a failed make.
demo: setup
	$(VENV)/bin/ldog_walk --course $(COURSE) --obstacle-height $(OBSTACLE) --controller $(CONTROLLER) \
	  --servo $(SERVO) --duration $(DEMO_TIME) --out runs/$$(date +%Y%m%d-%H%M%S); \
	  status=$$?; [ $$status -le 1 ] || exit $$status

test: setup
	$(PY) -m pytest -q --durations=25 -m "not soak" test

test-fast: setup
	$(PY) -m pytest -q -m "not slow" test

# The fault-injection suite, including the soak (SOAK_SECONDS of sim time, default
# 10 minutes: ~30 min wall on 2 loaded cores), then the table: class, cases tried, handled, lost messages.
# `make test` runs the same tests less the `soak` ones.
SOAK_SECONDS    ?= 600
RELIABILITY_LOG := build/reliability.jsonl

reliability: setup
	mkdir -p build && rm -f $(RELIABILITY_LOG)
	LDOG_RELIABILITY_LOG=$(abspath $(RELIABILITY_LOG)) LDOG_SOAK_SECONDS=$(SOAK_SECONDS) \
	  $(PY) -m pytest -q -m reliability test; status=$$?; \
	  $(PY) -m ldog_tools.faults.fault_report $(RELIABILITY_LOG); exit $$status

bench: setup
	$(PY) bench/run_all.py

lint: setup
	$(VENV)/bin/ruff check .

clean:
	rm -rf build $(VENV) .pytest_cache
