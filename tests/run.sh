#!/usr/bin/env bash
# The whole test suite, from a fresh machine: installs what the tests need, then runs
# every test (unit, integration, doc, the vendored RustDDS's network tests, the peers).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo-nextest >/dev/null 2>&1; then
    echo "== installing cargo-nextest"
    cargo install --locked cargo-nextest
fi

# sox and espeak-ng make the tones and the speech of tests/notes_cli.rs (sox also the
# fake microphone's tone of tests/web); chromium and node run the web view's browser tests.
missing=()
command -v sox >/dev/null 2>&1 || missing+=(sox)
command -v espeak-ng >/dev/null 2>&1 || missing+=(espeak-ng)
command -v chromium >/dev/null 2>&1 || missing+=(chromium)
command -v npm >/dev/null 2>&1 || missing+=(nodejs npm)
if [ ${#missing[@]} -gt 0 ]; then
    echo "== installing ${missing[*]}"
    sudo_=""
    [ "$(id -u)" -eq 0 ] || sudo_="sudo"
    $sudo_ apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_ apt-get install -y -qq "${missing[@]}"
fi

echo "== building ($(df -h --output=avail . | tail -1 | tr -d ' ') free on the disk of $PWD)"
cargo build --all-targets --locked

echo "== tests"
# The fuzz harness (tests/fuzz.rs) and the soaks (tests/soak.rs, and with DDS peers
# tests/peers/test_soak_peers.py, FOUNTAIN_PEER_SOAK_STEPS) at their CI budgets; raise
# them for a long run.
export FOUNTAIN_FUZZ_CASES="${FOUNTAIN_FUZZ_CASES:-48}"
export FOUNTAIN_SOAK_STEPS="${FOUNTAIN_SOAK_STEPS:-2000}"
cargo nextest run --locked --no-fail-fast
echo "== doc tests"
cargo test --doc --locked
echo "== the web view in a real browser (Debian's headless chromium, playwright-core from npm)"
(cd tests/web && npm ci --no-audit --no-fund --loglevel=error)
(cd tests/web && FOUNTAIN_BIN="$PWD/../../target/debug/fountain" node --test web.test.mjs)
echo "== the vendored RustDDS's tests of its patches (vendor/README.md: the loopback pin, DATA_FRAG inline QoS, KeepLast depth, detached payloads)"
(cd vendor/rustdds && CARGO_TARGET_DIR=../../target/vendor-rustdds cargo test --locked --lib -- network:: data_frag writer_send_buffer detached)

echo "== peer tests (rclpy, iceoryx2, mcap readers)"
if ! command -v tcpdump >/dev/null 2>&1; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq tcpdump >/dev/null
fi
bash tests/peers/setup_env.sh
(
    . target/peers-env.sh
    FOUNTAIN_BIN="$PWD/target/debug/fountain" python -m pytest -q -s -p no:cacheprovider tests/peers
)

echo "== colcon workspace (the node and fountain_msgs built with colcon, the install layout, the launch files' command line)"
bash tests/colcon/test_workspace.sh
echo "== all passed ($(du -sh target | cut -f1) in target/, $(df -h --output=avail . | tail -1 | tr -d ' ') left on the disk)"
