#!/usr/bin/env bash
# Installs what aviary needs and is missing: Debian packages (OpenCV, clang for its bindings,
# Vulkan/Mesa + Xvfb for the GUI and its tests) and the ONNX Runtime library from PyPI.
# Idempotent: does nothing when everything is present.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(
  libopencv-dev clang libclang-dev pkg-config
  libavformat-dev libavcodec-dev libavutil-dev libswscale-dev
  libvulkan1 mesa-vulkan-drivers libegl1 libgl1-mesa-dri
  libxkbcommon-x11-0 libxcursor1 libxi6 libx11-xcb1
  xvfb xauth ffmpeg unzip python3-pip
)
ORT_VERSION=1.31.1
ORT_DIR=.deps/onnxruntime
ORT_LIB="$ORT_DIR/libonnxruntime.so.$ORT_VERSION"

missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if ((${#missing[@]})); then
  # python3-pip is only a fallback for pip; skip it when some pip already works.
  if python3 -m pip --version >/dev/null 2>&1; then
    missing=("${missing[@]/python3-pip/}")
  fi
fi
missing=($(printf '%s\n' "${missing[@]}" | sed '/^$/d'))
if ((${#missing[@]})); then
  echo "setup: installing Debian packages: ${missing[*]}"
  SUDO=""
  if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

if ! command -v cargo >/dev/null 2>&1; then
  if [ -f "$HOME/.cargo/env" ]; then . "$HOME/.cargo/env"; fi
fi
if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo (Rust) is not installed; install it with rustup (https://rustup.rs) and rerun" >&2
  exit 1
fi

if [ ! -f "$ORT_LIB" ]; then
  echo "setup: fetching the ONNX Runtime $ORT_VERSION library (PyPI wheel)"
  tmp=$(mktemp -d)
  trap 'rm -rf "$tmp"' EXIT
  python3 -m pip download --no-deps --quiet --disable-pip-version-check -d "$tmp" "onnxruntime==$ORT_VERSION"
  mkdir -p "$ORT_DIR"
  python3 - "$tmp" "$ORT_DIR" <<'PY'
import glob, os, sys, zipfile
tmp, out = sys.argv[1], sys.argv[2]
wheel = glob.glob(os.path.join(tmp, "onnxruntime-*.whl"))[0]
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        base = os.path.basename(name)
        if name.startswith("onnxruntime/capi/") and base.startswith("libonnxruntime.so"):
            with z.open(name) as src, open(os.path.join(out, base), "wb") as dst:
                dst.write(src.read())
PY
  test -f "$ORT_LIB" || { echo "setup: $ORT_LIB was not in the wheel" >&2; exit 1; }
fi
