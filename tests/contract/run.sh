#!/usr/bin/env bash
# Contract test: schemathesis (PyPI) against a running `catapult serve` on a free
# loopback port with a temporary database. Checks: not_a_server_error,
# status_code_conformance, content_type_conformance, response_schema_conformance.
# Usage: tests/contract/run.sh [path/to/catapult]   (default: builds target/release)
set -euo pipefail
cd "$(dirname "$0")/../.."

if ! command -v schemathesis >/dev/null 2>&1 && ! python3 -m schemathesis.cli --version >/dev/null 2>&1; then
    python3 -m pip install --quiet 'schemathesis>=3.30,<4'
fi
ST=(schemathesis)
command -v schemathesis >/dev/null 2>&1 || ST=(python3 -m schemathesis.cli)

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

"${ST[@]}" run openapi.yaml \
    --base-url "http://127.0.0.1:$PORT" \
    --checks not_a_server_error,status_code_conformance,content_type_conformance,response_schema_conformance \
    --exclude-path /api/v1/events \
    --hypothesis-max-examples "${CONTRACT_MAX_EXAMPLES:-30}" \
    --hypothesis-derandomize \
    --request-timeout 20000
echo "contract: schemathesis passed"
