# Developer entry points. `make test` is what CI runs.

CARGO ?= cargo
# Interpreter that creates the virtual environment of the Python tests.
PYTHON ?= python3
# Virtual environment of the Python package and its tests (under the ignored target/).
VENV ?= target/python-venv
PYTHON_TEST_DEPS = "maturin==1.16.*" numpy mitsuba==3.9.1 pyoidn==2.5.1 flip-evaluator matplotlib pytest "dask[distributed]"

.PHONY: build test system-packages fmt clippy unit python-env python-test

## Build every crate with optimisations (the `tlfr` binary lands in target/release/).
build:
	$(CARGO) build --release --workspace

## Formatting, lints and every test (Rust with the fuzzers' smoke campaign, then Python): the
## full check CI runs. First the system packages it needs (installed when run as root).
test: system-packages
	$(MAKE) fmt clippy unit
	$(MAKE) python-test

## make and a C linker, Python 3 with venv, Chromium: installed with apt-get as root, else
## named in one line; notes whether Debian's optional libllvm19 is there.
system-packages:
	@scripts/system-packages.sh

fmt:
	$(CARGO) fmt --all -- --check

clippy:
	$(CARGO) clippy --workspace --all-targets -- -D warnings

unit:
	$(CARGO) test --workspace

## A virtual environment with the Python test dependencies and the tlfr package (release build).
python-env:
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install -q $(PYTHON_TEST_DEPS)
	PATH="$(abspath $(VENV))/bin:$$PATH" $(VENV)/bin/python -m pip install -q --no-build-isolation \
		--force-reinstall --no-deps ./python

## The Python package's tests (bindings, metrics, Mitsuba adapter, evaluation report), after the Rust tests.
## They run from python/tests, where neither pytest nor the interpreters the tests start find
## the source tree's `tlfr/` (which has no compiled extension) before the installed package.
python-test: python-env
	cd python/tests && $(abspath $(VENV))/bin/pytest -q .
