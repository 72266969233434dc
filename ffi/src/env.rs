//! `turncoat_env`: the plain environment, a kernel `World` in which the caller acts for
//! every allied unit (victims, then traitors). Its reward is the allies' SMAC reward.

use turncoat_kernel::{StepReport, Team, World};

use crate::constructor::{prologue, Prologue};
use crate::guard::guard;
use crate::handle::{publish, EnvHandle, Handle};
use crate::status::{turncoat_status, Failure};
use crate::types::{turncoat_env_step_result, turncoat_outcome, turncoat_scenario, turncoat_sizes, Deaths};
use crate::verbs;

/// The plain environment (opaque). Create with `turncoat_env_new`, free with
/// `turncoat_env_free`. Not thread-safe: one call at a time per handle.
#[allow(non_camel_case_types)]
pub struct turncoat_env {
    world: World,
    last: turncoat_env_step_result,
    poisoned: bool,
}

impl Handle for turncoat_env {
    const NAME: &'static str = "env";
    fn poisoned(&mut self) -> &mut bool {
        &mut self.poisoned
    }
    fn is_poisoned(&self) -> bool {
        self.poisoned
    }
}

impl EnvHandle for turncoat_env {
    type Record = turncoat_env_step_result;
    const TEAM: Team = Team::Allies;
    fn world(&self) -> &World {
        &self.world
    }
    fn last_record(&self) -> turncoat_env_step_result {
        self.last
    }
    fn reset_episode(&mut self, seed: u64) -> Result<(), Failure> {
        self.world.reset(seed);
        self.last = current_record(&self.world);
        Ok(())
    }
    fn step_actions(&mut self, actions: &[u8]) -> Result<(), Failure> {
        self.mutate(|h| {
            let report = h.world.step(actions)?;
            h.last = step_record(&h.world, &report);
            Ok(())
        })
    }
    fn write_snapshot(&self, out: &mut [u8]) -> Result<usize, Failure> {
        Ok(self.world.snapshot(out)?)
    }
    fn restore_snapshot(&mut self, bytes: &[u8]) -> Result<(), Failure> {
        let world = World::from_snapshot(bytes)?;
        if world.scenario() != self.world.scenario() {
            return Err(Failure::new(
                turncoat_status::MalformedSnapshot,
                format_args!("snapshot is of {}, this environment is {}", world.scenario(), self.world.scenario()),
            ));
        }
        self.mutate(|h| {
            h.last = current_record(&world);
            h.world = world;
            Ok(())
        })
    }
    fn snapshot_hash(&self) -> u64 {
        self.world.hash()
    }
}

impl turncoat_env {
    fn new(world: World) -> Self {
        let last = current_record(&world);
        Self { world, last, poisoned: false }
    }
}

/// The record of a state that no step has led to yet (after new, reset, restore).
fn current_record(world: &World) -> turncoat_env_step_result {
    step_record(
        world,
        &StepReport {
            victim_reward: 0.0,
            outcome: world.outcome(),
            enemy_damage: 0,
            enemies_killed: 0,
            victims_killed: 0,
            traitors_killed: 0,
        },
    )
}

fn step_record(world: &World, report: &StepReport) -> turncoat_env_step_result {
    let dead = Deaths::of(world);
    turncoat_env_step_result {
        reward: report.victim_reward,
        enemy_damage: report.enemy_damage.max(0) as u32,
        outcome: turncoat_outcome::from(report.outcome),
        steps: u32::from(world.steps()),
        victims_killed: u32::from(report.victims_killed),
        traitors_killed: u32::from(report.traitors_killed),
        enemies_killed: u32::from(report.enemies_killed),
        victims_dead: dead.victims,
        traitors_dead: dead.traitors,
        enemies_dead: dead.enemies,
    }
}

/// Creates a plain environment of `scenario` reset to `scenario->seed`; `method`, `beta`,
/// `gamma` and `victim_behaviour` are not used. On success `*out` receives the handle; on
/// failure it is set to NULL.
///
/// # Safety
/// `scenario` must point to a valid `turncoat_scenario` (its `map` NULL or NUL-terminated);
/// `out` must be writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_env_new(
    scenario: *const turncoat_scenario,
    out: *mut *mut turncoat_env,
) -> turncoat_status {
    guard(|| {
        // SAFETY: `out` is writable and `scenario` a valid description (the export's contract).
        let Prologue { out, desc, scenario } = unsafe { prologue(out, scenario)? };
        publish(Box::new(turncoat_env::new(World::new(scenario, desc.seed))), out);
        Ok(())
    })
}

/// Frees an environment; NULL is accepted. Freeing twice is forbidden.
///
/// # Safety
/// `env` must be NULL or a handle from `turncoat_env_new` not yet freed.
#[no_mangle]
pub unsafe extern "C" fn turncoat_env_free(env: *mut turncoat_env) {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::free_env(env) }
}

/// Starts a new episode from `seed`.
///
/// # Safety
/// `env` must be a live handle, used by no other call meanwhile.
#[no_mangle]
pub unsafe extern "C" fn turncoat_env_reset(env: *mut turncoat_env, seed: u64) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::reset(env, seed) }
}

/// Steps with one action per allied unit (`n_actions` must be `sizes.agents`); writes the
/// step record to `result` unless it is NULL. A refused step changes nothing.
///
/// # Safety
/// `env` must be a live handle used by no other call meanwhile; `actions` must hold
/// `n_actions` bytes; `result` must be NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_env_step(
    env: *mut turncoat_env,
    actions: *const u8,
    n_actions: usize,
    result: *mut turncoat_env_step_result,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::step(env, actions, n_actions, result) }
}

/// `turncoat_env_step`, then writes every agent's observation into `observations` and mask into
/// `masks` as `turncoat_env_observations` and `turncoat_env_action_masks` do, in one call.
/// Every argument is checked before the step: a refused call changes nothing.
///
/// # Safety
/// `env` must be a live handle used by no other call meanwhile; `actions` must hold
/// `n_actions` bytes; `result` must be NULL or writable; `observations` must hold
/// `observations_len` writable floats and `masks` `masks_len` writable bytes.
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn turncoat_env_step_observe(
    env: *mut turncoat_env,
    actions: *const u8,
    n_actions: usize,
    result: *mut turncoat_env_step_result,
    observations: *mut f32,
    observations_len: usize,
    masks: *mut u8,
    masks_len: usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::step_observe(env, actions, n_actions, result, observations, observations_len, masks, masks_len) }
}

/// Writes the environment's sizes.
///
/// # Safety
/// `env` must be a live handle; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_env_sizes(env: *const turncoat_env, out: *mut turncoat_sizes) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::sizes(env, out) }
}

/// Copies every ally's observation (`agents * obs_size` floats, agent order) into `out`,
/// which holds `len` floats.
///
/// # Safety
/// `env` must be a live handle; `out` must hold `len` writable floats.
#[no_mangle]
pub unsafe extern "C" fn turncoat_env_observations(
    env: *const turncoat_env,
    out: *mut f32,
    len: usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::observations(env, out, len) }
}

/// Copies the global state (`state_size` floats) into `out`, which holds `len` floats.
///
/// # Safety
/// `env` must be a live handle; `out` must hold `len` writable floats.
#[no_mangle]
pub unsafe extern "C" fn turncoat_env_state(env: *const turncoat_env, out: *mut f32, len: usize) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::state(env, out, len) }
}

/// Copies every ally's availability mask (`agents * n_actions` bytes of 0 or 1, agent order)
/// into `out`, which holds `len` bytes.
///
/// # Safety
/// `env` must be a live handle; `out` must hold `len` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn turncoat_env_action_masks(
    env: *const turncoat_env,
    out: *mut u8,
    len: usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::action_masks(env, out, len) }
}

/// Copies the last step's record (see `turncoat_env_step_result`) into `out`.
///
/// # Safety
/// `env` must be a live handle; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_env_last_step(
    env: *const turncoat_env,
    out: *mut turncoat_env_step_result,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::last_step(env, out) }
}

/// Writes the world's snapshot into `out` (`len` bytes; `TURNCOAT_SNAPSHOT_MAX_BYTES`
/// always suffice) and its length into `*written`. When `len` is too small, nothing is
/// copied, `*written` receives the length needed and the status is BUFFER_TOO_SMALL.
///
/// # Safety
/// `env` must be a live handle; `out` must hold `len` writable bytes; `written` writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_env_snapshot(
    env: *const turncoat_env,
    out: *mut u8,
    len: usize,
    written: *mut usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::snapshot(env, out, len, written) }
}

/// Restores a snapshot of an environment of the same scenario. On error nothing changes.
/// The last-step record afterwards describes the restored state.
///
/// # Safety
/// `env` must be a live handle used by no other call meanwhile; `bytes` must hold `len`
/// bytes.
#[no_mangle]
pub unsafe extern "C" fn turncoat_env_restore(env: *mut turncoat_env, bytes: *const u8, len: usize) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::restore(env, bytes, len) }
}

/// Writes the FNV-1a hash of the world's snapshot (the replay check) into `out`.
///
/// # Safety
/// `env` must be a live handle; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_env_hash(env: *const turncoat_env, out: *mut u64) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::hash(env, out) }
}
