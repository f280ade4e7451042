#!/bin/sh
# Check the Debian runtime packages Waldo needs; install them with apt-get when
# root, otherwise print the exact command and stop (exit 1).
set -e
PKGS="libusb-1.0-0 libgl1 libegl1 libegl-mesa0 libgl1-mesa-dri libx11-6 libxi6 libxext6 libxfixes3 libxrender1 libxkbcommon0 libsm6 libice6 libopenni2-0 libopenni2-dev libvulkan1 mesa-vulkan-drivers espeak-ng sox leocad xvfb xauth chromium"
if ! python3 -c 'import venv, ensurepip' >/dev/null 2>&1; then PKGS="$PKGS python3-venv"; fi
missing=""
for p in $PKGS; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
[ -z "$missing" ] && exit 0
if [ "$(id -u)" = 0 ]; then
  echo "waldo: installing Debian packages:$missing"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq && apt-get install -y -qq --no-install-recommends $missing >/dev/null
else
  echo "waldo: missing Debian packages. Run:" >&2
  echo "  sudo apt-get install -y$missing" >&2
  echo "then run make again." >&2
  exit 1
fi
