#!/usr/bin/env bash
# Rebuilds everything in results/ that the README shows: the paper-settings Table 1
# sweep, the "best" sweep (--encoding ego), the table with both, and the two figure-9
# episodes. About 26 minutes on 2 idle cores from nothing.
#
#   scripts/reproduce-results.sh [SEEDS] [JOBS]
#
# SEEDS defaults to 3, JOBS to the number of cores. Every sweep resumes: runs already
# finished under results/runs/ and results/best/runs/ are reused, not retrained (and
# their wall time is not counted again), so after an interruption run it again.
# The shaping sweep of results/shaping/ is not rerun here; its command is in the README.
set -euo pipefail
seeds="${1:-3}"
jobs="${2:-$(nproc)}"
for v in "$seeds" "$jobs"; do
    case "$v" in
    '' | *[!0-9]* | 0)
        echo "usage: $0 [SEEDS] [JOBS] (positive integers); got '$v'" >&2
        exit 2
        ;;
    esac
done
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cargo build --release -p trainer
trainer=target/release/trainer
"$trainer" table --seeds "$seeds" --jobs "$jobs" --out results
"$trainer" table --seeds "$seeds" --jobs "$jobs" --out results/best --encoding ego
"$trainer" table --seeds "$seeds" --jobs "$jobs" --out results --report-only --best-from results/best
"$trainer" render --run results/best/runs/env-2-omc-n25-rpo-s1 --out results/fig9_episode_n25.png
"$trainer" render --run results/runs/env-2-omc-n25-rpo-s1 --out results/fig9_episode_n25_paper.png
echo "reproduce-results: done; see results/table1.md"
