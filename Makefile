# The two commands of README.md are `make run` and `make test`; both set up what they need.
SHELL := /bin/bash
.DEFAULT_GOAL := run
.PHONY: setup run test lint lock stress-test

setup:
	@bash scripts/setup.sh

run: setup
	@source scripts/env.sh && foosball demo

test: setup
	@source scripts/env.sh && ruff check . && python -m pytest

lint: setup
	@source scripts/env.sh && ruff check . && ruff format --check .

# Re-resolve requirements.in into requirements.lock, and requirements-table.in (the table
# computer's set) within it into requirements-table.lock (needs the venv's pip).
lock: setup
	@.venv/bin/python scripts/lock.py

# The whole suite three times on a fresh clone while a CPU hog keeps every core busy.
stress-test:
	@bash scripts/stress-test 3
