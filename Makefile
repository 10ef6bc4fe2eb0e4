# Two commands do everything on a fresh machine:
#   make sim    set up .venv if needed, then run the simulated Lancelet on the default mission
#   make test   set up .venv if needed, then run the test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= out/sim
# DDS discovery stays on this machine unless the user says otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: sim test setup lint bench clean

setup: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml interfaces/requirements.txt \
		$(wildcard interfaces/*/*.txt interfaces/*/*.xml interfaces/*/msg/*.msg)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	# the interface packages the wheels lack (tf2_msgs for /tf_static): cmake and a compiler
	interfaces/build.sh $(VENV)
	touch $(STAMP)

sim: $(STAMP)
	$(BIN)/lancelet sim --out $(OUT)

test: $(STAMP)
	$(BIN)/python -m pytest -n 2 -q test

lint: $(STAMP)
	$(BIN)/ruff check --line-length 99 lancelet_ros bench test

bench: $(STAMP)
	$(BIN)/lancelet bench plant

clean:
	rm -rf build install log out .pytest_cache
