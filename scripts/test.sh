#!/usr/bin/env bash
# Every test of the project, from a fresh machine: installs what the tests need when it is
# missing (Debian's chromium and Node.js for the browser test, schemathesis for the API
# contract test), then runs the Rust test suite and the contract test.
set -euo pipefail
cd "$(dirname "$0")/.."

as_root() { if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi; }

missing=()
[ -x /usr/bin/chromium ] || missing+=(chromium)
command -v node >/dev/null 2>&1 || missing+=(nodejs)
command -v npm >/dev/null 2>&1 || missing+=(npm)
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing ${missing[*]} (Debian packages) for the browser test"
  as_root apt-get update -qq
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
if [ -f tests/browser/package.json ] && [ ! -d tests/browser/node_modules ]; then
  (cd tests/browser && npm ci --no-audit --no-fund)
fi
if [ -f tests/contract/run.sh ] && ! command -v schemathesis >/dev/null 2>&1; then
  python3 -m pip install --quiet schemathesis
fi

# The house rules: no import cycle between modules, no source file over 700 lines.
python3 scripts/import-cycles.py >/dev/null || { python3 scripts/import-cycles.py | grep CYCLE; exit 1; }
long=$(find src tests web/js -name node_modules -prune -o \( -name '*.rs' -o -name '*.js' -o -name '*.mjs' \) -print \
  | xargs wc -l | awk '$2 != "total" && $1 > 700')
if [ -n "$long" ]; then echo "source files over 700 lines:"; echo "$long"; exit 1; fi

# A throw-away PostgreSQL cluster (Debian's postgresql, installed when missing) for the
# PostgreSQL tests (tests/service/service_postgres.rs), stopped and deleted on exit. A
# CATAPULT_TEST_PG_URL given by the caller is used as it is.
if [ -z "${CATAPULT_TEST_PG_URL:-}" ]; then
  eval "$(bash scripts/pg-cluster.sh start)"
  trap 'bash scripts/pg-cluster.sh stop "$CATAPULT_TEST_PG_DIR"' EXIT
fi
export CATAPULT_TEST_PG_URL

if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --lib --bins --tests --no-fail-fast
else
  cargo test --lib --bins --tests --no-fail-fast
fi
# The contract test serves the binary the test run just built (no extra release build).
bash tests/contract/run.sh "${CARGO_TARGET_DIR:-target}/debug/catapult"
# The probe suite of issue 18 against the real server (bounded work, output, connections).
bash tests/probe/run.sh "${CARGO_TARGET_DIR:-target}/debug/catapult"
