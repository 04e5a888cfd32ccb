# st3m: the two entry points of the README are `make demo` and `make test`.
# Both set up everything they need on a fresh Debian machine (system packages
# via apt when missing, a virtual environment in .venv pinned by constraints.txt).

PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
APT_PACKAGES := clang gcc-arm-none-eabi libnewlib-arm-none-eabi libclang-rt-14-dev

.PHONY: setup sysdeps demo test test-fast lint pytest firmware-check fuzz-smoke fuzz clean

FUZZ_SECONDS ?= 30

setup: $(VENV)/.installed

# torch first, from the pinned CPU build, so nothing later pulls a CUDA build.
$(VENV)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -c constraints.txt torch==2.13.0
	$(PIP) install -q -c constraints.txt -e '.[train,sweep,dev]'
	touch $@

# C toolchains for the firmware core: host clang (libFuzzer, sanitizers) and
# arm-none-eabi-gcc for the Cortex-M7 cross-compile.
sysdeps:
	@missing=""; \
	command -v clang >/dev/null || missing="$$missing clang"; \
	command -v arm-none-eabi-gcc >/dev/null || missing="$$missing gcc-arm-none-eabi libnewlib-arm-none-eabi"; \
	ls /usr/lib/llvm-14/lib/clang/*/lib/linux/libclang_rt.fuzzer-x86_64.a >/dev/null 2>&1 || \
	  ls /usr/lib/llvm-*/lib/clang/*/lib/linux/libclang_rt.fuzzer*.a >/dev/null 2>&1 || missing="$$missing libclang-rt-14-dev"; \
	if [ -n "$$missing" ]; then \
	  echo "installing:$$missing"; \
	  (apt-get update -qq || true) && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(APT_PACKAGES); \
	fi

demo: setup
	$(VENV)/bin/st3m demo

# The bounded fuzz runs (protocol parser, whole core: 30 s each) are part of the tests;
# a longer one is `make fuzz FUZZ_SECONDS=3600`.
test: setup sysdeps
	$(MAKE) lint
	$(MAKE) firmware-check
	$(MAKE) fuzz-smoke FUZZ_SECONDS=30
	$(MAKE) pytest

# The inner loop (about a minute on an idle machine): lint and the tests not marked slow (training,
# acceptance, tuning and end-to-end flights are); the host library is built on first use.
test-fast: setup
	$(MAKE) lint
	$(PY) -m pytest -m "not slow"

# ruff (lint and format), then the layer contract of docs/ARCHITECTURE.md (pyproject.toml
# [tool.importlinter]).
lint: setup
	$(VENV)/bin/ruff check python tests protocol/tools
	$(VENV)/bin/ruff format --check python tests protocol/tools
	PYTHONPATH=python $(VENV)/bin/lint-imports --no-cache

pytest: setup
	$(PY) -m pytest

firmware-check: sysdeps
	$(MAKE) -C firmware check

fuzz-smoke fuzz: sysdeps
	$(MAKE) -C firmware $@ FUZZ_SECONDS=$(FUZZ_SECONDS)

clean:
	rm -rf $(VENV) firmware/build
