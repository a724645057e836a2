#!/usr/bin/env bash
# A smoke sweep through a real one-node Slurm cluster on this machine, against the same sweep
# trained locally: every run's episodes.csv (and the collected sweep.csv) must be the same bytes.
#
#   scripts/slurm_test.sh [SMAL_BINARY]     (default target/release/smal; tests/sweep_slurm.rs runs it)
#
# It installs Debian's slurm-wlm and munge when they are missing (apt-get, as root), writes a
# minimal slurm.conf in a temporary directory (select/cons_tres, proctrack/linuxproc, task/none,
# no cgroups, no accounting, this machine's CPUs and memory), starts munged, slurmctld and
# slurmd from there on their own ports and socket, submits the sweep with
# `smal sweep FILE --slurm --submit`, waits for the job array, collects, trains the same sweep
# with `smal sweep FILE` and compares, then stops the daemons it started (by their ids).
# Exit status 77: skipped (no apt-get, or not root), with the reason on stderr.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
SMAL=$(realpath "${1:-target/release/smal}")
PORT=${SMAL_SLURM_PORT:-16817}

skip() { echo "SKIP: $*" >&2; exit 77; }
say() { echo "[slurm_test $(date +%T)] $*"; }

# --- install ---
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
    || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
    command -v apt-get >/dev/null || skip "slurm-wlm and munge are missing and there is no apt-get"
    [ "$(id -u)" = 0 ] || skip "slurm-wlm and munge are missing and apt-get needs root"
    say "installing slurm-wlm and munge"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends slurm-wlm munge >/dev/null
fi
[ "$(id -u)" = 0 ] || skip "slurmd must run as root to start jobs"

T=$(mktemp -d /tmp/smal-slurm.XXXXXX)
chmod 700 "$T"
PIDS=()
cleanup() {
    local status=$?
    for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
    for pid in "${PIDS[@]}"; do wait "$pid" 2>/dev/null || true; done
    if [ "$status" != 0 ] && [ "$status" != 77 ]; then
        for log in "$T"/munged.log "$T"/slurmctld.log "$T"/slurmd.log; do
            [ -f "$log" ] && { echo "--- $log (end)"; tail -n 30 "$log"; }
        done
        for out in "$T"/slurm_out/slurm/*.out; do
            [ -f "$out" ] && { echo "--- $out"; tail -n 20 "$out"; }
        done
        echo "(kept $T)"
    else
        rm -rf "$T"
    fi
    exit "$status"
}
trap cleanup EXIT

# --- munge: a key and a socket of its own ---
mkdir -p "$T/munge"
chmod 700 "$T/munge"
dd if=/dev/urandom of="$T/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$T/munge/munge.key"
munged --foreground --force --key-file="$T/munge/munge.key" \
    --socket="$T/munge/munge.socket" --pid-file="$T/munge/munged.pid" \
    --seed-file="$T/munge/munged.seed" --log-file="$T/munged.log" >>"$T/munged.log" 2>&1 &
PIDS+=($!)
for _ in $(seq 50); do [ -S "$T/munge/munge.socket" ] && break; sleep 0.1; done
[ -S "$T/munge/munge.socket" ] || { echo "munged did not start"; exit 1; }

# --- slurm.conf: one node, this machine ---
HOST=$(hostname -s)
CPUS=$(nproc)
MEM=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 * 9 / 10 ))
mkdir -p "$T/state" "$T/spool"
cat > "$T/slurm.conf" <<EOF
ClusterName=smaltest
SlurmctldHost=$HOST(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$T/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
MpiDefault=none
SwitchType=switch/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
ReturnToService=2
SlurmdTimeout=60
InactiveLimit=0
MinJobAge=600
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=smoke Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$T/slurm.conf"
say "starting slurmctld and slurmd ($HOST, $CPUS CPUs, $MEM MB, ports $PORT-$((PORT + 1)))"
slurmctld -D -i -f "$SLURM_CONF" >>"$T/slurmctld.log" 2>&1 &
PIDS+=($!)
slurmd -D -f "$SLURM_CONF" -N "$HOST" >>"$T/slurmd.log" 2>&1 &
PIDS+=($!)
state=""
for _ in $(seq 120); do
    state=$(sinfo -h -n "$HOST" -o %T 2>/dev/null || true)
    [ "$state" = idle ] && break
    sleep 0.5
done
[ "$state" = idle ] || { echo "the node did not come up (state: '${state:-none}')"; exit 1; }

# --- the smoke sweep: 4 runs on the tiny signal env ---
cat > "$T/smoke.toml" <<'EOF'
steps = 1500

[env]
n_agents = 3
episode_len = 5

[smal]
hidden = 16
h_dim = 3
m_dim = 3
g_dim = 4
warmup = 20
update_every = 10
batch = 8
buffer = 2000
shards = 3
checkpoint_every = 200
log_every = 500
pg = { rollout = 20, anneal_lr = false }

[axes]
env = "signal"
seeds = [0, 1]
"smal.share_messages" = [true, false]

[slurm]
time = "00:10:00"
cpus_per_task = 1
mem = "500M"
EOF

say "submitting"
sub=$("$SMAL" sweep "$T/smoke.toml" --out "$T/slurm_out" --slurm --submit)
echo "$sub"
job=$(echo "$sub" | sed -n 's/^submitted job \([0-9]*\).*/\1/p')
[ -n "$job" ] || { echo "no job id in: $sub"; exit 1; }
for _ in $(seq 600); do
    [ -z "$(squeue -h -j "$job" 2>/dev/null)" ] && break
    sleep 0.5
done
[ -z "$(squeue -h -j "$job")" ] || { echo "job $job still queued after 5 minutes"; squeue; exit 1; }
say "job $job finished"
scontrol show job "$job" | grep -E "JobState|ExitCode" | sort | uniq -c || true

say "collecting"
"$SMAL" sweep "$T/smoke.toml" --out "$T/slurm_out" --collect
say "the same sweep, locally"
"$SMAL" sweep "$T/smoke.toml" --out "$T/local_out" --progress-every 60 >/dev/null

n=0
for dir in "$T"/local_out/*/; do
    run=$(basename "$dir")
    [ -f "$T/slurm_out/$run/done" ] || { echo "$run: not done on Slurm"; exit 1; }
    cmp "$dir/episodes.csv" "$T/slurm_out/$run/episodes.csv"
    n=$((n + 1))
done
[ "$n" = 4 ] || { echo "expected 4 runs, found $n"; exit 1; }
cmp "$T/local_out/sweep.csv" "$T/slurm_out/sweep.csv"
say "OK: $n runs through Slurm equal the local runs bit for bit (episodes.csv, sweep.csv)"
