#!/usr/bin/env bash
# The node's load benchmark: the round trip of ~/reassemble against a trivial rclpy
# service, start-up time and resident memory, measured by tests/benches/node_load.rs (a
# ros2-client client). A benchmark, not a test: run it by hand, it is not part of the CI suite.
#   usage: bash tests/ros/load.sh [--calls N] [--requests N]
set -euo pipefail
repo=$(cd "$(dirname "$0")/../.." && pwd)
work=${REASSEMBLY_ROS_WORK:-$repo/target/ros}
bash "$repo/tests/ros/setup.sh" "$work"
# shellcheck disable=SC1091
source "$work/env.sh"
cargo build --locked --release --bin reassembly --manifest-path "$repo/Cargo.toml"
domain=$(( (RANDOM % 97) + 120 ))
ROS_DOMAIN_ID=$domain "$PY" "$repo/tests/ros/trivial_service.py" /trivial/reassemble &
trivial=$!
trap 'kill -INT $trivial 2>/dev/null || true; wait $trivial 2>/dev/null || true' EXIT
cargo bench --locked --manifest-path "$repo/Cargo.toml" --bench node_load -- \
  --node "$repo/target/release/reassembly" --trivial /trivial/reassemble --domain "$domain" "$@"
