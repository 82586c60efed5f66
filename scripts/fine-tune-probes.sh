#!/usr/bin/env bash
# Fine-tuning the distilled map policies (README "Obstacles and vessels", "Fine-tuning a
# distilled map policy"). Each probe distils the map planner into an ego-path actor
# (`trainer distill`, seed 1, the RL run's options of the probe, --steps 2000000,
# --init-log-std -2.5), evaluates it (eval-distilled.json), fine-tunes it for 2M steps
# (`trainer train --resume DIR --critic-warmup 50`: 50 iterations of the critic alone)
# and evaluates it again (eval.json), on the seed's 100 evaluation episodes, beside the
# planner. Then results/obstacles/fine-tune/probes.csv, a row per probe.
#
#   scripts/fine-tune-probes.sh [PROBE...]     (default: all of them)
#
# Resumable: a probe's finished steps are not made again. TRAINER=path uses that binary
# instead of building one.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
trainer="${TRAINER:-}"
if [ -z "$trainer" ]; then
    cargo build --release -q -p trainer
    trainer=target/release/trainer
fi
out=results/obstacles/fine-tune
mkdir -p "$out/runs"
# NAME|PRESET|SWIMMERS|ROUNDS|ALGO|OPTIONS (learning rate 1e-12: no learning)
probes=(
    "maze-still-update|env-4-maze|16|8|ppo|--learning-rate 1e-12"
    "maze-still-frozen|env-4-maze|16|8|ppo|--learning-rate 1e-12 --obs-norm frozen"
    "maze-update|env-4-maze|16|8|ppo|--learning-rate 0.00003"
    "maze-frozen|env-4-maze|16|8|ppo|--learning-rate 0.00003 --obs-norm frozen"
    "maze-frozen-shaped|env-4-maze|16|8|ppo|--learning-rate 0.00003 --obs-norm frozen --shaping 0.01 --shaping-metric path"
    "maze-frozen-g999|env-4-maze|16|8|ppo|--learning-rate 0.00003 --obs-norm frozen --gamma 0.999"
    "maze-frozen-g999-cost|env-4-maze|16|8|ppo|--learning-rate 0.00003 --obs-norm frozen --gamma 0.999 --step-cost 0.01"
    "maze-rpo-a01|env-4-maze|16|8|rpo|--learning-rate 0.00003 --rpo-alpha 0.1"
    "bend25-frozen|env-4-bend|25|4|ppo|--learning-rate 0.00003 --obs-norm frozen"
    "bend25-frozen-g999-cost|env-4-bend|25|4|ppo|--learning-rate 0.00003 --obs-norm frozen --gamma 0.999 --step-cost 0.05"
)
selected=" $* "
for line in "${probes[@]}"; do
    IFS='|' read -r name preset n rounds algo options <<<"$line"
    [ "$selected" = "  " ] || [[ "$selected" == *" $name "* ]] || continue
    run="$out/runs/$name"
    read -r -a opts <<<"$options"
    if [ ! -f "$run/eval-distilled.json" ]; then
        echo "fine-tune-probes: $name: distilling" >&2
        "$trainer" distill --preset "$preset" --swimmers "$n" --algo "$algo" --seed 1 \
            --encoding ego-path --rounds "$rounds" --steps 2000000 --init-log-std -2.5 \
            --distill-jobs 1 --force --out "$run" "${opts[@]}"
        "$trainer" eval --run "$run" >/dev/null
        mv "$run/eval.json" "$run/eval-distilled.json"
    fi
    if [ ! -f "$run/eval.json" ]; then
        echo "fine-tune-probes: $name: fine-tuning" >&2
        "$trainer" train --resume "$run" --critic-warmup 50 --no-progress
        "$trainer" eval --run "$run" >/dev/null
    fi
done
python3 - "$out" "${probes[@]}" <<'EOF'
import csv, json, os, sys
from pathlib import Path
out = Path(sys.argv[1])
rows = []
for line in sys.argv[2:]:
    name, preset, n, rounds, algo, options = line.split("|")
    run = out / "runs" / name
    if not (run / "eval.json").exists():
        continue
    d = json.loads((run / "eval-distilled.json").read_text())
    t = json.loads((run / "eval.json").read_text())
    with (run / "metrics.csv").open(newline="") as f:
        last = list(csv.DictReader(f))[-1]
    rows.append({
        "probe": name, "preset": preset, "swimmers": n, "seed": 1, "rounds": rounds,
        "algo": algo, "options": options, "rl_steps": last["global_step"],
        "return_last100": last["return_last100"],
        "distilled_all_in": d["policy"]["success_rate"],
        "distilled_steps": d["policy"]["mean_steps"],
        "tuned_all_in": t["policy"]["success_rate"], "tuned_steps": t["policy"]["mean_steps"],
        "planner_all_in": t["baseline"]["success_rate"],
        "planner_steps": t["baseline"]["mean_steps"],
    })
if not rows:
    sys.exit("fine-tune-probes: no finished probe")
tmp = out / "probes.csv.tmp"
with tmp.open("w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
os.replace(tmp, out / "probes.csv")
print(f"fine-tune-probes: {len(rows)} probes in {out / 'probes.csv'}")
EOF
