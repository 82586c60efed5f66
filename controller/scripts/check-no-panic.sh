#!/usr/bin/env bash
# Fails if a built static library or firmware image contains a panic path.
#
#   scripts/check-no-panic.sh FILE [NM] [REQUIRED_SYMBOL]
#
# FILE is libswarmnav.a (controller/ffi-lib, built with LTO and panic=abort) or
# a firmware ELF; NM defaults to `nm` (use llvm-nm-22 for thumb objects). With
# LTO every function unreachable from the exported `swarmnav_*` symbols is
# removed, so a panic path that survives (a failed bounds check, an unwrap, a
# clamp assertion, core::fmt's panics) shows up as one of the symbols below.
# The script also requires REQUIRED_SYMBOL (default swarmnav_policy_act), so
# that an empty or unreadable file cannot pass.
set -euo pipefail
file=${1:?usage: check-no-panic.sh FILE [NM]}
nm_tool=${2:-nm}
required=${3:-swarmnav_policy_act}
syms=$("$nm_tool" -C "$file" 2>/dev/null || true)
if ! grep -q -- "$required" <<<"$syms"; then
    echo "check-no-panic: no $required symbol in $file (wrong file?)" >&2
    exit 2
fi
pattern='core::panicking|panic_bounds_check|panic_fmt|panic_const|rust_begin_unwind|slice_start_index_len_fail|slice_end_index_len_fail|slice_index_order_fail|slice_index_fail|unwrap_failed|expect_failed|core::result::unwrap|core::option::unwrap|assert_failed'
if hits=$(grep -E "$pattern" <<<"$syms"); then
    echo "check-no-panic: $file contains panic paths:" >&2
    sort -u <<<"$hits" | sed 's/^/  /' >&2
    exit 1
fi
echo "check-no-panic: $file: no panic path"

