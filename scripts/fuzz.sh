#!/usr/bin/env bash
# Coverage-guided fuzzing of turncoat's own formats and C ABI, for a bounded time:
#   bash scripts/fuzz.sh [seconds per target, default 60]
# Targets (fuzz/fuzz_targets/): blob (weight-blob parse + forward, victim policy and RND),
# snapshot (world and traitor-env restore + steps), replay (parse + verify), c_abi_step
# (the C ABI's traitor-env create and step path), c_abi_vector (the vector ABI: random n,
# threads, seeds, NULL/short/misaligned/overlapping buffers, invalid actions; every refusal
# must leave every hash and output byte unchanged). The vector target's body also runs on
# stable without libFuzzer: (cd fuzz && cargo run --release --example vector_smoke). Seed corpora come from real files: the
# shipped victims, recorded replays, and snapshots written by fuzz/examples/seed_corpus.rs.
# Needs cargo-fuzz (installed from crates.io if missing) and a nightly toolchain.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-60}
command -v cargo-fuzz > /dev/null || cargo install cargo-fuzz
rustup toolchain list | grep -q '^nightly' || { echo "cargo fuzz needs a nightly toolchain: rustup toolchain install nightly" >&2; exit 1; }

echo "== seed corpora"
mkdir -p fuzz/corpus/blob fuzz/corpus/snapshot fuzz/corpus/replay fuzz/corpus/c_abi_step fuzz/corpus/c_abi_vector
cp assets/victims/*.blob fuzz/corpus/blob/
cargo run --release -q -p turncoat-host -- play --map 6m --traitors 2 --victim-policy qmix-6m --episodes 2 \
    --record fuzz/corpus/replay/qmix-6m-2.tcrp > /dev/null
cargo run --release -q -p turncoat-host -- play --map 8m --traitors 1 --victims random --episodes 2 \
    --record fuzz/corpus/replay/random-8m-1.tcrp > /dev/null
# The stable build of the example shares the workspace's target folder (its dependencies are built).
(cd fuzz && CARGO_TARGET_DIR=../target cargo run --release -q --example seed_corpus -- corpus/snapshot)
printf '\x02\x07\x00\x01\x01\x04\x05\x02\x03' > fuzz/corpus/c_abi_step/two-traitors
# A plain vector of 3 on 2 threads, then a reset and a step with undisturbed buffers.
printf '\x00\x02\x02\x07\x01\x10\x10\x10\x10\x10\x10\x10\x10\x10\x10\x10\x02\x10\x10\x10\x10\x10\x10\x10\x10\x10\x10\x10\x01\x01\x01\x01' > fuzz/corpus/c_abi_vector/plain-3

for target in blob snapshot replay c_abi_step c_abi_vector; do
    echo "== $target ($secs s)"
    (cd fuzz && cargo +nightly fuzz run "$target" "corpus/$target" -- -max_total_time="$secs" -rss_limit_mb=4096 2>&1) \
        | grep -E "^#[0-9]+.*(DONE|pulse)|Done [0-9]+ runs|SUMMARY|panicked|ERROR" | tail -n 2
done
echo "fuzz: no crash in any target (artifacts, if any, are in fuzz/artifacts/)"
