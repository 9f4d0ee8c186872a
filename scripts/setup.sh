#!/usr/bin/env bash
# One command for a fresh Debian/Ubuntu machine: software Vulkan where no GPU driver is present,
# a virtual environment with PERIA-Bench, then the main job on a small embedded default.
#   bash scripts/setup.sh            # set up and run the quick-start evaluation
#   bash scripts/setup.sh --no-run   # set up only (scripts/test.sh runs it on a fresh clone)
set -euo pipefail
cd "$(dirname "$0")/.."
RUN=1
[[ "${1:-}" == "--no-run" ]] && RUN=0
SUDO=""
if [[ $(id -u) -ne 0 ]] && command -v sudo >/dev/null; then SUDO="sudo"; fi

have_nvidia() { ls /usr/share/vulkan/icd.d/nvidia*.json /etc/vulkan/icd.d/nvidia*.json >/dev/null 2>&1 && [[ -e /dev/nvidiactl ]]; }
mesa_ok() {  # lavapipe from Mesa >= 23 (Debian 12's own 22.3 is refused by SAPIEN)
  local v; v=$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true)
  [[ -n "$v" ]] && dpkg --compare-versions "$v" ge 23 && [[ -f /usr/share/vulkan/icd.d/lvp_icd.json ]]
}

if have_nvidia; then
  echo "[setup] NVIDIA Vulkan driver found: using the GPU renderer"
elif mesa_ok; then
  echo "[setup] Mesa lavapipe already installed"
elif command -v apt-get >/dev/null; then
  echo "[setup] installing Mesa lavapipe (software Vulkan)"
  . /etc/os-release
  if [[ "${ID:-}" == "debian" && "${VERSION_CODENAME:-}" == "bookworm" ]]; then
    if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
      printf 'Types: deb\nURIs: http://deb.debian.org/debian\nSuites: bookworm-backports\nComponents: main\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n' \
        | $SUDO tee /etc/apt/sources.list.d/bookworm-backports.sources >/dev/null
    fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null
  else
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq mesa-vulkan-drivers libvulkan1 >/dev/null
  fi
else
  echo "[setup] no apt-get: install Mesa >= 23 (lavapipe) or a GPU Vulkan driver yourself" >&2
fi

# headless Chromium, only for the slow-tier check that opens the leaderboard pages (tests/test_site.py)
if command -v chromium >/dev/null || command -v chromium-browser >/dev/null || command -v google-chrome >/dev/null; then
  echo "[setup] Chromium found"
elif command -v apt-get >/dev/null; then
  echo "[setup] installing Chromium (headless check of leaderboards/**/site/index.html)"
  { $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null; } \
    || echo "[setup] could not install chromium: the slow-tier page check will skip" >&2
else
  echo "[setup] no apt-get: install Chromium yourself for the slow-tier page check (it skips without one)" >&2
fi

PY=${PYTHON:-python3}
if [[ ! -x .venv/bin/python ]]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip setuptools wheel
.venv/bin/python -m pip install -q -e ".[dev,ray,clip]"
.venv/bin/peria-bench doctor

if [[ $RUN -eq 1 ]]; then
  .venv/bin/peria-bench run --agent oracle --tasks "StackBlocksOfSameColor,PutBlockInMatchingBowl,MoveColorBlocktoArea" \
    --episodes 2 --seed 0 --out runs/quickstart --save-images
  echo "[setup] done: results in runs/quickstart/results.json, images in runs/quickstart/images/"
fi
