#!/usr/bin/env bash
# The probe suite of issue 18, against the real server: a hostile but legal user on
# loopback. Each probe is a case from `catapult example` with fields changed; each must
# get a 422 naming the field or fail in bounded time with a reason naming the limit,
# while the server stays up, its RSS stays under RSS_BOUND_KB and the case beside them
# succeeds. Also: cross-site requests (415, 403, Host), 414 and bad-path 400 as
# problem+json, partial-header connections, repeated names, no-launch verdicts.
#
#   bash tests/probe/run.sh [path/to/catapult]
#
# Needs curl and python3. Exits non-zero on the first probe that does not hold.
set -euo pipefail
BIN=${1:-${CARGO_TARGET_DIR:-target}/debug/catapult}
RSS_BOUND_KB=${RSS_BOUND_KB:-1048576}
RUN_SECONDS=${RUN_SECONDS:-5}
[ -x "$BIN" ] || { echo "probe: no binary at $BIN (cargo build --bin catapult)"; exit 2; }

dir=$(mktemp -d)
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
base="http://127.0.0.1:$port"
"$BIN" serve --bind "127.0.0.1:$port" --database "$dir/probe.db" --workers 2 \
  --max-run-seconds "$RUN_SECONDS" --header-timeout-seconds 2 --max-connections 64 \
  >"$dir/stdout" 2>"$dir/server.log" &
pid=$!
peak=0
cleanup() {
  kill "$pid" 2>/dev/null || true
  wait "$pid" 2>/dev/null || true
  rm -rf "$dir"
}
trap cleanup EXIT
fail() { echo "PROBE FAILED: $*"; echo "--- server log (tail)"; tail -20 "$dir/server.log"; exit 1; }
rss() {
  local kb
  kb=$(awk '/^VmRSS:/ {print $2}' "/proc/$pid/status" 2>/dev/null || echo 0)
  [ "${kb:-0}" -gt "$peak" ] && peak=$kb
  [ "${kb:-0}" -lt "$RSS_BOUND_KB" ] || fail "RSS ${kb} kB over ${RSS_BOUND_KB} kB"
  kill -0 "$pid" 2>/dev/null || fail "the server died"
}
for _ in $(seq 100); do curl -sf "$base/healthz" >/dev/null 2>&1 && break; sleep 0.1; done
curl -sf "$base/healthz" >/dev/null || fail "server did not start"
"$BIN" example >"$dir/example.json"

# case FILE PYTHON: the example with changes (python statements on `c`).
case_doc() {
  python3 - "$dir/example.json" "$1" <<'EOF'
import json, sys
c = json.load(open(sys.argv[1]))
exec(sys.argv[2])
print(json.dumps(c))
EOF
}
# post PATH BODY [curl args…]: the status (body in $dir/body); CT= another content type
post() {
  local path=$1 body=$2; shift 2
  printf '%s' "$body" | curl -s -o "$dir/body" -w '%{http_code}' -X POST "$base$path" \
    -H "content-type: ${CT:-application/json}" "$@" --data-binary @-
}
field() { python3 -c "import json,sys; d=json.load(open('$dir/body')); print(d$1)" 2>/dev/null; }

expect_422() {
  local what=$1 path=$2 changes=$3
  local code
  code=$(post /api/v1/cases "$(case_doc "$changes")")
  [ "$code" = 422 ] || fail "$what: expected 422, got $code: $(cat "$dir/body")"
  field "['errors'][0]['path']" | grep -qx "$path" ||
    grep -q "\"path\":\"$path\"" "$dir/body" || fail "$what: 422 does not name $path: $(cat "$dir/body")"
  echo "ok  422 $path  ($what)"
}

expect_422 "valve larger than its cover" valves.rv1.diameter "c['valves']['rv1']['diameter'] = 4.0"
expect_422 "overflowing work estimate" solver \
  "c['solver'].update(fidelity='axisymmetric', cfl=1e-250)"
expect_422 "frames × cells" solver.frames \
  "c['solver'].update(fidelity='axisymmetric', t_end=1.5e-4, cell_size=1.6e-4, frames=1800)"
expect_422 "no dead volume, axisymmetric" cylinder.dead_volume_drive \
  "c['solver']['fidelity'] = 'axisymmetric'; c['cylinder']['dead_volume_drive'] = 0"
expect_422 "a 245 MB series" solver.series_interval \
  "c['solver'].update(t_end=9.5, series_interval=2e-5)"
expect_422 "a 1 MB name" name "c['name'] = 'x' * 1_000_000"

# Runs that are valid but run away: each fails with a reason naming its limit.
declare -A reasons
submit_case() {
  local code
  code=$(post /api/v1/cases "$(case_doc "$1")")
  [ "$code" = 202 ] || fail "submit: $code $(cat "$dir/body")"
  field "['id']"
}
# The paper's model on a grid four times finer than the paper's (40 radial cells, 5 mm):
# within the work estimate, but minutes of a solver thread. (A cover as stiff as 1e18 N/m
# was one until the lumped step limit by reach: it now runs in 0.3 s, its contacts
# resolved at 1e-9 s steps and the flight between them at the accuracy's.)
runaway_slow=$(submit_case "c['solver'].update(fidelity='axisymmetric', cell_size=0.005, cells_radial=40, frames=10)")
runaway_gamma=$(submit_case "c['gas']['gamma'] = 5e5")
neighbour=$(submit_case "c['control']['braking_length'] = 0.74")
reasons[$runaway_slow]="max_wall_seconds"
reasons[$runaway_gamma]="max_steps|max_wall_seconds"
deadline=$((SECONDS + 2 * RUN_SECONDS + 30))
for id in "$runaway_slow" "$runaway_gamma" "$neighbour"; do
  while :; do
    rss
    curl -s "$base/api/v1/cases/$id" -o "$dir/body"
    status=$(field "['status']")
    case $status in succeeded|failed|cancelled) break ;; esac
    [ $SECONDS -lt $deadline ] || fail "case $id still $status"
    sleep 0.2
  done
  if [ "$id" = "$neighbour" ]; then
    [ "$status" = succeeded ] || fail "the neighbour $status: $(field "['error']")"
    echo "ok  the case beside them succeeded"
  else
    error=$(field "['error']")
    [ "$status" = failed ] || fail "runaway $id: $status"
    echo "$error" | grep -Eq "${reasons[$id]}" || fail "runaway $id: reason $error"
    echo "ok  failed in bounded time: $error"
  fi
done

# No launch: infeasible.
id=$(submit_case "c['valves']['supply']['diameter'] = 2e-6")
for _ in $(seq 200); do
  curl -s "$base/api/v1/cases/$id" -o "$dir/body"; [ "$(field "['status']")" = succeeded ] && break; sleep 0.1
done
[ "$(field "['feasible']")" = False ] || fail "no launch reported feasible"
echo "ok  no launch => infeasible"

# Requests from elsewhere.
doc=$(case_doc "c['control']['braking_length'] = 0.75")
code=$(CT=text/plain post /api/v1/cases "$doc"); [ "$code" = 415 ] || fail "text/plain: $code"
echo "ok  415 text/plain"
code=$(post /api/v1/cases "$doc" -H 'origin: http://elsewhere.example'); [ "$code" = 403 ] || fail "origin: $code"
echo "ok  403 foreign Origin"
code=$(curl -s -o "$dir/body" -w '%{http_code}' -H 'host: rebind.example' "$base/api/v1/cases")
[ "$code" = 403 ] || fail "host: $code"
echo "ok  403 foreign Host"
long=$(python3 -c "print('a' * 20000)")
ct=$(curl -s -o /dev/null -w '%{http_code} %{content_type}' "$base/api/v1/cases?status=$long")
[[ $ct == "414 application/problem+json"* ]] || fail "414: $ct"
ct=$(curl -s -o /dev/null -w '%{http_code} %{content_type}' "$base/api/v1/cases/%C3%28")
[[ $ct == "400 application/problem+json"* ]] || fail "bad UTF-8: $ct"
echo "ok  414 and bad-UTF-8 400 are problem+json"

# Connections: 100 partial headers are closed (cap 64, header timeout 2 s); health answers.
python3 - "$port" <<'EOF'
import socket, sys, time
port = int(sys.argv[1])
socks = []
for _ in range(100):
    s = socket.create_connection(("127.0.0.1", port))
    s.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1")
    s.settimeout(10)
    socks.append(s)
t0 = time.time(); closed = 0
for s in socks:
    try:
        s.recv(64); closed += 1
    except (ConnectionResetError, ConnectionAbortedError):
        closed += 1
    except socket.timeout:
        pass
assert closed == 100, f"{closed} of 100 closed"
assert time.time() - t0 < 8, time.time() - t0
EOF
curl -sf -m 5 "$base/healthz" >/dev/null || fail "healthz after the partial headers"
grep -q "connection cap hit" "$dir/server.log" || fail "no log line for the connection cap"
echo "ok  partial headers closed; cap logged; healthz answers"

# Names and list sizes: the list is bounded by the name cap.
for i in $(seq 20); do post /api/v1/cases "$(case_doc "c['name'] = 'copy $i ' + 'n' * 150")" >/dev/null; done
bytes=$(curl -s "$base/api/v1/cases?limit=500" | wc -c)
[ "$bytes" -lt 2000000 ] || fail "the case list is $bytes bytes"
echo "ok  list of cases: $bytes bytes"

rss
curl -sf "$base/healthz" >/dev/null || fail "the server is down"
echo "probe suite passed; peak RSS $((peak / 1024)) MB (bound $((RSS_BOUND_KB / 1024)) MB)"
