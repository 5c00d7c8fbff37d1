# ldog: `make demo` and `make test` set everything up from nothing first.
PYTHON ?= python3.11
VENV   ?= .venv
PY     := $(VENV)/bin/python
BUILD  := build/msg_defs
# Each run gets its own DDS domain and stays on this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

MSG_SOURCES := msg_defs/CMakeLists.txt msg_defs/package.xml $(wildcard msg_defs/msg/*.msg)

.PHONY: setup demo test test-fast bench lint clean reliability

setup: $(VENV)/.ldog-installed

$(VENV)/.deps-installed: requirements.lock
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade "pip==26.3"
	$(PY) -m pip install --quiet -r requirements.lock
	touch $@

$(VENV)/.msgs-installed: $(VENV)/.deps-installed $(MSG_SOURCES)
	mkdir -p $(BUILD)
	AMENT_PREFIX_PATH=$(abspath $(VENV)) CMAKE_PREFIX_PATH=$(abspath $(VENV)) PATH=$(abspath $(VENV))/bin:$$PATH \
	  cmake -S msg_defs -B $(BUILD) -DCMAKE_INSTALL_PREFIX=$(abspath $(VENV)) \
	    -DPython3_EXECUTABLE=$(abspath $(PY)) -DBUILD_TESTING=OFF > $(BUILD).configure.log 2>&1 \
	  || (cat $(BUILD).configure.log; exit 1)
	PATH=$(abspath $(VENV))/bin:$$PATH cmake --build $(BUILD) -j2 > $(BUILD).build.log 2>&1 || (tail -50 $(BUILD).build.log; exit 1)
	cmake --install $(BUILD) > $(BUILD).install.log 2>&1 || (cat $(BUILD).install.log; exit 1)
	touch $@

$(VENV)/.ldog-installed: $(VENV)/.msgs-installed setup.py setup.cfg package.xml
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $@

# The demo walk; override e.g. `make demo COURSE=round_rocks OBSTACLE=0.02 CONTROLLER=HG-PD SERVO=host`.
COURSE     ?= logs
OBSTACLE   ?= 0.01
CONTROLLER ?= LG-F/ID
SERVO      ?= onboard
DEMO_TIME  ?= 90

demo: setup
	$(VENV)/bin/ldog_walk --course $(COURSE) --obstacle-height $(OBSTACLE) --controller $(CONTROLLER) \
	  --servo $(SERVO) --duration $(DEMO_TIME) --out runs/$$(date +%Y%m%d-%H%M%S)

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
	  $(PY) -m ldog_tools.fault_report $(RELIABILITY_LOG); exit $$status

bench: setup
	$(PY) bench/run_all.py

lint: setup
	$(VENV)/bin/ruff check .

clean:
	rm -rf build $(VENV) .pytest_cache
