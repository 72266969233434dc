//! What may never change: status numbers and struct layouts are part of the ABI.

use super::*;

/// Status numbers are part of the ABI: pinned here, never renumbered or reused.
#[test]
fn status_numbers_are_stable() {
    let pinned = [
        (S::Ok, 0, "TURNCOAT_STATUS_OK"),
        (S::NullParameter, 1, "TURNCOAT_STATUS_NULL_PARAMETER"),
        (S::BufferTooSmall, 2, "TURNCOAT_STATUS_BUFFER_TOO_SMALL"),
        (S::WrongLength, 3, "TURNCOAT_STATUS_WRONG_LENGTH"),
        (S::InvalidAction, 4, "TURNCOAT_STATUS_INVALID_ACTION"),
        (S::EpisodeOver, 5, "TURNCOAT_STATUS_EPISODE_OVER"),
        (S::MalformedBlob, 6, "TURNCOAT_STATUS_MALFORMED_BLOB"),
        (S::MalformedSnapshot, 7, "TURNCOAT_STATUS_MALFORMED_SNAPSHOT"),
        (S::InvalidScenario, 8, "TURNCOAT_STATUS_INVALID_SCENARIO"),
        (S::Panic, 9, "TURNCOAT_STATUS_PANIC"),
        (S::InvalidArgument, 10, "TURNCOAT_STATUS_INVALID_ARGUMENT"),
        (S::BlobMismatch, 11, "TURNCOAT_STATUS_BLOB_MISMATCH"),
        (S::MissingRnd, 12, "TURNCOAT_STATUS_MISSING_RND"),
        (S::KernelError, 13, "TURNCOAT_STATUS_KERNEL_ERROR"),
    ];
    for (status, number, name) in pinned {
        assert_eq!(status as u32, number);
        // SAFETY: static NUL-terminated strings.
        assert_eq!(unsafe { CStr::from_ptr(turncoat_status_name(number)) }.to_str().unwrap(), name);
    }
    // SAFETY: as above.
    assert_eq!(unsafe { CStr::from_ptr(turncoat_status_name(14)) }.to_str().unwrap(), "TURNCOAT_STATUS_UNKNOWN");
    // SAFETY: as above.
    assert_eq!(unsafe { CStr::from_ptr(turncoat_version()) }.to_str().unwrap(), env!("CARGO_PKG_VERSION"));
}

/// Struct sizes are part of the ABI; `ffi/python/tests/test_layout.py` pins the same numbers
/// for the ctypes mirrors.
#[test]
fn struct_sizes_are_pinned() {
    use std::mem::size_of;
    assert_eq!(size_of::<turncoat_scenario>(), 48);
    assert_eq!(size_of::<turncoat_sizes>(), 64); // eight size_t on a 64-bit target
    assert_eq!(size_of::<turncoat_traitor_step_result>(), 52);
    assert_eq!(size_of::<turncoat_env_step_result>(), 40);
    assert_eq!(size_of::<turncoat_layer_shape>(), 4);
    assert_eq!(std::mem::offset_of!(turncoat_scenario, seed), 24);
    assert_eq!(std::mem::offset_of!(turncoat_scenario, victim_behaviour), 40);
}
