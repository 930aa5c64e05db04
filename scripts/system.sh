#!/usr/bin/env bash
# The system side of `make test`: Debian packages and the local Redis and PostgreSQL services.
# As root it installs what is missing (apt-get) and starts the services; otherwise it names each missing
# package and the command that installs it. The browser and rendering packages are needed (exit 1 without
# them); without the others their tests are skipped with a reason (outside CI, see scripts/test.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
needed=(chromium libegl1 libgl1 libxrender1)  # Playwright's browser; EGL/GL for the pyrender previews
optional=(redis-server postgresql docker-compose)  # Redis on :6379, the PostgreSQL pass, the compose check
missing() { for pkg in "$@"; do dpkg -s "$pkg" >/dev/null 2>&1 || echo "$pkg"; done; }
if ! command -v dpkg >/dev/null; then
  echo "system.sh: not a Debian system; install by hand: ${needed[*]} ${optional[*]}" >&2
  exit 0
fi
mapfile -t need < <(missing "${needed[@]}" "${optional[@]}")
if [ ${#need[@]} -gt 0 ] && [ "$(id -u)" = 0 ]; then
  echo "== installing Debian packages: ${need[*]}"
  if ! { DEBIAN_FRONTEND=noninteractive apt-get update -qq &&
         DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}"; }; then
    echo "system.sh: apt-get could not install ${need[*]}" >&2
  fi
  mapfile -t need < <(missing "${needed[@]}" "${optional[@]}")
fi
for pkg in "${need[@]}"; do echo "missing Debian package: $pkg" >&2; done
if [ ${#need[@]} -gt 0 ]; then
  echo "install them with: sudo apt-get install --no-install-recommends ${need[*]}" >&2
fi
mapfile -t lacking < <(missing "${needed[@]}")
if [ ${#lacking[@]} -gt 0 ]; then
  echo "make test needs ${lacking[*]} (the browser tests and previews); stopping here" >&2
  exit 1
fi
# Redis on 127.0.0.1:6379 for `make run` and anything else that expects one (the tests start their own).
if command -v redis-server >/dev/null && ! redis-cli -h 127.0.0.1 -p 6379 ping >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then dir=/var/lib/redis; log=/var/log/redis/motioneval.log; else dir=$PWD/var/redis6379; log=$dir/redis.log; fi
  mkdir -p "$dir" "$(dirname "$log")"
  redis-server --daemonize yes --bind 127.0.0.1 -::1 --port 6379 --save "" --appendonly no --dir "$dir" --logfile "$log"
fi
# PostgreSQL on 127.0.0.1:5432 for the database pass (trust auth for user postgres, as Debian's CI images).
if command -v pg_isready >/dev/null && ! pg_isready -h 127.0.0.1 -p 5432 -q; then
  if [ "$(id -u)" = 0 ] && [ -d /etc/postgresql ]; then
    pg_ctlcluster --skip-systemctl-redirect "$(ls /etc/postgresql | head -1)" main start
    for _ in $(seq 30); do pg_isready -h 127.0.0.1 -p 5432 -q && break; sleep 1; done
  else
    echo "PostgreSQL is not running on 127.0.0.1:5432; start it (sudo pg_ctlcluster <version> main start) for the database pass" >&2
  fi
fi
