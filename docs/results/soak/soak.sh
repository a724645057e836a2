#!/bin/bash
# 2M env steps of Multi-Ant training, RSS and open files sampled every 30 s
cd /work/runs/soak
RAYON_NUM_THREADS=1 /work/bin/smal-b94b534 train --env multiant --steps 2000000 --seed 0 --out runs > train.log 2>&1 &
pid=$!
echo "t_s,rss_kib,open_files,threads,step" > samples.csv
start=$(date +%s)
while kill -0 $pid 2>/dev/null; do
  rss=$(awk '/^VmRSS/{print $2}' /proc/$pid/status 2>/dev/null)
  fds=$(ls /proc/$pid/fd 2>/dev/null | wc -l)
  thr=$(awk '/^Threads/{print $2}' /proc/$pid/status 2>/dev/null)
  step=$(grep -o '^step [0-9]*' train.log | tail -1 | cut -d' ' -f2)
  [ -n "$rss" ] && echo "$(( $(date +%s) - start )),$rss,$fds,$thr,${step:-0}" >> samples.csv
  sleep 30
done
wait $pid; echo "exit $?" >> train.log
