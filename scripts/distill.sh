#!/usr/bin/env bash
# The distilled faster policy of issue 13: for each cell (preset, swimmers, seed), the
# planner distilled into an `ego` actor (`trainer distill`: behaviour cloning, then
# DAgger rounds), then fine-tuned with PPO (env-2) or RPO (env-2-omc) from it (`trainer
# train --resume` of a copy, the first WARMUP iterations training the critic only); both
# evaluated on the speed table's episodes (`trainer eval --seed 1`: the episodes of
# results/speed/speed.csv). Prints mean steps and all-in of both per run.
#
#   scripts/distill.sh OUT CELL... [-- DISTILL/TRAIN OPTIONS...]
#   scripts/distill.sh results/speed/runs/distill env-2:16:1 env-2-omc:16:1 -- --learning-rate 0.0001
#
# CELL is PRESET:SWIMMERS:SEED. Runs go to OUT/<preset>-n<N>-<algo>-s<seed>-distilled/
# (the distilled run, iteration 0) and OUT/<preset>-n<N>-<algo>-s<seed>-tuned/ (the
# fine-tuned one); a finished run is not made again. Environment: WARMUP (critic-only
# iterations of the fine-tuning, default 10), TUNE (0: distil only, default 1),
# ENCODING (the actor's observation, default ego; ego-sorted: the rows in canonical order),
# TRAINER (a trainer binary to use instead of building one).
set -euo pipefail
if [ $# -lt 2 ]; then
    echo "usage: $0 OUT PRESET:SWIMMERS:SEED... [-- OPTIONS...]" >&2
    exit 2
fi
out="$1"
shift
cells=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do
    cells+=("$1")
    shift
done
[ "${1:-}" = "--" ] && shift
warmup="${WARMUP:-10}"
tune="${TUNE:-1}"
encoding="${ENCODING:-ego}"
if [ -n "${TRAINER:-}" ]; then
    trainer=("$TRAINER")
else
    cargo build --release -q -p trainer
    trainer=(target/release/trainer)
fi
report() {
    python3 - "$1" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
p, b = r["policy"], r["baseline"]
print(f"{sys.argv[1]:<60} {p['mean_steps']:8.1f} {100 * p['success_rate']:5.0f}% {b['mean_steps']:8.1f}")
PY
}
for c in "${cells[@]}"; do
    IFS=: read -r preset n seed <<<"$c"
    algo=ppo
    [ "$preset" = env-2-omc ] && algo=rpo
    base="$out/$preset-n$n-$algo-s$seed"
    if [ ! -f "$base-distilled/distill.json" ]; then
        # env-2-omc's training episodes (at the curriculum's final half-width) are
        # env-2's: take env-2's labels when they are there (the fits run again).
        from=()
        src="$out/env-2-n$n-ppo-s$seed-distilled"
        [ "$preset" = env-2-omc ] && [ -f "$src/labels.bin" ] && from=(--labels-from "$src")
        "${trainer[@]}" distill --preset "$preset" --swimmers "$n" --algo "$algo" --seed "$seed" \
            --encoding "$encoding" "$@" "${from[@]}" --out "$base-distilled" --force
    fi
    [ -f "$base-distilled/eval.json" ] || "${trainer[@]}" eval --run "$base-distilled" --seed 1 >/dev/null
    if [ "$tune" = 1 ]; then
        if [ ! -f "$base-tuned/policy.rs" ]; then
            rm -rf "$base-tuned"
            cp -r "$base-distilled" "$base-tuned"
            rm -f "$base-tuned/eval.json"
            "${trainer[@]}" train --resume "$base-tuned" --critic-warmup "$warmup" --no-progress >/dev/null
        fi
        # Training's own evaluation uses the run's seed: evaluate on the table's episodes.
        "${trainer[@]}" eval --run "$base-tuned" --seed 1 >/dev/null
    fi
done
printf '%-60s %8s %6s %8s\n' run steps all-in baseline
for c in "${cells[@]}"; do
    IFS=: read -r preset n seed <<<"$c"
    algo=ppo
    [ "$preset" = env-2-omc ] && algo=rpo
    base="$out/$preset-n$n-$algo-s$seed"
    report "$base-distilled/eval.json"
    if [ "$tune" = 1 ]; then report "$base-tuned/eval.json"; fi
done
