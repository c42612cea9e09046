# Two commands do everything on a fresh Debian 12 machine:
#   make run   — install what is missing, build (release), open the app on the demo project
#   make test  — install what is missing, then the whole test suite
SHELL := /bin/bash
export ORT_DYLIB_PATH ?= $(CURDIR)/.deps/onnxruntime/libonnxruntime.so.1.31.1
export XDG_RUNTIME_DIR ?= /tmp/aviary-xdg-$(shell id -u)
DEMO ?= projects/encl4

.PHONY: setup build run test lint fmt

setup:
	@bash scripts/setup.sh
	@mkdir -p -m 700 $(XDG_RUNTIME_DIR)

build: setup
	cargo build --release

run: build
	@if [ -z "$$DISPLAY$$WAYLAND_DISPLAY" ]; then \
	  echo "no display: running the app under Xvfb"; \
	  xvfb-run -a -s "-screen 0 1600x1000x24" target/release/aviary gui $(DEMO); \
	else \
	  target/release/aviary gui $(DEMO); \
	fi

test: setup
	cargo fmt --check
	cargo clippy --all-targets -- -D warnings
	cargo test --no-fail-fast

lint: setup
	cargo fmt --check
	cargo clippy --all-targets -- -D warnings

fmt:
	cargo fmt
