#!/usr/bin/env bash
# Installs seafused on the vehicle's payload computer (run as root from the
# repository root after `cargo build --release`).
set -euo pipefail
cd "$(dirname "$0")/.."
prefix=${PREFIX:-/usr/local}
install -d "$prefix/bin"
install -m 0755 target/release/seafused target/release/seafuse "$prefix/bin/"
getent group seafuse >/dev/null || groupadd --system seafuse
getent passwd seafuse >/dev/null || useradd --system --gid seafuse --groups dialout \
  --home-dir /var/lib/seafuse --shell /usr/sbin/nologin seafuse
install -d -m 0750 -o seafuse -g seafuse /var/lib/seafuse /var/lib/seafuse/log
install -d -m 0755 /etc/seafuse
# Never overwrite an integrator's configuration.
[ -e /etc/seafuse/seafused.toml ] || install -m 0640 -g seafuse deploy/seafused.toml /etc/seafuse/seafused.toml
"$prefix/bin/seafused" --check-config /etc/seafuse/seafused.toml
install -m 0644 deploy/seafused.service /etc/systemd/system/seafused.service
systemctl daemon-reload
echo "installed; start with: systemctl enable --now seafused"
