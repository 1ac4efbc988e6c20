#!/usr/bin/env bash
# The robot files the import tests read, from the package that ships them: example-robot-data
# (PyPI; Agility Robotics' Cassie in SDFormat among them), installed once into target/robots.
# Prints the folder of its robots/ (REASSEMBLY_ROBOTS for the tests).
#   usage: tests/robots/setup.sh [WORK_DIR]
set -euo pipefail
repo=$(cd "$(dirname "$0")/../.." && pwd)
work=${1:-$repo/target/robots}
version=6.0.0
dir="$work/example-robot-data-$version"
robots="$dir/cmeel.prefix/share/example-robot-data/robots"
if [ ! -d "$robots/cassie_description" ]; then
  mkdir -p "$work"
  python3 -m pip install -q --disable-pip-version-check --no-deps --target "$dir" "example-robot-data==$version" >&2
fi
echo "$robots"
