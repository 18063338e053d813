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
echo "== doc tests"
cargo test --doc --locked

echo "== iceoryx2 peers (Python)"
bash tests/peers/setup_env.sh
( . target/peers-env.sh && python -m pytest -q tests/peers/test_iox2.py )
