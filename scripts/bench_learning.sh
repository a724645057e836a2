#!/usr/bin/env bash
# A learning benchmark (not a test): one algorithm with its default config on one env for a
# fixed budget and 3 seeds, against the random policy; keeps each run's episodes.csv and text
# curve and prints the final returns.
# Usage: scripts/bench_learning.sh [ENV] [STEPS] [ALGO] [OUT_DIR]   (ALGO: smal, maddpg, cmaddpg, ic3net, trpo)
# The binary is $SMAL_BIN when set (no build), else built into ${CARGO_TARGET_DIR:-target}.
set -euo pipefail
cd "$(dirname "$0")/.."
env="${1:-waterworld}"
steps="${2:-100000}"
algo="${3:-smal}"
out="${4:-docs/results/${env}_${algo}}"
if [ -n "${SMAL_BIN:-}" ]; then
  smal="$SMAL_BIN"
else
  cargo build --release --quiet
  smal="${CARGO_TARGET_DIR:-target}/release/smal"
fi
mkdir -p "$out"
tmp=$(mktemp -d)
for seed in 0 1 2; do
  $smal train --env "$env" --algo "$algo" --steps "$steps" --seed "$seed" --out "$tmp" > "$tmp/log_$seed.txt" 2>&1
  run=$(ls -d "$tmp"/"${env}"__"${algo}"__"${seed}"__* | head -1)
  cp "$run/episodes.csv" "$out/episodes_seed$seed.csv"
  sed -n '/^team return per episode/,/^ *+-/p' "$tmp/log_$seed.txt" > "$out/curve_seed$seed.txt"
done
$smal rollout --env "$env" --policy random --episodes 20 --seed 0 > "$out/random.txt"
python3 - "$out" "$steps" "$algo" "$env" <<'PY'
import csv, sys, statistics as st
out, steps, algo, env = sys.argv[1:5]
lines = [f"{algo} (default config) on {env}, {steps} env steps per seed; team return",
         "seed | episodes | first 10 | last 10"]
finals = []
for seed in range(3):
    r = [float(x["team_return"]) for x in csv.DictReader(open(f"{out}/episodes_seed{seed}.csv"))]
    finals.append(st.mean(r[-10:]))
    lines.append(f"{seed} | {len(r)} | {st.mean(r[:10]):.1f} | {st.mean(r[-10:]):.1f}")
lines.append(f"final (last 10 episodes, mean over seeds): {st.mean(finals):.1f} ± {st.pstdev(finals):.1f}")
lines.append("random policy: " + open(f"{out}/random.txt").readline().strip())
open(f"{out}/summary.txt", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
rm -rf "$tmp"
