#!/usr/bin/env bash
# Instructions a solve executes, counted by valgrind's callgrind (a count, unlike a time, is the
# same on every run of the same binary, whatever else the machine does): each case runs
# `reassembly solve ... --repeat N` twice, with N = A and N = B, and the difference divided by
# B - A is one solve without the process start-up. Usage: bash tests/benches/instructions.sh
# (needs valgrind; builds the release binary). callgrind's files stay in target/callgrind/, one
# per case and N (`callgrind_annotate target/callgrind/table2_q.6000` splits a count by function).
set -euo pipefail
repo=$(cd "$(dirname "$0")/../.." && pwd)
cargo build --release --locked --bin reassembly --manifest-path "$repo/Cargo.toml" >&2
bin="$repo/target/release/reassembly"
out="$repo/target/callgrind"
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
