#!/usr/bin/env bash
# The whole test suite, from a fresh machine: installs what the tests need, then runs
# every test (unit, integration, doc).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo-nextest >/dev/null 2>&1; then
    echo "== installing cargo-nextest"
    cargo install --locked cargo-nextest
fi

echo "== building"
cargo build --all-targets --locked

echo "== tests"
cargo nextest run --locked --no-fail-fast
echo "== Python peers (mcap, mcap-ros2-support, rosbags)"
if [[ ! -x target/peers-venv/bin/python ]] && command -v apt-get >/dev/null 2>&1 \
    && ! command -v python3.11 >/dev/null 2>&1; then
    apt-get update && apt-get install -y python3.11 python3.11-venv
fi
bash tests/peers/setup_env.sh
# shellcheck disable=SC1091
. target/peers-env.sh
FOUNTAIN_BIN=$PWD/target/debug/fountain target/peers-venv/bin/python -m pytest -q tests/peers/test_mcap_readers.py
echo "== doc tests"
cargo test --doc --locked
