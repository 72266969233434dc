//! Running work on a thread with a large stack.
//!
//! The kernel has no allocator, so its networks live inline: a `TraitorEnv` is about 400 KiB
//! (a kernel unit test bounds it) and a network `AgentPolicy` about 150 KiB. Unoptimised
//! builds copy such values through several frames, so building one traitor environment in
//! debug takes several MiB of stack, more than a default 2 MiB thread has. Release builds
//! need far less, but the command line and the tests must work in debug too.

/// Stack reserved for [`on_large_stack`]: only touched pages are committed, so a generous
/// reservation costs nothing.
pub const LARGE_STACK_BYTES: usize = 256 << 20;

/// Runs `work` on a scoped thread with [`LARGE_STACK_BYTES`] of stack and returns its
/// result; a panic in `work` is resumed in the caller.
pub fn on_large_stack<T: Send>(work: impl FnOnce() -> T + Send) -> T {
    std::thread::scope(|scope| {
        let worker = std::thread::Builder::new()
            .name("turncoat-large-stack".into())
            .stack_size(LARGE_STACK_BYTES)
            .spawn_scoped(scope, work)
            .expect("cannot start a thread");
        worker.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    })
}
