#!/usr/bin/env bash
# The teacher without straight-in candidates (`trainer distill --straight-in 0`, README
# "What limits the distilled policy") on the four goal cells of issue 13: env-2 and
# env-2-omc with 16 and 25 swimmers, seeds 1-3, `ego-sorted`, 10 DAgger rounds, each run
# evaluated on the speed table's episodes (`trainer eval --seed 1`) and set against the
# `best` run of its cell and seed when this was made (results/speed/runs/distill-sorted/,
# the `sorted` family; scripts/best-seeds.sh compares today's `best` with both). env-2-omc's runs
# take env-2's labels of the same seed (its final environment is env-2's), as
# scripts/distill.sh does. Writes results/speed/straight-in0.csv (and prints it).
#
#   scripts/straight-in0.sh
#
# Runs go to results/speed/runs/probes/straight-in0[-omc][-n25][-sSEED] (the 16-swimmer
# env-2 ones are scripts/distill-probes.sh's); a run with its eval.json is not made again.
# JOBS (default 2) labels on that many threads (the same runs).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cargo build --release -q -p trainer
trainer=target/release/trainer
runs=results/speed/runs/probes
jobs="${JOBS:-2}"
name() { # PRESET SWIMMERS SEED
    local n=straight-in0
    [ "$1" = env-2-omc ] && n+=-omc
    [ "$2" = 25 ] && n+=-n25
    [ "$3" != 1 ] && n+=-s$3
    echo "$n"
}
for seed in 1 2 3; do
    for n in 16 25; do
        for preset in env-2 env-2-omc; do
            dir="$runs/$(name "$preset" "$n" "$seed")"
            [ -f "$dir/eval.json" ] && continue
            extra=(--algo ppo)
            if [ "$preset" = env-2-omc ]; then
                extra=(--algo rpo --labels-from "$runs/$(name env-2 "$n" "$seed")")
            fi
            "$trainer" distill --preset "$preset" --swimmers "$n" --seed "$seed" \
                --encoding ego-sorted --rounds 10 --straight-in 0 --distill-jobs "$jobs" \
                "${extra[@]}" --out "$dir" --force
            "$trainer" eval --run "$dir" --seed 1 >/dev/null
        done
    done
done
python3 - "$runs" <<'PY'
import json, os, sys
sys.path.insert(0, "scripts")
from speed_csv import against, planner_steps, write_rows
runs = sys.argv[1]
planner = planner_steps()
rows = []
for preset in ("env-2", "env-2-omc"):
    for n in ("16", "25"):
        for seed in (1, 2, 3):
            name = "straight-in0" + ("-omc" if preset == "env-2-omc" else "") \
                + ("-n25" if n == "25" else "") + (f"-s{seed}" if seed != 1 else "")
            algo = "rpo" if preset == "env-2-omc" else "ppo"
            best = f"results/speed/runs/distill-sorted/{preset}-n{n}-{algo}-s{seed}-distilled"
            ev = json.load(open(os.path.join(runs, name, "eval.json")))
            ref = json.load(open(os.path.join(best, "eval.json")))
            vs, se = against(ev["policy"]["steps"], best)
            base = ev["baseline"]["mean_steps"]
            steps = ev["policy"]["mean_steps"]
            rows.append({
                "preset": preset, "swimmers": n, "seed": seed,
                "all_in": f"{ev['policy']['success_rate']:.2f}", "steps": f"{steps:.1f}",
                "best_steps": f"{ref['policy']['mean_steps']:.1f}",
                "vs_best": vs, "se_vs_best": se,
                "baseline_steps": f"{base:.1f}", "planner_steps": f"{planner[(preset, n)]:.1f}",
                "of_baseline": f"{steps / base:.3f}",
                "of_planner": f"{steps / planner[(preset, n)]:.3f}",
            })
write_rows(rows, "results/speed/straight-in0.csv")
PY
