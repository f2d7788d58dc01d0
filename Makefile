# The two commands a new user needs: `make demo` and `make test`. Both set up what they need first.
SHELL := /bin/bash
.DEFAULT_GOAL := help

.PHONY: help setup demo test check lint unit clean

help:
	@echo "make demo   - run the two-robot tea-time demo (sets everything up the first time)"
	@echo "make test   - run the whole test suite (sets everything up the first time)"
	@echo "make check  - the fast part: every test not marked slow (under a minute)"
	@echo "make setup  - only the set-up: Debian packages, venv, catkin workspace under build/"
	@echo "make lint   - ruff over the Python sources"
	@echo "make clean  - remove build/ (venv and workspace)"

setup:
	@bash tools/setup.sh

demo: setup
	./rosenv bash tools/demo.sh

lint: setup
	./rosenv ruff check src test $(wildcard bench scripts/*)

test: setup lint
	./rosenv python -m pytest test

check: setup lint
	./rosenv python -m pytest -m "not slow" test

clean:
	rm -rf build
