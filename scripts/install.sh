#!/usr/bin/env bash
# Installs Foci and everything it needs into a project-local virtual environment (.venv):
# the Python packages (torch pinned to the CPU build), and, where this machine has no Vulkan GPU
# driver, the SwiftShader software Vulkan driver that SAPIEN needs even without rendering.
# Safe to run again: it only does what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${FOCI_VENV:-.venv}
PY=${PYTHON:-python3}

log() { printf '\033[1m[foci install]\033[0m %s\n' "$*"; }
# pip here warns about every local index folder it cannot read; keep the log to what matters.
pip_quiet() { "$VENV/bin/python" -m pip "$@" 2>&1 | { grep -v -e "^WARNING: Location" -e "BuildBackendWarning" || true; }; }

if [ ! -x "$VENV/bin/python" ]; then
  log "creating virtual environment $VENV"
  if ! "$PY" -m venv "$VENV" 2>/dev/null; then
    if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
      apt-get update -qq && apt-get install -y -qq python3-venv >/dev/null
      "$PY" -m venv "$VENV"
    else
      echo "error: '$PY -m venv' failed; install python3-venv (Debian: apt-get install python3-venv)" >&2
      exit 1
    fi
  fi
fi

# System libraries the wheels link against (open3d needs libusb, which a bare Debian lacks).
need=()
for pair in libusb-1.0.so.0:libusb-1.0-0 libEGL.so.1:libegl1 libGL.so.1:libgl1 libX11.so.6:libx11-6 libgomp.so.1:libgomp1; do
  ldconfig -p 2>/dev/null | grep -q "${pair%%:*}" || need+=("${pair##*:}")
done
if [ ${#need[@]} -gt 0 ]; then
  if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
    log "installing system libraries: ${need[*]}"
    apt-get update -qq >/dev/null && apt-get install -y -qq "${need[@]}" >/dev/null
  else
    echo "error: missing system libraries ${need[*]}; install them (Debian: sudo apt-get install ${need[*]})" >&2
    exit 1
  fi
fi

stamp="$VENV/.foci-installed"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  log "installing Python packages (first time: a few minutes)"
  pip_quiet install -q --upgrade pip
  # torch first, pinned: an unpinned torch would pull a multi-GB CUDA build.
  pip_quiet install -q "torch==2.13.0"
  pip_quiet install -q -e ".[all,test]"
  touch "$stamp"
fi

# --- Vulkan: SAPIEN needs a Vulkan device even for physics only.
has_gpu_icd() {
  for d in /usr/share/vulkan/icd.d /etc/vulkan/icd.d /usr/local/nvidia/share/vulkan/icd.d; do
    ls "$d"/*nvidia* "$d"/*radeon* "$d"/*intel* >/dev/null 2>&1 && return 0
  done
  return 1
}
SS_DIR="$VENV/share/foci/swiftshader"
if has_gpu_icd; then
  log "GPU Vulkan driver found; SAPIEN will use it"
elif [ ! -f "$SS_DIR/vk_swiftshader_icd.json" ]; then
  log "no GPU Vulkan driver: installing SwiftShader (software Vulkan) into $SS_DIR"
  if ! command -v apt-get >/dev/null; then
    echo "error: no GPU Vulkan driver and no apt-get to fetch SwiftShader; install a Vulkan driver" >&2
    exit 1
  fi
  tmp=$(mktemp -d)
  ( cd "$tmp" && { apt-get download chromium-common >/dev/null 2>&1 || { apt-get update -qq && apt-get download chromium-common >/dev/null; }; } )
  dpkg -x "$tmp"/chromium-common_*.deb "$tmp/x"
  mkdir -p "$SS_DIR"
  cp "$tmp/x/usr/lib/chromium/libvk_swiftshader.so" "$SS_DIR/"
  # The library path is relative to the json, so the pair can live anywhere.
  cp "$tmp/x/usr/lib/chromium/vk_swiftshader_icd.json" "$SS_DIR/"
  rm -rf "$tmp"
fi
log "done: $VENV/bin/foci is ready ($("$VENV/bin/foci" --version 2>/dev/null || echo 'foci not importable'))"
