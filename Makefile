# Developer entry points. `make test` is what CI runs.

CARGO ?= cargo

.PHONY: build test fmt clippy unit

## Build every crate with optimisations (the `tlfr` binary lands in target/release/).
build:
	$(CARGO) build --release --workspace

## Formatting, lints and every test: the full check CI runs.
test: fmt clippy unit

fmt:
	$(CARGO) fmt --all -- --check

clippy:
	$(CARGO) clippy --workspace --all-targets -- -D warnings

unit:
	$(CARGO) test --workspace
