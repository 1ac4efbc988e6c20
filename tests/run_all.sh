#!/usr/bin/env bash
# Every test of the project: the Rust suite (no DDS graph needed; the robot files it reads are
# installed from PyPI first), then the ROS 2 suite, which
# runs the node against rclpy (Jazzy, Fast DDS) from PyPI wheels over real DDS.
set -euo pipefail
cd "$(dirname "$0")/.."
# The robot files of the import tests, from the package that ships them (example-robot-data).
REASSEMBLY_ROBOTS=$(bash tests/robots/setup.sh)
export REASSEMBLY_ROBOTS
# The code's form: rustfmt (rustfmt.toml) and clippy without a warning, every target.
cargo fmt --check
cargo clippy --locked --all-targets -- -D warnings
cargo test --locked
# The library alone (default-features = false: no DDS, no command line), and its API
# documentation without a warning (the crate example runs as a doctest above).
cargo test --locked --no-default-features
RUSTDOCFLAGS="-D warnings" cargo doc --locked --no-deps
# The patched RustDDS (vendor/README.md): its own unit tests, the fix's among them.
CARGO_TARGET_DIR=target/rustdds cargo test --locked --manifest-path vendor/rustdds/Cargo.toml --lib
# The vendored crates are crates.io's plus vendor/patches/, exactly (downloads the published
# crates once).
bash vendor/check.sh
# The patched ros2-client likewise, against the patched RustDDS as the node builds it: on a copy
# (its manifest and lock file stay as published; the copy's lock takes the path of vendor/rustdds).
rm -rf target/ros2-client-src && mkdir -p target/ros2-client-src
tar -C vendor/ros2-client --exclude=./target -cf - . | tar -C target/ros2-client-src -xf -
printf '\n[workspace]\n' >> target/ros2-client-src/Cargo.toml  # a workspace of its own, not ours
CARGO_TARGET_DIR=target/ros2-client cargo test --manifest-path target/ros2-client-src/Cargo.toml --lib \
  --config "patch.crates-io.rustdds.path='$PWD/vendor/rustdds'"
# The benchmarks are not run here (they are measurements, not tests), but they must build.
cargo build --locked --benches
bash tests/ros/run.sh
