#!/usr/bin/env bash
# The speed table of issue 13 (results/speed/{speed.csv, speed.md, speed.png,
# episodes.csv}), `best` being our fastest family: the planner distilled into an
# `--encoding ego-sorted` actor, 10 DAgger rounds, seed 1, no RL fine-tuning.
#
#   scripts/speed.sh [-- DISTILL OPTIONS...]
#   scripts/speed.sh -- --distill-jobs 1
#
# 1. scripts/distill.sh makes the 12 cells' distilled runs in
#    results/speed/runs/distill-sorted/ (a finished one is not made again; env-2-omc
#    takes env-2's labels of the same seed) and evaluates them;
# 2. `trainer speed --best-distilled` trains or reuses the paper-settings runs in
#    results/speed/runs/paper/ and evaluates every method on the same episodes.
# Environment: JOBS (`trainer speed --jobs`, default 2). Options after `--` go to
# `trainer distill` (thread counts only, if the table is to stay the committed one).
set -euo pipefail
[ "${1:-}" = "--" ] && shift
runs=results/speed/runs/distill-sorted
cells=()
for preset in env-0 env-2 env-2-omc; do
    for n in 4 9 16 25; do
        cells+=("$preset:$n:1")
    done
done
ENCODING=ego-sorted TUNE=0 scripts/distill.sh "$runs" "${cells[@]}" -- --rounds 10 "$@"
target/release/trainer speed --out results/speed --best-distilled "$runs" --jobs "${JOBS:-2}"
