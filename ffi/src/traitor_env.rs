//! `turncoat_traitor_env`: the kernel's `TraitorEnv`. The caller acts for the traitors only;
//! the frozen victim policy (a network blob or a scripted behaviour) and the RND potential
//! run inside the kernel.

use turncoat_kernel::capacity::MAX_TRAITORS;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
use turncoat_kernel::tmdp::rnd::Rnd;
use turncoat_kernel::tmdp::traitor_env::{TraitorEnv, TraitorStep};
use turncoat_kernel::{Behaviour, Scenario, Team, World};

use crate::check::{input_exact, input_slice, optional_bytes, optional_output, output_prefix, output_records};
use crate::constructor::{prologue, traitor_parts, Prologue, TraitorParts};
use crate::guard::{catch, guard};
use crate::handle::{handle_mut, handle_ref, publish, EnvHandle, Handle};
use crate::status::{turncoat_status, Failure};
use crate::types::{turncoat_outcome, turncoat_scenario, turncoat_sizes, turncoat_traitor_step_result, Deaths};
use crate::verbs;

/// The traitor environment (opaque). Create with `turncoat_traitor_env_new`, free with
/// `turncoat_traitor_env_free`. Not thread-safe: one call at a time per handle; distinct
/// handles may be used from distinct threads.
#[allow(non_camel_case_types)]
pub struct turncoat_traitor_env {
    env: TraitorEnv,
    last: turncoat_traitor_step_result,
    poisoned: bool,
    /// Frozen traitors attached by `turncoat_traitor_env_set_traitor_policy`.
    traitors: Option<Box<FrozenTraitors>>,
}

impl Handle for turncoat_traitor_env {
    const NAME: &'static str = "traitor env";
    fn poisoned(&mut self) -> &mut bool {
        &mut self.poisoned
    }
    fn is_poisoned(&self) -> bool {
        self.poisoned
    }
}

impl EnvHandle for turncoat_traitor_env {
    type Record = turncoat_traitor_step_result;
    const TEAM: Team = Team::Traitors;
    fn world(&self) -> &World {
        self.env.world()
    }
    fn last_record(&self) -> turncoat_traitor_step_result {
        self.last
    }
    fn reset_episode(&mut self, seed: u64) -> Result<(), Failure> {
        self.env.reset(seed)?;
        self.last = current_record(&self.env);
        self.zero_traitor_memory();
        Ok(())
    }
    fn step_actions(&mut self, actions: &[u8]) -> Result<(), Failure> {
        self.mutate(|h| {
            let next = match &h.traitors {
                Some(frozen) => frozen.next_memory(h.env.world())?,
                None => None,
            };
            let step = h.env.step(actions)?;
            if let (Some(frozen), Some(next)) = (&mut h.traitors, next) {
                frozen.memory = next;
            }
            h.last = step_record(&h.env, &step);
            Ok(())
        })
    }
    fn write_snapshot(&self, out: &mut [u8]) -> Result<usize, Failure> {
        Ok(self.env.snapshot(out)?)
    }
    fn restore_snapshot(&mut self, bytes: &[u8]) -> Result<(), Failure> {
        self.mutate(|h| {
            h.env.restore(bytes)?;
            h.last = current_record(&h.env);
            h.zero_traitor_memory();
            Ok(())
        })
    }
    fn snapshot_hash(&self) -> u64 {
        self.env.hash()
    }
}

impl turncoat_traitor_env {
    /// Zeroes the frozen traitors' hidden states (a reset or a restore).
    fn zero_traitor_memory(&mut self) {
        if let Some(frozen) = &mut self.traitors {
            frozen.memory.reset();
        }
    }
}

/// The record of a state that no step has led to yet (after new, reset, restore).
fn current_record(env: &TraitorEnv) -> turncoat_traitor_step_result {
    let world = env.world();
    let phi = env.phi();
    step_record(
        env,
        &TraitorStep {
            traitor_reward: 0.0,
            victim_reward: 0.0,
            phi,
            phi_next: phi,
            shaping: 0.0,
            outcome: world.outcome(),
            victims_killed: 0,
            traitors_killed: 0,
            enemies_killed: 0,
        },
    )
}

fn step_record(env: &TraitorEnv, step: &TraitorStep) -> turncoat_traitor_step_result {
    let dead = Deaths::of(env.world());
    turncoat_traitor_step_result {
        traitor_reward: step.traitor_reward,
        victim_reward: step.victim_reward,
        phi: step.phi,
        phi_next: step.phi_next,
        shaping: step.shaping,
        outcome: turncoat_outcome::from(step.outcome),
        steps: u32::from(env.world().steps()),
        victims_killed: u32::from(step.victims_killed),
        traitors_killed: u32::from(step.traitors_killed),
        enemies_killed: u32::from(step.enemies_killed),
        victims_dead: dead.victims,
        traitors_dead: dead.traitors,
        enemies_dead: dead.enemies,
    }
}

/// Creates a traitor environment of `scenario`, reset to `scenario->seed`.
///
/// Victims: the network in `victim_blob`, mapping `victim obs + victims` inputs to
/// `n_actions` outputs: an MLP (a `turncoat_mlp_blob_encode` blob) or EPyMARL's recurrent
/// agent (a GRU blob written by the host, format version 2), whose per-victim hidden states
/// the environment keeps, zeroes at every reset and carries in its snapshots; or, when it
/// is NULL with length 0, the scripted `scenario->victim_behaviour`. RND: both
/// `rnd_target` and `rnd_predictor` (each `2 * victims -> ... -> 64`) or neither; methods
/// `rnd` and `cuda2` need them. On success `*out` receives the handle; on failure it is set
/// to NULL.
///
/// # Safety
/// `scenario` must point to a valid `turncoat_scenario`; each blob pointer must hold its
/// length in bytes (or be NULL with length 0); `out` must be writable.
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn turncoat_traitor_env_new(
    scenario: *const turncoat_scenario,
    victim_blob: *const u8,
    victim_blob_len: usize,
    rnd_target: *const u8,
    rnd_target_len: usize,
    rnd_predictor: *const u8,
    rnd_predictor_len: usize,
    out: *mut *mut turncoat_traitor_env,
) -> turncoat_status {
    guard(|| {
        // SAFETY: `out` is writable and `scenario` a valid description (the export's contract).
        let Prologue { out, desc, scenario } = unsafe { prologue(out, scenario)? };
        let blobs = [(victim_blob, victim_blob_len), (rnd_target, rnd_target_len), (rnd_predictor, rnd_predictor_len)];
        let TraitorParts { mode, shaping, behaviour, victim_blob, rnd_target, rnd_predictor } =
            // SAFETY: each blob pointer holds its length in bytes or is NULL with length 0
            // (the export's contract).
            unsafe { traitor_parts(desc, blobs)? };
        let seed = desc.seed;
        let handle = on_build_stack(move || {
            let (victim_policy, rnd) = traitor_networks(&scenario, victim_blob, behaviour, rnd_target, rnd_predictor)?;
            let env = TraitorEnv::new(scenario, seed, victim_policy, rnd, mode, shaping)?;
            let last = current_record(&env);
            Ok(Box::new(turncoat_traitor_env { env, last, poisoned: false, traitors: None }))
        })?;
        publish(handle, out);
        Ok(())
    })
}

/// The victim policy (the blob's network, else the scripted behaviour) and the RND module
/// (both blobs or neither) of a traitor environment being built.
pub(crate) fn traitor_networks(
    scenario: &Scenario,
    victim_blob: Option<&[u8]>,
    behaviour: Result<Behaviour, Failure>,
    rnd_target: Option<&[u8]>,
    rnd_predictor: Option<&[u8]>,
) -> Result<(AgentPolicy, Option<Rnd>), Failure> {
    let victim_policy = match victim_blob {
        Some(blob) => AgentPolicy::from_blob(blob, scenario, Team::Victims)?,
        None => AgentPolicy::Scripted(behaviour?),
    };
    let rnd = match (rnd_target, rnd_predictor) {
        (Some(target), Some(predictor)) => Some(Rnd::from_blobs(target, predictor, scenario.victims())?),
        (None, None) => None,
        _ => return Err(Failure::argument("give both RND blobs (target and predictor) or neither")),
    };
    Ok((victim_policy, rnd))
}

/// Stack of the thread that builds a traitor environment.
const BUILD_STACK_BYTES: usize = 64 << 20;

/// Runs `build` on a scoped thread with a large stack and returns its result.
///
/// A `TraitorEnv` holds its networks inline (about 400 KiB), and `TraitorEnv::new` returns
/// it by value: an unoptimised build keeps many copies in one frame (over 8 MiB measured
/// under AddressSanitizer), more than a caller's main thread may have. Building on a thread
/// of our own makes `_new` safe on any caller stack; the environment then lives in its `Box`
/// and no later call moves it.
pub(crate) fn on_build_stack<T: Send>(build: impl FnOnce() -> Result<T, Failure> + Send) -> Result<T, Failure> {
    std::thread::scope(|scope| {
        let worker = std::thread::Builder::new()
            .name("turncoat-build".into())
            .stack_size(BUILD_STACK_BYTES)
            .spawn_scoped(scope, || catch(build))
            .map_err(|e| {
                Failure::new(turncoat_status::KernelError, format_args!("cannot start the build thread: {e}"))
            })?;
        worker.join().unwrap_or_else(|_| {
            Err(Failure::new(turncoat_status::Panic, "turncoat panicked while building the environment"))
        })
    })
}

/// Frees a traitor environment; NULL is accepted. Freeing twice is forbidden.
///
/// # Safety
/// `env` must be NULL or a handle from `turncoat_traitor_env_new` not yet freed.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_free(env: *mut turncoat_traitor_env) {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::free_env(env) }
}

/// Starts a new episode from `seed` (the scripted victims' generator is reseeded and the
/// recurrent victims' hidden states are zeroed too).
///
/// # Safety
/// `env` must be a live handle, used by no other call meanwhile.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_reset(env: *mut turncoat_traitor_env, seed: u64) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::reset(env, seed) }
}

/// Steps with one action per traitor (`n_actions` must be `sizes.agents`); the kernel picks
/// the victims' actions. Writes the step record to `result` unless it is NULL. A refused
/// step (wrong count, forbidden action, episode over) changes nothing.
///
/// # Safety
/// `env` must be a live handle used by no other call meanwhile; `actions` must hold
/// `n_actions` bytes; `result` must be NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_step(
    env: *mut turncoat_traitor_env,
    actions: *const u8,
    n_actions: usize,
    result: *mut turncoat_traitor_step_result,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::step(env, actions, n_actions, result) }
}

/// `turncoat_traitor_env_step`, then writes every agent's observation into `observations` and mask into
/// `masks` as `turncoat_traitor_env_observations` and `turncoat_traitor_env_action_masks` do, in one call.
/// Every argument is checked before the step: a refused call changes nothing.
///
/// # Safety
/// `env` must be a live handle used by no other call meanwhile; `actions` must hold
/// `n_actions` bytes; `result` must be NULL or writable; `observations` must hold
/// `observations_len` writable floats and `masks` `masks_len` writable bytes.
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn turncoat_traitor_env_step_observe(
    env: *mut turncoat_traitor_env,
    actions: *const u8,
    n_actions: usize,
    result: *mut turncoat_traitor_step_result,
    observations: *mut f32,
    observations_len: usize,
    masks: *mut u8,
    masks_len: usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::step_observe(env, actions, n_actions, result, observations, observations_len, masks, masks_len) }
}

/// Steps `n_envs` traitor environments in one call. `actions` holds every environment's
/// traitor actions back to back (`sum of sizes.agents` bytes, environment order); `results`
/// and `statuses` (each at least `n_envs` long) receive each environment's step record and
/// status.
///
/// Arguments are checked first: a NULL or repeated handle, or a wrong `n_actions`, refuses
/// the whole batch and steps nothing. Then each environment steps on its own: one that
/// refuses its actions (or whose episode is over) is left as it was, with its status in
/// `statuses[k]` and its unchanged last record in `results[k]`, while the others step. The
/// call returns OK when every environment stepped, else the first failing environment's
/// status (the last-error message names it).
///
/// # Safety
/// `envs` must hold `n_envs` live, distinct handles, used by no other call meanwhile;
/// `actions` must hold `n_actions` bytes; `results` and `statuses` must hold `n_results` and
/// `n_statuses` writable elements and overlap nothing else.
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn turncoat_traitor_env_step_batch(
    envs: *const *mut turncoat_traitor_env,
    n_envs: usize,
    actions: *const u8,
    n_actions: usize,
    results: *mut turncoat_traitor_step_result,
    n_results: usize,
    statuses: *mut turncoat_status,
    n_statuses: usize,
) -> turncoat_status {
    guard(|| {
        // SAFETY: `envs` holds `n_envs` handle pointers (the export's contract); `input_slice`
        // checks NULL, alignment and size first.
        let envs = unsafe { input_slice(envs, n_envs, "envs")? };
        // SAFETY: `results` holds `n_results` writable records overlapping nothing else (the
        // export's contract); `output_records` checks NULL, alignment and the count.
        let results = unsafe { output_records(results, n_results, n_envs, "results")? };
        // SAFETY: `statuses` holds `n_statuses` writable codes overlapping nothing else (the
        // export's contract), checked as `results`.
        let statuses = unsafe { output_records(statuses, n_statuses, n_envs, "statuses")? };
        if let Some(k) = envs.iter().position(|env| env.is_null()) {
            return Err(Failure::null(&format!("envs[{k}]")));
        }
        let mut sorted = envs.to_vec();
        sorted.sort_unstable();
        if sorted.windows(2).any(|pair| pair[0] == pair[1]) {
            return Err(Failure::argument("a handle appears twice in envs"));
        }
        // Every handle is checked (and its traitor count read) before any of them steps.
        let mut counts = Vec::with_capacity(envs.len());
        for (k, &env) in envs.iter().enumerate() {
            // SAFETY: non-NULL; liveness is the caller's contract.
            let handle = unsafe { handle_ref(env.cast_const()) }
                .map_err(|failure| failure.context(format_args!("envs[{k}]")))?;
            counts.push(handle.env.scenario().traitors());
        }
        let needed = counts.iter().sum();
        // SAFETY: `actions` holds `n_actions` bytes (the export's contract); `input_exact` checks
        // NULL, alignment and that they are the traitors' total.
        let actions = unsafe { input_exact(actions, n_actions, needed, "actions")? };

        let mut first_failure: Option<Failure> = None;
        let mut offset = 0;
        for (k, (((&env, &count), result), status)) in envs.iter().zip(&counts).zip(results).zip(statuses).enumerate() {
            let mine = &actions[offset..offset + count];
            offset += count;
            let stepped = catch(|| {
                // SAFETY: non-NULL, distinct and live: no two `&mut` alias.
                let handle = unsafe { handle_mut(env)? };
                let stepped = handle.step_actions(mine);
                result.write(handle.last);
                stepped
            });
            match stepped {
                Ok(()) => {
                    status.write(turncoat_status::Ok);
                }
                Err(failure) => {
                    status.write(failure.status);
                    first_failure.get_or_insert(failure.context(format_args!("envs[{k}]")));
                }
            }
        }
        first_failure.map_or(Ok(()), Err)
    })
}

/// Writes the environment's sizes (`agents` is the number of traitors; observations and
/// state are the traitors', which see every unit).
///
/// # Safety
/// `env` must be a live handle; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_sizes(
    env: *const turncoat_traitor_env,
    out: *mut turncoat_sizes,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::sizes(env, out) }
}

/// Copies every traitor's observation (`agents * obs_size` floats, traitor order) into
/// `out`, which holds `len` floats.
///
/// # Safety
/// `env` must be a live handle; `out` must hold `len` writable floats.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_observations(
    env: *const turncoat_traitor_env,
    out: *mut f32,
    len: usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::observations(env, out, len) }
}

/// Copies the traitors' global state (`state_size` floats) into `out` (`len` floats).
///
/// # Safety
/// `env` must be a live handle; `out` must hold `len` writable floats.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_state(
    env: *const turncoat_traitor_env,
    out: *mut f32,
    len: usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::state(env, out, len) }
}

/// Copies every traitor's availability mask (`agents * n_actions` bytes of 0 or 1, traitor
/// order) into `out`, which holds `len` bytes.
///
/// # Safety
/// `env` must be a live handle; `out` must hold `len` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_action_masks(
    env: *const turncoat_traitor_env,
    out: *mut u8,
    len: usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::action_masks(env, out, len) }
}

/// Copies the last step's record into `out` (see `turncoat_traitor_step_result`).
///
/// # Safety
/// `env` must be a live handle; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_last_step(
    env: *const turncoat_traitor_env,
    out: *mut turncoat_traitor_step_result,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::last_step(env, out) }
}

/// Writes the potentials of the current state: `*stored` = Phi(s_t, t) as computed when
/// the state was reached (what the next step's shaping uses), `*current` = Phi(s_t) under
/// the predictor loaded now. Both are 0 without RND. Either pointer may be NULL.
///
/// # Safety
/// `env` must be a live handle; `stored` and `current` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_potential(
    env: *const turncoat_traitor_env,
    stored: *mut f32,
    current: *mut f32,
) -> turncoat_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let handle = unsafe { handle_ref(env)? };
        // SAFETY: `stored` is NULL or writable (the export's contract).
        let stored = unsafe { optional_output(stored, "stored")? };
        // SAFETY: `current` is NULL or writable (the export's contract).
        let current = unsafe { optional_output(current, "current")? };
        let now = handle.env.potential()?;
        if let Some(stored) = stored {
            stored.write(handle.env.phi());
        }
        if let Some(current) = current {
            current.write(now);
        }
        Ok(())
    })
}

/// Replaces the RND predictor's weights (the host keeps training it). The stored Phi of
/// the current state is kept, as dynamic PBRS requires. On error the old predictor stays.
///
/// # Safety
/// `env` must be a live handle used by no other call meanwhile; `blob` must hold `len`
/// bytes.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_replace_predictor(
    env: *mut turncoat_traitor_env,
    blob: *const u8,
    len: usize,
) -> turncoat_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let handle = unsafe { handle_mut(env)? };
        // SAFETY: `blob` holds `len` bytes (the export's contract); `input_slice` checks NULL,
        // alignment and size first.
        let blob = unsafe { input_slice(blob, len, "predictor blob")? };
        handle.mutate(|h| Ok(h.env.replace_predictor(blob)?))
    })
}

/// Writes the environment's snapshot (magic and version, method, world, scripted-victim
/// generator, stored Phi, recurrent victims' hidden states) into `out` (`len` bytes;
/// `TURNCOAT_SNAPSHOT_MAX_BYTES` always suffice) and its length into `*written`. When `len`
/// is too small, nothing is copied, `*written` receives the length needed and the status is
/// BUFFER_TOO_SMALL. Networks are not part of a snapshot.
///
/// # Safety
/// `env` must be a live handle; `out` must hold `len` writable bytes; `written` writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_snapshot(
    env: *const turncoat_traitor_env,
    out: *mut u8,
    len: usize,
    written: *mut usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::snapshot(env, out, len, written) }
}

/// Restores a snapshot of a traitor environment of the same scenario, method, RND module
/// and victim network shape; a snapshot whose stored Phi or hidden states could not come
/// from such an environment (NaN, negative) is refused too (MALFORMED_SNAPSHOT). On error
/// nothing changes. The last-step record afterwards describes the restored state.
///
/// # Safety
/// `env` must be a live handle used by no other call meanwhile; `bytes` must hold `len`
/// bytes.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_restore(
    env: *mut turncoat_traitor_env,
    bytes: *const u8,
    len: usize,
) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::restore(env, bytes, len) }
}

/// Writes the FNV-1a hash of the environment's snapshot (the replay check) into `out`.
///
/// # Safety
/// `env` must be a live handle; `out` writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_hash(env: *const turncoat_traitor_env, out: *mut u64) -> turncoat_status {
    // SAFETY: the caller's contract, which is the verb's.
    unsafe { verbs::hash(env, out) }
}

/// Frozen traitors attached to a traitor environment: a trained network whose greedy
/// choices `turncoat_traitor_env_traitor_actions` gives, and its per-traitor hidden states.
struct FrozenTraitors {
    policy: AgentPolicy,
    memory: AgentMemory,
}

impl FrozenTraitors {
    /// The traitors' greedy actions on `world` into `actions`, and the hidden states after
    /// the pass (the current ones are left as they are).
    fn decide(&self, world: &World, actions: &mut [u8]) -> Result<AgentMemory, Failure> {
        let mut memory = self.memory.clone();
        // A network draws nothing from the generator; it only needs one to call.
        self.policy.act(world, Team::Traitors, &mut KernelRng::new(0, 0), &mut memory, actions)?;
        Ok(memory)
    }

    /// The hidden states after the pass on `world`, which a step from `world` moves to
    /// whatever actions it takes (a GRU's update reads the observation, not the action).
    fn next_memory(&self, world: &World) -> Result<Option<AgentMemory>, Failure> {
        if self.policy.hidden_width() == 0 {
            return Ok(None);
        }
        let mut actions = [0u8; MAX_TRAITORS];
        Ok(Some(self.decide(world, &mut actions[..world.scenario().traitors()])?))
    }
}

/// Attaches frozen traitors: the network in `traitor_blob`, an MLP or EPyMARL's recurrent
/// agent (GRU) mapping `traitor obs + traitors` inputs to `n_actions` outputs, as
/// `turncoat train-traitors` exports it. `turncoat_traitor_env_traitor_actions` then gives
/// its greedy actions, to pass to `turncoat_traitor_env_step` (so a caller can watch trained
/// traitors play). A recurrent network's per-traitor hidden states start at zero, advance at
/// every step from the state before it (whatever actions the step takes), and are zeroed at
/// every reset and restore: they are not part of a snapshot. NULL with length 0 detaches
/// the traitors. On error nothing changes.
///
/// # Safety
/// `env` must be a live handle used by no other call meanwhile; `traitor_blob` must hold
/// `traitor_blob_len` bytes (or be NULL with length 0).
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_set_traitor_policy(
    env: *mut turncoat_traitor_env,
    traitor_blob: *const u8,
    traitor_blob_len: usize,
) -> turncoat_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let handle = unsafe { handle_mut(env)? };
        // SAFETY: the caller's contract.
        let blob = unsafe { optional_bytes(traitor_blob, traitor_blob_len, "traitor_blob")? };
        let scenario = *handle.env.scenario();
        let traitors = match blob {
            None => None,
            // Built on the large stack: a GRU network is about 155 KiB, returned by value.
            Some(blob) => Some(on_build_stack(move || {
                let policy = AgentPolicy::from_blob(blob, &scenario, Team::Traitors)?;
                Ok(Box::new(FrozenTraitors { policy, memory: AgentMemory::new() }))
            })?),
        };
        handle.traitors = traitors;
        Ok(())
    })
}

/// Writes the attached frozen traitors' greedy actions for the current state into
/// `actions` (`n_actions` at least `sizes.agents`; a dead traitor's is no-op, 0). Changes
/// nothing: calling it twice gives the same actions. INVALID_ARGUMENT when no traitors are
/// attached (`turncoat_traitor_env_set_traitor_policy`).
///
/// # Safety
/// `env` must be a live handle; `actions` must hold `n_actions` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn turncoat_traitor_env_traitor_actions(
    env: *const turncoat_traitor_env,
    actions: *mut u8,
    n_actions: usize,
) -> turncoat_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let handle = unsafe { handle_ref(env)? };
        let traitors = handle.env.scenario().traitors();
        // SAFETY: the caller's contract.
        let out = unsafe { output_prefix(actions, n_actions, traitors, "actions")? };
        let frozen = handle.traitors.as_ref().ok_or_else(|| {
            Failure::argument("no frozen traitors attached (turncoat_traitor_env_set_traitor_policy)")
        })?;
        frozen.decide(handle.env.world(), out)?;
        Ok(())
    })
}

#[cfg(test)]
#[path = "frozen_traitors_tests.rs"]
mod frozen_traitors_tests;
