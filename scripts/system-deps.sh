#!/usr/bin/env bash
# Headless MuJoCo rendering needs EGL on Mesa (llvmpipe). Install the Debian libraries if missing.
set -euo pipefail
ldconfig=$(command -v ldconfig || echo /sbin/ldconfig)  # /sbin may not be on a CI PATH
if "$ldconfig" -p | grep -q 'libEGL_mesa.so.0' && "$ldconfig" -p | grep -q 'libEGL.so.1'; then
  exit 0
fi
if ! command -v apt-get >/dev/null; then
  echo "error: EGL/Mesa libraries missing and no apt-get: install libEGL + Mesa's EGL driver" >&2
  exit 2
fi
SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri libglib2.0-0
