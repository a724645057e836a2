#!/usr/bin/env bash
# Installs what smal needs on Debian 12 when it is missing: MuJoCo 2.2.2 (headers, library,
# samples for the benchmarks), libclang for bindgen, and OSMesa (Mesa's software OpenGL, loaded
# at run time by `--video` for MuJoCo's renderer on a machine without display or GPU). Crates
# come through cargo. ffmpeg (MP4 videos) is optional: without it videos are GIFs.
set -euo pipefail

need=()
for pkg in libmujoco-dev libmujoco-samples libclang-dev libosmesa6; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  echo "smal: installing ${need[*]}" >&2
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends "${need[@]}"
fi
if ! command -v cargo >/dev/null 2>&1; then
  echo "smal: cargo not found: install a Rust toolchain (rustup, Rust >= 1.89) first" >&2
  exit 1
fi
