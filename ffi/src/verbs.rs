//! The verbs both environments share, each written once over [`EnvHandle`]: the exported
//! `turncoat_env_*` and `turncoat_traitor_env_*` functions are one-line calls of these.
//!
//! Every function here has the contract of the export that calls it: `env` is NULL or a
//! live handle of type `H` from its `_new` (used by no other call meanwhile where it is
//! `*mut`), and each other pointer holds the number of elements its length says (or is
//! NULL with length 0). Checks run in argument order and before anything changes, so a
//! refused call leaves the environment as it was.

use crate::check::{input_exact, input_slice, optional_output, output, output_prefix};
use crate::guard::{guard, guard_value};
use crate::handle::{free, handle_mut, handle_ref, EnvHandle};
use crate::observe::{copy_masks, copy_observations, copy_state};
use crate::snapshot::{copy_snapshot, SnapshotBuffer};
use crate::status::turncoat_status;
use crate::types::turncoat_sizes;

/// `_free`: NULL is accepted; a handle of another type does not compile.
///
/// # Safety
/// `env` must be NULL or a handle from `H`'s `_new` not yet freed.
pub(crate) unsafe fn free_env<H: EnvHandle>(env: *mut H) {
    // SAFETY: the caller's contract.
    guard_value((), || unsafe { free(env) });
}

/// `_reset`: a new episode from `seed`.
///
/// # Safety
/// See the module documentation.
pub(crate) unsafe fn reset<H: EnvHandle>(env: *mut H, seed: u64) -> turncoat_status {
    guard(|| {
        // SAFETY: the caller's contract.
        let handle = unsafe { handle_mut(env)? };
        handle.mutate(|h| h.reset_episode(seed))
    })
}

/// `_step`: one action per agent of the handle's team; the record into `result` unless it
/// is NULL.
///
/// # Safety
/// See the module documentation.
pub(crate) unsafe fn step<H: EnvHandle>(
    env: *mut H,
    actions: *const u8,
    n_actions: usize,
    result: *mut H::Record,
) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call uses meanwhile (the export's
        // contract); `handle_mut` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_mut(env)? };
        let agents = handle.world().scenario().team_size(H::TEAM);
        // SAFETY: `actions` holds `n_actions` bytes (the export's contract); `input_exact` checks
        // NULL, alignment and the count before the slice is built.
        let actions = unsafe { input_exact(actions, n_actions, agents, "actions")? };
        // SAFETY: `result` is NULL or a writable record (the export's contract).
        let result = unsafe { optional_output(result, "result")? };
        handle.step_actions(actions)?;
        if let Some(result) = result {
            result.write(handle.last_record());
        }
        Ok(())
    })
}

/// `_step_observe`: `_step`, then the handle team's observations and masks as
/// `_observations` and `_action_masks` write them, in one call (what a caller stepping one
/// environment at a time reads every step). Every buffer is checked before the step, so a
/// refused call leaves the environment and the buffers as they were.
///
/// # Safety
/// See the module documentation.
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn step_observe<H: EnvHandle>(
    env: *mut H,
    actions: *const u8,
    n_actions: usize,
    result: *mut H::Record,
    observations: *mut f32,
    observations_len: usize,
    masks: *mut u8,
    masks_len: usize,
) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call uses meanwhile (the export's
        // contract); `handle_mut` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_mut(env)? };
        let s = handle.world().scenario();
        let agents = s.team_size(H::TEAM);
        // SAFETY: `actions` holds `n_actions` bytes (the export's contract); `input_exact` checks
        // NULL, alignment and the count before the slice is built.
        let actions = unsafe { input_exact(actions, n_actions, agents, "actions")? };
        // SAFETY: `result` is NULL or a writable record (the export's contract).
        let result = unsafe { optional_output(result, "result")? };
        let (obs_needed, masks_needed) = (s.obs_size(H::TEAM) * agents, s.n_actions() * agents);
        // SAFETY: `observations` holds `observations_len` writable floats (the export's contract);
        // `output_prefix` checks NULL, alignment and that they cover `obs_needed`.
        let obs = unsafe { output_prefix(observations, observations_len, obs_needed, "observations buffer")? };
        // SAFETY: `masks` holds `masks_len` writable bytes (the export's contract), checked as above.
        let masks = unsafe { output_prefix(masks, masks_len, masks_needed, "masks buffer")? };
        handle.step_actions(actions)?;
        if let Some(result) = result {
            result.write(handle.last_record());
        }
        // SAFETY: the slices checked above, passed on with their exact lengths.
        unsafe {
            copy_observations(handle.world(), H::TEAM, obs.as_mut_ptr(), obs.len())?;
            copy_masks(handle.world(), H::TEAM, masks.as_mut_ptr(), masks.len())
        }
    })
}

/// `_sizes`.
///
/// # Safety
/// See the module documentation.
pub(crate) unsafe fn sizes<H: EnvHandle>(env: *const H, out: *mut turncoat_sizes) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call mutates meanwhile (the export's
        // contract); `handle_ref` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_ref(env)? };
        // SAFETY: `out` is writable (the export's contract); `output` refuses NULL and misalignment.
        let out = unsafe { output(out, "out")? };
        out.write(turncoat_sizes::of(handle.world().scenario(), H::TEAM));
        Ok(())
    })
}

/// `_observations`: every agent's observation of the handle's team.
///
/// # Safety
/// See the module documentation.
pub(crate) unsafe fn observations<H: EnvHandle>(env: *const H, out: *mut f32, len: usize) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call mutates meanwhile (the export's
        // contract); `handle_ref` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_ref(env)? };
        // SAFETY: `out` holds `len` writable floats (the export's contract); the copy checks the
        // length it needs.
        unsafe { copy_observations(handle.world(), H::TEAM, out, len) }
    })
}

/// `_state`: the global state of the handle's team.
///
/// # Safety
/// See the module documentation.
pub(crate) unsafe fn state<H: EnvHandle>(env: *const H, out: *mut f32, len: usize) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call mutates meanwhile (the export's
        // contract); `handle_ref` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_ref(env)? };
        // SAFETY: `out` holds `len` writable floats (the export's contract); the copy checks the
        // length it needs.
        unsafe { copy_state(handle.world(), H::TEAM, out, len) }
    })
}

/// `_action_masks`: every agent's availability mask of the handle's team.
///
/// # Safety
/// See the module documentation.
pub(crate) unsafe fn action_masks<H: EnvHandle>(env: *const H, out: *mut u8, len: usize) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call mutates meanwhile (the export's
        // contract); `handle_ref` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_ref(env)? };
        // SAFETY: `out` holds `len` writable bytes (the export's contract); the copy checks the
        // length it needs.
        unsafe { copy_masks(handle.world(), H::TEAM, out, len) }
    })
}

/// `_last_step`: the record of the last step (or of the state no step has led to yet).
///
/// # Safety
/// See the module documentation.
pub(crate) unsafe fn last_step<H: EnvHandle>(env: *const H, out: *mut H::Record) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call mutates meanwhile (the export's
        // contract); `handle_ref` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_ref(env)? };
        // SAFETY: `out` is a writable record (the export's contract); `output` refuses NULL and
        // misalignment.
        unsafe { output(out, "out")? }.write(handle.last_record());
        Ok(())
    })
}

/// `_snapshot`: the snapshot into `out`, its length into `*written`.
///
/// # Safety
/// See the module documentation.
pub(crate) unsafe fn snapshot<H: EnvHandle>(
    env: *const H,
    out: *mut u8,
    len: usize,
    written: *mut usize,
) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call mutates meanwhile (the export's
        // contract); `handle_ref` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_ref(env)? };
        let mut buffer = SnapshotBuffer::new();
        let size = handle.write_snapshot(&mut buffer.bytes)?;
        // SAFETY: `out` holds `len` writable bytes and `written` is writable (the export's
        // contract); the copy checks both before it writes.
        unsafe { copy_snapshot(&buffer.bytes[..size], out, len, written) }
    })
}

/// `_restore`: the state of a snapshot of the same scenario; on error nothing changes.
///
/// # Safety
/// See the module documentation.
pub(crate) unsafe fn restore<H: EnvHandle>(env: *mut H, bytes: *const u8, len: usize) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call uses meanwhile (the export's
        // contract); `handle_mut` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_mut(env)? };
        // SAFETY: `bytes` holds `len` bytes (the export's contract); `input_slice` checks NULL,
        // alignment and size first.
        let bytes = unsafe { input_slice(bytes, len, "snapshot bytes")? };
        handle.restore_snapshot(bytes)
    })
}

/// `_hash`: the FNV-1a hash of the snapshot, the replay check.
///
/// # Safety
/// See the module documentation.
pub(crate) unsafe fn hash<H: EnvHandle>(env: *const H, out: *mut u64) -> turncoat_status {
    guard(|| {
        // SAFETY: `env` is NULL or a live handle no other call mutates meanwhile (the export's
        // contract); `handle_ref` refuses NULL, misalignment and a poisoned handle.
        let handle = unsafe { handle_ref(env)? };
        // SAFETY: `out` is writable (the export's contract); `output` refuses NULL and misalignment.
        unsafe { output(out, "out")? }.write(handle.snapshot_hash());
        Ok(())
    })
}
