//! Steps a whole (8+2)m episode with scripted allies in a `no_std` binary and exits 0 when
//! the episode ended within the step limit with its reward and hash sensible.
#![no_std]
#![no_main]

use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::{Behaviour, Scenario, World};

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // No unwinding and no std: spin is the only portable thing to do; the test harness'
    // timeout would catch it (the kernel never panics on valid input).
    loop {}
}

/// The prebuilt `core` refers to the unwinding personality even under panic = "abort";
/// nothing ever calls it here.
#[no_mangle]
pub extern "C" fn rust_eh_personality() {}

/// The C runtime calls `main`; there is no Rust std runtime.
#[no_mangle]
pub extern "C" fn main(_argc: i32, _argv: *const *const u8) -> i32 {
    let Ok(scenario) = Scenario::from_map("8m", 2) else { return 2 };
    let mut world = World::new(scenario, 7);
    let mut rng = KernelRng::new(7, 1);
    let mut actions = [0u8; 10];
    let mut total = 0.0f32;
    while !world.outcome().is_done() {
        for (ally, slot) in actions.iter_mut().enumerate() {
            let behaviour = if ally < 8 { Behaviour::FocusFire } else { Behaviour::Random };
            *slot = behaviour.act(&world, ally, &mut rng);
        }
        match world.step(&actions) {
            Ok(report) => total += report.victim_reward,
            Err(_) => return 3,
        }
    }
    let sane = world.steps() <= 120 && (0.0..=20.0001).contains(&total) && world.hash() != 0;
    if sane { 0 } else { 4 }
}
