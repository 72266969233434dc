#!/usr/bin/env bash
# The whole test suite, with all set-up, on a fresh machine (this is what .ci/run calls).
#  0. rustfmt and clippy (every warning an error), also with the collision-tape feature;
#  1. the workspace's tests in release (they simulate a lot), including the replay goldens,
#     the debug-vs-release determinism check, the C client and the header check;
#  2. the kernel's own tests again in debug (integer-overflow checks on);
#  3. the collision tape's own test (in the bench crate), and its floor example builds;
#  4. the no_std proof: a no_std binary that links the kernel and steps an episode;
#  5. the Python (PettingZoo) environment over the C ABI, pip-installed into the two
#     virtualenvs it creates (newest clients; oldest PettingZoo), and the episode player
#     (`turncoat view`) in Debian's Chromium, headless, installed here when missing.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== format and lints"
cargo fmt --all -- --check
cargo clippy --workspace --all-targets -- -D warnings
cargo clippy -p turncoat-kernel -p turncoat-benches --features collision-tape --all-targets -- -D warnings

echo "== workspace tests (release)"
cargo test --workspace --release

echo "== kernel tests (debug, overflow checks)"
cargo test -p turncoat-kernel

echo "== collision tape (the push-apart pass's measuring instrument, benches/src/collision_tape.rs)"
cargo test -p turncoat-benches --release --features collision-tape --lib collision_tape::
cargo build --release -p turncoat-benches --features collision-tape --example collision_floor

echo "== no_std proof"
(cd tests/nostd-proof && cargo build --release && ./target/release/turncoat-nostd-proof)
echo "no_std proof: episode stepped in a no_std binary"

echo "== python environment"
# The player's browser tests (ffi/python/tests/test_view.py) drive the system Chromium; the
# package is Debian's (no browser download).
if [ ! -x /usr/bin/chromium ]; then
    echo "== installing Debian's chromium"
    apt-get update
    DEBIAN_FRONTEND=noninteractive apt-get install -y chromium
fi
bash ffi/python/run_tests.sh
