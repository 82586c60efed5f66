#!/usr/bin/env bash
# Runs evaluated on selection episodes, apart from the speed table's: each RUN's
# checkpoint.bin, config.json and distill.json are copied into a fresh folder under a
# temporary directory, evaluated there with `trainer eval --seed SEED` (default 7), and
# its mean steps and all-in printed beside the baseline's; the run's own eval.json (the
# table's episodes, seed 1) stays as it is. The copies are removed afterwards.
#
#   scripts/selection-episodes.sh RUN...
#   SEED=7 scripts/selection-episodes.sh results/speed/runs/rollout-iter/{1,2,3}/env-2-n25-ppo-s3-distilled
#
# TRAINER=path uses that binary instead of building one.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
if [ $# -eq 0 ]; then
    echo "usage: $0 RUN..." >&2
    exit 2
fi
seed="${SEED:-7}"
if [ -z "${TRAINER:-}" ]; then
    cargo build --release -q -p trainer
    TRAINER=target/release/trainer
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf '%-64s %8s %6s %8s\n' run steps all-in baseline
for k in $(seq 1 $#); do
    run="${!k}"
    for f in checkpoint.bin config.json; do
        [ -f "$run/$f" ] || { echo "selection-episodes: $run/$f is missing" >&2; exit 1; }
    done
    copy="$tmp/$k"
    mkdir "$copy"
    cp "$run/checkpoint.bin" "$run/config.json" "$copy/"
    [ -f "$run/distill.json" ] && cp "$run/distill.json" "$copy/"
    "$TRAINER" eval --run "$copy" --seed "$seed" >/dev/null
    python3 - "$run" "$copy/eval.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[2]))
p, b = r["policy"], r["baseline"]
print(f"{sys.argv[1]:<64} {p['mean_steps']:8.1f} {100 * p['success_rate']:5.0f}% {b['mean_steps']:8.1f}")
PY
done
