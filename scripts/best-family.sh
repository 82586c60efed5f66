# The speed table's `best` family, sourced by scripts/speed.sh (seed 1, every cell) and
# scripts/best-seeds.sh (seeds 1-3, the goal cells), so that both make the same runs:
# where they go, and the `trainer distill` options beyond the cell's
# (`ENCODING=ego-sorted TUNE=0 scripts/distill.sh "$best_runs" CELL... -- "${best_options[@]}"`).
# shellcheck disable=SC2034 # used by the scripts that source this one
best_runs=results/speed/runs/distill-si0-noise
best_options=(--rounds 10 --straight-in 0 --steer-noise 0.2)
