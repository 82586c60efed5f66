#!/usr/bin/env bash
# Runs every cargo-fuzz target in fuzz/, one after the other, one process each
# (the machine is small and shared).
#
#   scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]
#
# SECONDS_PER_TARGET defaults to 600. With no TARGET every target runs.
# The committed seeds in fuzz/corpus/<target>/ are read, never written: new
# inputs go to fuzz/work/<target>/ (git-ignored). With FUZZ_UPDATE_CORPUS=1 the
# inputs that add coverage are merged back into fuzz/corpus/<target>/ at the
# end (libFuzzer's -merge=1 keeps only those), which is how the committed
# corpus is refreshed; keep it small.
# Set FUZZ_SEED to a number for a reproducible run (libFuzzer's -seed).
# A crash stops the script with a non-zero status; the input that crashed is
# in fuzz/artifacts/<target>/, and `cargo +nightly fuzz run -a <target> <file>`
# replays it.
set -euo pipefail

secs="${1:-600}"
shift || true
case "$secs" in
'' | *[!0-9]*)
    echo "usage: $0 [SECONDS_PER_TARGET] [TARGET...]; got '$secs'" >&2
    exit 2
    ;;
esac

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root/fuzz"

if ! rustup toolchain list | grep -q '^nightly'; then
    echo "the nightly toolchain is needed (cargo-fuzz builds with sanitizers): rustup toolchain install nightly" >&2
    exit 1
fi
if ! cargo fuzz --help >/dev/null 2>&1; then
    cargo install cargo-fuzz --locked
fi

if [ "$#" -gt 0 ]; then
    targets=("$@")
else
    mapfile -t targets < <(cargo +nightly fuzz list)
fi

seed_flag=()
if [ -n "${FUZZ_SEED:-}" ]; then
    seed_flag=("-seed=$FUZZ_SEED")
fi

summary=()
for t in "${targets[@]}"; do
    mkdir -p "work/$t" "corpus/$t"
    log="work/$t.log"
    # The trainer's targets need the optional trainer dependency.
    features=()
    case "$t" in trainer_*) features=(--features trainer) ;; esac
    # Per-target input limit: checkpoints are larger than anything else.
    max_len=4096
    case "$t" in trainer_checkpoint) max_len=262144 ;; esac
    echo "== $t: ${secs}s (log: fuzz/$log)"
    # -a: debug assertions and overflow checks on, so arithmetic overflow is a
    # finding too. Inputs past 4 KiB add nothing the targets can use.
    if ! cargo +nightly fuzz run -a "${features[@]}" "$t" "work/$t" "corpus/$t" -- \
        -max_total_time="$secs" -jobs=1 -workers=1 -max_len="$max_len" \
        -print_final_stats=1 "${seed_flag[@]}" >"$log" 2>&1; then
        # With -jobs libFuzzer writes the child's output to fuzz-0.log.
        cat fuzz-0.log >>"$log" 2>/dev/null || true
        grep -m1 -A20 'panicked\|ERROR: libFuzzer\|SUMMARY' "$log" >&2 || tail -40 "$log" >&2
        echo "$t: FAILED, input in fuzz/artifacts/$t/" >&2
        exit 1
    fi
    cat fuzz-0.log >>"$log" 2>/dev/null || true
    runs="$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | tail -1 | grep -o '[0-9]*$' || true)"
    if [ -z "$runs" ]; then
        runs="$(grep -o '^Done [0-9]* runs' "$log" | tail -1 | grep -o '[0-9]*' || echo '?')"
    fi
    summary+=("$t: ${secs}s, $runs executions, no crash")
    if [ "${FUZZ_UPDATE_CORPUS:-0}" = 1 ]; then
        cargo +nightly fuzz run -a "${features[@]}" "$t" "corpus/$t" "work/$t" -- -merge=1 -max_len="$max_len" >>"$log" 2>&1
        echo "   corpus/$t: $(ls "corpus/$t" | wc -l) inputs, $(du -sh "corpus/$t" | cut -f1)"
    fi
done
rm -f fuzz-*.log
printf '%s\n' "${summary[@]}"
