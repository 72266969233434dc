//! The vector ABI under random use, shared by the `c_abi_vector` fuzz target and the stable
//! driver `fuzz/examples/vector_smoke.rs`: a plain or traitor vector of random `n`, thread
//! count (huge ones included) and seed, then random resets and steps into output arrays
//! carved from one arena, some NULL, short, misaligned or overlapping one another, with
//! seeds and actions that may lie inside an output and actions that may be invalid. Every
//! call returns a status and no panic crosses the boundary; every refusal leaves every
//! environment's hash and every byte of the arena as they were.

use turncoat::*;

/// Reads bytes from the input, 0 once it runs out.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn byte(&mut self) -> u8 {
        let (&first, rest) = self.0.split_first().unwrap_or((&0, &[]));
        self.0 = rest;
        first
    }
    fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// A vector handle of either kind.
enum Vector {
    Plain(*mut turncoat_vector_env),
    Traitor(*mut turncoat_vector_traitor_env),
}

impl Vector {
    fn sizes(&self) -> Option<turncoat_vector_sizes> {
        let mut sizes = turncoat_vector_sizes::default();
        // SAFETY: a live handle and a local output.
        let status = unsafe {
            match self {
                Self::Plain(v) => turncoat_vector_env_sizes(*v, &mut sizes),
                Self::Traitor(v) => turncoat_vector_traitor_env_sizes(*v, &mut sizes),
            }
        };
        (status == turncoat_status::Ok).then_some(sizes)
    }
    fn hashes(&self, n: usize) -> Option<Vec<u64>> {
        let mut out = vec![0u64; n];
        // SAFETY: a live handle and a local output of `n` values.
        let status = unsafe {
            match self {
                Self::Plain(v) => turncoat_vector_env_hashes(*v, out.as_mut_ptr(), n),
                Self::Traitor(v) => turncoat_vector_traitor_env_hashes(*v, out.as_mut_ptr(), n),
            }
        };
        (status == turncoat_status::Ok).then_some(out)
    }
    /// # Safety
    /// Every pointer holds its length (or is NULL), inside one live arena.
    unsafe fn reset(&self, seeds: *const u64, n_seeds: usize, buffers: &turncoat_vector_buffers) -> turncoat_status {
        unsafe {
            match self {
                Self::Plain(v) => turncoat_vector_env_reset(*v, seeds, n_seeds, buffers),
                Self::Traitor(v) => turncoat_vector_traitor_env_reset(*v, seeds, n_seeds, buffers),
            }
        }
    }
    /// # Safety
    /// As [`Self::reset`].
    unsafe fn step(&self, actions: *const u8, n_actions: usize, buffers: &turncoat_vector_buffers) -> turncoat_status {
        unsafe {
            match self {
                Self::Plain(v) => turncoat_vector_env_step(*v, actions, n_actions, buffers),
                Self::Traitor(v) => turncoat_vector_traitor_env_step(*v, actions, n_actions, buffers),
            }
        }
    }
}

impl Drop for Vector {
    fn drop(&mut self) {
        // SAFETY: handles from their `_new`, freed once.
        unsafe {
            match self {
                Self::Plain(v) => turncoat_vector_env_free(*v),
                Self::Traitor(v) => turncoat_vector_traitor_env_free(*v),
            }
        }
    }
}

/// Thread counts from one byte: small ones, every core, and counts no machine has.
fn threads_of(byte: u8) -> usize {
    match byte % 8 {
        5 => usize::MAX,
        6 => 1 << 40,
        7 => TURNCOAT_VECTOR_MAX_THREADS + usize::from(byte),
        small => usize::from(small),
    }
}

/// Where the arrays of one call lie in the arena, in bytes (every array a multiple of its
/// element size long, so arrays of the right length fit behind one another).
struct Layout {
    offsets: [usize; 11],
    lengths: [usize; 11],
    null: [bool; 11],
}

/// Element sizes of observations, states, masks, rewards, terminated, truncated, outcomes,
/// final observations, final states, then the inputs: seeds and actions.
const ELEMENT: [usize; 11] = [4, 4, 1, 4, 1, 1, 1, 4, 4, 8, 1];

/// Arrays of the lengths a call needs, behind one another, then about one in ten of them
/// disturbed by the input: NULL, short, misaligned, moved inside another, longer.
fn layout(needed: &[usize; 11], bytes: &mut Bytes<'_>, arena: usize) -> Layout {
    let mut offsets = [0; 11];
    let mut lengths = *needed;
    let mut null = [false; 11];
    let mut at = 0usize;
    for i in 0..11 {
        at = at.next_multiple_of(8);
        offsets[i] = at;
        at += needed[i] * ELEMENT[i];
    }
    for i in 0..11 {
        let how = bytes.byte();
        match how % 64 {
            0 => null[i] = true,
            1 => {
                null[i] = true;
                lengths[i] = 0;
            }
            2 => lengths[i] = lengths[i].saturating_sub(1 + usize::from(how >> 6)),
            3 => offsets[i] += 1,
            4 => {
                // Inside another array (or itself), at an aligned spot.
                let other = usize::from(bytes.byte()) % 11;
                offsets[i] = offsets[other] + (usize::from(bytes.byte()) * 4).min(needed[other] * ELEMENT[other]);
                offsets[i] -= offsets[i] % ELEMENT[i];
            }
            5 => lengths[i] += 1 + usize::from(how >> 6),
            _ => {}
        }
        // Never past the arena: the library may write the whole prefix it needs.
        let room = arena.saturating_sub(offsets[i]) / ELEMENT[i];
        lengths[i] = lengths[i].min(room);
    }
    Layout { offsets, lengths, null }
}

pub fn run(data: &[u8]) {
    let mut bytes = Bytes(data);
    let (kind, n_byte, threads, seed) = (bytes.byte(), bytes.byte(), bytes.byte(), bytes.byte());
    let n = if n_byte == 255 { 0 } else { 1 + usize::from(n_byte % 6) };
    let threads = threads_of(threads);
    let mut scenario = turncoat_scenario { seed: u64::from(seed), ..Default::default() };
    let mut out = core::ptr::null_mut::<turncoat_vector_env>();
    let mut out_traitor = core::ptr::null_mut::<turncoat_vector_traitor_env>();
    let (no_seeds, no_blob) = (core::ptr::null::<u64>(), core::ptr::null::<u8>());
    // SAFETY: local descriptions and outputs; no blobs (scripted victims, minus_r).
    let status = unsafe {
        if kind % 2 == 0 {
            scenario.traitors = 0;
            turncoat_vector_env_new(&scenario, n, no_seeds, 0, threads, &mut out)
        } else {
            scenario.traitors = 1 + u32::from(kind / 2 % 3);
            turncoat_vector_traitor_env_new(
                &scenario,
                n,
                no_seeds,
                0,
                threads,
                no_blob,
                0,
                no_blob,
                0,
                no_blob,
                0,
                &mut out_traitor,
            )
        }
    };
    assert_ne!(status, turncoat_status::Panic);
    if status != turncoat_status::Ok {
        assert!(out.is_null() && out_traitor.is_null(), "a refused _new hands out no handle");
        return;
    }
    let vector = if kind % 2 == 0 { Vector::Plain(out) } else { Vector::Traitor(out_traitor) };
    let sizes = vector.sizes().expect("a new vector reports its sizes");
    assert!(sizes.threads >= 1 && sizes.threads <= n.min(TURNCOAT_VECTOR_MAX_THREADS), "{sizes:?}");
    let e = sizes.env;
    let (obs, state, masks) = (n * e.agents * e.obs_size, n * e.state_size, n * e.agents * e.n_actions);
    let needed = [obs, state, masks, n, n, n, n, obs, state, n, n * e.agents];
    let arena_bytes = needed.iter().zip(ELEMENT).map(|(len, size)| len * size + 8).sum::<usize>() + 64;
    // u64 elements: the arena starts 8-byte aligned.
    let mut arena = vec![0u64; arena_bytes / 8];
    let base = arena.as_mut_ptr().cast::<u8>();
    let arena_len = arena.len() * 8;
    while !bytes.is_empty() {
        let op = bytes.byte();
        let layout = layout(&needed, &mut bytes, arena_len);
        // SAFETY: every offset below is inside the arena (`layout` clamps the lengths).
        let at = |i: usize| unsafe { base.add(layout.offsets[i].min(arena_len)) };
        let pointer = |i: usize| if layout.null[i] { core::ptr::null_mut() } else { at(i) };
        let buffers = turncoat_vector_buffers {
            observations: pointer(0).cast(),
            observations_len: layout.lengths[0],
            states: pointer(1).cast(),
            states_len: layout.lengths[1],
            masks: pointer(2),
            masks_len: layout.lengths[2],
            rewards: pointer(3).cast(),
            rewards_len: layout.lengths[3],
            terminated: pointer(4),
            terminated_len: layout.lengths[4],
            truncated: pointer(5),
            truncated_len: layout.lengths[5],
            outcomes: pointer(6),
            outcomes_len: layout.lengths[6],
            final_observations: pointer(7).cast(),
            final_observations_len: layout.lengths[7],
            final_states: pointer(8).cast(),
            final_states_len: layout.lengths[8],
        };
        // Inputs written into the arena where they lie (possibly inside an output): seeds
        // from the input, actions from the input (mostly valid-looking, some out of range).
        if !layout.null[9] && layout.offsets[9] % 8 == 0 {
            for k in 0..layout.lengths[9] {
                // SAFETY: inside the arena, aligned.
                unsafe { at(9).cast::<u64>().add(k).write(u64::from(bytes.byte())) };
            }
        }
        if !layout.null[10] {
            for k in 0..layout.lengths[10] {
                // SAFETY: inside the arena.
                unsafe { at(10).add(k).write(bytes.byte() % (e.n_actions as u8 + 2)) };
            }
        }
        let before_hashes = vector.hashes(n);
        let before_arena = arena_snapshot(base, arena_len);
        // SAFETY: every pointer is NULL or inside the live arena with its length.
        let status = unsafe {
            if op % 3 == 0 {
                vector.reset(pointer(9).cast(), layout.lengths[9], &buffers)
            } else if op % 3 == 1 {
                vector.reset(core::ptr::null(), 0, &buffers)
            } else {
                vector.step(pointer(10), layout.lengths[10], &buffers)
            }
        };
        assert_ne!(status, turncoat_status::Panic, "a panic or a poisoned vector");
        if status != turncoat_status::Ok {
            assert_eq!(vector.hashes(n), before_hashes, "refusal {status:?} moved an environment");
            assert!(arena_snapshot(base, arena_len) == before_arena, "refusal {status:?} wrote an output byte");
        }
    }
    drop(arena);
}

fn arena_snapshot(base: *const u8, len: usize) -> Vec<u8> {
    // SAFETY: `len` bytes of the live arena.
    unsafe { core::slice::from_raw_parts(base, len) }.to_vec()
}
