//! Turning the caller's opaque handle pointers into references, and the poison flag that
//! retires a handle whose call panicked half-way.
//!
//! Ownership is in the type, after rustls-ffi's `Castable`: a [`Handle`] is always boxed
//! ([`publish`] is the only way one reaches the caller) and [`free`] accepts nothing but a
//! `Handle`, so an export cannot free a pointer of another type, and each `_free` takes
//! the pointer type of its own `_new`.

use std::mem::MaybeUninit;

use turncoat_kernel::{Team, World};

use crate::check::check_pointer;
use crate::status::{turncoat_status, Failure};

/// A heap-allocated handle the caller owns between `_new` and `_free`.
pub(crate) trait Handle: Sized {
    /// The handle's name in messages ("env", "traitor env").
    const NAME: &'static str;
    fn poisoned(&mut self) -> &mut bool;
    fn is_poisoned(&self) -> bool;
    /// What left the handle poisoned, as the refusal of a later call names it.
    fn poisoned_by(&self) -> &str {
        "an earlier panic"
    }

    /// Runs a mutation with the poison flag raised; a panic inside leaves it raised.
    fn mutate<R>(&mut self, body: impl FnOnce(&mut Self) -> Result<R, Failure>) -> Result<R, Failure> {
        *self.poisoned() = true;
        let result = body(self);
        *self.poisoned() = false;
        result
    }
}

/// An environment handle: what the verbs of [`crate::verbs`] need of it, so that each verb
/// is written once for both environments.
pub(crate) trait EnvHandle: Handle {
    /// The step record `_step` and `_last_step` write.
    type Record: Copy;
    /// The team the caller acts for, observes and is sized by.
    const TEAM: Team;
    /// The world being stepped.
    fn world(&self) -> &World;
    /// The last step's record (or that of a state no step has led to yet).
    fn last_record(&self) -> Self::Record;
    /// Starts a new episode from `seed`; runs inside [`Handle::mutate`].
    fn reset_episode(&mut self, seed: u64) -> Result<(), Failure>;
    /// One step with one action per agent of [`Self::TEAM`] (the count is checked), or the
    /// failure that left the handle as it was.
    fn step_actions(&mut self, actions: &[u8]) -> Result<(), Failure>;
    /// Writes the snapshot into `out`; returns its length.
    fn write_snapshot(&self, out: &mut [u8]) -> Result<usize, Failure>;
    /// Restores a snapshot of the same scenario; on error nothing changes.
    fn restore_snapshot(&mut self, bytes: &[u8]) -> Result<(), Failure>;
    /// The FNV-1a hash of the snapshot.
    fn snapshot_hash(&self) -> u64;
}

fn poisoned_failure<H: Handle>(handle: &H) -> Failure {
    let (name, cause) = (H::NAME, handle.poisoned_by());
    Failure::new(turncoat_status::Panic, format_args!("this {name} was left unusable by {cause}; free it"))
}

/// The handle behind `ptr`, shared.
///
/// # Safety
/// Unless NULL, `ptr` must come from the matching `_new` and not have been freed, and no
/// other call may be using it mutably at the same time.
pub(crate) unsafe fn handle_ref<'a, H: Handle>(ptr: *const H) -> Result<&'a H, Failure> {
    if check_pointer(ptr, 1, H::NAME)? {
        return Err(Failure::null(H::NAME));
    }
    // SAFETY: checked non-NULL and aligned; liveness is the caller's contract.
    let handle = unsafe { &*ptr };
    if handle.is_poisoned() {
        return Err(poisoned_failure(handle));
    }
    Ok(handle)
}

/// The handle behind `ptr`, exclusive.
///
/// # Safety
/// As [`handle_ref`], and no other call may be using the handle at all.
pub(crate) unsafe fn handle_mut<'a, H: Handle>(ptr: *mut H) -> Result<&'a mut H, Failure> {
    if check_pointer(ptr.cast_const(), 1, H::NAME)? {
        return Err(Failure::null(H::NAME));
    }
    // SAFETY: checked non-NULL and aligned; liveness and exclusivity are the caller's contract.
    let handle = unsafe { &mut *ptr };
    if handle.is_poisoned() {
        return Err(poisoned_failure(handle));
    }
    Ok(handle)
}

/// Moves a new handle to the heap and hands it to the caller through `out`.
pub(crate) fn publish<H: Handle>(handle: Box<H>, out: &mut MaybeUninit<*mut H>) {
    out.write(Box::into_raw(handle));
}

/// Frees a handle from `_new`; NULL is accepted and does nothing.
///
/// # Safety
/// Unless NULL, `ptr` must come from the matching `_new` and not have been freed.
pub(crate) unsafe fn free<H: Handle>(ptr: *mut H) {
    if !ptr.is_null() {
        // SAFETY: by the contract, `ptr` is a live `Box::into_raw` result.
        drop(unsafe { Box::from_raw(ptr) });
    }
}

#[cfg(test)]
mod tests {
    use std::ptr;

    use crate::guard::catch;
    use crate::status::turncoat_status;
    use crate::{turncoat_env, turncoat_env_free, turncoat_env_new, turncoat_env_reset};
    use crate::{turncoat_env_hash, turncoat_scenario};

    use super::{handle_mut, Handle};

    /// A call that panics half-way through a mutation retires the handle: every later call
    /// reports PANIC instead of using a possibly half-updated environment; `_free` still works.
    #[test]
    fn a_panic_inside_a_mutation_poisons_the_handle() {
        let mut env: *mut turncoat_env = ptr::null_mut();
        // SAFETY: a local description and output.
        assert_eq!(unsafe { turncoat_env_new(&turncoat_scenario::default(), &mut env) }, turncoat_status::Ok);
        let failure = catch(|| {
            // SAFETY: the live handle made above.
            let handle = unsafe { handle_mut(env)? };
            handle.mutate(|_| -> Result<(), _> { panic!("planted") })
        })
        .unwrap_err();
        assert_eq!(failure.status, turncoat_status::Panic);
        let mut hash = 0;
        // SAFETY: the live (poisoned) handle.
        unsafe {
            assert_eq!(turncoat_env_reset(env, 1), turncoat_status::Panic);
            assert_eq!(turncoat_env_hash(env, &mut hash), turncoat_status::Panic);
            assert!((*env).is_poisoned());
            turncoat_env_free(env);
        }
    }
}
