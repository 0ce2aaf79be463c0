#!/usr/bin/env bash
# The system packages `make test` needs beyond Rust: make and a C linker, Python 3 with venv
# (the Python tests' virtual environment), Chromium (headless check of the evaluation
# report) and the Vulkan loader with lavapipe (the GPU back end's tests, on the CPU). Run as root where apt-get exists, it installs what is missing; otherwise it names
# what is missing in one line and fails, before any build. Debian's libllvm19 is optional:
# without it Mitsuba runs its scalar_rgb variant instead of llvm_ad_rgb, which is only noted.
set -euo pipefail

missing=()
command -v make >/dev/null 2>&1 || missing+=(make)
command -v cc >/dev/null 2>&1 || missing+=(gcc libc6-dev)
if ! command -v python3 >/dev/null 2>&1; then
    missing+=(python3 python3-venv)
elif ! python3 -c 'import ensurepip, venv' >/dev/null 2>&1; then
    missing+=(python3-venv)
fi
command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 ||
    missing+=(chromium)
ldconfig -p 2>/dev/null | grep -q 'libvulkan\.so\.1' || missing+=(libvulkan1)
ls /usr/share/vulkan/icd.d/lvp_icd.*.json >/dev/null 2>&1 || missing+=(mesa-vulkan-drivers)

if [ "${#missing[@]}" -gt 0 ]; then
    if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "make test: installing ${missing[*]} with apt-get"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -q </dev/null >/dev/null
        apt-get install -y -q --no-install-recommends "${missing[@]}" </dev/null >/dev/null
    else
        echo "make test needs ${missing[*]}: sudo apt-get install ${missing[*]}" >&2
        exit 1
    fi
fi

if ! ldconfig -p 2>/dev/null | grep -qE 'libLLVM(-19|\.so\.19)'; then
    echo "note: Debian's libllvm19 is not installed: the Mitsuba tests run the slower" \
        "scalar_rgb variant (apt-get install libllvm19 for llvm_ad_rgb)"
fi
