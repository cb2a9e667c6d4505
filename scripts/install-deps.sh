#!/usr/bin/env bash
# Installs the Debian 12 packages the project builds, tests and documents with.
# Idempotent: packages already present are left alone. Needs root (or sudo).
set -euo pipefail

packages=(
  cmake g++ make pkg-config
  libboost1.81-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libmodbus-dev libusb-1.0-0-dev libgpiod-dev libspdlog-dev libfmt-dev
  libtomlplusplus-dev libsystemd-dev libnetcdf-dev netcdf-bin python3-netcdf4
  socat python3-pymodbus python3-serial python3-serial-asyncio
  libmosquitto-dev mosquitto mosquitto-clients openssl
  chromium
  # The Debian package (scripts/build-deb.sh, tests/packaging), its man pages and the
  # bash completion's test; git names the commit the programs report.
  git python3 dpkg-dev debhelper lintian help2man man-db bash-completion
)

# Node.js and npm for the web page's JavaScript (uPlot, compiled into the daemon) and its
# browser test (playwright-core driving Debian's Chromium): Debian's packages unless the
# machine already has them.
command -v node >/dev/null 2>&1 || packages+=(nodejs)
command -v npm >/dev/null 2>&1 || packages+=(npm)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -gt 0 ]; then
  as_root=()
  [ "$(id -u)" -ne 0 ] && as_root=(sudo)
  export DEBIAN_FRONTEND=noninteractive
  "${as_root[@]}" apt-get update -qq
  "${as_root[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The web page's npm packages, exactly as web/package-lock.json pins them (npm ci), from the
# npm registry; again only when the lock file changed since the last install.
cd "$(dirname "$0")/.."
if ! cmp -s web/package-lock.json web/node_modules/.installed-package-lock.json 2>/dev/null; then
  npm ci --prefix web --no-audit --no-fund --loglevel=error
  cp web/package-lock.json web/node_modules/.installed-package-lock.json
fi
