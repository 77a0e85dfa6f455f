#!/usr/bin/env bash
# Installs seafused on the vehicle's payload computer: run as root from the
# repository root after `cargo build --release`.
#
#   PREFIX   where the binaries go (default /usr/local; the unit follows)
#   BIN_DIR  where the built binaries are (default target/release)
#   DESTDIR  stage the same tree under this directory instead, touching
#            nothing on the running system (no user, no ownership, no
#            systemctl): for packaging, and for the test that runs this script.
set -euo pipefail
cd "$(dirname "$0")/.."
destdir=${DESTDIR:-}
prefix=${PREFIX:-/usr/local}
bin_dir=${BIN_DIR:-target/release}
root=$destdir

install -d "$root$prefix/bin" "$root/etc/seafuse" "$root/etc/systemd/system"
install -m 0755 "$bin_dir/seafused" "$bin_dir/seafuse" "$root$prefix/bin/"
if [ -z "$destdir" ]; then
  # The service runs in the operators' group (the unit's Group=): what it
  # writes, logs and health socket, is theirs to read; only the socket
  # (0660) is theirs to write. Add operators with: usermod -aG seafuse-ops NAME
  getent group seafuse-ops >/dev/null || groupadd --system seafuse-ops
  getent passwd seafuse >/dev/null || useradd --system --gid seafuse-ops --groups dialout \
    --home-dir /var/lib/seafuse --shell /usr/sbin/nologin seafuse
  install -d -m 0750 -o seafuse -g seafuse-ops /var/lib/seafuse /var/lib/seafuse/log
else
  install -d -m 0750 "$root/var/lib/seafuse" "$root/var/lib/seafuse/log"
fi
# Never overwrite an integrator's configuration.
config=$root/etc/seafuse/seafused.toml
if [ ! -e "$config" ]; then
  install -m 0640 deploy/seafused.toml "$config"
fi
# Readable by the service (its group), writable only by root; an older
# install gave it to the group `seafuse`, which the service no longer has.
[ -n "$destdir" ] || chgrp seafuse-ops "$config"
# The check also opens the model and proves the log directory takes a file;
# a staged tree is checked against its own log directory.
if [ -z "$destdir" ]; then
  "$root$prefix/bin/seafused" --check-config "$config"
else
  "$root$prefix/bin/seafused" --check-config "$config" --log-dir "$root/var/lib/seafuse/log"
fi
# The unit names the binaries where they were installed.
sed "s|/usr/local/bin/|$prefix/bin/|g" deploy/seafused.service >"$root/etc/systemd/system/seafused.service"
chmod 0644 "$root/etc/systemd/system/seafused.service"
if [ -z "$destdir" ]; then
  systemctl daemon-reload
  echo "installed; start with: systemctl enable --now seafused"
else
  echo "staged under $destdir"
fi
