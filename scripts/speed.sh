#!/usr/bin/env bash
# The speed table of issue 13 (results/speed/{speed.csv, speed.md, speed.png,
# episodes.csv}), `best` being the family that delivers every swimmer in every cell
# (scripts/best-family.sh): the planner without straight-in candidates distilled into
# an `--encoding ego-sorted` actor, 10 DAgger rounds, the training episodes steered
# with 0.2 rad of noise, seed 1, no RL fine-tuning.
#
#   scripts/speed.sh [-- DISTILL OPTIONS...]
#   scripts/speed.sh -- --distill-jobs 1
#
# 1. scripts/distill.sh makes the 12 cells' distilled runs in
#    results/speed/runs/distill-si0-noise/ (a finished one is not made again; env-2-omc
#    takes env-2's labels of the same seed) and evaluates them;
# 2. `trainer speed --best-distilled` trains or reuses the paper-settings runs in
#    results/speed/runs/paper/ and evaluates every method on the same episodes.
# Environment: JOBS (`trainer speed --jobs`, default 2). Options after `--` go to
# `trainer distill` (thread counts only, if the table is to stay the committed one).
# The table's first distilled family (README "Sorted rows") was made with
# runs=results/speed/runs/distill-sorted and only `--rounds 10`.
set -euo pipefail
[ "${1:-}" = "--" ] && shift
cd "$(dirname "${BASH_SOURCE[0]}")/.."
. scripts/best-family.sh
runs=$best_runs
cells=()
for preset in env-0 env-2 env-2-omc; do
    for n in 4 9 16 25; do
        cells+=("$preset:$n:1")
    done
done
ENCODING=ego-sorted TUNE=0 scripts/distill.sh "$runs" "${cells[@]}" -- "${best_options[@]}" "$@"
target/release/trainer speed --out results/speed --best-distilled "$runs" --jobs "${JOBS:-2}"
