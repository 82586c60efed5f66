#!/usr/bin/env bash
# Probes of what limits the distilled ego-sorted policy on env-2 with 16 swimmers
# (issue 13; seed 1, 10 DAgger rounds, evaluated on the speed table's episodes with
# `trainer eval --seed 1`): a wider actor (fitted again to the 64-wide run's labels, or
# with its own DAgger rounds), tied labels, and the planning reference rolled out under
# the policy being distilled. Writes results/speed/probes.csv (and prints it).
#
#   scripts/distill-probes.sh [NAME...]     # default: every probe
#
# Runs go to results/speed/runs/probes/NAME; a finished run is not made again. The
# reference run is results/speed/runs/distill-sorted/env-2-n16-ppo-s1-distilled (the
# `best` family of the speed table; scripts/speed.sh makes it).
set -euo pipefail
cargo build --release -q -p trainer
trainer=target/release/trainer
runs=results/speed/runs/probes
sorted=results/speed/runs/distill-sorted/env-2-n16-ppo-s1-distilled
if [ ! -f "$sorted/labels.bin" ]; then
    echo "missing $sorted: make it with scripts/speed.sh (or its first step)" >&2
    exit 1
fi
mkdir -p "$runs"
# name|options (beyond: --preset env-2 --swimmers 16 --seed 1 --encoding ego-sorted --rounds 10)
probes=(
    "h96-refit|--hidden 96 --labels-from $sorted"
    "h128-refit|--hidden 128 --labels-from $sorted"
    "h128|--hidden 128"
    "ties0|--tie-tolerance 0"
    "ties1|--tie-tolerance 1"
    "ties0-h128|--tie-tolerance 0 --hidden 128"
    "rollout-policy|--rollout-base policy"
)
want() {
    [ ${#selected[@]} -eq 0 ] && return 0
    local s
    for s in "${selected[@]}"; do [ "$s" = "$1" ] && return 0; done
    return 1
}
selected=("$@")
for p in "${probes[@]}"; do
    name="${p%%|*}"
    opts="${p#*|}"
    want "$name" || continue
    dir="$runs/$name"
    if [ ! -f "$dir/distill.json" ]; then
        # shellcheck disable=SC2086 # the options are words
        "$trainer" distill --preset env-2 --swimmers 16 --seed 1 --encoding ego-sorted \
            --rounds 10 $opts --out "$dir" --force
    fi
    [ -f "$dir/eval.json" ] || "$trainer" eval --run "$dir" --seed 1 >/dev/null
done
python3 - "$runs" "$sorted" "${probes[@]}" <<'PY'
import csv, io, json, os, sys
runs, sorted_run, probes = sys.argv[1], sys.argv[2], sys.argv[3:]
rows = []
def row(name, options, d):
    if not os.path.isfile(os.path.join(d, "eval.json")):
        return
    ev = json.load(open(os.path.join(d, "eval.json")))
    ds = json.load(open(os.path.join(d, "distill.json")))
    fit = ds["rounds"][-1]["fit"]
    p, b = ev["policy"], ev["baseline"]
    rows.append({
        "probe": name, "options": options,
        "all_in": f"{p['success_rate']:.2f}", "steps": f"{p['mean_steps']:.1f}",
        "baseline_steps": f"{b['mean_steps']:.1f}",
        "fit_error_rad": f"{fit['mean_abs_error']:.3f}", "within_0_1": f"{fit['within_0_1']:.2f}",
        "seconds": f"{ds['seconds']:.0f}",
    })
row("ego-sorted (best)", "", sorted_run)
for p in probes:
    name, options = p.split("|", 1)
    row(name, options.replace(sorted_run, "<best>"), os.path.join(runs, name))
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
