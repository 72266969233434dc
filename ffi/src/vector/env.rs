//! `turncoat_vector_env`: `n_envs` plain environments (the caller acts for every allied
//! unit) stepped by one call. See [`crate::vector`] for checks, automatic reset, seeds and
//! threads.

use turncoat_kernel::{Team, World};

use crate::check::input_slice;
use crate::constructor::{prologue, Prologue};
use crate::guard::guard;
use crate::handle::{publish, Handle};
use crate::status::turncoat_status;
use crate::status::Failure;
use crate::types::turncoat_scenario;
use crate::vector::{
    self, first_seeds, turncoat_vector_buffers, turncoat_vector_sizes, Member, VectorEnv, VectorHandle,
};

impl Member for World {
    const TEAM: Team = Team::Allies;
    type Engine = ();
    fn world(&self) -> &World {
        self
    }
    fn reset(&mut self, _: &mut (), seed: u64) -> Result<(), Failure> {
        World::reset(self, seed);
        Ok(())
    }
    fn step(&mut self, _: &mut (), actions: &[u8]) -> Result<f32, Failure> {
        Ok(World::step(self, actions)?.victim_reward)
    }
    fn hash(&self, _: &mut ()) -> u64 {
        World::hash(self)
    }
}

/// `n_envs` plain environments stepped together (opaque). Create with
/// `turncoat_vector_env_new`, free with `turncoat_vector_env_free`. One call at a time per
/// handle; the call itself runs on several threads.
#[allow(non_camel_case_types)]
pub struct turncoat_vector_env {
    vector: VectorEnv<World>,
}

impl Handle for turncoat_vector_env {
    const NAME: &'static str = "vector env";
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

impl VectorHandle for turncoat_vector_env {
    type Member = World;
    fn vector(&self) -> &VectorEnv<World> {
        &self.vector
    }
    fn vector_mut(&mut self) -> &mut VectorEnv<World> {
        &mut self.vector
    }
}

/// Creates `n_envs` (1 to `TURNCOAT_VECTOR_MAX_ENVS`) plain environments of `scenario`,
/// environment `k` reset to `seeds[k]` (`n_seeds` must then be `n_envs`) or, when `seeds`
/// is NULL with `n_seeds` 0, to `scenario->seed + k`. `threads` worker threads step them
/// (0: every core the process may use; clamped to `n_envs` and
/// `TURNCOAT_VECTOR_MAX_THREADS`, the count used is `_sizes`' `threads`). On success `*out` receives the handle; on failure
/// it is set to NULL.
///
/// # Safety
/// `scenario` must point to a valid `turncoat_scenario`; `seeds` must hold `n_seeds`
/// values; `out` must be writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_vector_env_new(
    scenario: *const turncoat_scenario,
    n_envs: usize,
    seeds: *const u64,
    n_seeds: usize,
    threads: usize,
    out: *mut *mut turncoat_vector_env,
) -> turncoat_status {
    guard(|| {
        // SAFETY: `out` is writable and `scenario` a valid description (the export's contract).
        let Prologue { out, desc, scenario } = unsafe { prologue(out, scenario)? };
        // SAFETY: `seeds` holds `n_seeds` values or is NULL with 0 (the export's contract).
        let seeds = unsafe { input_slice(seeds, n_seeds, "seeds")? };
        let seeds = first_seeds(n_envs, desc.seed, seeds)?;
        let worlds = seeds.iter().map(|&seed| World::new(scenario, seed)).collect();
        let engines = vec![(); VectorEnv::<World>::chunks(n_envs, threads)];
        publish(Box::new(turncoat_vector_env { vector: VectorEnv::new(worlds, &seeds, threads, engines) }), out);
        Ok(())
    })
}

/// Frees a vector environment; NULL is accepted. Freeing twice is forbidden.
///
/// # Safety
/// `env` must be NULL or a handle from `turncoat_vector_env_new` not yet freed.
#[no_mangle]
pub unsafe extern "C" fn turncoat_vector_env_free(env: *mut turncoat_vector_env) {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { vector::free_vector(env) }
}

/// Writes the vector's sizes (`env.agents` is the allied units of one environment).
///
/// # Safety
/// `env` must be a live handle; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_vector_env_sizes(
    env: *const turncoat_vector_env,
    out: *mut turncoat_vector_sizes,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { vector::sizes(env, out) }
}

/// Starts a new episode in every environment, from `seeds` (`n_seeds` = `n_envs`) or, when
/// `seeds` is NULL with `n_seeds` 0, from each environment's next seed; later episodes of
/// environment `k` start from its seed plus multiples of `n_envs`. Writes every
/// observation, state and mask into `buffers`, rewards 0, done flags 0 and outcomes
/// running; final observations and states are left as they were.
///
/// # Safety
/// `env` must be a live handle used by no other call meanwhile; `seeds` must hold `n_seeds`
/// values; `buffers` must point to a `turncoat_vector_buffers` whose arrays hold their
/// lengths and overlap nothing else.
#[no_mangle]
pub unsafe extern "C" fn turncoat_vector_env_reset(
    env: *mut turncoat_vector_env,
    seeds: *const u64,
    n_seeds: usize,
    buffers: *const turncoat_vector_buffers,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { vector::reset(env, seeds, n_seeds, buffers) }
}

/// Steps every environment with `actions` (`n_actions` = `n_envs * agents` bytes,
/// environment-major, dead agents 0 = no-op) and writes every output into `buffers`.
/// Every action is checked before any environment moves: an action out of range or not in
/// its agent's mask refuses the call (INVALID_ACTION, the message names the environment and
/// the agent) and changes nothing. An environment whose episode ends is reset in the same
/// call (see `turncoat_vector_buffers` for what its rows then hold).
///
/// # Safety
/// As `turncoat_vector_env_reset`; `actions` must hold `n_actions` bytes.
#[no_mangle]
pub unsafe extern "C" fn turncoat_vector_env_step(
    env: *mut turncoat_vector_env,
    actions: *const u8,
    n_actions: usize,
    buffers: *const turncoat_vector_buffers,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { vector::step(env, actions, n_actions, buffers) }
}

/// Writes each environment's snapshot hash (FNV-1a, as `turncoat_env_hash`) into `out`,
/// which holds `len` (at least `n_envs`) values.
///
/// # Safety
/// `env` must be a live handle used by no other call meanwhile; `out` must hold `len`
/// writable values.
#[no_mangle]
pub unsafe extern "C" fn turncoat_vector_env_hashes(
    env: *mut turncoat_vector_env,
    out: *mut u64,
    len: usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { vector::hashes(env, out, len) }
}

/// Writes the seed of each environment's current episode into `out`, which holds `len`
/// (at least `n_envs`) values.
///
/// # Safety
/// `env` must be a live handle; `out` must hold `len` writable values.
#[no_mangle]
pub unsafe extern "C" fn turncoat_vector_env_seeds(
    env: *const turncoat_vector_env,
    out: *mut u64,
    len: usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { vector::seeds(env, out, len) }
}
