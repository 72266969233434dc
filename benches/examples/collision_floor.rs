//! How fast could the env step be with a faster push-apart pass? The `env_step/(8+2)m` bench's
//! loop (random actions from the previous masks, the step, every observation, the state and
//! every mask), run four ways on the same episodes:
//!
//! - **record**: the normal pass, each push written to a tape (`src/collision_tape.rs`);
//! - **normal**: the normal pass (the kernel's own `World::step`, no probe);
//! - **pushes from tape**: every pair still tested, each push read instead of computed;
//! - **pass from tape**: no pair tested, each pass applies its taped pushes.
//!
//! The replays give the same bits (checked: every episode's final world hash), so their times
//! are what the step costs with a free push computation, or with a free pass (a perfect
//! broadphase and free pushes). It also measures one push's latency in a dependent chain and
//! the longest chain of dependent pushes per pass (pairs run in index order; a push needs both
//! units' positions after their earlier pushes), whose product is a latency floor of the
//! pass as DESIGN section 3 (`docs/DESIGN.md`) defines it.
//!
//! ```sh
//! cargo run --release -p turncoat-benches --features collision-tape --example collision_floor -- [STEPS] [MAP] [TRAITORS] [ROUNDS]
//! ```

use std::hint::black_box;
use std::time::Instant;

use turncoat_benches::collision_tape::{Tape, TapeMode};
use turncoat_benches::RandomPlay;
use turncoat_kernel::capacity::MAX_UNITS;
use turncoat_kernel::sim::consts::{COLLISION_PASSES, TICKS_PER_STEP};
use turncoat_kernel::{overlap_push_checked, Scenario};

const USAGE: &str = "usage: collision_floor [STEPS=20000] [MAP=8m] [TRAITORS=2] [ROUNDS=7]";

struct Args {
    steps: u64,
    map: String,
    traitors: usize,
    rounds: usize,
}

fn parse_args() -> Result<Args, String> {
    let mut args = std::env::args().skip(1);
    let number = |arg: Option<String>, default: u64, what: &str| {
        arg.map_or(Ok(default), |s| s.parse::<u64>().map_err(|e| format!("{what} {s:?}: {e}")))
    };
    let first = args.next();
    if first.as_deref() == Some("--help") {
        println!("{USAGE}");
        std::process::exit(0);
    }
    let steps = number(first, 20_000, "steps")?;
    let map = args.next().unwrap_or_else(|| "8m".into());
    let traitors = number(args.next(), 2, "traitors")? as usize;
    let rounds = number(args.next(), 7, "rounds")?.max(1) as usize;
    Ok(Args { steps, map, traitors, rounds })
}

/// The bench's loop for `steps` steps, through `tape` in mode `mode` (the kernel's own step
/// when `mode` is off): (µs per step, a digest of every episode's final world hash).
fn run(scenario: Scenario, steps: u64, tape: &mut Tape, mode: TapeMode) -> (f64, u64) {
    tape.start(mode);
    let mut play = RandomPlay::new(scenario);
    let mut digest = 0u64;
    let start = Instant::now();
    for _ in 0..steps {
        let finished = |world: &turncoat_kernel::World| digest = digest.rotate_left(7) ^ world.hash();
        black_box(match mode {
            TapeMode::Off => play.step_noting_episodes(finished),
            _ => play.step_with_probe(tape, finished),
        });
    }
    let micros = start.elapsed().as_secs_f64() * 1e6 / steps as f64;
    (micros, digest.rotate_left(7) ^ play.world().hash())
}

/// Pushes per pass and the mean, over passes, of the longest chain of dependent pushes.
fn chain_statistics(tape: &Tape) -> (f64, f64, usize) {
    let (mut passes, mut pushes, mut chain_total) = (0usize, 0usize, 0usize);
    let mut depth = [0usize; MAX_UNITS];
    for index in 0..tape.position() {
        match tape.entry(index) {
            Some(push) => {
                let (p, q) = (usize::from(push.p), usize::from(push.q));
                let after = depth[p].max(depth[q]) + 1;
                (depth[p], depth[q]) = (after, after);
                pushes += 1;
            }
            None => {
                chain_total += depth.iter().copied().max().unwrap_or(0);
                depth = [0; MAX_UNITS];
                passes += 1;
            }
        }
    }
    let per_pass = |n: usize| n as f64 / passes.max(1) as f64;
    (per_pass(pushes), per_pass(chain_total), passes)
}

/// Nanoseconds per push when each push's offset depends on the previous push's result.
fn push_latency_ns() -> f64 {
    let rounds = 5_000_000u32;
    (0..5)
        .map(|_| {
            let (mut dx, dy) = (black_box(20_000i32), black_box(9_000i32));
            let start = Instant::now();
            for _ in 0..rounds {
                let (push_x, _) = overlap_push_checked(dx, dy).expect("in range");
                // Keeps dx in (15000, 31384): inside the overlap range, dependent on the push.
                dx = 15_000 + ((dx + push_x) & 0x3fff);
            }
            black_box(dx);
            start.elapsed().as_secs_f64() * 1e9 / f64::from(rounds)
        })
        .fold(f64::MAX, f64::min)
}

fn main() {
    let args = match parse_args() {
        Ok(args) => args,
        Err(message) => {
            eprintln!("{message}\n{USAGE}");
            std::process::exit(2);
        }
    };
    let scenario = match Scenario::from_map(&args.map, args.traitors) {
        Ok(scenario) => scenario,
        Err(error) => {
            eprintln!("scenario {} with {} traitors: {error}", args.map, args.traitors);
            std::process::exit(2);
        }
    };
    let mut tape = Tape::new();
    let (_, recorded) = run(scenario, args.steps, &mut tape, TapeMode::Record);
    let (pushes, chain, passes) = chain_statistics(&tape);
    let modes = [TapeMode::Off, TapeMode::PushesFromTape, TapeMode::PassFromTape];
    let mut best = [f64::MAX; 3];
    for _ in 0..args.rounds {
        for (slot, &mode) in best.iter_mut().zip(&modes) {
            let (micros, digest) = run(scenario, args.steps, &mut tape, mode);
            assert_eq!(digest, recorded, "{mode:?} changed the episodes");
            *slot = slot.min(micros);
        }
    }
    let latency = push_latency_ns();
    // One pass per tick (COLLISION_PASSES), TICKS_PER_STEP ticks a step, fewer in a step that ends early.
    let passes_per_step = passes as f64 / args.steps.max(1) as f64;
    debug_assert!(passes_per_step <= f64::from(TICKS_PER_STEP) * COLLISION_PASSES as f64);
    println!(
        "{} with {} traitors, {} steps, min over {} rounds (same episodes in every mode):",
        args.map, args.traitors, args.steps, args.rounds
    );
    println!("| pass | µs per env step |");
    println!("|---|---|");
    println!("| normal | {:.3} |", best[0]);
    println!("| pushes read from the tape (pairs still tested) | {:.3} |", best[1]);
    println!("| whole pass read from the tape (no pair tested) | {:.3} |", best[2]);
    println!("pushes per pass {pushes:.2}; longest chain of dependent pushes per pass {chain:.2}; passes per step {passes_per_step:.2}");
    println!(
        "one push in a dependent chain: {latency:.1} ns, so the chains alone take {:.3} µs per step",
        chain * latency * passes_per_step / 1000.0
    );
}
