#!/usr/bin/env bash
# Installs the built daemon as a systemd service (docs/http-api.md, "Running it: systemd"):
# the binary, an example config (only if there is none), the docs, the units (epsqc.service;
# epsqc@.service for several daemons on one PostgreSQL, docs/postgresql.md), and the system
# user `epsqc`. Run as root after `deploy/build.sh release`. Does not start a service.
#
#   sudo deploy/install.sh [--prefix /usr/local]
set -euo pipefail
cd "$(dirname "$0")/.."
prefix=/usr/local
[ "${1:-}" = "--prefix" ] && prefix="$2"
[ "$(id -u)" -eq 0 ] || { echo "epsqc install: run as root" >&2; exit 1; }
[ -x build/release/epsqc ] || { echo "epsqc install: build first: deploy/build.sh release" >&2; exit 1; }

getent passwd epsqc >/dev/null ||
  useradd --system --user-group --home-dir /var/lib/epsqc --shell /usr/sbin/nologin epsqc
install -d -o epsqc -g epsqc -m 0750 /var/lib/epsqc  # the unit's StateDirectory
install -m 0755 build/release/epsqc "$prefix/bin/epsqc"
install -d -m 0755 "$prefix/share/doc/epsqc" "$prefix/share/epsqc/profiles"
install -m 0644 docs/*.md server/openapi.yaml "$prefix/share/doc/epsqc/"
install -m 0644 profiles/*.json "$prefix/share/epsqc/profiles/"
install -d -m 0755 /etc/epsqc
if [ ! -e /etc/epsqc/epsqc.json ]; then
  install -m 0640 -g epsqc deploy/epsqc.json /etc/epsqc/epsqc.json
else
  echo "epsqc install: keeping the existing /etc/epsqc/epsqc.json" >&2
fi
for unit in epsqc.service systemd/epsqc@.service; do
  sed "s|/usr/local/bin/epsqc|$prefix/bin/epsqc|; s|/usr/local/share/doc|$prefix/share/doc|" \
    "deploy/$unit" >"/etc/systemd/system/$(basename "$unit")"
  chmod 0644 "/etc/systemd/system/$(basename "$unit")"
done
systemctl daemon-reload 2>/dev/null || true
echo "epsqc install: done. First admin token:"
echo "  sudo -u epsqc $prefix/bin/epsqc token create --db /var/lib/epsqc/epsqc.db --role admin --name NAME"
echo "then: systemctl enable --now epsqc"
echo "(several daemons on PostgreSQL behind haproxy: epsqc@NAME with /etc/epsqc/NAME.json, docs/postgresql.md)"
