#!/usr/bin/env bash
# Installs Debian's chromium and chromium-driver for the online tests
# (tests/online_browser.rs drive the real browser client headless through
# WebDriver). Idempotent: quiet when both are there. As root, installs what
# is missing with apt-get; otherwise prints what is missing and fails.
set -euo pipefail
packages=(chromium chromium-driver)
missing=()
for p in "${packages[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
  [ "$status" = "install ok installed" ] || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -ne 0 ]; then
  echo "chromium.sh: missing Debian packages: ${missing[*]}" >&2
  echo "chromium.sh: install them with: sudo apt-get install ${missing[*]}" >&2
  exit 1
fi
echo "chromium.sh: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
if ! apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null; then
  apt-get update -qq >/dev/null
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
command -v chromedriver >/dev/null || { echo "chromium.sh: chromedriver not on PATH after installing chromium-driver" >&2; exit 1; }
