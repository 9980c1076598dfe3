# Workspace commands. `make test` and `make demo` install what is missing first; every step
# is a stamp, so a second run does nothing that is already up to date.
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
VENV_STAMP := $(VENV)/.requirements-installed
BUILD_STAMP := install/.built
SRC := $(shell find src -type f -not -path '*/__pycache__/*' -not -name '*.pyc' 2>/dev/null)
SCENE ?= omni
PYTEST_ARGS ?=
# Test processes: each pytest-xdist worker has a ROS domain of its own (tests/conftest.py); a test
# file runs whole on one worker (its module fixtures are made once).
PYTEST_WORKERS ?= 2
ENV := source ./env.sh &&

.PHONY: setup build lint test test-unit demo bench bench-quick mutate soak reliability clean

setup: $(BUILD_STAMP)

$(VENV_STAMP): requirements.txt
	@tools/system-deps.sh
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --disable-pip-version-check -q -r requirements.txt
	@# The wheels put ~80 package.xml files under the venv's share/: keep colcon out of it.
	@touch $(VENV)/COLCON_IGNORE
	@touch $@

$(BUILD_STAMP): $(VENV_STAMP) $(SRC)
	@tools/system-deps.sh
	@# src/vendor/* (tf2_msgs) is built only where no ROS 2 install provides it: tools/provided-packages.sh
	skip="$$(tools/provided-packages.sh | tr '\n' ' ')"; \
	$(ENV) colcon --log-base log build --base-paths src --build-base build --install-base install \
	  $${skip:+--packages-skip $$skip} --event-handlers console_direct- console_stderr- \
	  --cmake-args -DPython3_EXECUTABLE=$(abspath $(VENV))/bin/python -DBUILD_TESTING=OFF
	@touch $@

build: $(BUILD_STAMP)

# The linter (ruff.toml); `make test` runs it first.
lint: $(VENV_STAMP)
	$(ENV) ruff check src tests tools bench

test: lint $(BUILD_STAMP)
	$(ENV) JAM_MAKE_TEST=1 python -m pytest tests -n $(PYTEST_WORKERS) --dist loadfile --durations=15 $(PYTEST_ARGS)

# The inner loop: the unit tests alone (pure modules and in-process nodes), no node processes.
test-unit: $(BUILD_STAMP)
	$(ENV) python -m pytest tests/unit -n $(PYTEST_WORKERS) --dist loadfile $(PYTEST_ARGS)

demo: $(BUILD_STAMP)
	$(ENV) python -m jam_controller.demo --scene $(SCENE)

bench: $(BUILD_STAMP)
	$(ENV) python bench/run_all.py

bench-quick: $(BUILD_STAMP)
	$(ENV) python bench/run_all.py --quick --out out/bench-quick

# Mutation testing (mutmut) of the safety-critical modules on their unit tests; writes docs/mutation.md.
# Modules and their tests: TARGETS in tools/mutate.py. Not part of `make test`.
mutate: $(BUILD_STAMP)
	$(ENV) nice -n 10 python tools/mutate.py

# The reliability tests with full counts (1000 inputs per interface, 10 s flood, 30 s loss), and
# docs/reliability.md regenerated from the same scenarios. Not part of `make test` (which runs short counts).
soak: $(BUILD_STAMP)
	$(ENV) JAM_SOAK=1 JAM_FUZZ_COUNT=1000 JAM_FLOOD_SECONDS=10 JAM_LOSS_SECONDS=30 nice -n 10 python -m pytest \
	  tests/integration/test_reliability_fuzz.py tests/integration/test_reliability_restarts.py \
	  tests/integration/test_reliability_two_hosts.py tests/integration/test_hold_under_load.py \
	  tests/integration/test_shutdown.py tests/integration/test_hold.py tests/unit/test_protocol_fuzz.py -rxs $(PYTEST_ARGS)

reliability: $(BUILD_STAMP)
	$(ENV) nice -n 10 python tools/reliability.py

clean:
	rm -rf build install log out
