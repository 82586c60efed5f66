#!/usr/bin/env bash
# Installs what the firmware build needs (../../shared/EMBEDDED.md): Debian's
# Rust with the thumb targets and core's source, lld (as rust-lld) and qemu.
# Idempotent; CI calls it before firmware/run.sh.
set -euo pipefail
pkgs=(rustc-web cargo-web rust-web-src rust-web-llvm lld-22 qemu-system-arm)
missing=()
for p in "${pkgs[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
    echo "install-toolchain: all present"
    exit 0
fi
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
