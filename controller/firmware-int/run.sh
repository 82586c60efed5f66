#!/usr/bin/env bash
# Builds the integer-controller firmware for the FPU-less Cortex-M0
# (thumbv6m-none-eabi, qemu microbit) and Cortex-M3 (thumbv7m-none-eabi, qemu
# mps2-an385) and runs it, for both quantised policies. Installs nothing (see
# ../firmware/install-toolchain.sh). Exits non-zero when any theta_m differs
# from the host's, when an image has a panic path, when the integer image
# contains any float routine, or when a build or a run fails or hangs.
#
#   controller/firmware-int/run.sh     # checks, footprints, instruction counts
#
# Policies: the two per-N quantised policies, and the any-size one
# (controller::quant::anysize) at 16, 25 and 64 swimmers (SWARMNAV_INT_SWIMMERS).
#
# Prints the table that ../INTEGER.md quotes: flash = vector table + text +
# rodata, RAM = data + bss + measured peak stack, instructions per call from
# qemu -icount (one instruction per virtual ns) read with SysTick.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
cd "$here"
export RUSTC=/usr/bin/rustc RUSTDOC=/usr/bin/rustdoc RUSTC_BOOTSTRAP=1
for tool in /usr/bin/cargo /usr/bin/rustc qemu-system-arm llvm-size-22 llvm-nm-22; do
    command -v "$tool" >/dev/null || { echo "run.sh: $tool missing: run ../firmware/install-toolchain.sh" >&2; exit 3; }
done
machine() { case $1 in thumbv6m*) echo microbit ;; *) echo mps2-an385 ;; esac; }
core() { case $1 in thumbv6m*) echo M0 ;; *) echo M3 ;; esac; }
qemu() {
    timeout 300 qemu-system-arm -machine "$(machine "$1")" -nographic \
        -semihosting-config enable=on,target=native "${@:3}" -kernel "$2"
}
build() { # target policy features
    SWARMNAV_INT_POLICY=$2 /usr/bin/cargo build --release --quiet --target "$1" ${3:+--features "$3"}
}
section() { llvm-size-22 -A "$1" | awk -v s="$2" '$1 == s { print $2 }'; }
# Soft-float and libm routines: none may be in the integer deployment image.
float_symbols='__aeabi_[fd]|[a-z]+[sd]f[23]$|__(add|sub|mul|div|neg)[sd]f3|__fix(uns)?[sd]f|__float(un)?[sd]i[sd]f|__(eq|ne|lt|le|gt|ge|un)[sd]f2|libm::'
kib() { awk -v b="$1" 'BEGIN { printf "%.1f KiB", b / 1024 }'; }

status=0
report=()
for target in thumbv6m-none-eabi thumbv7m-none-eabi; do
    for entry in env_2_omc_n16_rpo_s1_int8:16 env_2_omc_n25_rpo_ego_s1_int8:25 \
        env_2_anysize_n4_25_ppo_s1_int8:16 env_2_anysize_n4_25_ppo_s1_int8:25 \
        env_2_anysize_n4_25_ppo_s1_int8:64; do
        policy=${entry%%:*} n=${entry##*:}
        export SWARMNAV_INT_SWIMMERS=$n
        bin=target/$target/release/swarmnav-firmware-int
        echo "== $policy ($n swimmers) on the Cortex-$(core $target) ($target, qemu $(machine $target)): host-vs-firmware check"
        # The M0 board has 16 KiB of RAM: too little for sim's SwarmEnv (the world's
        # camera frames alone are ~7 KiB), so its image checks the recorded cases only
        # and the M3 image replays the reference episode.
        case $target in thumbv6m*) check_features=no-episode ;; *) check_features="" ;; esac
        build $target $policy "$check_features" || { status=1; continue; }
        qemu $target "$bin" || { echo "run.sh: firmware check FAILED for $policy on $target" >&2; status=1; }
        # The check image runs sim's whole episode loop on the MCU too.
        ../scripts/check-no-panic.sh "$bin" llvm-nm-22 swarmnav_firmware_int::act || status=1

        echo "== $policy ($n swimmers) on the Cortex-$(core $target): deployment footprint (integer only)"
        build $target $policy footprint || { status=1; continue; }
        out=$(qemu $target "$bin" -icount shift=0,align=off) || { echo "run.sh: footprint image failed: $out" >&2; status=1; }
        echo "$out"
        ../scripts/check-no-panic.sh "$bin" llvm-nm-22 swarmnav_firmware_int::act || status=1
        if hits=$(llvm-nm-22 -C "$bin" | grep -E "$float_symbols"); then
            echo "run.sh: the integer image contains float routines:" >&2
            echo "$hits" >&2
            status=1
        else
            echo "no-float check: $bin: no soft-float or libm routine"
        fi
        stack=$(sed -n 's/.*peak stack of act \([0-9]*\) B.*/\1/p' <<<"$out")
        instr=$(sed -n 's/.*instructions per act \([0-9]*\).*/\1/p' <<<"$out")
        vt=$(section "$bin" .vector_table); text=$(section "$bin" .text); ro=$(section "$bin" .rodata)
        data=$(section "$bin" .data); bss=$(section "$bin" .bss)
        # Flash by symbol: the policy's arrays; the harness (semihosting output,
        # exit, the measurement, startup, vectors); the rest is what a
        # deployment carries besides the arrays (integer controller and
        # encoder, tanh and CORDIC tables, compiler builtins).
        # The any-size policy's mean divides by N: the u32 division routine is
        # controller code there, harness elsewhere.
        case $policy in *anysize*) div_is_harness=0 ;; *) div_is_harness=1 ;; esac
        sizes=$(llvm-nm-22 -C -S -t d "$bin" | awk -v div_h="$div_is_harness" '
            NF >= 4 && $3 ~ /^[tTrR]$/ {
                name = $4; for (i = 5; i <= NF; i++) name = name " " $i
                size = $2 + 0
                if (name ~ /quant::policies::.*::POLICY/) w += size
                else if (div_h && name ~ /div_rem|__udivsi3|__aeabi_uidiv/) h += size
                else if (name ~ /swarmnav_firmware_int::(harness::|footprint|__cortex_m_rt_main)|^Reset$|^main$|DefaultPreInit|HardFault|__INTERRUPTS|__EXCEPTIONS|from_utf8|cortex_m_semihosting|cortex_m::peripheral|memclr|memset/) h += size
                else c += size
            }
            END { printf "%d %d %d", w, h, c }')
        read -r weights harness code <<<"$sizes"
        flash=$((vt + text + ro))
        harness=$((flash - weights - code)) # with the vector table and padding
        ms=$(awk -v i="${instr:-0}" -v f="$([ $target = thumbv6m-none-eabi ] && echo 16 || echo 25)" 'BEGIN { printf "%.1f", i / f / 1000 }')
        echo "== $policy ($n swimmers) on the Cortex-$(core $target): the integer encoder alone"
        build $target $policy encoder || { status=1; continue; }
        out=$(qemu $target "$bin" -icount shift=0,align=off) || { echo "run.sh: encoder image failed: $out" >&2; status=1; }
        echo "$out"
        ../scripts/check-no-panic.sh "$bin" llvm-nm-22 encode_only || status=1
        enc=$(sed -n 's/.*instructions per act \([0-9]*\).*/\1/p' <<<"$out")
        report+=("| Cortex-$(core $target), $policy | $n | $flash ($(kib $flash)) | $weights | $code | $harness | $((data + bss)) | ${stack:-?} | ${instr:-?} (encoder ${enc:-?}) | $ms |")

        # The f32 any-size policy's soft-float cost at 25 only.
        if [[ "$entry" != env_2_anysize_n4_25_ppo_s1_int8:* || $n = 25 ]]; then
            echo "== $policy's f32 source policy on the Cortex-$(core $target) (soft-float), for comparison"
            build $target $policy float || { status=1; continue; }
            out=$(qemu $target "$bin" -icount shift=0,align=off) || { echo "run.sh: float image failed: $out" >&2; status=1; }
            echo "$out"
            vt=$(section "$bin" .vector_table); text=$(section "$bin" .text); ro=$(section "$bin" .rodata)
            instr=$(sed -n 's/.*instructions per act \([0-9]*\).*/\1/p' <<<"$out")
            stack=$(sed -n 's/.*peak stack of act \([0-9]*\) B.*/\1/p' <<<"$out")
            flash=$((vt + text + ro))
            ms=$(awk -v i="${instr:-0}" -v f="$([ $target = thumbv6m-none-eabi ] && echo 16 || echo 25)" 'BEGIN { printf "%.1f", i / f / 1000 }')
            report+=("| Cortex-$(core $target), f32 source of $policy (soft-float) | $n | $flash ($(kib $flash)) | | | | | ${stack:-?} | ${instr:-?} | $ms |")
        fi
    done
done

echo
echo "| core | N | flash (vector table + text + rodata) | policy arrays B | controller code + tables B | harness + vectors B | RAM static B | peak stack B | instructions per act (of which the encoder) | ms at 16 MHz (M0) / 25 MHz (M3) if 1 instruction = 1 cycle |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
printf '%s\n' "${report[@]}"
if [ $status -ne 0 ]; then
    echo "run.sh: FAILED" >&2
fi
exit $status
