//! The worker threads of a vector environment: how many, and running one piece of work per
//! contiguous chunk of environments on them.
//!
//! Threads are scoped to one call (`std::thread::scope`): no thread outlives the call, so a
//! vector environment holds no thread and needs no shutdown. Starting and joining one costs
//! about 12-15 µs here (a call of 2 envs: 10 µs on one thread, 22 µs on two), against the
//! 0.7-2.5 ms a call of 128 traitor or 1024 plain environments takes on two threads: a
//! persistent pool would save about 1-2% there. For a handful of environments, one thread
//! is faster.

use std::num::NonZeroUsize;
use std::sync::Mutex;

use crate::status::{turncoat_status, Failure};

/// Most worker threads of one vector environment. Each thread of a traitor vector holds
/// its own engine (about 400 KiB with the networks' capacity), so the cap bounds that
/// memory (25 MiB) whatever `threads` says: a garbage count (a -1 cast to `size_t`) can
/// neither exhaust memory nor overflow a size.
pub const TURNCOAT_VECTOR_MAX_THREADS: usize = 64;

/// The threads `n_envs` environments use when `requested` are asked for (0: every core
/// this process may use, `std::thread::available_parallelism`, 1 when unknown): never more
/// than there are environments or [`TURNCOAT_VECTOR_MAX_THREADS`]. Every output has the same
/// bits for every thread count, so clamping changes no result.
pub(crate) fn resolve_threads(requested: usize, n_envs: usize) -> usize {
    let requested =
        if requested > 0 { requested } else { std::thread::available_parallelism().map_or(1, NonZeroUsize::get) };
    requested.min(n_envs).clamp(1, TURNCOAT_VECTOR_MAX_THREADS)
}

/// Environments in each chunk when `n_envs` are shared among `threads`: the chunks are
/// contiguous and all of this size but the last.
pub(crate) fn chunk_len(n_envs: usize, threads: usize) -> usize {
    n_envs.div_ceil(threads.clamp(1, n_envs.max(1))).max(1)
}

/// Runs `work` on every part, the first on the calling thread and each other on a thread of
/// its own, and returns the results in part order. A part whose thread cannot be started
/// runs on the calling thread instead. `work` must not panic (callers wrap their body in
/// [`crate::guard::catch`]); a panic that escapes anyway becomes a `Panic` failure.
pub(crate) fn run_parts<P: Send, R: Send>(
    parts: Vec<P>,
    work: &(impl Fn(P) -> Result<R, Failure> + Sync),
) -> Vec<Result<R, Failure>> {
    // Each part waits in a slot that its thread takes it from, so that a part whose thread
    // did not start is still there to run here.
    let slots: Vec<Mutex<Option<P>>> = parts.into_iter().map(|part| Mutex::new(Some(part))).collect();
    let run = |slot: &Mutex<Option<P>>| match slot.lock().ok().and_then(|mut part| part.take()) {
        Some(part) => work(part),
        None => Err(Failure::new(turncoat_status::Panic, "a vector-env part was lost")),
    };
    std::thread::scope(|scope| {
        let mut spawned = Vec::with_capacity(slots.len());
        for slot in slots.iter().skip(1) {
            let started =
                std::thread::Builder::new().name("turncoat-vector".into()).spawn_scoped(scope, move || run(slot));
            spawned.push(started.ok());
        }
        let mut results = Vec::with_capacity(slots.len());
        if let Some(first) = slots.first() {
            results.push(run(first));
        }
        for (slot, handle) in slots.iter().skip(1).zip(spawned) {
            results.push(match handle {
                Some(handle) => handle.join().unwrap_or_else(|_| {
                    Err(Failure::new(turncoat_status::Panic, "turncoat panicked in a vector-env worker thread"))
                }),
                None => run(slot),
            });
        }
        results
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_cover_every_environment() {
        for n in 1..40 {
            for threads in 1..6 {
                let len = chunk_len(n, threads);
                assert!(n.div_ceil(len) <= threads, "{n} envs, {threads} threads: {len}");
                assert!(len * threads >= n);
            }
        }
        assert_eq!(chunk_len(10, 4), 3);
        assert_eq!(chunk_len(3, 8), 1);
    }

    #[test]
    fn results_come_back_in_part_order() {
        let parts: Vec<usize> = (0..7).collect();
        let results = run_parts(parts, &|p: usize| Ok(p * p));
        let values: Vec<usize> = results.into_iter().map(Result::unwrap).collect();
        assert_eq!(values, [0, 1, 4, 9, 16, 25, 36]);
    }

    #[test]
    fn zero_threads_means_every_core() {
        assert!(resolve_threads(0, 1000) >= 1);
        assert_eq!(resolve_threads(3, 1000), 3);
    }

    #[test]
    fn threads_are_clamped_to_the_environments_and_the_cap() {
        assert_eq!(resolve_threads(16, 7), 7);
        assert_eq!(resolve_threads(usize::MAX, 1 << 16), TURNCOAT_VECTOR_MAX_THREADS);
        assert_eq!(resolve_threads(1 << 40, 3), 3);
        assert!(resolve_threads(0, 2) <= 2);
    }
}
