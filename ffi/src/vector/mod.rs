//! Vector environments: `n_envs` environments of one scenario stepped by one call, every
//! output written into the caller's contiguous arrays ([`turncoat_vector_buffers`]).
//!
//! - **Checks first.** A step's actions are all checked (range and availability mask, for
//!   every agent, dead ones included: a dead agent may only no-op) before any environment
//!   moves; one refused action refuses the whole call, names the environment and the agent
//!   (`envs[3]: agent 1: action 5 is not available`) and leaves every environment as it was.
//! - **Automatic reset in the same step** (Gymnasium's `AutoresetMode.SAME_STEP`): an
//!   environment whose episode ends in a step writes that step's reward, done flags and
//!   outcome, copies the ended episode's last observations and state into
//!   `final_observations` and `final_states`, resets itself, and writes the new episode's
//!   first observations, state and masks. Every row of a step's output is therefore a state
//!   to act in.
//! - **Seeds.** Environment `k` starts from `seeds[k]` (or `scenario.seed + k`), and its
//!   `e`-th episode after that from `seeds[k] + e * n_envs` (wrapping), so the default
//!   seeds number episodes `seed, seed + 1, ...` across the vector without repeats.
//! - **Threads.** The environments are cut into contiguous chunks of
//!   [`threads::chunk_len`] and each chunk runs on its own thread. Environments share
//!   nothing, so the bits of every output are the same for every thread count and equal to
//!   those of `n_envs` single environments stepped one by one (tested in
//!   `tests/tests/ffi_abi/vector.rs`).
//! - **Failures.** A panic, or a kernel failure after the checks (a non-finite network
//!   output), may leave some environments stepped and others not: the handle is then
//!   poisoned and refuses every call but `_free`, naming what poisoned it.
//!
//!
//! The plain environments' exports are in [`env`], the traitor environments' in [`traitor`];
//! [`buffers`] checks the caller's arrays and [`threads`] runs the chunks.

use turncoat_kernel::{Scenario, StepError, Team, World};

use crate::check::{input, input_exact, input_slice, output, output_records};
use crate::guard::{catch, guard, guard_value};
use crate::handle::{free, handle_mut, handle_ref, Handle};
use crate::status::{turncoat_status, Failure};
use crate::types::turncoat_sizes;
use buffers::{RowSizes, Rows, Span};
use threads::{chunk_len, resolve_threads, run_parts};

mod buffers;
pub(crate) mod env;
mod threads;
pub(crate) mod traitor;

pub use buffers::turncoat_vector_buffers;
pub use threads::TURNCOAT_VECTOR_MAX_THREADS;

/// A vector environment's sizes: how many environments and threads, and each
/// environment's own sizes.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct turncoat_vector_sizes {
    /// Environments stepped together.
    pub n_envs: usize,
    /// Worker threads a call uses: the count asked for (or every core), clamped to
    /// `n_envs` and `TURNCOAT_VECTOR_MAX_THREADS`.
    pub threads: usize,
    /// Each environment's sizes (`agents`, `obs_size`, ...), as its single counterpart's.
    pub env: turncoat_sizes,
}

/// One environment of a vector: what [`VectorEnv`] needs of it.
pub(crate) trait Member: Send + Sync {
    /// The team whose agents the caller acts for.
    const TEAM: Team;
    /// What the environments of one chunk share while they step, one per thread: the
    /// traitor environments' networks; nothing for plain worlds.
    type Engine: Send + Sync;
    /// The world being stepped.
    fn world(&self) -> &World;
    /// Starts a new episode from `seed`.
    fn reset(&mut self, engine: &mut Self::Engine, seed: u64) -> Result<(), Failure>;
    /// One step with one (already checked) action per agent; returns the team reward.
    fn step(&mut self, engine: &mut Self::Engine, actions: &[u8]) -> Result<f32, Failure>;
    /// The FNV-1a hash of the environment's snapshot, the replay check.
    fn hash(&self, engine: &mut Self::Engine) -> u64;
}

/// One environment and the seed of its current episode.
struct Slot<M> {
    member: M,
    seed: u64,
}

/// `n_envs` environments of one scenario and the threads that step them.
pub(crate) struct VectorEnv<M: Member> {
    slots: Vec<Slot<M>>,
    /// One per chunk, in chunk order.
    engines: Vec<M::Engine>,
    scenario: Scenario,
    sizes: RowSizes,
    threads: usize,
    poisoned: bool,
    /// What poisoned the vector (a panic, or a kernel failure after the checks).
    poisoned_by: String,
}

/// Most environments in one vector: a bound that refuses a garbage count (a negative number
/// cast to `size_t`, say) before it is allocated for.
pub const TURNCOAT_VECTOR_MAX_ENVS: usize = 1 << 16;

/// The seed of each environment's first episode: `seeds` (exactly `n_envs` of them) or,
/// when it is empty, `base + k`.
pub(crate) fn first_seeds(n_envs: usize, base: u64, seeds: &[u64]) -> Result<Vec<u64>, Failure> {
    if n_envs == 0 {
        return Err(Failure::argument("n_envs is 0; a vector environment holds at least one environment"));
    }
    if n_envs > TURNCOAT_VECTOR_MAX_ENVS {
        return Err(Failure::argument(format_args!(
            "n_envs is {n_envs}, more than TURNCOAT_VECTOR_MAX_ENVS ({TURNCOAT_VECTOR_MAX_ENVS})"
        )));
    }
    if seeds.is_empty() {
        return Ok((0..n_envs as u64).map(|k| base.wrapping_add(k)).collect());
    }
    if seeds.len() != n_envs {
        return Err(Failure::wrong_length("seeds", seeds.len(), n_envs));
    }
    Ok(seeds.to_vec())
}

/// Most actions whose check runs on the calling thread alone (about 20 ns each, so some
/// tens of microseconds, what starting the worker threads costs).
const SERIAL_CHECK_ACTIONS: usize = 2048;

/// One chunk of a call: its first environment's index, its environments, their engine,
/// its actions and its output rows.
struct Part<'a, M: Member> {
    first: usize,
    slots: &'a mut [Slot<M>],
    engine: &'a mut M::Engine,
    actions: &'a [u8],
    rows: Rows<'a>,
}

impl<M: Member> VectorEnv<M> {
    /// The number of chunks, so of engines, that `n_envs` environments on `threads`
    /// threads (0: every core) take.
    pub fn chunks(n_envs: usize, threads: usize) -> usize {
        n_envs.div_ceil(chunk_len(n_envs, resolve_threads(threads, n_envs)))
    }

    /// Environments from `members` (each already reset to its seed in `seeds`), with
    /// [`Self::chunks`] engines.
    pub fn new(members: Vec<M>, seeds: &[u64], threads: usize, engines: Vec<M::Engine>) -> Self {
        let scenario = *members[0].world().scenario();
        assert_eq!(engines.len(), Self::chunks(members.len(), threads), "one engine per chunk");
        let threads = resolve_threads(threads, members.len());
        let slots = members.into_iter().zip(seeds).map(|(member, &seed)| Slot { member, seed }).collect();
        Self {
            slots,
            engines,
            scenario,
            sizes: RowSizes::of(&scenario, M::TEAM),
            threads,
            poisoned: false,
            poisoned_by: String::new(),
        }
    }

    pub fn n_envs(&self) -> usize {
        self.slots.len()
    }

    pub fn sizes(&self) -> turncoat_vector_sizes {
        turncoat_vector_sizes {
            n_envs: self.n_envs(),
            threads: self.threads,
            env: turncoat_sizes::of(&self.scenario, M::TEAM),
        }
    }

    /// The parts of a call, in environment order.
    fn parts<'a>(&'a mut self, actions: &'a [u8], rows: Rows<'a>) -> Vec<Part<'a, M>> {
        let per_chunk = chunk_len(self.slots.len(), self.threads);
        let (agents, sizes) = (self.sizes.agents, self.sizes);
        // One part per chunk, so per engine (at most TURNCOAT_VECTOR_MAX_THREADS).
        let mut parts = Vec::with_capacity(self.engines.len());
        let (mut slots, mut actions, mut rows, mut first) = (&mut self.slots[..], actions, rows, 0);
        let mut engines = self.engines.iter_mut();
        while !slots.is_empty() {
            let take = per_chunk.min(slots.len());
            let (mine, rest) = slots.split_at_mut(take);
            let (my_actions, rest_actions) = actions.split_at(if actions.is_empty() { 0 } else { take * agents });
            let (my_rows, rest_rows) = rows.split_at(take, sizes);
            let engine = engines.next().expect("one engine per chunk");
            parts.push(Part { first, slots: mine, engine, actions: my_actions, rows: my_rows });
            (slots, actions, rows, first) = (rest, rest_actions, rest_rows, first + take);
        }
        parts
    }

    /// Steps every environment with `actions` (`n_envs * agents`, environment-major), after
    /// checking all of them.
    pub fn step(&mut self, actions: &[u8], rows: Rows<'_>) -> Result<(), Failure> {
        let (sizes, n_envs) = (self.sizes, self.n_envs() as u64);
        let first_unit = self.scenario.team_range(M::TEAM).start;
        let n_actions = self.scenario.n_actions();
        let check = |part: &Part<'_, M>| -> Result<(), Failure> {
            for (j, (slot, actions)) in part.slots.iter().zip(part.actions.chunks_exact(sizes.agents)).enumerate() {
                let world = slot.member.world();
                let at = |e: StepError| Failure::from(e).context(format_args!("envs[{}]", part.first + j));
                if world.outcome().is_done() {
                    return Err(at(StepError::EpisodeOver));
                }
                for (agent, &action) in actions.iter().enumerate() {
                    if usize::from(action) >= n_actions || !world.is_available(first_unit + agent, action) {
                        return Err(at(StepError::ForbiddenAction { agent, action }));
                    }
                }
            }
            Ok(())
        };
        self.poisoned = true;
        let parts = self.parts(actions, rows);
        // Checking is read-only; the first refusal in environment order is reported. Few
        // actions are checked here faster than threads start (tens of microseconds), many
        // are checked on the worker threads too.
        let checks = if actions.len() <= SERIAL_CHECK_ACTIONS {
            parts.iter().map(|part| catch(|| check(part))).collect()
        } else {
            run_parts(parts.iter().collect(), &|part: &Part<'_, M>| catch(|| check(part)))
        };
        if let Some(refusal) = checks.into_iter().find_map(Result::err) {
            self.poisoned = refusal.status == turncoat_status::Panic;
            return Err(refusal);
        }
        let stepped = run_parts(parts, &|mut part: Part<'_, M>| {
            catch(|| {
                for (j, (slot, actions)) in
                    part.slots.iter_mut().zip(part.actions.chunks_exact(sizes.agents)).enumerate()
                {
                    let at = |failure: Failure| failure.context(format_args!("envs[{}]", part.first + j));
                    let reward = slot.member.step(part.engine, actions).map_err(at)?;
                    let outcome = slot.member.world().outcome();
                    part.rows.write_step(j, reward, outcome);
                    if outcome.is_done() {
                        part.rows.write_final(j, slot.member.world(), sizes)?;
                        slot.seed = slot.seed.wrapping_add(n_envs);
                        slot.member.reset(part.engine, slot.seed).map_err(at)?;
                    }
                    part.rows.write_view(j, slot.member.world(), sizes)?;
                }
                Ok(())
            })
        });
        // Some environments may have stepped and others not: the vector stays poisoned.
        self.settle(stepped.into_iter().find_map(Result::err))
    }

    /// Starts a new episode in every environment: from `seeds` (one each) or, when it is
    /// empty, from each environment's next seed. Rewards, done flags and outcomes are
    /// written as 0 (running); final observations and states are left as they were.
    pub fn reset(&mut self, seeds: &[u64], rows: Rows<'_>) -> Result<(), Failure> {
        if !seeds.is_empty() && seeds.len() != self.n_envs() {
            return Err(Failure::wrong_length("seeds", seeds.len(), self.n_envs()));
        }
        let (sizes, n_envs) = (self.sizes, self.n_envs() as u64);
        self.poisoned = true;
        let parts = self.parts(&[], rows);
        let reset = run_parts(parts, &|mut part: Part<'_, M>| {
            catch(|| {
                for (j, slot) in part.slots.iter_mut().enumerate() {
                    let k = part.first + j;
                    slot.seed = seeds.get(k).copied().unwrap_or_else(|| slot.seed.wrapping_add(n_envs));
                    let at = |failure: Failure| failure.context(format_args!("envs[{k}]"));
                    slot.member.reset(part.engine, slot.seed).map_err(at)?;
                    part.rows.write_step(j, 0.0, slot.member.world().outcome());
                    part.rows.write_view(j, slot.member.world(), sizes)?;
                }
                Ok(())
            })
        });
        self.settle(reset.into_iter().find_map(Result::err))
    }

    /// Ends a call that may have moved some environments: a failure poisons the vector and
    /// is remembered as its cause.
    fn settle(&mut self, failure: Option<Failure>) -> Result<(), Failure> {
        self.poisoned = failure.is_some();
        let Some(failure) = failure else { return Ok(()) };
        let kind = if failure.status == turncoat_status::Panic { "panic" } else { "kernel failure" };
        self.poisoned_by = format!("an earlier {kind} ({})", failure.message);
        Err(failure)
    }
}

impl<M: Member> VectorEnv<M> {
    /// Each environment's snapshot hash.
    pub fn hashes(&mut self, out: &mut [std::mem::MaybeUninit<u64>]) {
        let engine = &mut self.engines[0];
        for (dst, slot) in out.iter_mut().zip(&self.slots) {
            dst.write(slot.member.hash(engine));
        }
    }
}

/// A vector-environment handle: what the verbs below need of it.
pub(crate) trait VectorHandle: Handle {
    type Member: Member;
    fn vector(&self) -> &VectorEnv<Self::Member>;
    fn vector_mut(&mut self) -> &mut VectorEnv<Self::Member>;
}

impl<M: Member> VectorEnv<M> {
    pub fn poisoned(&mut self) -> &mut bool {
        &mut self.poisoned
    }
    pub fn is_poisoned(&self) -> bool {
        self.poisoned
    }
    pub fn poisoned_by(&self) -> &str {
        if self.poisoned_by.is_empty() {
            "an earlier panic"
        } else {
            &self.poisoned_by
        }
    }
}

// The verbs both vector environments share, each written once over [`VectorHandle`]. Each
// has its export's contract: `env` is NULL or a live handle of type `H` (used by no other
// call meanwhile where it is `*mut`); every other pointer holds the number of elements its
// length says, or is NULL with length 0.

/// `_free`: NULL is accepted.
///
/// # Safety
/// See above.
pub(crate) unsafe fn free_vector<H: VectorHandle>(env: *mut H) {
    // SAFETY: the caller's contract.
    guard_value((), || unsafe { free(env) });
}

/// `_step`.
///
/// # Safety
/// See above; `buffers` must point to a `turncoat_vector_buffers` whose arrays hold their
/// lengths.
pub(crate) unsafe fn step<H: VectorHandle>(
    env: *mut H,
    actions: *const u8,
    n_actions: usize,
    buffers: *const turncoat_vector_buffers,
) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call uses meanwhile (the export's
        // contract); `handle_mut` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_mut(env)? };
        let vector = handle.vector_mut();
        let needed = vector.n_envs() * vector.sizes.agents;
        // SAFETY: `actions` holds `n_actions` bytes (the export's contract); `input_exact` checks
        // NULL, alignment and that they are one per agent of every environment.
        let actions = unsafe { input_exact(actions, n_actions, needed, "actions")? };
        // A copy: the arrays it points to are written while it is still read.
        // SAFETY: `buffers` points to a readable `turncoat_vector_buffers` (the export's
        // contract); `input` refuses NULL and misalignment.
        let buffers = *unsafe { input(buffers, "buffers")? };
        // SAFETY: every array of `buffers` holds its length (the export's contract); `rows` checks
        // each and that no output overlaps another or `actions`.
        let rows = unsafe { buffers.rows(vector.n_envs(), vector.sizes, &[Span::of(actions, "actions")])? };
        vector.step(actions, rows)
    })
}

/// `_reset`.
///
/// # Safety
/// As [`step`]; `seeds` holds `n_seeds` values.
pub(crate) unsafe fn reset<H: VectorHandle>(
    env: *mut H,
    seeds: *const u64,
    n_seeds: usize,
    buffers: *const turncoat_vector_buffers,
) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call uses meanwhile (the export's
        // contract); `handle_mut` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_mut(env)? };
        let vector = handle.vector_mut();
        // SAFETY: `seeds` holds `n_seeds` values or is NULL with 0 (the export's contract).
        let seeds = unsafe { input_slice(seeds, n_seeds, "seeds")? };
        // SAFETY: `buffers` points to a readable `turncoat_vector_buffers` (the export's
        // contract); `input` refuses NULL and misalignment.
        let buffers = *unsafe { input(buffers, "buffers")? };
        // SAFETY: every array of `buffers` holds its length (the export's contract); `rows` checks
        // each and that no output overlaps another or `seeds`.
        let rows = unsafe { buffers.rows(vector.n_envs(), vector.sizes, &[Span::of(seeds, "seeds")])? };
        vector.reset(seeds, rows)
    })
}

/// `_sizes`.
///
/// # Safety
/// See above.
pub(crate) unsafe fn sizes<H: VectorHandle>(env: *const H, out: *mut turncoat_vector_sizes) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call mutates meanwhile (the export's
        // contract); `handle_ref` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_ref(env)? };
        // SAFETY: `out` is writable (the export's contract); `output` refuses NULL and misalignment.
        unsafe { output(out, "out")? }.write(handle.vector().sizes());
        Ok(())
    })
}

/// `_hashes`: each environment's snapshot hash (mutable: an environment sharing an engine
/// is hashed in it).
///
/// # Safety
/// See above.
pub(crate) unsafe fn hashes<H: VectorHandle>(env: *mut H, out: *mut u64, len: usize) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call uses meanwhile (the export's
        // contract); `handle_mut` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_mut(env)? };
        let vector = handle.vector_mut();
        // SAFETY: `out` holds `len` writable values (the export's contract); `output_records`
        // checks NULL, alignment and that they cover every environment.
        let out = unsafe { output_records(out, len, vector.n_envs(), "hashes")? };
        vector.poisoned = true;
        vector.hashes(out);
        vector.poisoned = false;
        Ok(())
    })
}

/// `_seeds`: the seed of each environment's current episode.
///
/// # Safety
/// See above.
pub(crate) unsafe fn seeds<H: VectorHandle>(env: *const H, out: *mut u64, len: usize) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call mutates meanwhile (the export's
        // contract); `handle_ref` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_ref(env)? };
        let slots = &handle.vector().slots;
        // SAFETY: `out` holds `len` writable values (the export's contract), checked as in `hashes`.
        let out = unsafe { output_records(out, len, slots.len(), "seeds")? };
        for (dst, slot) in out.iter_mut().zip(slots) {
            dst.write(slot.seed);
        }
        Ok(())
    })
}
