//! What every `_new` export does before it builds anything, written once.
//!
//! [`prologue`] sets the caller's handle slot to NULL first, so that a refused constructor
//! leaves no stale pointer there, then reads and checks the scenario description. The two
//! traitor constructors then read the reward method, the shaping and the networks' bytes
//! with [`traitor_parts`]. Every check runs before any environment exists.

use std::mem::MaybeUninit;
use std::ptr;

use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::{Behaviour, Scenario};

use crate::check::{input, optional_bytes, output};
use crate::status::Failure;
use crate::types::turncoat_scenario;

/// A constructor's start: the caller's handle slot, already NULL, and the checked scenario.
pub(crate) struct Prologue<'a, H> {
    /// Where the new handle goes ([`crate::handle::publish`]).
    pub(crate) out: &'a mut MaybeUninit<*mut H>,
    /// The caller's description, for the fields each constructor reads beyond the scenario.
    pub(crate) desc: &'a turncoat_scenario,
    /// The checked kernel scenario.
    pub(crate) scenario: Scenario,
}

/// Sets `*out` to NULL, then reads and checks `scenario`, in that order.
///
/// # Safety
/// `out` must be NULL or point to a writable `*mut H`; `scenario` must be NULL or point to
/// an initialised `turncoat_scenario` whose `map` is NULL or a NUL-terminated string; both
/// valid for `'a`.
pub(crate) unsafe fn prologue<'a, H>(
    out: *mut *mut H,
    scenario: *const turncoat_scenario,
) -> Result<Prologue<'a, H>, Failure> {
    // SAFETY: `out` is NULL or a writable slot valid for `'a` (this function's contract);
    // `output` refuses NULL and a misaligned pointer before it builds the reference.
    let out = unsafe { output(out, "out")? };
    out.write(ptr::null_mut());
    // SAFETY: `scenario` is NULL or an initialised description valid for `'a` (this
    // function's contract); `input` refuses NULL and a misaligned pointer.
    let desc = unsafe { input(scenario, "scenario")? };
    // SAFETY: `desc.map` is NULL or a NUL-terminated string (this function's contract).
    let scenario = unsafe { desc.scenario()? };
    Ok(Prologue { out, desc, scenario })
}

/// The reward and the networks' bytes of a traitor environment about to be built.
pub(crate) struct TraitorParts<'a> {
    /// The checked reward method.
    pub(crate) mode: TraitorRewardMode,
    /// The checked shaping weights.
    pub(crate) shaping: ShapingConfig,
    /// The scripted victim behaviour; an error only matters without a victim blob.
    pub(crate) behaviour: Result<Behaviour, Failure>,
    /// The victim network's blob, if any.
    pub(crate) victim_blob: Option<&'a [u8]>,
    /// The RND target network's blob, if any.
    pub(crate) rnd_target: Option<&'a [u8]>,
    /// The RND predictor's blob, if any.
    pub(crate) rnd_predictor: Option<&'a [u8]>,
}

/// Reads the method, the shaping, the scripted behaviour, then the blobs given as (pointer,
/// length in bytes) in the order victim network, RND target, RND predictor.
///
/// # Safety
/// Each blob pointer must be NULL with length 0, or point to that many initialised bytes
/// that stay unchanged for `'a`.
pub(crate) unsafe fn traitor_parts<'a>(
    desc: &turncoat_scenario,
    blobs: [(*const u8, usize); 3],
) -> Result<TraitorParts<'a>, Failure> {
    let (mode, shaping, behaviour) = (desc.mode()?, desc.shaping()?, desc.behaviour());
    let [(victim, victim_len), (target, target_len), (predictor, predictor_len)] = blobs;
    // SAFETY: each pair is NULL with length 0 or that many bytes valid for `'a` (this
    // function's contract); `optional_bytes` checks NULL, alignment and size first.
    let (victim_blob, rnd_target, rnd_predictor) = unsafe {
        (
            optional_bytes(victim, victim_len, "victim_blob")?,
            optional_bytes(target, target_len, "rnd_target")?,
            optional_bytes(predictor, predictor_len, "rnd_predictor")?,
        )
    };
    Ok(TraitorParts { mode, shaping, behaviour, victim_blob, rnd_target, rnd_predictor })
}
