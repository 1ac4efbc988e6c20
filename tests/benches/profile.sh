#!/usr/bin/env bash
# Where a bench's time goes: samples the bench binary of `cargo bench --bench solve` with
# `perf record -e cpu-clock` (a timer, so it works on VMs without hardware counters) while
# criterion runs one bench for a few seconds (--profile-time), then prints the machine
# (`lscpu`) and each function's share of the samples. A time profile, unlike
# instructions.sh's counts: it shows where a solve waits (a division, a square root), and it
# moves with the machine. Usage: bash tests/benches/profile.sh [BENCH_REGEX] [SECONDS]
# (default "^table2/q$", 5; needs perf, from Debian's linux-perf). BENCH=path profiles another
# build of the bench binary (one of an older commit, say) instead of building this one.
set -euo pipefail
repo=$(cd "$(dirname "$0")/../.." && pwd)
regex=${1:-^table2/q\$}
seconds=${2:-5}
bench=${BENCH:-}
if [ -z "$bench" ]; then
  bench=$(cargo bench --locked --bench solve --no-run --manifest-path "$repo/Cargo.toml" 2>&1 \
    | sed -n 's/.*Executable .*(\(.*\)).*/\1/p' | tail -1)
  case $bench in /*) ;; *) bench="$repo/$bench" ;; esac
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
lscpu | grep -E '^(Model name|Core\(s\) per socket|L1d cache|L2 cache|L3 cache):' || true
perf record -q -e cpu-clock -F 20000 -o "$tmp/perf.data" "$bench" --bench --profile-time "$seconds" "$regex" >/dev/null 2>&1
perf report -i "$tmp/perf.data" --no-children --stdio --sort symbol 2>/dev/null | grep -E '^ +[0-9]' | sed 's/[ -]*$//' | head -15
