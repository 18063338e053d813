#!/usr/bin/env bash
# The whole test suite, from a fresh machine: installs what the tests need, then runs
# every test (unit, integration, doc).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo-nextest >/dev/null 2>&1; then
    echo "== installing cargo-nextest"
    cargo install --locked cargo-nextest
fi

# sox and espeak-ng make the tones and the speech of tests/notes_cli.rs.
missing=()
command -v sox >/dev/null 2>&1 || missing+=(sox)
command -v espeak-ng >/dev/null 2>&1 || missing+=(espeak-ng)
if [ ${#missing[@]} -gt 0 ]; then
    echo "== installing ${missing[*]}"
    sudo_=""
    [ "$(id -u)" -eq 0 ] || sudo_="sudo"
    $sudo_ apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_ apt-get install -y -qq "${missing[@]}"
fi

echo "== building"
cargo build --all-targets --locked

echo "== tests"
cargo nextest run --locked --no-fail-fast
echo "== doc tests"
cargo test --doc --locked

# The ROS 2 peers (rclpy, fountain_msgs) against the built binaries.
echo "== peers"
bash tests/peers/setup_env.sh
# shellcheck disable=SC1091
. target/peers-env.sh
python -m pytest -q -s tests/peers
