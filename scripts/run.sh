#!/usr/bin/env bash
# The main job on the built-in default: builds smal and runs it on the bundled ant.
# Extra arguments replace the default command, e.g. scripts/run.sh inspect models/ant.xml
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh
cargo build --release --quiet
if [ $# -eq 0 ]; then
  set -- inspect ant
fi
exec target/release/smal "$@"
