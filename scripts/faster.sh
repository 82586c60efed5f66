#!/usr/bin/env bash
# The faster-policy experiment of issue 13: trains env-2 and env-2-omc with 16 and 25
# swimmers, seeds 1-3, `--encoding ego` plus the given options, and evaluates every run
# on the speed table's episodes (`trainer eval --seed 1`: the episodes of
# results/speed/speed.csv), printing mean steps and all-in per run.
#
#   scripts/faster.sh OUT [TRAIN OPTIONS...]
#   scripts/faster.sh results/speed/faster/c0.02 --step-cost 0.02
#
# Runs go to OUT/<preset>-n<N>-<algo>-s<seed>/ (RPO for env-2-omc, PPO for env-2, as
# `trainer speed`); a finished run is not trained again. Two runs train at once.
set -euo pipefail
if [ $# -lt 1 ]; then
    echo "usage: $0 OUT [TRAIN OPTIONS...]" >&2
    exit 2
fi
out="$1"
shift
trainer=(cargo run --release -q -p trainer --)
cells=()
for preset in env-2 env-2-omc; do
    for n in 16 25; do
        for seed in 1 2 3; do
            cells+=("$preset $n $seed")
        done
    done
done
train_one() {
    local preset="$1" n="$2" seed="$3"
    shift 3
    local algo=ppo
    [ "$preset" = env-2-omc ] && algo=rpo
    local dir="$out/$preset-n$n-$algo-s$seed"
    if [ ! -f "$dir/policy.rs" ]; then
        "${trainer[@]}" train --preset "$preset" --swimmers "$n" --algo "$algo" --seed "$seed" \
            --encoding ego "$@" --out "$dir" --force --no-progress >/dev/null
    fi
    "${trainer[@]}" eval --run "$dir" --seed 1 >/dev/null
}
cargo build --release -q -p trainer
running=0
for c in "${cells[@]}"; do
    # shellcheck disable=SC2086
    train_one $c "$@" &
    running=$((running + 1))
    if [ "$running" -ge 2 ]; then
        wait -n
        running=$((running - 1))
    fi
done
wait
printf '%-24s %10s %8s %10s\n' run steps all-in baseline
for c in "${cells[@]}"; do
    set -- $c
    algo=ppo
    [ "$1" = env-2-omc ] && algo=rpo
    python3 - "$out/$1-n$2-$algo-s$3/eval.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
print(f"{r['run']:<24} {r['policy']['mean_steps']:10.1f} {100 * r['policy']['success_rate']:7.0f}% {r['baseline']['mean_steps']:10.1f}")
PY
done
