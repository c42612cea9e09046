# Two commands do everything on a fresh Debian 12 machine:
#   make run   — install what is missing, build (release), generate the synthetic demo project
#                (projects/demo, once) and open the app on it
#   make test  — install what is missing, then the whole test suite
SHELL := /bin/bash
export ORT_DYLIB_PATH ?= $(CURDIR)/.deps/onnxruntime/libonnxruntime.so.1.31.1
export XDG_RUNTIME_DIR ?= /tmp/aviary-xdg-$(shell id -u)
DEMO ?= projects/demo
DEMO_SECONDS ?= 10

.PHONY: setup build demo run test lint fmt

setup:
	@bash scripts/setup.sh
	@mkdir -p -m 700 $(XDG_RUNTIME_DIR)

build: setup
	cargo build --release

# The synthetic demo is generated once (it is git-ignored); delete projects/demo to regenerate it.
demo: build
	@if [ ! -f projects/demo/project.toml ]; then \
	  echo "generating the synthetic demo project (projects/demo, $(DEMO_SECONDS) s of 5 cameras)"; \
	  target/release/aviary synth projects/demo --seconds $(DEMO_SECONDS); \
	fi

run: build demo
	@if [ -z "$$DISPLAY$$WAYLAND_DISPLAY" ]; then \
	  echo "no display: running the app under Xvfb"; \
	  xvfb-run -a -s "-screen 0 1600x1000x24" target/release/aviary gui $(DEMO); \
	else \
	  target/release/aviary gui $(DEMO); \
	fi

# The Slurm test needs a local cluster; where none can be started it prints SKIP (never fails).
test: setup
	cargo fmt --check
	cargo clippy --all-targets -- -D warnings
	@bash scripts/slurm-local.sh start || echo "slurm: no local cluster (the batch Slurm test will print SKIP)"
	cargo test --no-fail-fast

lint: setup
	cargo fmt --check
	cargo clippy --all-targets -- -D warnings

fmt:
	cargo fmt
