#!/usr/bin/env bash
# The module graph of src/, from the paths the code names (`crate::x`, `super::x`), and
# its cycles: between top-level modules, and between the files of one module folder.
# Prints the edges with --edges; exits 1 when there is a cycle.
set -u
cd "${SRC:-$(dirname "$0")/../src}"
show=${1:-}
status=0

# A module's name from a file path: src/http/jobs.rs → http, src/main.rs → main.
top() { local p=${1#./}; p=${p%%/*}; echo "${p%.rs}"; }

check() { # $1: what, stdin: "from to" edges
  local edges; edges=$(sort -u)
  [ "$show" = --edges ] && printf '%s\n' "$edges" | sed "s|^|$1: |"
  local loops
  loops=$(printf '%s\n' "$edges" | tsort 2>&1 >/dev/null || true)
  if [ -n "$loops" ]; then
    echo "a cycle among $1:"
    printf '%s\n' "$loops" | grep -v 'input contains a loop' | sed 's|^tsort: |  |'
    status=1
  fi
}

# Top level: every `crate::x` a module's files name (comments included: a doc link is a
# dependency of the reader too). lib.rs only declares the modules; main.rs and the CLI
# name the library as `catapult::`, and nothing names them.
for f in $(find . -name '*.rs' ! -name lib.rs); do
  from=$(top "$f")
  grep -oE 'crate::[a-z_]+' "$f" | sed 's/crate:://' | while read -r to; do
    [ "$to" != "$from" ] && echo "$from $to"
  done
done > /tmp/layers.$$
check "top-level modules" < /tmp/layers.$$

# Inside a folder: a file's `super::x` and `crate::<folder>::x` (x a sibling file).
for dir in $(find . -mindepth 1 -maxdepth 1 -type d); do
  d=${dir#./}
  for f in "$d"/*.rs; do
    from=$(basename "$f" .rs)
    [ "$from" = mod ] && continue
    grep -oE "(super|crate::$d)::[a-z_]+" "$f" | sed -E "s/^(super|crate::$d):://" | while read -r to; do
      [ -f "$d/$to.rs" ] || [ -d "$d/$to" ] || continue
      [ "$to" != "$from" ] && echo "$from $to"
    done
  done > /tmp/layers.$$
  check "the files of $d/" < /tmp/layers.$$
done
rm -f /tmp/layers.$$
[ $status = 0 ] && echo "no cycles"
exit $status
