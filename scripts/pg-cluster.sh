#!/usr/bin/env bash
# A throw-away PostgreSQL cluster for the tests: never a system-wide service.
#
#   eval "$(bash scripts/pg-cluster.sh start)"   # exports CATAPULT_TEST_PG_URL, CATAPULT_TEST_PG_DIR
#   bash scripts/pg-cluster.sh stop "$CATAPULT_TEST_PG_DIR"
#
# `start` installs Debian's postgresql package when no server binaries are found, runs
# `initdb` in a fresh temporary folder (as the `postgres` user when run as root: initdb
# refuses root), starts the server on a free loopback port with its socket in that folder,
# and prints the shell exports. `stop` stops the server and deletes the folder.
set -euo pipefail

as_root() { if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi; }

pg_bin() {
  local dir
  for dir in /usr/lib/postgresql/*/bin; do
    [ -x "$dir/initdb" ] && { echo "$dir"; return 0; }
  done
  return 1
}

free_port() {
  python3 - <<'EOF'
import socket
s = socket.socket()
s.bind(("127.0.0.1", 0))
print(s.getsockname()[1])
s.close()
EOF
}

# Run a command as the cluster's owner: ourselves, or `postgres` when we are root.
as_owner() {
  if [ "$(id -u)" = 0 ]; then
    runuser -u postgres -- "$@"
  else
    "$@"
  fi
}

start() {
  local bin
  if ! bin=$(pg_bin); then
    echo "installing postgresql (Debian package) for the PostgreSQL tests" >&2
    as_root apt-get update -qq >&2
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends postgresql >&2
    bin=$(pg_bin)
  fi
  local dir port
  dir=$(mktemp -d /tmp/catapult-pg.XXXXXX)
  chmod 755 "$dir"
  [ "$(id -u)" = 0 ] && chown postgres: "$dir"
  port=$(free_port)
  as_owner "$bin/initdb" -D "$dir/data" -U catapult --auth=trust --encoding=UTF8 --no-sync >/dev/null
  as_owner "$bin/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 60 \
    -o "-c listen_addresses=127.0.0.1 -p $port -k $dir -c fsync=off -c synchronous_commit=off -c full_page_writes=off -c max_connections=200" \
    start >/dev/null
  as_owner "$bin/createdb" -h 127.0.0.1 -p "$port" -U catapult catapult
  echo "export CATAPULT_TEST_PG_DIR=$dir"
  echo "export CATAPULT_TEST_PG_URL=postgres://catapult@127.0.0.1:$port/catapult"
}

stop() {
  local dir=${1:?usage: pg-cluster.sh stop DIR}
  local bin
  bin=$(pg_bin)
  if [ -d "$dir/data" ]; then
    as_owner "$bin/pg_ctl" -D "$dir/data" -m immediate -w stop >/dev/null 2>&1 || true
  fi
  case "$dir" in
    /tmp/catapult-pg.*) rm -rf "$dir" ;;
    *) echo "refusing to delete $dir (not a cluster of this script)" >&2; exit 1 ;;
  esac
}

case "${1:-}" in
  start) start ;;
  stop) shift; stop "$@" ;;
  *) echo "usage: $0 start | stop DIR" >&2; exit 2 ;;
esac
