#!/usr/bin/env bash
# The main job on the built-in default: builds smal and trains SMAL on Waterworld (4 agents)
# for 100 000 env steps (a few minutes on 2 cores), then prints the learning curve.
# Extra arguments replace the default command, e.g. scripts/run.sh inspect models/ant.xml
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh
cargo build --release --quiet
if [ $# -eq 0 ]; then
  set -- train --env waterworld --steps 100000
fi
exec target/release/smal "$@"
