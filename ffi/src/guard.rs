//! The panic boundary: every exported function runs its body through [`guard`] (or
//! [`guard_value`] where it returns something other than a status), so a panic becomes
//! `TURNCOAT_STATUS_PANIC` and a message instead of unwinding into C.

use std::any::Any;
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::status::{clear_last_error, set_last_error, turncoat_status, Failure};

/// Runs `body`, clearing the last error first; a failure or a panic sets it again.
///
/// `AssertUnwindSafe` is sound here because a handle whose call panicked half-way is marked
/// poisoned (see `crate::handle::Handle::mutate`) and refuses every later call but `_free`.
pub(crate) fn guard(body: impl FnOnce() -> Result<(), Failure>) -> turncoat_status {
    clear_last_error();
    match catch(body) {
        Ok(()) => turncoat_status::Ok,
        Err(failure) => {
            set_last_error(failure.message);
            failure.status
        }
    }
}

/// Runs `body`, turning a panic into a `Panic` failure (for work inside one entry point
/// that must go on after a part of it panicked, such as one environment of a batch).
pub(crate) fn catch<T>(body: impl FnOnce() -> Result<T, Failure>) -> Result<T, Failure> {
    catch_unwind(AssertUnwindSafe(body))
        .unwrap_or_else(|payload| Err(Failure::new(turncoat_status::Panic, panic_message(payload.as_ref()))))
}

/// Runs `body` for a function that cannot report a status; a panic gives `fallback`.
pub(crate) fn guard_value<T>(fallback: T, body: impl FnOnce() -> T) -> T {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(value) => value,
        Err(payload) => {
            set_last_error(panic_message(payload.as_ref()));
            fallback
        }
    }
}

fn panic_message(payload: &(dyn Any + Send)) -> String {
    let detail = payload
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| payload.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("(no message)");
    format!("turncoat panicked: {detail}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::status::copy_last_error;

    fn last_error() -> String {
        let mut buf = [0 as std::ffi::c_char; 256];
        let n = copy_last_error(&mut buf);
        buf[..n].iter().map(|&c| c as u8 as char).collect()
    }

    #[test]
    fn a_panic_becomes_a_status_and_a_message() {
        let status = guard(|| panic!("planted failure {}", 7));
        assert_eq!(status, turncoat_status::Panic);
        assert_eq!(last_error(), "turncoat panicked: planted failure 7");
        let status = guard(|| std::panic::panic_any(3_u8));
        assert_eq!(status, turncoat_status::Panic);
        assert_eq!(last_error(), "turncoat panicked: (no message)");
    }

    #[test]
    fn success_clears_the_last_error() {
        let status = guard(|| Err(Failure::argument("bad")));
        assert_eq!(status, turncoat_status::InvalidArgument);
        assert_eq!(last_error(), "bad");
        assert_eq!(guard(|| Ok(())), turncoat_status::Ok);
        assert_eq!(last_error(), "");
    }

    #[test]
    fn guard_value_falls_back_on_panic() {
        assert_eq!(guard_value(-1, || 5), 5);
        assert_eq!(guard_value(-1, || panic!("no")), -1);
    }
}
