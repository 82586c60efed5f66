#!/usr/bin/env bash
# Builds the firmware for the emulated Cortex-M4F (qemu mps2-an386) and runs it.
# Installs nothing (see install-toolchain.sh). Exits non-zero when any theta_m
# differs from the host's bits, when an image contains a panic path, or when a
# build or a run fails or hangs.
#
#   controller/firmware/run.sh            # 16- and 25-swimmer checks + footprint
#   FIRMWARE_FEATURES=fast-math run.sh    # the same with the fast-math tanh
#   FIRMWARE_FEATURES=bf16 run.sh         # the same with bf16 weight storage
#   FIRMWARE_ONLY=anysize run.sh          # only the exported policies whose name
#                                         # contains the text (no test images, no C ABI)
#
# Prints the footprint table (flash = vector table + text + rodata, RAM =
# data + bss + measured peak stack) that the README quotes.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
cd "$here"
export RUSTC=/usr/bin/rustc RUSTDOC=/usr/bin/rustdoc RUSTC_BOOTSTRAP=1
for tool in /usr/bin/cargo /usr/bin/rustc qemu-system-arm llvm-size-22 llvm-nm-22; do
    command -v "$tool" >/dev/null || { echo "run.sh: $tool missing: run install-toolchain.sh" >&2; exit 3; }
done
target=thumbv7em-none-eabihf
bin=target/$target/release/swarmnav-firmware
extra=${FIRMWARE_FEATURES:-}
only=${FIRMWARE_ONLY:-}
qemu() {
    timeout 120 qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic \
        -semihosting-config enable=on,target=native "${@:2}" -kernel "$1"
}
build() {
    local features
    features=$(printf '%s\n' "$1" "$extra" | { grep -v '^$' || true; } | paste -sd, -)
    /usr/bin/cargo build --release --quiet ${features:+--features "$features"}
}
section() { llvm-size-22 -A "$bin" | awk -v s="$1" '$1 == s { print $2 }'; }

# Runs the footprint image just built and adds its row to the report: $1 the
# table's first cells, $2 an awk pattern naming the weights' symbols.
footprint_row() {
    out=$(qemu "$bin" -icount shift=0,align=off) || { echo "run.sh: footprint image failed: $out" >&2; status=1; }
    echo "$out"
    stack=$(sed -n 's/.*peak stack of act \([0-9]*\) B.*/\1/p' <<<"$out")
    ticks=$(sed -n 's/.*systick ticks per act \([0-9]*\).*/\1/p' <<<"$out")
    vt=$(section .vector_table); text=$(section .text); ro=$(section .rodata)
    data=$(section .data); bss=$(section .bss)
    # Attribute flash by symbol: the weights, the test harness (semihosting
    # output, exit, main, startup), everything else (controller, sim's encoder,
    # libm, compiler builtins) is what a deployment carries besides the weights.
    sizes=$(llvm-nm-22 -C -S -t d "$bin" | awk -v wpat="$2" '
        NF >= 4 && $3 ~ /^[tTrR]$/ {
            name = $4; for (i = 5; i <= NF; i++) name = name " " $i
            size = $2 + 0
            if (name ~ wpat) w += size
            else if (name ~ /swarmnav_firmware::(harness::|__cortex_m_rt_main)|^Reset$|^main$|DefaultPreInit|HardFault|__INTERRUPTS|__EXCEPTIONS|from_utf8|u64_div_rem|__udivmoddi4|__aeabi_uldivmod|cortex_m_semihosting|cortex_m::peripheral/) h += size
            else c += size
        }
        END { printf "%d %d %d", w, h, c }')
    read -r weights harness code <<<"$sizes"
    flash=$((vt + text + ro))
    kib() { awk -v b="$1" 'BEGIN { printf "%.1f KiB", b / 1024 }'; }
    report+=("| $1 | $flash ($(kib $flash)) | $weights ($(kib "$weights")) | $code ($(kib "$code")) | $harness | $((data + bss)) | ${stack:-?} | ~$((${ticks:-0} * 40)) |")
    ../scripts/check-no-panic.sh "$bin" llvm-nm-22 act_with_fallback || status=1
}

status=0
report=()
for n in $([ -z "$only" ] && echo 16 25); do
    feat=""
    [ "$n" = 25 ] && feat="n25"
    echo "== $n swimmers: host-vs-firmware check"
    build "$feat"
    if ! qemu "$bin"; then
        echo "run.sh: firmware check FAILED for $n swimmers" >&2
        status=1
    fi
    # The check image runs sim's whole episode loop (reset, step, encode) on the MCU.
    ../scripts/check-no-panic.sh "$bin" llvm-nm-22 controller::rollout::rollout || status=1
    echo "== $n swimmers: deployment footprint"
    build "footprint${feat:+,$feat}"
    footprint_row "$n | $((3 * n + 4))" 'policy::POLICY'
done

# Every exported (trained) policy: the file as the trainer wrote it, on the MCU.
for name in $(sed -n 's/^ *exported\(_bf16\|_anysize\)\?!(\([a-z0-9_]*\)),.*/\2/p' ../src/policies/mod.rs); do
    [[ -z "$only" || "$name" == *"$only"* ]] || continue
    echo "== exported policy $name: host-vs-firmware check"
    SWARMNAV_FIRMWARE_POLICY=$name build "${extra:-}" || { status=1; continue; }
    qemu "$bin" || { echo "run.sh: firmware check FAILED for $name" >&2; status=1; }
    ../scripts/check-no-panic.sh "$bin" llvm-nm-22 controller::rollout::rollout || status=1
done

# Every any-size policy: the deployment footprint (the any-size controller and the
# baseline fallback; N = its reference episode's swarm size, any N up to 64 runs).
for name in $(sed -n 's/^ *exported_anysize!(\([a-z0-9_]*\)),.*/\1/p' ../src/policies/mod.rs); do
    [[ -z "$only" || "$name" == *"$only"* ]] || continue
    echo "== any-size policy $name: deployment footprint"
    SWARMNAV_FIRMWARE_POLICY=$name build footprint || { status=1; continue; }
    footprint_row "any ($name) | 4 per swimmer" "policies::$name::POLICY"
done

if [ -z "$only" ]; then
    echo "== C ABI static library for $target: no panic path"
    (cd ../ffi-lib && /usr/bin/cargo build --release --quiet --target $target -Zbuild-std=core \
        --target-dir ../../target/ffi-lib)
    ../scripts/check-no-panic.sh ../../target/ffi-lib/$target/release/libswarmnav.a llvm-nm-22 || status=1
fi

echo
echo "| N | OBS | flash (vector table + text + rodata) | weights | controller + encoder + libm code | test harness + vectors | RAM static B | peak stack B | instructions per act |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"
printf '%s\n' "${report[@]}"
if [ $status -ne 0 ]; then
    echo "run.sh: FAILED" >&2
fi
exit $status
