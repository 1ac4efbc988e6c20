#!/usr/bin/env bash
# Every test of the project: the Rust suite (no DDS graph needed), then the ROS 2 suite, which
# runs the node against rclpy (Jazzy, Fast DDS) from PyPI wheels over real DDS.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --locked
# The benchmarks are not run here (they are measurements, not tests), but they must build.
cargo build --locked --benches
bash tests/ros/run.sh
