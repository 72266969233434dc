//! The `c_abi_vector` fuzz target's body on seeded random inputs, on the stable toolchain
//! and without libFuzzer: `cargo run --release --example vector_smoke -- [inputs] [seed]`
//! from `fuzz/` (what `scripts/fuzz.sh` cannot run without nightly still runs here). Each
//! input is 16-400 random bytes; a failed check panics with the input's index and seed.

#[path = "../fuzz_targets/c_abi_vector_body.rs"]
mod body;

use turncoat_kernel::rng::KernelRng;

fn main() {
    let mut args = std::env::args().skip(1);
    let inputs: u64 = args.next().map_or(2000, |a| a.parse().expect("inputs: a count"));
    let seed: u64 = args.next().map_or(1, |a| a.parse().expect("seed: a number"));
    let mut rng = KernelRng::new(seed, 31);
    for index in 0..inputs {
        let len = 16 + rng.below(385) as usize;
        let data: Vec<u8> = (0..len).map(|_| rng.below(256) as u8).collect();
        let run = std::panic::catch_unwind(|| body::run(&data));
        if run.is_err() {
            eprintln!("input {index} of seed {seed} failed: {data:?}");
            std::process::exit(1);
        }
    }
    println!("vector_smoke: {inputs} inputs (seed {seed}), every refusal changed nothing");
}
