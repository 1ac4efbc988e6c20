#!/usr/bin/env bash
# Mutation testing of a change: cargo-mutants on the lines of src/ changed since BASE (default
# origin/main, else the previous commit), run against the whole Rust suite. Not part of the test
# command (after a first build of some minutes, about 15 s a mutant, 8 s with -j 2 on two cores);
# run it before calling a change done.
# A mutant that survives ("missed") is a behaviour no test states: add the test, or list it with
# its reason in tests/MUTANTS.md if it is equivalent.
#   usage: tests/mutants.sh [BASE] [extra cargo-mutants options, e.g. -f src/solver/mod.rs -j 2]
# Needs cargo-mutants (`cargo install --locked cargo-mutants`). Results in target/mutants/.
set -euo pipefail
cd "$(dirname "$0")/.."
base=${1:-}
if [ -z "$base" ]; then
  base=$(git rev-parse --verify -q origin/main || git rev-parse HEAD~1)
else
  shift
fi
command -v cargo-mutants >/dev/null || { echo "error: cargo-mutants is not installed (cargo install --locked cargo-mutants)" >&2; exit 2; }
REASSEMBLY_ROBOTS=${REASSEMBLY_ROBOTS:-$(bash tests/robots/setup.sh)}
export REASSEMBLY_ROBOTS
# The mutants' builds (in cargo-mutants' copies of the tree, with targets of their own) without
# debug information: a mutant's build takes about a third of the time, mostly linking.
export CARGO_PROFILE_DEV_DEBUG=${CARGO_PROFILE_DEV_DEBUG:-0}
mkdir -p target/mutants
diff=target/mutants/change.diff
git diff "$base" -- src > "$diff"
if [ ! -s "$diff" ]; then
  echo "no change to src/ since $base"
  exit 0
fi
status=0
cargo mutants --in-diff "$diff" --timeout 60 -o target/mutants "$@" || status=$?
echo "missed (add a test, or list as equivalent in tests/MUTANTS.md):"
cat target/mutants/mutants.out/missed.txt 2>/dev/null || true
exit $status
