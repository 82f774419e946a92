#!/usr/bin/env bash
# One idempotent set-up for a fresh Debian 12/13 machine: system packages, then .venv/.
# Re-running is cheap: each part is skipped when already in place.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
VENV=.venv
STAMP=$VENV/.installed

need_root() {
  if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null; then sudo "$@"; else
      echo "setup: '$*' needs root; run it as root or install sudo" >&2; exit 1; fi
  else "$@"; fi
}

# --- system packages -------------------------------------------------------------
# libgl1/libglib2.0-0: OpenCV; libvulkan1 + Mesa lavapipe (>= 24.3): SAPIEN's CPU renderer;
# libusb-1.0-0: pyrealsense2; chromium + fonts-dejavu-core: the tests of method=human's page
# (Playwright drives Debian's browser).
APT_PKGS=(libgl1 libglib2.0-0 libusb-1.0-0 chromium fonts-dejavu-core)
# FFmpeg's libraries for torchcodec (LeRobot's video backend, in .venv-lerobot below): the
# release's own (Debian 12: FFmpeg 5.1, Debian 13: 7.1), which torchcodec supports both.
. /etc/os-release
case "${VERSION_CODENAME:-}" in
  bookworm) APT_PKGS+=(libavcodec59 libavformat59 libavutil57 libswscale6 libswresample4 libavdevice59 libavfilter8) ;;
  trixie) APT_PKGS+=(libavcodec61 libavformat61 libavutil59 libswscale8 libswresample5 libavdevice61 libavfilter10) ;;
  *) APT_PKGS+=(ffmpeg) ;;
esac
missing=()
for p in "${APT_PKGS[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done

mesa_version() { dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true; }
mesa_ok() {
  local v; v=$(mesa_version)
  [ -n "$v" ] && dpkg --compare-versions "$v" ge 24.3 && dpkg -s libvulkan1 >/dev/null 2>&1
}

if [ ${#missing[@]} -gt 0 ] || ! mesa_ok; then
  need_root apt-get update -qq
  if [ ${#missing[@]} -gt 0 ]; then need_root apt-get install -y -qq --no-install-recommends "${missing[@]}"; fi
  if ! mesa_ok; then
    if [ "${VERSION_CODENAME:-}" = bookworm ]; then
      # Debian 12 ships Mesa 22.3, whose lavapipe lacks VK_KHR_external_semaphore_fd.
      src=/etc/apt/sources.list.d/bookworm-backports.sources
      if [ ! -f "$src" ]; then
        mirror=$(grep -hoE 'https?://[^ ]+/debian/?$' /etc/apt/sources.list.d/*.sources /etc/apt/sources.list 2>/dev/null | head -n1 || true)
        mirror=${mirror:-http://deb.debian.org/debian}
        printf 'Types: deb\nURIs: %s\nSuites: bookworm-backports\nComponents: main\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n' "$mirror" \
          | need_root tee "$src" >/dev/null
        need_root apt-get update -qq
      fi
      need_root apt-get install -y -qq --no-install-recommends -t bookworm-backports mesa-vulkan-drivers libvulkan1
    else
      need_root apt-get install -y -qq --no-install-recommends mesa-vulkan-drivers libvulkan1
    fi
  fi
fi

# --- Python environment ----------------------------------------------------------
[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$want" ]; then
  "$VENV/bin/python" -m pip install -q --upgrade "pip==25.3"
  # [learn]: PyTorch for python -m flatten.train and method=learned (see pyproject.toml)
  "$VENV/bin/python" -m pip install -q -e ".[dev,learn]"
  echo "$want" > "$STAMP"
fi

# --- the LeRobot ecosystem's own tools, in an environment of their own -------------
# tests/record/test_export.py reads the exports with PyPI's LeRobotDataset and runs lerobot-doctor
# on them; lerobot-dataset pins av < 16 and opencv-python-headless, which .venv/ cannot share
# (scripts/lerobot-requirements.txt says more). 6.3 GB, ~3 min the first time.
LEROBOT_VENV=.venv-lerobot
want=$(sha256sum scripts/lerobot-requirements.txt | cut -d' ' -f1)
if [ ! -f "$LEROBOT_VENV/.installed" ] || [ "$(cat "$LEROBOT_VENV/.installed")" != "$want" ]; then
  [ -x "$LEROBOT_VENV/bin/python" ] || "$PYTHON" -m venv "$LEROBOT_VENV"
  "$LEROBOT_VENV/bin/python" -m pip install -q --upgrade "pip==25.3"
  "$LEROBOT_VENV/bin/python" -m pip install -q -r scripts/lerobot-requirements.txt
  echo "$want" > "$LEROBOT_VENV/.installed"
fi
