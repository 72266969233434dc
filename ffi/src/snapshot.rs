//! Copying snapshot bytes out to the caller, shared by both environments.

use turncoat_kernel::tmdp::traitor_env::TRAITOR_SNAPSHOT_BYTES;

use crate::check::{check_pointer, output, output_prefix};
use crate::status::{turncoat_status, Failure};

/// Bytes that always hold a snapshot of either environment: the largest traitor-environment
/// snapshot (a world of 35 units and 16 victims' GRU hidden states of 64 floats).
pub const TURNCOAT_SNAPSHOT_MAX_BYTES: usize = 5184;
const _: () = assert!(TURNCOAT_SNAPSHOT_MAX_BYTES == TRAITOR_SNAPSHOT_BYTES);
const _: () = assert!(turncoat_kernel::capacity::MAX_SNAPSHOT_BYTES <= TURNCOAT_SNAPSHOT_MAX_BYTES);

/// Scratch space for one snapshot, so the needed length is known before copying out.
pub(crate) struct SnapshotBuffer {
    pub bytes: [u8; TURNCOAT_SNAPSHOT_MAX_BYTES],
}

impl SnapshotBuffer {
    pub fn new() -> Self {
        Self { bytes: [0; TURNCOAT_SNAPSHOT_MAX_BYTES] }
    }
}

/// Copies `bytes` into the caller's `out` of `len` bytes and stores the length in
/// `*written`; when `out` is too short, only `*written` (the length needed) is set.
///
/// # Safety
/// `out` must hold `len` writable bytes (or be NULL with `len` 0); `written` writable.
pub(crate) unsafe fn copy_variable(
    bytes: &[u8],
    out: *mut u8,
    len: usize,
    written: *mut usize,
    what: &str,
) -> Result<(), Failure> {
    // SAFETY: the caller's contract.
    let written = unsafe { output(written, "written")? };
    check_pointer(out.cast_const(), len, what)?;
    written.write(bytes.len());
    if len < bytes.len() {
        return Err(Failure::new(
            turncoat_status::BufferTooSmall,
            format_args!("{what} holds {len} bytes, {} needed", bytes.len()),
        ));
    }
    // SAFETY: the caller's contract; the length is checked above.
    let out = unsafe { output_prefix(out, len, bytes.len(), what)? };
    out.copy_from_slice(bytes);
    Ok(())
}

/// [`copy_variable`] for snapshots.
///
/// # Safety
/// As [`copy_variable`].
pub(crate) unsafe fn copy_snapshot(bytes: &[u8], out: *mut u8, len: usize, written: *mut usize) -> Result<(), Failure> {
    // SAFETY: forwarded contract.
    unsafe { copy_variable(bytes, out, len, written, "snapshot buffer") }
}
