#!/usr/bin/env bash
# Installs what epsqc needs, from Debian 12 packages only: `deploy/setup.sh daemon` what the
# daemon's build needs (deploy/run.sh), `deploy/setup.sh` (or `all`) also what the tests need.
# Idempotent and quiet when everything is already there.
set -euo pipefail
what="${1:-all}"

packages=(
  g++ cmake ninja-build pkg-config
  libeigen3-dev libboost-dev nlohmann-json3-dev libmuparser-dev libcli11-dev
  libgtest-dev libgmock-dev libbenchmark-dev  # the release preset configures the tests too
  libfmt-dev  # fmt: text tables and messages (core, server/report, server/api)
  libnlopt-cxx-dev  # core/lab: global (MLSL/CRS2/DIRECT) and bounded local optimisers for the diagnosis fits
  libsqlite3-dev libssl-dev  # db/: SQLite storage; OpenSSL for token hashing and random tokens
  libpq-dev zlib1g-dev  # db/: the PostgreSQL backend (libpq); zlib compresses stored traces
  openssl curl  # the TLS test makes a certificate; the README sends a trace with curl
  tzdata libhowardhinnant-date-dev  # IANA time zones (/usr/share/zoneinfo) read by date, for the shift calendar
)
case "$what" in
  daemon) ;;
  all)
    packages+=(
      chromium  # the headless-browser tests of the HTML pages
      clang-16 libclang-rt-16-dev  # the sanitizer build and its libFuzzer targets (debug preset)
      postgresql  # the db suite and the failover tests start their own server (initdb, pg_ctl)
      haproxy  # the two-daemon failover test puts haproxy in front, as deploy/haproxy/ does
      e2fsprogs util-linux  # HostileFaults makes, fails (read-only) and repairs an ext4 image on a loop device
    )
    ;;
  *) echo "usage: deploy/setup.sh [daemon|all]" >&2; exit 2 ;;
esac
# node and npm fetch the web assets (uPlot) pinned in server/web/package-lock.json; a node
# installed otherwise (it bundles npm) is fine, so the command decides, not the package.
command -v npm >/dev/null || packages+=(nodejs npm)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
install_web_assets() {
  # uPlot is embedded into the binary at build time; npm ci installs exactly the locked version.
  local root web
  root="$(cd "$(dirname "$0")/.." && pwd)"
  web="$root/server/web"
  if [ ! -d "$web/node_modules/uplot" ]; then
    echo "epsqc setup: installing web assets (npm ci in server/web)" >&2
    npm ci --prefix "$web" --no-audit --no-fund --loglevel=error >/dev/null
  fi
  # The browser tests' drivers (puppeteer-core for Debian's chromium, axe-core), locked in
  # tests/browser/package-lock.json; not needed to build or run the daemon.
  if [ "$what" = all ] && [ ! -d "$root/tests/browser/node_modules/puppeteer-core" ]; then
    echo "epsqc setup: installing the browser test drivers (npm ci in tests/browser)" >&2
    npm ci --prefix "$root/tests/browser" --no-audit --no-fund --loglevel=error >/dev/null
  fi
}

if [ ${#missing[@]} -eq 0 ]; then
  install_web_assets
  exit 0
fi

echo "epsqc setup: installing ${missing[*]}" >&2
sudo=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "epsqc setup: need root (or sudo) to install: ${missing[*]}" >&2; exit 1; }
  sudo="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
install_web_assets
