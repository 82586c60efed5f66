#!/usr/bin/env bash
# Probes of what limits the distilled ego-sorted policy on env-2 with 16 swimmers
# (issue 13; seed 1, 10 DAgger rounds, evaluated on the speed table's episodes with
# `trainer eval --seed 1`): a wider actor (fitted again to the 64-wide run's labels, or
# with its own DAgger rounds), tied labels, the planning reference rolled out under
# the policy being distilled, other searches as the teacher (no straight-in
# candidates, a shorter hold), and training episodes steered with noise (0.1, 0.2 and
# 0.4 rad, without straight-in candidates; 0.2 also with them). Writes
# results/speed/probes.csv (and prints it).
#
#   scripts/distill-probes.sh [NAME...]                 # default: every probe, seed 1
#   SEEDS="2 3" scripts/distill-probes.sh h128 ties0    # other seeds of some probes
#
# Runs go to results/speed/runs/probes/NAME (seed 1) and NAME-sSEED (other seeds); a
# finished run is not made again. The reference runs are
# results/speed/runs/distill-sorted/env-2-n16-ppo-sSEED-distilled (the `sorted`
# family, the speed table's `best` when these probes began and called `best` here;
# scripts/distill.sh makes them, README "Sorted rows"). The CSV has a row for every
# run found, whatever was selected.
set -euo pipefail
cargo build --release -q -p trainer
trainer=target/release/trainer
runs=results/speed/runs/probes
seeds=(${SEEDS:-1})
best() { echo "results/speed/runs/distill-sorted/env-2-n16-ppo-s$1-distilled"; }
for seed in "${seeds[@]}"; do
    if [ ! -f "$(best "$seed")/labels.bin" ]; then
        echo "missing $(best "$seed"): make it with scripts/speed.sh or scripts/distill.sh" >&2
        exit 1
    fi
done
mkdir -p "$runs"
# name|options (beyond: --preset env-2 --swimmers 16 --seed SEED --encoding ego-sorted
# --rounds 10); <best> is the seed's reference run.
probes=(
    "h96-refit|--hidden 96 --labels-from <best>"
    "h128-refit|--hidden 128 --labels-from <best>"
    "h128|--hidden 128"
    "ties0|--tie-tolerance 0"
    "ties1|--tie-tolerance 1"
    "ties0-h128|--tie-tolerance 0 --hidden 128"
    "rollout-policy|--rollout-base policy"
    "straight-in0|--straight-in 0"
    "hold3|--hold 3"
    "noise0.2|--steer-noise 0.2"
    "si0-noise0.2|--straight-in 0 --steer-noise 0.2"
    "si0-noise0.1|--straight-in 0 --steer-noise 0.1"
    "si0-noise0.4|--straight-in 0 --steer-noise 0.4"
)
want() {
    [ ${#selected[@]} -eq 0 ] && return 0
    local s
    for s in "${selected[@]}"; do [ "$s" = "$1" ] && return 0; done
    return 1
}
selected=("$@")
run_dir() { if [ "$2" = 1 ]; then echo "$runs/$1"; else echo "$runs/$1-s$2"; fi; }
for seed in "${seeds[@]}"; do
    for p in "${probes[@]}"; do
        name="${p%%|*}"
        opts="${p#*|}"
        opts="${opts//<best>/$(best "$seed")}"
        want "$name" || continue
        dir=$(run_dir "$name" "$seed")
        if [ ! -f "$dir/distill.json" ]; then
            # shellcheck disable=SC2086 # the options are words
            "$trainer" distill --preset env-2 --swimmers 16 --seed "$seed" --encoding ego-sorted \
                --rounds 10 $opts --out "$dir" --force
        fi
        # The speed table's episodes (evaluation seed 1) for every seed's run.
        [ -f "$dir/eval.json" ] || "$trainer" eval --run "$dir" --seed 1 >/dev/null
    done
done
python3 - "$runs" "${probes[@]}" <<'PY'
import csv, io, json, math, os, sys
runs, probes = sys.argv[1], sys.argv[2:]
rows = []
best_steps = {}
def row(name, seed, options, d):
    if not os.path.isfile(os.path.join(d, "eval.json")):
        return
    ev = json.load(open(os.path.join(d, "eval.json")))
    # Against the seed's best run on the same episodes: the mean of the per-episode
    # step differences and its standard error.
    steps = ev["policy"]["steps"]
    if not options:
        best_steps[seed] = steps
    vs, se = "", ""
    if options and seed in best_steps:
        diff = [a - b for a, b in zip(steps, best_steps[seed])]
        m = sum(diff) / len(diff)
        sd = math.sqrt(sum((x - m) ** 2 for x in diff) / len(diff))
        vs, se = f"{m:.1f}", f"{sd / math.sqrt(len(diff)):.1f}"
    ds = json.load(open(os.path.join(d, "distill.json")))
    fit = ds["rounds"][-1]["fit"]
    p, b = ev["policy"], ev["baseline"]
    rows.append({
        "probe": name, "seed": seed, "options": options,
        "all_in": f"{p['success_rate']:.2f}", "steps": f"{p['mean_steps']:.1f}",
        "baseline_steps": f"{b['mean_steps']:.1f}", "vs_best": vs, "se_vs_best": se,
        "fit_error_rad": f"{fit['mean_abs_error']:.3f}", "within_0_1": f"{fit['within_0_1']:.2f}",
        # The teacher's own pace: round 0, the planner steering the training episodes.
        "teacher_train_steps": f"{ds['rounds'][0]['mean_steps']:.1f}",
        "seconds": f"{ds['seconds']:.0f}",
    })
for seed in (1, 2, 3):
    row("ego-sorted (best)", seed, "",
        f"results/speed/runs/distill-sorted/env-2-n16-ppo-s{seed}-distilled")
    for p in probes:
        name, options = p.split("|", 1)
        d = os.path.join(runs, name if seed == 1 else f"{name}-s{seed}")
        row(name, seed, options, d)
buf = io.StringIO()
w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
w.writeheader()
w.writerows(rows)
out = "results/speed/probes.csv"
tmp = out + ".tmp"
with open(tmp, "w") as f:
    f.write(buf.getvalue())
os.replace(tmp, out)
print(buf.getvalue(), end="")
PY
