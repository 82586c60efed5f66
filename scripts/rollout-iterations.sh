#!/usr/bin/env bash
# Approximate policy iteration on issue 13's cells (README "Fastest delivery", "The search
# under the student"): the speed table's `best` run of a cell (scripts/best-family.sh) is
# iteration 0; iteration k is `trainer distill` with the same options whose planning
# reference rolls its copies out under iteration k-1's policy (`--rollout-under`) instead
# of under the baseline. Each run is evaluated on the speed table's episodes (`trainer eval
# --seed 1`) and set, episode by episode, against the iteration before it. Writes the
# cells' rows into results/speed/rollout-iterations.csv (and prints it), keeping the rows
# of cells not given, and draws its figure, results/speed/rollout-iterations.png (the
# `iterations_figure` example).
#
#   scripts/rollout-iterations.sh [PRESET:SWIMMERS:SEED[:ITERATIONS]...] [-- DISTILL OPTIONS...]
#       (default cell env-2:16:1; a cell's iterations default to ITERATIONS, 2 unless set)
#
# The runs go in results/speed/runs/rollout-iter/K/ (iteration 0 in the `best` family's
# folder, made by scripts/distill.sh when missing); a finished one is not made again.
# TRAINER=path uses that binary instead of building one.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cells=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do
    cells+=("$1")
    shift
done
[ "${1:-}" = "--" ] && shift
[ ${#cells[@]} -eq 0 ] && cells=(env-2:16:1)
iterations="${ITERATIONS:-2}"
if [ -z "${TRAINER:-}" ]; then
    cargo build --release -q -p trainer
    TRAINER=target/release/trainer
fi
export TRAINER
. scripts/best-family.sh
base_cells=()
for c in "${cells[@]}"; do
    IFS=: read -r preset n seed _ <<<"$c"
    base_cells+=("$preset:$n:$seed")
done
ENCODING=ego-sorted TUNE=0 scripts/distill.sh "$best_runs" "${base_cells[@]}" -- "${best_options[@]}" "$@" \
    >/dev/null
for c in "${cells[@]}"; do
    IFS=: read -r preset n seed its <<<"$c"
    algo=ppo
    [ "$preset" = env-2-omc ] && algo=rpo
    name="$preset-n$n-$algo-s$seed-distilled"
    prev="$best_runs/$name"
    for k in $(seq 1 "${its:-$iterations}"); do
        run="results/speed/runs/rollout-iter/$k/$name"
        if [ ! -f "$run/eval.json" ]; then
            echo "rollout-iterations: $run (copies rolled out under $prev)" >&2
            "$TRAINER" distill --preset "$preset" --swimmers "$n" --algo "$algo" --seed "$seed" \
                --encoding ego-sorted "${best_options[@]}" --rollout-under "$prev" "$@" \
                --out "$run" --force
            "$TRAINER" eval --run "$run" --seed 1 >/dev/null
        fi
        prev="$run"
    done
done
python3 - "$best_runs" "$iterations" "${cells[@]}" <<'PY'
import json, os, sys
sys.path.insert(0, "scripts")
from speed_csv import against, merge_rows, planner_steps, write_rows
best_runs, iterations, cells = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
planner = planner_steps()
rows = []
for cell in cells:
    preset, n, seed, *its = cell.split(":")
    its = int(its[0]) if its else iterations
    algo = "rpo" if preset == "env-2-omc" else "ppo"
    name = f"{preset}-n{n}-{algo}-s{seed}-distilled"
    runs = [os.path.join(best_runs, name)] + [
        f"results/speed/runs/rollout-iter/{k}/{name}" for k in range(1, its + 1)]
    for k, run in enumerate(runs):
        ev = json.load(open(os.path.join(run, "eval.json")))
        report = json.load(open(os.path.join(run, "distill.json")))
        under = report.get("rollout_under")
        steps, base = ev["policy"]["mean_steps"], ev["baseline"]["mean_steps"]
        vs = against(ev["policy"]["steps"], runs[k - 1]) if k > 0 else ("", "")
        rows.append({
            "preset": preset, "swimmers": n, "seed": seed, "iteration": k,
            "rollout_under": under["name"] + " " + under["checkpoint_fnv1a"] if under else "baseline",
            # Round 0's training episodes: the teacher's own, with the steering noise.
            "teacher_train_steps": f"{report['rounds'][0]['mean_steps']:.1f}",
            "all_in": f"{ev['policy']['success_rate']:.2f}", "steps": f"{steps:.1f}",
            "baseline_steps": f"{base:.1f}", "planner_steps": f"{planner[(preset, n)]:.1f}",
            "of_baseline": f"{steps / base:.3f}",
            "of_planner": f"{steps / planner[(preset, n)]:.3f}",
            "vs_previous": vs[0], "se_vs_previous": vs[1],
        })
# The cells given replace their rows of the CSV (where they stood); the other cells' rows
# are kept as they are, so a run of some cells leaves the rest of the table.
out = "results/speed/rollout-iterations.csv"
rows = merge_rows(out, rows, ("preset", "swimmers", "seed"))
write_rows(rows, out)
PY
cargo run --release -q -p trainer --example iterations_figure -- \
    results/speed/rollout-iterations.csv results/speed/rollout-iterations.png
