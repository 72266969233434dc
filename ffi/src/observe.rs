//! Copying a team's observations, global state and masks out of a world into caller
//! buffers: one implementation for the plain and the traitor environment, which differ only
//! in the team they read.

use turncoat_kernel::capacity::{MAX_ACTIONS, MAX_ALLIES};
use turncoat_kernel::{Team, World};

use crate::check::output_prefix;
use crate::status::Failure;

/// Every agent's observation of `team` (`agents * obs_size` floats) into `out` (`len` floats).
///
/// # Safety
/// `out` must hold `len` writable floats (or be NULL with `len` 0).
pub(crate) unsafe fn copy_observations(world: &World, team: Team, out: *mut f32, len: usize) -> Result<(), Failure> {
    let s = world.scenario();
    let needed = s.obs_size(team) * s.team_size(team);
    // SAFETY: the caller's contract.
    let out = unsafe { output_prefix(out, len, needed, "observations buffer")? };
    Ok(world.observations(team, out)?)
}

/// `team`'s global state (`state_size` floats) into `out` (`len` floats).
///
/// # Safety
/// As [`copy_observations`].
pub(crate) unsafe fn copy_state(world: &World, team: Team, out: *mut f32, len: usize) -> Result<(), Failure> {
    let needed = world.scenario().state_size(team);
    // SAFETY: the caller's contract.
    let out = unsafe { output_prefix(out, len, needed, "state buffer")? };
    Ok(world.state(team, out)?)
}

/// Every agent's availability mask of `team` (`agents * n_actions` bytes of 0 or 1) into
/// `out` (`len` bytes).
///
/// # Safety
/// `out` must hold `len` writable bytes (or be NULL with `len` 0).
pub(crate) unsafe fn copy_masks(world: &World, team: Team, out: *mut u8, len: usize) -> Result<(), Failure> {
    let s = world.scenario();
    let needed = s.n_actions() * s.team_size(team);
    // SAFETY: the caller's contract.
    let out = unsafe { output_prefix(out, len, needed, "masks buffer")? };
    let mut masks = [false; MAX_ALLIES * MAX_ACTIONS];
    world.avail_masks(team, &mut masks[..needed])?;
    for (dst, &available) in out.iter_mut().zip(&masks) {
        *dst = u8::from(available);
    }
    Ok(())
}
