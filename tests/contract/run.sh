#!/usr/bin/env bash
# Contract test: schemathesis (PyPI) against a running `catapult serve` on a free
# loopback port with a temporary database. Checks: not_a_server_error,
# status_code_conformance, content_type_conformance, response_schema_conformance.
# Usage: tests/contract/run.sh [path/to/catapult]   (default: builds target/release)
set -euo pipefail
cd "$(dirname "$0")/../.."

if ! schemathesis --version 2>/dev/null | grep -q ' 4\.'; then
    python3 -m pip install --quiet 'schemathesis>=4,<5'
fi

BIN="${1:-}"
if [[ -z "$BIN" ]]; then
    cargo build --release --quiet
    BIN="${CARGO_TARGET_DIR:-target}/release/catapult"
fi

TMP="$(mktemp -d)"
PORT="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1]); s.close()')"
"$BIN" serve --bind "127.0.0.1:$PORT" --database "$TMP/contract.db" --workers 2 \
    --max-t-end 2 --max-study-evaluations 20 >"$TMP/stdout" 2>"$TMP/stderr" &
SERVER=$!
cleanup() { kill -TERM "$SERVER" 2>/dev/null || true; wait "$SERVER" 2>/dev/null || true; rm -rf "$TMP"; }
trap cleanup EXIT

for _ in $(seq 1 100); do
    curl -fsS "http://127.0.0.1:$PORT/healthz" >/dev/null 2>&1 && break
    sleep 0.1
done

schemathesis run openapi.yaml \
    --url "http://127.0.0.1:$PORT" \
    --checks not_a_server_error,status_code_conformance,content_type_conformance,response_schema_conformance \
    --exclude-path /api/v1/events \
    --max-examples "${CONTRACT_MAX_EXAMPLES:-30}" \
    --seed 1 \
    --request-timeout 20
echo "contract: schemathesis passed"
