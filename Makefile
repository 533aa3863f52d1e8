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
# Every property test draws the same cases on every machine, so that a verdict never depends on
# the draw: proptest from a fixed seed with nothing written on failure, hypothesis derandomised
# (its `ci` profile). `make test-thorough` draws from random seeds, ten times as many.
PROPTEST_SEED ?= 20231217
DETERMINISTIC := PROPTEST_RNG_SEED=$(PROPTEST_SEED) PROPTEST_DISABLE_FAILURE_PERSISTENCE=1
THOROUGH_SCALE ?= 10

.PHONY: help env build demo test lint fmt test-rust test-python stubtest clean \
	gateway gateway-aarch64 cross-deps cross-build test-aarch64 test-thorough wheel wheel-aarch64

# aarch64 cross-build (Raspberry Pi Zero 2) with Debian's Rust and cross toolchain, in its own
# target directory so that it never fights the rustup toolchain's artefacts.
CROSS_TARGET := aarch64-unknown-linux-gnu
CROSS_DIR := $(CURDIR)/target/cross
CROSS_ENV := RUSTC=/usr/bin/rustc CARGO_TARGET_DIR=$(CROSS_DIR)
CROSS_CARGO := $(CROSS_ENV) /usr/bin/cargo
CROSS_PKGS := rustc-web cargo-web libstd-rust-web-dev:arm64 libc6:arm64 gcc-aarch64-linux-gnu \
	libc6-dev-arm64-cross qemu-user-static
GATEWAY_AARCH64 := $(CROSS_DIR)/$(CROSS_TARGET)/release/estop-gateway

help: ## list the targets
	@grep -E '^[a-zA-Z0-9_-]+:.*## ' $(MAKEFILE_LIST) | \
		awk 'BEGIN {FS = ":.*## "}; {printf "  make %-18s %s\n", $$1, $$2}'

$(ENV_STAMP): requirements-dev.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements-dev.txt
	touch $@

env: $(ENV_STAMP) ## create the Python environment in .venv

build: env ## build the extension (release) into .venv
	@# a version-specific extension left by an older build would shadow _core.abi3.so
	rm -f python/estop/_core.cpython-*.so
	VIRTUAL_ENV=$(CURDIR)/$(VENV) $(BIN)/maturin develop --release --quiet 2>&1 \
		| sed '/^Requirement already satisfied/d'

# The wheel: one file for every CPython from 3.11 on (pyo3's abi3-py311, the stable ABI), with the
# package data (the DBC, py.typed, _core.pyi, Autoware's message definitions). Built with the
# interpreter and the features of `make build`, so that it reuses its Cargo artefacts (seconds).
DIST := dist
WHEEL_GLOB = $(DIST)/estop-*-cp311-abi3-*_$(1).whl

wheel: env ## build the wheel (release, abi3, x86-64) into dist/
	rm -f $(call WHEEL_GLOB,x86_64)
	$(BIN)/maturin build --release --locked --quiet --interpreter $(PY) --out $(DIST)
	@ls -l $(call WHEEL_GLOB,x86_64)

demo: build ## the main job: simulate the paper's e-stop lane change, write the report
	$(BIN)/estop demo --out $(OUT)/demo
	@echo "== make demo: report in $(OUT)/demo/report.html"

test: lint test-rust test-aarch64 test-python stubtest ## every test suite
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

test-rust: ## Rust unit and property tests (fixed seeds)
	$(DETERMINISTIC) cargo test --profile optimised-test --workspace --locked

test-thorough: build ## property tests from random seeds, THOROUGH_SCALE times the cases (not in CI)
	ESTOP_PROPTEST_SCALE=$(THOROUGH_SCALE) PROPTEST_CASES=$$((256 * $(THOROUGH_SCALE))) \
		ESTOP_FUZZ_CASES=100000 cargo test --release --workspace --locked
	HYPOTHESIS_PROFILE=thorough $(BIN)/pytest -q -p no:cacheprovider -m "not sil"

# The gateway's codec, CLI and SIL tests run the x86-64 release build and the aarch64 release
# build under qemu: the model-predictive tracking stop (`control.law = "mpc"`) does not keep the
# 50 Hz command period in an unoptimised build (its pose goes stale and the stop falls back),
# so the binary tested is the one shipped.
test-python: build wheel gateway-aarch64 ## pytest + hypothesis (+ the gateway's codec, CLI and SIL tests)
	cargo build --release --locked -p estop-gateway
	ESTOP_GATEWAY=$(CURDIR)/target/release/estop-gateway ESTOP_GATEWAY_AARCH64=$(GATEWAY_AARCH64) \
		ESTOP_WHEEL=$$(ls $(call WHEEL_GLOB,x86_64)) $(BIN)/pytest -q

gateway: ## build the gateway (x86-64, release)
	cargo build --release --locked -p estop-gateway

cross-deps: ## install Debian's aarch64 cross toolchain and qemu when missing (as root)
	@missing=""; \
	for p in $(CROSS_PKGS); do \
		dpkg-query -W -f='$${Status}' "$$p" 2>/dev/null | grep -q 'install ok installed' \
			|| missing="$$missing $$p"; \
	done; \
	if [ -z "$$missing" ]; then exit 0; fi; \
	if [ "$$(id -u)" != 0 ]; then \
		echo "missing Debian packages:$$missing (run 'make cross-deps' as root)" >&2; exit 1; \
	fi; \
	echo "installing$$missing"; \
	dpkg --print-foreign-architectures | grep -qx arm64 || dpkg --add-architecture arm64; \
	apt-get update -qq; \
	DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing

gateway-aarch64: cross-deps ## build the gateway for the Pi Zero 2 (aarch64, Cortex-A53)
	$(CROSS_CARGO) build --release --locked --target $(CROSS_TARGET) -p estop-gateway --bins
	@echo "built $(GATEWAY_AARCH64)"

# The binary (release), then the unit-test harnesses `test-aarch64` runs (profile optimised-test, see
# Cargo.toml; the integration tests under tests/ — fuzz, soak, bad input — run on x86-64 only:
# building them for aarch64 would only cost time).
cross-build: cross-deps
	$(CROSS_CARGO) build --release --locked --target $(CROSS_TARGET) -p estop-gateway --bins
	$(CROSS_CARGO) test --no-run --profile optimised-test --locked --target $(CROSS_TARGET) \
		-p estop-gateway -p estop-supervisor -p estop-core --lib --bins

test-aarch64: cross-build ## the gateway's, the supervisor's and estop-core's tests under qemu-aarch64-static
	$(DETERMINISTIC) $(CROSS_CARGO) test --profile optimised-test --locked --target $(CROSS_TARGET) \
		-p estop-gateway -p estop-supervisor -p estop-core --lib --bins

# The wheel for the Pi (aarch64), cross-built like the gateway with Debian's Rust and cross
# toolchain (abi3: no aarch64 interpreter is needed to build it), then installed and imported
# under qemu-aarch64-static (tests/wheel_aarch64.py) by Debian's arm64 CPython 3.11 with numpy's
# aarch64 wheel (PyPI, the pinned version). That CPython is unpacked from its Debian packages into
# target/cross/python, not installed: python3:arm64 would replace the machine's own python3.
AARCH64_PY_DEBS := python3.11-minimal libpython3.11-minimal libpython3.11-stdlib libexpat1 \
	zlib1g libffi8 libbz2-1.0 liblzma5 libuuid1 libcrypt1
AARCH64_ROOT := $(CROSS_DIR)/python/root
AARCH64_SITE := $(CROSS_DIR)/python/site-packages
AARCH64_LIBS := $(AARCH64_ROOT)/lib/aarch64-linux-gnu:$(AARCH64_ROOT)/usr/lib/aarch64-linux-gnu
AARCH64_PY := $(AARCH64_ROOT)/usr/bin/python3.11
# The wheels a Debian 12 / Raspberry Pi OS 12 aarch64 (glibc 2.36) installs (pip's --platform
# takes each tag literally).
AARCH64_PLATFORMS := $(foreach v,$(shell seq 17 36),--platform manylinux_2_$(v)_aarch64)

$(AARCH64_PY):
	rm -rf $(CROSS_DIR)/python
	mkdir -p $(CROSS_DIR)/python/debs
	cd $(CROSS_DIR)/python/debs && apt-get download -qq $(addsuffix :arm64,$(AARCH64_PY_DEBS))
	for deb in $(CROSS_DIR)/python/debs/*.deb; do dpkg-deb -x "$$deb" $(AARCH64_ROOT); done

wheel-aarch64: cross-deps env $(AARCH64_PY) ## the wheel for the Pi (aarch64, abi3) into dist/, imported under qemu
	rm -f $(call WHEEL_GLOB,aarch64)
	$(CROSS_ENV) CARGO=/usr/bin/cargo $(BIN)/maturin build --release --locked --quiet \
		--target $(CROSS_TARGET) --out $(DIST)
	rm -rf $(AARCH64_SITE)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --only-binary=:all: \
		--target $(AARCH64_SITE) --implementation cp --python-version 3.11 \
		$(AARCH64_PLATFORMS) $$(grep '^numpy==' requirements-dev.txt) \
		$$(ls $(call WHEEL_GLOB,aarch64))
	run=$$(mktemp -d) && trap 'rm -rf "$$run"' EXIT && cd "$$run" && \
		LD_LIBRARY_PATH=$(AARCH64_LIBS) qemu-aarch64-static $(AARCH64_PY) -I -S \
		$(CURDIR)/tests/wheel_aarch64.py $(AARCH64_SITE)
	@ls -l $(call WHEEL_GLOB,aarch64)

stubtest: build ## check python/estop/_core.pyi against the extension
	$(PY) -m mypy.stubtest estop._core

clean: ## remove build products and the environment
	cargo clean
	rm -rf $(VENV) $(OUT) $(DIST) .pytest_cache .mypy_cache .ruff_cache .hypothesis

# ---- Benchmarks -------------------------------------------------------------------------------
# `make bench` runs criterion (short measurement), the Python peers, the Monte Carlo timings, the
# gateway on loopback, the instruction counts and the heap test, then writes BENCHMARKS.md from
# their outputs in $(BENCH_OUT). A measurement, not a test: the figures depend on the load.
BENCH_OUT := $(OUT)/bench
BENCH_STAMP := $(VENV)/.requirements-bench-installed
CRITERION_ARGS := --warm-up-time 1 --measurement-time 2 --noplot
BENCH_THREADS ?= 2
# The realistic campaign at scale: trials per campaign and the profiles compared (a profile the
# planner does not know yet is recorded as unavailable).
BENCH_TAIL_TRIALS ?= 100000
BENCH_PROFILES ?= friction_aware optimal
# The peers' small dense solves run faster and steadier on one BLAS thread than with OpenBLAS
# spinning threads over a shared 2-core machine.
BENCH_PY := OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 $(PY)

.PHONY: bench bench-env bench-deps bench-tails

$(BENCH_STAMP): requirements-bench.txt $(ENV_STAMP)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements-bench.txt
	touch $@

bench-env: $(BENCH_STAMP) ## the benchmark peers (clarabel, cvxpy, toppra) in .venv

bench-deps: cross-deps ## valgrind (and the cross toolchain) for the instruction counts (as root)
	@command -v valgrind >/dev/null || { \
		if [ "$$(id -u)" != 0 ]; then echo "valgrind missing (run 'make bench-deps' as root)" >&2; exit 1; fi; \
		apt-get update -qq && apt-get install -y -qq valgrind; }

bench: build bench-env bench-deps gateway ## every benchmark, then BENCHMARKS.md (about 40 minutes)
	mkdir -p $(BENCH_OUT)
	echo "make bench" > $(BENCH_OUT)/command.txt
	rm -rf target/criterion
	cargo bench --locked -p estop-core --bench planning --bench control -- $(CRITERION_ARGS)
	$(BENCH_PY) -m bench.peers_planning $(BENCH_OUT)/peers_planning.json
	$(BENCH_PY) -m bench.peers_optimal $(BENCH_OUT)/peers_optimal.json
	cargo build --release --locked -p estop-core --example monte_carlo_timing \
		--example one_plan_one_step --example mpc_qp_export
	$(BENCH_PY) -m bench.peers_mpc $(BENCH_OUT)/peers_mpc.json
	target/release/examples/monte_carlo_timing 1000 $(BENCH_THREADS) paper \
		| tee $(BENCH_OUT)/monte_carlo_1000.txt
	target/release/examples/monte_carlo_timing 1000 $(BENCH_THREADS) realistic \
		| tee $(BENCH_OUT)/monte_carlo_realistic_1000.txt
	$(PY) -m bench.monte_carlo_instructions $(BENCH_OUT)/monte_carlo_instructions.json
	$(BENCH_PY) -m bench.campaign_tails $(BENCH_OUT)/campaign_scale.json \
		--trials $(BENCH_TAIL_TRIALS) --speeds 13.4 --profiles $(BENCH_PROFILES)
	$(BENCH_PY) -m bench.dask_overhead $(BENCH_OUT)/dask_overhead.json
	$(BENCH_PY) -m bench.peers_monte_carlo $(BENCH_OUT)/peers_monte_carlo.json
	ESTOP_GATEWAY=$(CURDIR)/target/release/estop-gateway \
		$(PY) -m bench.gateway_loopback $(BENCH_OUT)/gateway_loopback.json
	$(CROSS_CARGO) build --release --locked --target $(CROSS_TARGET) -p estop-core \
		--example one_plan_one_step
	$(PY) -m bench.instructions $(BENCH_OUT)/instructions.json
	cargo test --release --locked -p estop-core --test heap -- --nocapture \
		| tee $(BENCH_OUT)/heap.txt
	$(PY) -m bench.report $(BENCH_OUT) BENCHMARKS.md

# The tail tables at the paper's live-test speed and at 18 m/s, 10^5 trials each per profile on
# both plants (the paper's and the realistic; hours on 2 cores), into $(BENCH_OUT)/campaign_tails.json, which
# BENCHMARKS.md then reports instead of `make bench`'s 13.4 m/s campaign (campaign_scale.json).
bench-tails: build ## the 10^5-trial realistic campaigns at 13.4 and 18 m/s per profile
	mkdir -p $(BENCH_OUT)
	$(BENCH_PY) -m bench.campaign_tails $(BENCH_OUT)/campaign_tails.json \
		--trials $(BENCH_TAIL_TRIALS) --speeds 13.4 18 --profiles $(BENCH_PROFILES)
	$(PY) -m bench.report $(BENCH_OUT) BENCHMARKS.md

# The rare-event figures of RELIABILITY.md ("How likely is a stop to leave the path?"): the
# analytic table and OpenTURNS, subset simulation against crude sampling on the realistic plant
# (the default LQR at 13.4, 15 and 17 m/s; the model-predictive law at 13.4-18 m/s), the
# falsification and the Dask check, into $(BENCH_OUT)/reliability.json (about 40 minutes on 2 cores).
RELIABILITY := $(PY) -m bench.reliability $(BENCH_OUT)/reliability.json
.PHONY: reliability
reliability: build ## the rare-event estimates of RELIABILITY.md (about 40 minutes)
	mkdir -p $(BENCH_OUT)
	rm -f $(BENCH_OUT)/reliability.json
	$(RELIABILITY) --sections analytic
	$(RELIABILITY) --sections campaign --laws lqr --speeds 13.4 15 17 --crude 4000
	$(RELIABILITY) --sections campaign --laws mpc --speeds 18 17 --crude 4000 --budget 30000
	$(RELIABILITY) --sections campaign --laws mpc --speeds 17 --crude 16000 --no-subset --seed 1
	$(RELIABILITY) --sections falsify --laws mpc --speeds 13.4 15 17 --falsify-budget 600
	$(RELIABILITY) --sections dask --laws lqr --speeds 13.4 --budget 3000
	$(RELIABILITY) --sections campaign --laws mpc --speeds 15 13.4 --crude 0 --budget 15000

# ---- Fault injection and soak (reliability: fault injection, soak) ----
# `make test` runs the short forms: the SIL fault tests (tests/sil/test_faults.py), a 25 s
# SIL soak (tests/sil/test_soak.py), the bus-off and babbling tests and a 600 s simulated
# supervisor soak (crates/estop-gateway/tests/). `make soak` runs the long forms: ten hours of
# simulated driving through the supervisor, then 10 minutes of the gateway binary.
SOAK_SIM_S ?= 36000
SOAK_SIL_S ?= 600

.PHONY: test-faults soak

test-faults: build ## fault injection: SIL faults, bus-off, babbling, short soaks
	cargo build --release --locked -p estop-gateway
	$(DETERMINISTIC) cargo test --locked -p estop-gateway --test faults_bus_off --test faults_babble --test soak
	ESTOP_GATEWAY=$(CURDIR)/target/release/estop-gateway \
		$(BIN)/pytest -q tests/sil/test_faults.py tests/sil/test_soak.py

soak: build ## long soak: 10 h simulated driving (supervisor), 10 min of the gateway binary
	ESTOP_SOAK_SIM_S=$(SOAK_SIM_S) cargo test --release --locked -p estop-gateway --test soak \
		-- --nocapture
	cargo build --release --locked -p estop-gateway
	ESTOP_GATEWAY=$(CURDIR)/target/release/estop-gateway ESTOP_SIL_SOAK_S=$(SOAK_SIL_S) \
		$(BIN)/pytest -q tests/sil/test_soak.py
	@echo "== make soak: figures in $(OUT)/soak/"

# ---- Reliability: fuzzing (RELIABILITY.md) ---------------------------------------------------
# The fuzz targets are proptest properties in crates/*/tests/fuzz_*.rs; `make test` runs each
# as a short smoke (cargo test). `make fuzz` runs each for FUZZ_CASES executions (default 10^6)
# in a release build, one after another, printing each one's wall time, then the hypothesis
# boundary tests with the thorough profile.
FUZZ_CASES ?= 1000000
FUZZ_TARGETS := \
	estop-supervisor:fuzz_frames:fuzz_decode_every_message \
	estop-supervisor:fuzz_frames:fuzz_encode_every_message \
	estop-gateway:fuzz_socketcand:fuzz_socketcand_protocol \
	estop-supervisor:fuzz_supervisor:fuzz_supervisor \
	estop-gateway:fuzz_config:fuzz_config_mutations \
	estop-gateway:fuzz_config:fuzz_config_bytes \
	estop-core:fuzz_plan_stop:fuzz_plan_stop

.PHONY: fuzz fuzz-rust fuzz-python

fuzz: fuzz-rust fuzz-python ## every fuzz target for FUZZ_CASES (10^6) executions + hypothesis
	@echo "== make fuzz: all targets passed"

fuzz-rust: ## the Rust fuzz targets, FUZZ_CASES executions each (release build)
	@# Built per package, as the runs below build them (one package's features, not two's).
	cargo test --release --locked --no-run -p estop-supervisor --test fuzz_frames --test fuzz_supervisor
	cargo test --release --locked --no-run -p estop-gateway --test fuzz_socketcand --test fuzz_config
	cargo test --release --locked --no-run -p estop-core --test fuzz_plan_stop
	for t in $(FUZZ_TARGETS); do \
		IFS=: read -r pkg file name <<< "$$t"; \
		start=$$(date +%s.%N); \
		ESTOP_FUZZ_CASES=$(FUZZ_CASES) cargo test --release --locked -q -p $$pkg --test $$file \
			-- --exact $$name; \
		echo "== fuzz $$name: $(FUZZ_CASES) executions in $$(echo "$$(date +%s.%N) - $$start" | bc) s"; \
	done

fuzz-python: build ## hypothesis at the Python boundary, thorough profile (1000 examples each)
	HYPOTHESIS_PROFILE=thorough $(BIN)/pytest -q -p no:cacheprovider tests/test_fuzz_boundary.py

# ---- Reliability: mutation testing (RELIABILITY.md) ------------------------------------------
# cargo-mutants over the supervisor's decision logic (rules, watchdog, plan scheduler, takeover,
# timers: .cargo/mutants.toml) with the supervisor's unit tests, not part of `make test`. It is installed at a pinned version into
# target/tools. The mutants are split into MUTANTS_SHARDS round-robin shards of a few minutes
# each; `make mutants` runs them all one after another, `make mutants MUTANTS_SHARD=k` runs
# shard k only (0-based). Builds go to target/mutants (one build directory reused by every
# shard; a lock lets one shard at a time use it: two runs building the same packages from two
# copies of the tree into one directory would test each other's binaries); results to
# $(OUT)/mutants/shard-k. Fails on any surviving mutant.
MUTANTS_VERSION := 27.1.0
MUTANTS_ROOT := $(CURDIR)/target/tools
MUTANTS := $(MUTANTS_ROOT)/bin/cargo-mutants
MUTANTS_SHARDS ?= 8
MUTANTS_SHARD ?=
MUTANTS_OUT := $(OUT)/mutants
# Proptest draws the same cases in every run, so that a mutant is judged the same way twice.
MUTANTS_ENV := CARGO_TARGET_DIR=$(CURDIR)/target/mutants $(DETERMINISTIC)

.PHONY: mutants mutants-tool

$(MUTANTS):
	cargo install --locked --version $(MUTANTS_VERSION) --root $(MUTANTS_ROOT) cargo-mutants

mutants-tool: $(MUTANTS) ## install cargo-mutants (pinned) into target/tools

mutants: $(MUTANTS) ## mutation testing of the supervisor's decision logic (sharded; not in make test)
	mkdir -p $(MUTANTS_OUT)
	shards="$(if $(MUTANTS_SHARD),$(MUTANTS_SHARD),$$(seq 0 $$(($(MUTANTS_SHARDS) - 1))))"; \
	status=0; \
	for k in $$shards; do \
		rm -rf $(MUTANTS_OUT)/shard-$$k; \
		start=$$(date +%s); \
		$(MUTANTS_ENV) flock $(CURDIR)/target/mutants.lock \
			$(MUTANTS) mutants --no-shuffle --shard $$k/$(MUTANTS_SHARDS) \
			--sharding round-robin --output $(MUTANTS_OUT)/shard-$$k || status=$$?; \
		echo "== mutants shard $$k/$(MUTANTS_SHARDS): $$(( $$(date +%s) - start )) s"; \
	done; \
	results() { for k in $$shards; do cat $(MUTANTS_OUT)/shard-$$k/mutants.out/$$1.txt 2>/dev/null; done; }; \
	for kind in caught missed timeout unviable; do \
		printf '%-9s %s\n' "$$kind" "$$(results $$kind | wc -l)"; \
	done | tee $(MUTANTS_OUT)/summary.txt; \
	results missed | sort | tee $(MUTANTS_OUT)/missed.txt; \
	exit $$status
