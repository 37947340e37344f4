#!/usr/bin/env bash
# Installs the system libraries the simulators need (Debian 12): EGL/OSMesa for MuJoCo, and a
# Vulkan loader plus a lavapipe new enough for SAPIEN (Debian 12's own Mesa 22.3 is rejected by
# SAPIEN 3; bookworm-backports carries Mesa 25). Idempotent; needs root.
set -euo pipefail
if [ "$(id -u)" != 0 ]; then SUDO=sudo; else SUDO=; fi
src=/etc/apt/sources.list.d/stagegym-backports.sources
if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
  $SUDO tee "$src" >/dev/null <<'SRC'
Types: deb
URIs: http://deb.debian.org/debian
Suites: bookworm-backports
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SRC
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq -t bookworm-backports \
  mesa-vulkan-drivers libegl-mesa0 libgl1-mesa-dri libosmesa6 >/dev/null
$SUDO apt-get install -y -qq libvulkan1 libegl1 libgl1 libglu1-mesa ffmpeg >/dev/null
echo "system packages ready: $(dpkg-query -W -f='${Version}' mesa-vulkan-drivers) lavapipe"
