#!/usr/bin/env bash
# Rebuilds results/world/ (README "A realistic world"): the env-3 sweep (env-2-omc's
# cells on env-3, RPO, --encoding ego, 3M steps, 3 seeds), the ideal-world ego policy the
# robustness figure compares against, and the robustness grid with the paper-settings
# policy, that policy and the compiled-in env-3 policy.
#
#   scripts/reproduce-world.sh [JOBS]
#
# Finished runs under results/world/runs/ are reused, not retrained.
set -euo pipefail
jobs="${1:-$(nproc)}"
case "$jobs" in
'' | *[!0-9]* | 0)
    echo "usage: $0 [JOBS] (a positive integer); got '$jobs'" >&2
    exit 2
    ;;
esac
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cargo build --release -p trainer
trainer=target/release/trainer
"$trainer" table --seeds 3 --jobs "$jobs" --steps 3000000 --only env-2-omc --preset env-3 \
    --encoding ego --out results/world
ego=results/world/runs/env-2-omc-n16-rpo-ego-s1
if [ ! -f "$ego/policy.rs" ]; then
    "$trainer" train --preset env-2-omc --swimmers 16 --algo rpo --encoding ego --seed 1 \
        --out "$ego" --force
fi
"$trainer" robustness --policy env_2_omc_n16_rpo_s1 --run "$ego" --policy env_3_n16_rpo_ego_s1 \
    --jobs "$jobs" --out results/world
echo "reproduce-world: done; see results/world/"
