#!/usr/bin/env bash
# Instructions a solve executes, counted by valgrind's callgrind (a count, unlike a time, is the
# same on every run of the same binary, whatever else the machine does): each case runs
# `reassembly solve ... --repeat N` twice, with N = A and N = B, and the difference divided by
# B - A is one solve without the process start-up. Usage: bash tests/benches/instructions.sh
# (needs valgrind; builds the release binary). callgrind's files stay in target/callgrind/, one
# per case and N (`callgrind_annotate target/callgrind/table2_q.6000` splits a count by function).
# Honours CARGO_TARGET_DIR, so that a build with other flags can be counted beside the default
# one: `RUSTFLAGS="-C target-cpu=x86-64-v3" CARGO_TARGET_DIR=target/v3 bash tests/benches/instructions.sh`.
set -euo pipefail
repo=$(cd "$(dirname "$0")/../.." && pwd)
target=${CARGO_TARGET_DIR:-$repo/target}
case $target in /*) ;; *) target="$repo/$target" ;; esac
export CARGO_TARGET_DIR=$target
cargo build --release --locked --bin reassembly --manifest-path "$repo/Cargo.toml" >&2
bin="$target/release/reassembly"
out="$target/callgrind"
mkdir -p "$out"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin" generate --loops 1000 --kind chain > "$tmp/chain1000.yaml"
chain_sets=()
for k in $(seq 1 1000); do chain_sets+=(--set "S23_$k.s_parent=0,-10,0"); done

count() { # file name, repeats, then the solve arguments
  local name=$1 n=$2
  shift 2
  valgrind --tool=callgrind --callgrind-out-file="$out/$name.$n" "$bin" solve --json --repeat "$n" "$@" 2>&1 >/dev/null \
    | awk '/Collected/ {print $4}'
}

per_solve() { # name, A, B, then the solve arguments
  local name=$1 a=$2 b=$3
  shift 3
  local ia ib file
  file=$(echo "$name" | sed 's/ (.*//; s/[^A-Za-z0-9,]/_/g')
  ia=$(count "$file" "$a" "$@")
  ib=$(count "$file" "$b" "$@")
  printf '%-40s %10d\n' "$name" $(( (ib - ia) / (b - a) ))
}

t2=(--set S23.s_parent=0,-10,0)
t3=(--set R43.frame_parent=0,0,1,0,-1,0,1,0,0)
printf '%-40s %10s\n' case "instructions a solve"
per_solve "table2/q" 1000 6000 "${t2[@]}" --free q
per_solve "table2/s" 1000 6000 "${t2[@]}" --free s
per_solve "table2/q,s" 1000 6000 "${t2[@]}" --free q,s
per_solve "table3/q (matrix reading)" 200 1200 "${t3[@]}" --free q
per_solve "initial assembly" 1000 6000
per_solve "scale/chain 1000 loops" 2 7 --config "$tmp/chain1000.yaml" "${chain_sets[@]}" --free q --tolerance 3.2e-9

# The same change solved in the bench binary (`cargo bench --bench solve`): the library's
# `solve_in_place` and the hand-written yardstick of tests/benches/handwritten.rs, each counted
# only inside its own function (callgrind's --toggle-collect) during one second of criterion's
# --profile-time, and divided by the calls made from criterion's loop: instructions a call,
# whatever the machine's speed.
bench=$(cargo bench --locked --bench solve --no-run --manifest-path "$repo/Cargo.toml" 2>&1 \
  | sed -n 's/.*Executable .*(\(.*\)).*/\1/p' | tail -1)
case $bench in /*) ;; *) bench="$repo/$bench" ;; esac
per_call() { # name, bench regex, function pattern, function name in the output
  local name=$1 regex=$2 pattern=$3 fn=$4 file
  file="$out/bench_$(echo "$name" | sed 's/[^A-Za-z0-9,]/_/g')"
  valgrind --tool=callgrind --toggle-collect="$pattern" --callgrind-out-file="$file" \
    "$bench" --bench --profile-time 1 "$regex" >/dev/null 2>&1
  # Names are written once, then referred to by their number alone. Each call site's line
  # after `calls=N` carries the instructions of those N calls; the site with the most calls is
  # criterion's loop (the set-up's solves, made once, are other sites).
  awk -v fn="$fn" -v label="$name" '
    /^c?fn=\(/ {
      match($0, /\([0-9]+\)/); id = substr($0, RSTART, RLENGTH); rest = substr($0, RSTART + RLENGTH + 1)
      if (rest != "") names[id] = rest
      if ($0 ~ /^fn=/) caller = id
      if ($0 ~ /^cfn=/) pending = index(names[id], fn) > 0
      next
    }
    /^calls=/ { if (pending) { split($0, a, /[= ]/); n = a[2]; cost_next = 1 }; pending = 0; next }
    cost_next { site = caller SUBSEP NR; calls[site] = n; cost[site] = $NF; cost_next = 0 }
    END {
      for (s in calls) if (calls[s] > best) { best = calls[s]; per = cost[s] / calls[s] }
      if (best > 0) printf "%-40s %10d\n", label, per; else print label ": no calls counted"
    }' "$file"
}
per_call "table2/q, bench: solve_in_place" '^table2/q$' '*solver*solve_in_place*' 'solver::solve_in_place'
per_call "table2/q, bench: hand-written" '^table2/q hand-written' '*handwritten*FourBar*solve*' 'FourBar::solve'
