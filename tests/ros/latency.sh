#!/usr/bin/env bash
# Completing joint states: the solve alone and the latency from joint_states_in to joint_states
# over DDS at 1 kHz, for the Bennett linkage and Cassie, measured by tests/benches/completion.rs
# (a ros2-client publisher and subscriber). A benchmark, not a test: run it by hand.
#   usage: bash tests/ros/latency.sh [--seconds N]
set -euo pipefail
repo=$(cd "$(dirname "$0")/../.." && pwd)
robots=${REASSEMBLY_ROBOTS:-$(bash "$repo/tests/robots/setup.sh")}
cargo build --locked --release --bin reassembly --manifest-path "$repo/Cargo.toml"
domain=$(( (RANDOM % 97) + 120 ))
cargo bench --locked --manifest-path "$repo/Cargo.toml" --bench completion -- \
  --node "$repo/target/release/reassembly" --robots "$robots" --domain "$domain" "$@"
