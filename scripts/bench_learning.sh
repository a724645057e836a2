#!/usr/bin/env bash
# A learning benchmark (not a test): one algorithm on one env for a fixed budget and 3 seeds
# (2 at a time, one thread each; JOBS=3: all three at once; SEEDS: a subset), then each run
# evaluated on 10 episodes twice, with the deterministic policy (the mean action: the headline
# figure, `final_mean`) and with the sampled one (`smal eval --sample`, the training
# distribution and CleanRL's `ppo_eval.py` protocol: `final_sampled_mean`), against the zero
# and random policies. Keeps each run's episodes.csv and text curve
# and writes summary.txt and summary.json (env, algo, steps, seeds, final_mean, final_std and
# the task metrics by name: the env's `task/<name>` columns, e.g. forward_speed, captures,
# package_distance, of the last 20 training episodes under "task" and of the evaluation
# episodes under "task_eval" and "task_eval_sampled") into OUT_DIR.
# Usage: scripts/bench_learning.sh ENV STEPS [ALGO] [OUT_DIR] [CONFIG.toml] [NAME]
#   ALGO: smal (default), maddpg, cmaddpg, ic3net, trpo; CONFIG: a `smal train --config` file;
#   NAME: the env's name in the summary (default ENV; e.g. ant1 for the single-agent ant).
# Runs go to ${RUNS:-runs/bench}/NAME_ALGO/; an interrupted benchmark started again resumes
# each unfinished run from its last checkpoint. The binary is $SMAL_BIN when set (no build).
set -euo pipefail
cd "$(dirname "$0")/.."
env="${1:-waterworld}"
steps="${2:-100000}"
algo="${3:-smal}"
name="${6:-$env}"
out="${4:-docs/results/${name}_${algo}}"
config="${5:-}"
if [ -n "${SMAL_BIN:-}" ]; then
  smal="$SMAL_BIN"
else
  cargo build --release --quiet
  smal="${CARGO_TARGET_DIR:-target}/release/smal"
fi
runs="${RUNS:-runs/bench}/${name}_${algo}"
mkdir -p "$out" "$runs"
cfg_args=()
[ -n "$config" ] && cfg_args=(--config "$config")
# evaluates DIR's newest checkpoint on 10 episodes into DIR/NAME.csv unless it is there
# (extra arguments go to `smal eval`, e.g. --sample)
evaluate() {
  local dir=$1 name=$2 seed=$3
  shift 3
  [ -f "$dir/$name.csv" ] && return 0
  $smal eval "$dir" --episodes 10 --seed 1000 "$@" --out "$dir/$name.tmp.csv" > "$runs/${name}_$seed.txt"
  mv "$dir/$name.tmp.csv" "$dir/$name.csv"
}
one_seed() {
  local seed=$1 dir
  dir=$(ls -d "$runs"/"${env}"__"${algo}"__"${seed}"__* 2>/dev/null | head -1 || true)
  # evaluated: finished; trained (smal train leaves DIR/done) but not evaluated: evaluate
  if [ -z "$dir" ] || [ ! -f "$dir/eval.csv" ]; then
    if [ -n "$dir" ] && [ -f "$dir/done" ]; then
      :
    elif [ -n "$dir" ]; then
      RAYON_NUM_THREADS=1 $smal train --resume "$dir" --steps "$steps" > "$runs/log_$seed.txt" 2>&1
    else
      RAYON_NUM_THREADS=1 $smal train --env "$env" --algo "$algo" "${cfg_args[@]}" --steps "$steps" \
        --seed "$seed" --out "$runs" > "$runs/log_$seed.txt" 2>&1
      dir=$(ls -d "$runs"/"${env}"__"${algo}"__"${seed}"__* | head -1)
    fi
  fi
  evaluate "$dir" eval "$seed"
  # the sampled policy on the same 10 episodes (a run evaluated before this existed gets it now)
  evaluate "$dir" eval_sampled "$seed" --sample
}
# the seeds to train here ($SEEDS, default "0 1 2"), $JOBS (default 2) at a time; the summary
# covers every seed whose evaluation is in OUT_DIR, so seeds trained in separate sessions (on
# the same commit) add up: e.g. SEEDS="0 1" today, SEEDS=2 tomorrow
read -r -a seeds <<< "${SEEDS:-0 1 2}"
jobs_at_once="${JOBS:-2}"
for ((i = 0; i < ${#seeds[@]}; i += jobs_at_once)); do
  for seed in "${seeds[@]:i:jobs_at_once}"; do one_seed "$seed" & done
  wait
done
for seed in "${seeds[@]}"; do
  dir=$(ls -d "$runs"/"${env}"__"${algo}"__"${seed}"__* | head -1)
  cp "$dir/episodes.csv" "$out/episodes_seed$seed.csv"
  cp "$dir/updates.csv" "$out/updates_seed$seed.csv"
  cp "$dir/eval.csv" "$out/eval_seed$seed.csv"
  cp "$dir/eval_sampled.csv" "$out/eval_sampled_seed$seed.csv"
  sed -n '/^team return per episode/,/^ *+-/p' "$runs/log_$seed.txt" > "$out/curve_seed$seed.txt" || true
done
tmp=$(mktemp -d)
$smal rollout --env "$env" "${cfg_args[@]}" --policy random --episodes 20 --seed 0 --out "$tmp/random.csv" > "$out/random.txt"
$smal rollout --env "$env" "${cfg_args[@]}" --policy zero --episodes 5 --seed 0 --out "$tmp/zero.csv" > "$out/zero.txt"
rm -rf "$tmp"
python3 - "$out" "$steps" "$algo" "$name" "$env" <<'PY'
import csv, json, sys, statistics as st
out, steps, algo, name, env = sys.argv[1:6]
def rows(p): return list(csv.DictReader(open(p)))
def task_columns(eps):
    """the env's task metrics (columns task/<name>), mean over the episodes, by name"""
    return {k[5:]: st.mean(float(e[k]) for e in eps) for k in eps[0] if k.startswith("task/")}
def task(eps):
    """task metrics of training episodes, by name"""
    m = {}
    L = [float(e["length"]) for e in eps]
    if "reward/forward" in eps[0]:
        # forward reward per step is the torso's x velocity (m/s) summed over agents
        m["forward_speed_mps"] = st.mean(float(e["reward/forward"]) / max(1.0, float(e["length"])) for e in eps)
    for k in eps[0]:
        if k.startswith("reward/"):
            m[k[7:] + "_per_episode"] = st.mean(float(e[k]) for e in eps)
    m.update(task_columns(eps))
    m["episode_length"] = st.mean(L)
    m["edges"] = st.mean(float(e["edges"]) for e in eps)
    return m
import glob, os, re
seeds = sorted(int(re.search(r"eval_seed(\d+)\.csv$", p).group(1)) for p in glob.glob(f"{out}/eval_seed*.csv"))
finals, sampled, per_seed = [], [], []
for s in seeds:
    ev_rows = rows(f"{out}/eval_seed{s}.csv")
    ev = [float(r["team_return"]) for r in ev_rows]
    eps = rows(f"{out}/episodes_seed{s}.csv")
    last = eps[-20:]
    finals.append(st.mean(ev))
    per_seed.append({"seed": s, "eval_return": st.mean(ev), "episodes": len(eps),
                     "task_eval": task_columns(ev_rows),
                     "first10_train_return": st.mean(float(e["team_return"]) for e in eps[:10]),
                     "last20_train_return": st.mean(float(e["team_return"]) for e in last),
                     "task_last20": task(last)})
    # seeds evaluated before the sampled evaluation existed have none
    if os.path.exists(f"{out}/eval_sampled_seed{s}.csv"):
        sa_rows = rows(f"{out}/eval_sampled_seed{s}.csv")
        sampled.append(st.mean(float(r["team_return"]) for r in sa_rows))
        per_seed[-1]["eval_sampled_return"] = sampled[-1]
        per_seed[-1]["task_eval_sampled"] = task_columns(sa_rows)
def over_seeds(field):
    """mean over seeds of each metric of per_seed[*][field] (over the seeds that have it)"""
    have = [p[field] for p in per_seed if field in p]
    keys = list(dict.fromkeys(k for f in have for k in f))
    return {k: st.mean(f[k] for f in have if k in f) for k in keys}
def policy_return(txt):
    return open(txt).readline().strip()
summary = {"env": name, "env_id": env, "algo": algo, "steps": int(steps), "seeds": seeds,
           "final_mean": st.mean(finals), "final_std": st.pstdev(finals),
           "final": "mean over seeds of the deterministic policy's return on 10 evaluation episodes",
           "task": over_seeds("task_last20"),
           "task_eval": over_seeds("task_eval"),
           "per_seed": per_seed,
           "random_policy": policy_return(f"{out}/random.txt"),
           "zero_policy": policy_return(f"{out}/zero.txt")}
if len(sampled) == len(seeds):
    summary["final_sampled_mean"] = st.mean(sampled)
    summary["final_sampled_std"] = st.pstdev(sampled)
    summary["final_sampled"] = ("mean over seeds of the sampled policy's return (smal eval --sample) "
                                "on the same 10 evaluation episodes")
    summary["task_eval_sampled"] = over_seeds("task_eval_sampled")
json.dump(summary, open(f"{out}/summary.json", "w"), indent=1)
lines = [f"{algo} on {name} ({env}), {steps} env steps per seed",
         "seed | episodes | first 10 (train) | last 20 (train) | eval (10 episodes, deterministic) | eval (sampled)"]
for p in per_seed:
    sa = f"{p['eval_sampled_return']:.1f}" if "eval_sampled_return" in p else "—"
    lines.append(f"{p['seed']} | {p['episodes']} | {p['first10_train_return']:.1f} | {p['last20_train_return']:.1f} | {p['eval_return']:.1f} | {sa}")
lines.append(f"final (eval, mean over seeds): {summary['final_mean']:.1f} ± {summary['final_std']:.1f}")
if "final_sampled_mean" in summary:
    lines.append(f"final (sampled eval, mean over seeds): {summary['final_sampled_mean']:.1f} ± {summary['final_sampled_std']:.1f}")
lines.append("task (last 20 training episodes, mean over seeds): " + ", ".join(f"{k} {v:.3f}" for k, v in summary["task"].items()))
if summary["task_eval"]:
    lines.append("task (eval, mean over seeds): " + ", ".join(f"{k} {v:.3f}" for k, v in summary["task_eval"].items()))
if summary.get("task_eval_sampled"):
    lines.append("task (sampled eval, mean over seeds): " + ", ".join(f"{k} {v:.3f}" for k, v in summary["task_eval_sampled"].items()))
lines.append("random policy: " + summary["random_policy"])
lines.append("zero policy: " + summary["zero_policy"])
open(f"{out}/summary.txt", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
