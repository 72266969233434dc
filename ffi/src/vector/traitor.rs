//! `turncoat_vector_traitor_env`: `n_envs` traitor environments (the caller acts for the
//! traitors; victims' networks and the RND reward run inside) stepped by one call. See
//! [`crate::vector`] for checks, automatic reset, seeds and threads.
//!
//! The environments share the networks: each thread owns one kernel `TraitorEnv` (its
//! engine, about 400 KiB with the networks' capacity) and its environments, kept as
//! `TraitorEpisode`s (world, victims' generator and hidden states, stored Phi), take turns
//! in it through `TraitorEnv::swap_episode`. The weights a step reads (about 260 KiB for 8m
//! victims and RND) then stay in cache: with a copy per environment, 128 environments made
//! a step about 2.6 times slower on this machine.

use turncoat_kernel::tmdp::traitor_env::{TraitorEnv, TraitorEpisode};
use turncoat_kernel::{Team, World};

use crate::check::input_slice;
use crate::constructor::{prologue, traitor_parts, Prologue, TraitorParts};
use crate::guard::guard;
use crate::handle::{publish, Handle};
use crate::status::{turncoat_status, Failure};
use crate::traitor_env::{on_build_stack, traitor_networks};
use crate::types::turncoat_scenario;
use crate::vector::{
    self, first_seeds, turncoat_vector_buffers, turncoat_vector_sizes, Member, VectorEnv, VectorHandle,
};

/// Runs `body` on the engine with `episode` swapped in, and swaps it back out.
fn in_engine<R>(episode: &mut TraitorEpisode, engine: &mut TraitorEnv, body: impl FnOnce(&mut TraitorEnv) -> R) -> R {
    engine.swap_episode(episode);
    let result = body(engine);
    engine.swap_episode(episode);
    result
}

impl Member for TraitorEpisode {
    const TEAM: Team = Team::Traitors;
    type Engine = Box<TraitorEnv>;
    fn world(&self) -> &World {
        TraitorEpisode::world(self)
    }
    fn reset(&mut self, engine: &mut Box<TraitorEnv>, seed: u64) -> Result<(), Failure> {
        Ok(in_engine(self, engine, |env| env.reset(seed))?)
    }
    fn step(&mut self, engine: &mut Box<TraitorEnv>, actions: &[u8]) -> Result<f32, Failure> {
        Ok(in_engine(self, engine, |env| env.step(actions))?.traitor_reward)
    }
    fn hash(&self, engine: &mut Box<TraitorEnv>) -> u64 {
        let mut episode = self.clone();
        in_engine(&mut episode, engine, |env| env.hash())
    }
}

/// `n_envs` traitor environments stepped together (opaque). Create with
/// `turncoat_vector_traitor_env_new`, free with `turncoat_vector_traitor_env_free`. One call
/// at a time per handle; the call itself runs on several threads.
#[allow(non_camel_case_types)]
pub struct turncoat_vector_traitor_env {
    vector: VectorEnv<TraitorEpisode>,
}

impl Handle for turncoat_vector_traitor_env {
    const NAME: &'static str = "vector traitor env";
    fn poisoned(&mut self) -> &mut bool {
        self.vector.poisoned()
    }
    fn is_poisoned(&self) -> bool {
        self.vector.is_poisoned()
    }
    fn poisoned_by(&self) -> &str {
        self.vector.poisoned_by()
    }
}

impl VectorHandle for turncoat_vector_traitor_env {
    type Member = TraitorEpisode;
    fn vector(&self) -> &VectorEnv<TraitorEpisode> {
        &self.vector
    }
    fn vector_mut(&mut self) -> &mut VectorEnv<TraitorEpisode> {
        &mut self.vector
    }
}

/// Creates `n_envs` (1 to `TURNCOAT_VECTOR_MAX_ENVS`) traitor environments of `scenario`
/// with the victims and RND networks of `turncoat_traitor_env_new` (same blobs, same
/// rules), environment `k` reset to `seeds[k]` (`n_seeds` must then be `n_envs`) or, when
/// `seeds` is NULL with `n_seeds` 0, to `scenario->seed + k`. `threads` worker threads step
/// them (0: every core the process may use; clamped to `n_envs` and
/// `TURNCOAT_VECTOR_MAX_THREADS`, the count used is `_sizes`' `threads`); they share one
/// copy of the networks per thread. On success `*out` receives the handle; on failure it is set to NULL.
///
/// # Safety
/// `scenario` must point to a valid `turncoat_scenario`; `seeds` must hold `n_seeds`
/// values; each blob pointer must hold its length in bytes (or be NULL with length 0);
/// `out` must be writable.
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn turncoat_vector_traitor_env_new(
    scenario: *const turncoat_scenario,
    n_envs: usize,
    seeds: *const u64,
    n_seeds: usize,
    threads: usize,
    victim_blob: *const u8,
    victim_blob_len: usize,
    rnd_target: *const u8,
    rnd_target_len: usize,
    rnd_predictor: *const u8,
    rnd_predictor_len: usize,
    out: *mut *mut turncoat_vector_traitor_env,
) -> turncoat_status {
    guard(|| {
        // SAFETY: `out` is writable and `scenario` a valid description (the export's contract).
        let Prologue { out, desc, scenario } = unsafe { prologue(out, scenario)? };
        // SAFETY: `seeds` holds `n_seeds` values or is NULL with 0 (the export's contract).
        let seeds = unsafe { input_slice(seeds, n_seeds, "seeds")? };
        let seeds = first_seeds(n_envs, desc.seed, seeds)?;
        let blobs = [(victim_blob, victim_blob_len), (rnd_target, rnd_target_len), (rnd_predictor, rnd_predictor_len)];
        let TraitorParts { mode, shaping, behaviour, victim_blob, rnd_target, rnd_predictor } =
            // SAFETY: each blob pointer holds its length in bytes or is NULL with length 0
            // (the export's contract).
            unsafe { traitor_parts(desc, blobs)? };
        // Built on a large stack, as a single traitor environment is (see `on_build_stack`).
        let chunks = VectorEnv::<TraitorEpisode>::chunks(n_envs, threads);
        let (members, engines) = on_build_stack(|| {
            let (victim_policy, rnd) = traitor_networks(&scenario, victim_blob, behaviour, rnd_target, rnd_predictor)?;
            let mut engine = Box::new(TraitorEnv::new(scenario, seeds[0], victim_policy, rnd, mode, shaping)?);
            let mut members = Vec::with_capacity(seeds.len());
            for &seed in &seeds {
                engine.reset(seed)?;
                members.push(engine.episode());
            }
            let engines: Vec<Box<TraitorEnv>> = (0..chunks).map(|_| engine.clone()).collect();
            Ok((members, engines))
        })?;
        let vector = VectorEnv::new(members, &seeds, threads, engines);
        publish(Box::new(turncoat_vector_traitor_env { vector }), out);
        Ok(())
    })
}

/// Frees a vector traitor environment; NULL is accepted. Freeing twice is forbidden.
///
/// # Safety
/// `env` must be NULL or a handle from `turncoat_vector_traitor_env_new` not yet freed.
#[no_mangle]
pub unsafe extern "C" fn turncoat_vector_traitor_env_free(env: *mut turncoat_vector_traitor_env) {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { vector::free_vector(env) }
}

/// Writes the vector's sizes (`env.agents` is the traitors of one environment).
///
/// # Safety
/// `env` must be a live handle; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_vector_traitor_env_sizes(
    env: *const turncoat_vector_traitor_env,
    out: *mut turncoat_vector_sizes,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { vector::sizes(env, out) }
}

/// `turncoat_vector_env_reset` for traitor environments (a reset also reseeds the scripted
/// victims and zeroes the recurrent victims' hidden states).
///
/// # Safety
/// As `turncoat_vector_env_reset`.
#[no_mangle]
pub unsafe extern "C" fn turncoat_vector_traitor_env_reset(
    env: *mut turncoat_vector_traitor_env,
    seeds: *const u64,
    n_seeds: usize,
    buffers: *const turncoat_vector_buffers,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { vector::reset(env, seeds, n_seeds, buffers) }
}

/// `turncoat_vector_env_step` for traitor environments: one action per traitor
/// (`n_actions` = `n_envs * agents`); the kernel picks the victims' actions; `rewards` are
/// the traitors' rewards of the method.
///
/// # Safety
/// As `turncoat_vector_env_step`.
#[no_mangle]
pub unsafe extern "C" fn turncoat_vector_traitor_env_step(
    env: *mut turncoat_vector_traitor_env,
    actions: *const u8,
    n_actions: usize,
    buffers: *const turncoat_vector_buffers,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { vector::step(env, actions, n_actions, buffers) }
}

/// Writes each environment's snapshot hash (as `turncoat_traitor_env_hash`) into `out`
/// (`len` >= `n_envs` values).
///
/// # Safety
/// `env` must be a live handle used by no other call meanwhile; `out` must hold `len`
/// writable values.
#[no_mangle]
pub unsafe extern "C" fn turncoat_vector_traitor_env_hashes(
    env: *mut turncoat_vector_traitor_env,
    out: *mut u64,
    len: usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { vector::hashes(env, out, len) }
}

/// Writes the seed of each environment's current episode into `out` (`len` >= `n_envs`).
///
/// # Safety
/// `env` must be a live handle; `out` must hold `len` writable values.
#[no_mangle]
pub unsafe extern "C" fn turncoat_vector_traitor_env_seeds(
    env: *const turncoat_vector_traitor_env,
    out: *mut u64,
    len: usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { vector::seeds(env, out, len) }
}
