#!/usr/bin/env python3
"""Per-window means of training episodes, the tables of docs/results.md.

Reads one or more `episodes.csv` files (one per seed; `smal train` writes them, and
`scripts/bench_learning.sh` copies them to OUT_DIR/episodes_seed<k>.csv) and prints one
Markdown table row per file: the mean of `team_return` over the episodes that ended inside
each window of env steps, followed in parentheses by the means of the extra columns asked for
(e.g. `task/captures`, `reward/thrust`, `length`). Episodes are binned by the `step` at which
they ended: a window (a, b] holds the episodes with a < step <= b.

Usage: scripts/windows.py [--window STEPS | --edges E0,E1,...] [--col NAME]... FILE...
  --window 250000              windows of equal width from 0 (default)
  --edges 0,250000,500000,...  explicit window edges instead (a window per pair)
  --col task/captures          an extra column shown in parentheses (repeatable)
"""
import argparse
import csv
import math
import sys


def fmt_steps(s):
    """`250000` -> `250k`, `1250000` -> `1.25M`."""
    if s >= 1_000_000:
        return f"{s / 1e6:g}M"
    if s >= 1000:
        return f"{s / 1e3:g}k"
    return str(int(s))


def mean(vals):
    return sum(vals) / len(vals) if vals else math.nan


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--window", type=float, default=250_000)
    ap.add_argument("--edges", type=str, default=None)
    ap.add_argument("--col", action="append", default=[])
    args = ap.parse_args()
    tables = []
    for path in args.files:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        for c in ["step", "team_return"] + args.col:
            if rows and c not in rows[0]:
                sys.exit(f"error: {path}: no column `{c}` (columns: {', '.join(rows[0])})")
        tables.append((path, rows))
    if args.edges:
        edges = [float(e) for e in args.edges.split(",")]
    else:
        last = max(float(r["step"]) for _, rows in tables for r in rows)
        n = max(1, math.ceil(last / args.window))
        edges = [k * args.window for k in range(n + 1)]
    windows = list(zip(edges, edges[1:]))
    print("| file | " + " | ".join(f"{fmt_steps(a)}–{fmt_steps(b)}" for a, b in windows) + " |")
    print("|---" * (len(windows) + 1) + "|")
    for path, rows in tables:
        cells = []
        for a, b in windows:
            inside = [r for r in rows if a < float(r["step"]) <= b]
            if not inside:
                cells.append("")
                continue
            ret = mean([float(r["team_return"]) for r in inside])
            extra = [mean([float(r[c]) for r in inside if r[c] != ""]) for c in args.col]
            tail = f" ({'; '.join(f'{v:.2f}' for v in extra)})" if extra else ""
            cells.append(f"{ret:.1f}{tail}")
        print(f"| {path} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
