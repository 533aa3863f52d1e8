# estop — build, test and run everything from a fresh clone.
#
# The README's two commands:
#   make demo   set up the environment, build, simulate the paper's e-stop lane change, report
#   make test   set up the environment, build, run every test suite
# Everything else is a step of those two; `make help` lists them.

SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := help
MAKEFLAGS += --no-print-directory

PYTHON ?= python3
VENV := .venv
BIN := $(CURDIR)/$(VENV)/bin
PY := $(BIN)/python
ENV_STAMP := $(VENV)/.requirements-installed
OUT ?= out
export HYPOTHESIS_PROFILE ?= ci

.PHONY: help env build demo test lint fmt test-rust test-python stubtest clean

help: ## list the targets
	@grep -E '^[a-zA-Z0-9_-]+:.*## ' $(MAKEFILE_LIST) | \
		awk 'BEGIN {FS = ":.*## "}; {printf "  make %-18s %s\n", $$1, $$2}'

$(ENV_STAMP): requirements-dev.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements-dev.txt
	touch $@

env: $(ENV_STAMP) ## create the Python environment in .venv

build: env ## build the extension (release) into .venv
	VIRTUAL_ENV=$(CURDIR)/$(VENV) $(BIN)/maturin develop --release --quiet 2>&1 \
		| sed '/^Requirement already satisfied/d'

demo: build ## the main job: simulate the paper's e-stop lane change, write the report
	$(BIN)/estop demo --out $(OUT)/demo
	@echo "== make demo: report in $(OUT)/demo/report.html"

test: lint test-rust test-python stubtest ## every test suite
	@echo "== make test: all suites passed"

lint: env ## rustfmt, clippy -D warnings, ruff, mypy
	cargo fmt --all --check
	cargo clippy --workspace --all-targets --locked -- -D warnings
	$(BIN)/ruff check python tests
	$(BIN)/ruff format --check python tests
	$(BIN)/mypy

fmt: env ## format Rust and Python sources
	cargo fmt --all
	$(BIN)/ruff format python tests
	$(BIN)/ruff check --fix python tests

test-rust: ## Rust unit and property tests
	cargo test --workspace --locked

test-python: build ## pytest + hypothesis
	$(BIN)/pytest -q

stubtest: build ## check python/estop/_core.pyi against the extension
	$(PY) -m mypy.stubtest estop._core

clean: ## remove build products and the environment
	cargo clean
	rm -rf $(VENV) $(OUT) .pytest_cache .mypy_cache .ruff_cache .hypothesis
