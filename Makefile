# The two commands of README.md are `make run` and `make test`; both set up what they need.
SHELL := /bin/bash
.DEFAULT_GOAL := run
.PHONY: setup run test test-fast lint lock stress-test firmware test-firmware

setup:
	@bash scripts/setup.sh

run: setup
	@source scripts/env.sh && foosball demo

# The whole suite, one worker per core (at most 4; each file's tests stay on one worker, so its
# module fixtures are built once).
PYTEST_WORKERS := --numprocesses=auto --maxprocesses=4 --dist=loadfile

test: setup
	@source scripts/env.sh && ruff check . && python -m pytest $(PYTEST_WORKERS)

# The developer's loop: everything but the tests that start ROS 2 processes (`ros`) or take
# more than a few seconds (`slow`); `make test` runs the whole suite.
test-fast: setup
	@source scripts/env.sh && ruff check . && python -m pytest $(PYTEST_WORKERS) -m 'not ros and not slow'

# Lint alone (ruff's rules of pyproject.toml, line length 99). Not `ruff format --check`: the
# code keeps continuation lines aligned with their opening bracket, which ruff format rewrites.
lint: setup
	@source scripts/env.sh && ruff check .

# The firmware and its simavr harness (firmware/README.md; setup builds them too), its
# firmware-in-the-loop tests against the emulator and the firmware, and their timing figures.
firmware: setup
	@$(MAKE) -C firmware PYTHON=$(CURDIR)/.venv/bin/python && $(MAKE) -C firmware sim PYTHON=$(CURDIR)/.venv/bin/python

test-firmware: firmware
	@source scripts/env.sh && python -m pytest tests/firmware && python benchmarks/firmware_timing.py

# Re-resolve requirements.in into requirements.lock, and requirements-table.in (the table
# computer's set) within it into requirements-table.lock (needs the venv's pip).
lock: setup
	@.venv/bin/python scripts/lock.py

# The whole suite three times on a fresh clone while a CPU hog keeps every core busy.
stress-test:
	@bash scripts/stress-test 3
