#!/usr/bin/env bash
# Installs the Debian run-time packages the presenter's tests need: Mesa's
# software Vulkan (lavapipe) and GL for offscreen rendering, the X11 client
# libraries winit loads, and Xvfb + openbox + xdotool + imagemagick for the
# end-to-end test on a virtual display (tests/present_*.rs). Idempotent: quiet
# when everything is there. As root, installs what is missing with apt-get;
# otherwise prints what is missing and fails.
set -euo pipefail
packages=(libvulkan1 mesa-vulkan-drivers libegl1 libegl-mesa0 libgl1-mesa-dri
  libx11-6 libx11-xcb1 libxcursor1 libxi6 libxkbcommon-x11-0
  xvfb xdotool x11-utils imagemagick openbox)
missing=()
for p in "${packages[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
  [ "$status" = "install ok installed" ] || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -ne 0 ]; then
  echo "present.sh: missing Debian packages: ${missing[*]}" >&2
  echo "present.sh: install them with: sudo apt-get install ${missing[*]}" >&2
  exit 1
fi
echo "present.sh: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
if ! apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null; then
  apt-get update -qq >/dev/null
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
