#!/usr/bin/env bash
# The whole test suite, as CI runs it: formatting, lints, docs, then every test in release mode.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh
cargo fmt --all -- --check
cargo clippy --all-targets --quiet -- -D warnings
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --quiet
cargo test --release --all-targets
