#!/usr/bin/env bash
# The GPU back end on a machine with a GPU (written for one NVIDIA H100, no network): builds,
# runs the GPU tests, then times 1280x720, 16 spp, 128 locations per pixel on the GPU and on
# the CPU. Finishes in under 8 minutes on 16 cores.
#
# Where the machine lacks a Vulkan loader, the Debian packages in .gl/ (if present) are
# unpacked into / (e.g. `apt-get download libvulkan1` on a machine with the same release);
# where no Vulkan driver manifest is installed, NVIDIA's is used from /usr/local/nvidia.
# Without network, cargo builds from its local registry (CARGO_NET_OFFLINE is set when the
# registry cannot be reached). Timings are printed and written to $OUT/gpu-check.txt when
# OUT is set. WIDTH and HEIGHT change the bench's size (a dry run on a software rasteriser:
# WIDTH=64 HEIGHT=36 scripts/gpu-check.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
log=${OUT:-target}/gpu-check.txt
mkdir -p "$(dirname "$log")"
: >"$log"
say() { echo "$@" | tee -a "$log"; }
elapsed() { echo "$(( $(date +%s) - start )) s"; }

# The Vulkan loader.
if ! ldconfig -p 2>/dev/null | grep -q 'libvulkan\.so\.1'; then
    shopt -s nullglob
    debs=(.gl/*.deb)
    if [ ${#debs[@]} -gt 0 ]; then
        for f in "${debs[@]}"; do dpkg -x "$f" /; done
        ldconfig
        say "Vulkan loader unpacked from .gl/: ${debs[*]}"
    else
        say "warning: no Vulkan loader (libvulkan.so.1) and no .gl/*.deb to unpack"
    fi
fi

# The Vulkan driver: NVIDIA's manifest when none is installed where the loader looks.
if [ -z "${VK_DRIVER_FILES:-}${VK_ICD_FILENAMES:-}" ]; then
    manifests=$(ls /usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json \
        /usr/local/share/vulkan/icd.d/*.json 2>/dev/null | grep -iv -e lvp -e lavapipe || true)
    nvidia=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
    if [ -z "$manifests" ] && [ -f "$nvidia" ]; then
        export VK_DRIVER_FILES=$nvidia
        say "Vulkan driver: $nvidia"
    fi
fi
command -v nvidia-smi >/dev/null && nvidia-smi -L | tee -a "$log" || true

# Offline when the registry cannot be reached.
if ! timeout 5 bash -c 'exec 3<>/dev/tcp/index.crates.io/443' 2>/dev/null; then
    export CARGO_NET_OFFLINE=true
fi
export CARGO_TERM_COLOR=never
say "== build ($(elapsed))"
cargo build --release -p tlfr-cli 2>&1 | tail -n 3
cargo test --release -p tlfr-gpu --no-run 2>&1 | tail -n 3

say "== GPU tests ($(elapsed))"
cargo test --release -p tlfr-gpu -- --nocapture 2>&1 | tee -a "$log" | grep -E 'dB|test result|FAILED|panicked'

width=${WIDTH:-1280}
height=${HEIGHT:-720}
bench() {
    target/release/tlfr bench --device "$1" --scene butterflies --spp 16 --width "$width" \
        --height "$height" --rps 128 --quiet 2>&1 | tee -a "$log"
}
say "== ${width}x${height} on the GPU ($(elapsed))"
bench gpu
say "== ${width}x${height} on the CPU ($(elapsed))"
bench cpu
say "== done in $(elapsed)"
