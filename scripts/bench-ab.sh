#!/usr/bin/env bash
# A/B of the lumped run's metrics-only rate between bench binaries, interleaved.
#
#   bash scripts/bench-ab.sh ROUNDS RUNS BIN...
#
# Each BIN is a `lumped` bench executable (`cargo bench --bench lumped --no-run` prints
# its path; copy it aside before building the other side). Every round runs each binary's
# `--profile --runs RUNS` loop once, in turn, so a shared machine's slow minutes fall on
# both sides; the script prints each binary's median, lowest and highest runs per CPU
# second over the rounds. BENCH_ARGS adds arguments to every run (say
# `BENCH_ARGS="--case examples/FILE.json"` for a case other than the reference).
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 ROUNDS RUNS BIN..." >&2
  exit 2
fi
rounds=$1
runs=$2
shift 2
declare -A rates
for _ in $(seq "$rounds"); do
  for bin in "$@"; do
    # shellcheck disable=SC2086 # BENCH_ARGS splits into its words
    rate=$("$bin" --profile --runs "$runs" ${BENCH_ARGS:-} | grep -o '[0-9]* runs per CPU second' | cut -d' ' -f1)
    rates[$bin]="${rates[$bin]:-} $rate"
  done
done
for bin in "$@"; do
  printf '%s: ' "$bin"
  # shellcheck disable=SC2086 # the rates split into one per line
  printf '%s\n' ${rates[$bin]} | sort -n | awk '{a[NR] = $1} END {
    printf "median %d, lowest %d, highest %d runs per CPU second (%d rounds)\n", a[int((NR + 1) / 2)], a[1], a[NR], NR }'
done
