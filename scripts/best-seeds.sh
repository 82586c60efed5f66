#!/usr/bin/env bash
# The speed table's `best` family (scripts/best-family.sh: the planner without straight-in
# candidates distilled into an `ego-sorted` actor, 10 DAgger rounds, training episodes
# steered with 0.2 rad of noise) on issue 13's four goal cells, env-2 and env-2-omc with
# 16 and 25 swimmers, seeds 1-3, each run evaluated on the speed table's episodes
# (`trainer eval --seed 1`) and set, episode by episode, against two earlier families
# of the same cell and seed: `sorted` (results/speed/runs/distill-sorted/, only
# `--rounds 10`; the table's `best` before) and `straight-in0`
# (results/speed/runs/probes/, scripts/straight-in0.sh). Writes
# results/speed/best-seeds.csv (and prints it).
#
#   scripts/best-seeds.sh [-- DISTILL OPTIONS...]     # e.g. -- --distill-jobs 1
#
# scripts/distill.sh makes the missing runs in results/speed/runs/distill-si0-noise/
# (env-2-omc takes env-2's labels of the same seed); a finished one is not made again.
# TRAINER=path uses that binary instead of building one.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
[ "${1:-}" = "--" ] && shift
. scripts/best-family.sh
runs=$best_runs
cells=()
for seed in 1 2 3; do
    for n in 16 25; do
        cells+=("env-2:$n:$seed" "env-2-omc:$n:$seed")
    done
done
ENCODING=ego-sorted TUNE=0 scripts/distill.sh "$runs" "${cells[@]}" -- "${best_options[@]}" "$@" \
    >/dev/null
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
            algo = "rpo" if preset == "env-2-omc" else "ppo"
            name = f"{preset}-n{n}-{algo}-s{seed}-distilled"
            ev = json.load(open(os.path.join(runs, name, "eval.json")))
            si0 = "straight-in0" + ("-omc" if preset == "env-2-omc" else "") \
                + ("-n25" if n == "25" else "") + (f"-s{seed}" if seed != 1 else "")
            steps = ev["policy"]["mean_steps"]
            base = ev["baseline"]["mean_steps"]
            vs_sorted = against(ev["policy"]["steps"], f"results/speed/runs/distill-sorted/{name}")
            vs_si0 = against(ev["policy"]["steps"], f"results/speed/runs/probes/{si0}")
            rows.append({
                "preset": preset, "swimmers": n, "seed": seed,
                "all_in": f"{ev['policy']['success_rate']:.2f}", "steps": f"{steps:.1f}",
                "baseline_steps": f"{base:.1f}", "planner_steps": f"{planner[(preset, n)]:.1f}",
                "of_baseline": f"{steps / base:.3f}",
                "of_planner": f"{steps / planner[(preset, n)]:.3f}",
                "vs_sorted": vs_sorted[0], "se_vs_sorted": vs_sorted[1],
                "vs_straight_in0": vs_si0[0], "se_vs_straight_in0": vs_si0[1],
            })
write_rows(rows, "results/speed/best-seeds.csv")
PY
