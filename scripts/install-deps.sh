#!/usr/bin/env bash
# Installs the system packages bodyschema needs on Debian 12, and nothing else.
# Idempotent and quiet: when everything is present it prints nothing and exits 0.
# Called by `make demo` and `make test`; safe to run by hand.
set -euo pipefail

# OpenCV dev files + clang/libclang: the `opencv` crate's bindings generator.
# mesa-vulkan-drivers + libvulkan1: lavapipe, the software Vulkan adapter used without a GPU.
# pkg-config: how the opencv crate finds libopencv. protoc is vendored (protoc-bin-vendored).
# fonts-dejavu-core: the typeface of the PNG plots' labels.
# python3-venv: the Python gRPC client's test runs in .venv-python (packages pinned in
# tests/python/requirements.txt, from PyPI).
# chromium + chromium-driver: the live view's browser test opens rerun's web viewer (served by
# `bodyschema serve --viewer`) headless, on SwiftShader's software GL.
packages=(
  build-essential pkg-config
  clang libclang-dev
  libopencv-dev
  libvulkan1 mesa-vulkan-drivers
  fonts-dejavu-core
  python3 python3-venv
  chromium chromium-driver
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]})); then
  echo "install-deps: installing ${missing[*]}" >&2
  sudo=()
  if [ "$(id -u)" -ne 0 ]; then
    command -v sudo >/dev/null || { echo "install-deps: need root or sudo to install ${missing[*]}" >&2; exit 1; }
    sudo=(sudo)
  fi
  export DEBIAN_FRONTEND=noninteractive
  "${sudo[@]}" apt-get update -qq
  "${sudo[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if ! command -v cargo >/dev/null; then
  echo "install-deps: cargo not found; install the Rust toolchain (rustup, Rust >= 1.89) first" >&2
  exit 1
fi

# The Python virtual environments, each rebuilt when its pins change: the gRPC client's test
# (.venv-python, tests/python/requirements.txt) and the foreign-image benchmark's renderer
# (.venv-foreign, scripts/foreign/requirements.txt: PyBullet, NumPy, Pillow).
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv_with() { # FOLDER REQUIREMENTS
  local venv="$root/$1" requirements="$root/$2"
  if ! cmp -s "$requirements" "$venv/requirements.installed" 2>/dev/null; then
    echo "install-deps: installing $2 into $1" >&2
    rm -rf "$venv"
    /usr/bin/python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check -r "$requirements"
    cp "$requirements" "$venv/requirements.installed"
  fi
}
venv_with .venv-python tests/python/requirements.txt
venv_with .venv-foreign scripts/foreign/requirements.txt
