#!/usr/bin/env bash
# Install bladeseg and what it needs on a fresh Debian/Ubuntu machine:
# a software Vulkan (Mesa lavapipe) for offscreen GGUI rendering on the CPU,
# Xvfb for the live-view test, and the package with its test extras.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if command -v apt-get >/dev/null 2>&1; then
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends mesa-vulkan-drivers libvulkan1 xvfb >/dev/null
else
  echo "apt-get not found: install a Vulkan driver (Mesa lavapipe) and Xvfb yourself;" \
       "without Vulkan, bladeseg renders with its CPU rasteriser" >&2
fi
"$PY" -m pip install -q --disable-pip-version-check -e '.[test]'
echo "bladeseg installed: $("$PY" -c 'import bladeseg; print(bladeseg.__version__)' 2>/dev/null | tail -1)"
