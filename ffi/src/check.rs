//! Every pointer the caller hands in passes through [`check_pointer`] before it is read or
//! written: NULL, alignment and the byte size of `len` elements are checked, and only then is
//! a reference or a slice built.
//!
//! Conventions of the whole ABI:
//! - an array argument is a pointer and a length in elements; `NULL` with length 0 is an
//!   empty array, `NULL` with a non-zero length is `TURNCOAT_STATUS_NULL_PARAMETER`;
//! - an output array may be longer than what the call writes (the rest is untouched) and
//!   must not be shorter (`TURNCOAT_STATUS_BUFFER_TOO_SMALL`);
//! - an input array whose length is fixed by the environment (actions) must be exactly that
//!   long (`TURNCOAT_STATUS_WRONG_LENGTH`);
//! - every check runs before anything changes, so a refused call leaves the environment as
//!   it was.

use std::ffi::c_char;
use std::mem::{align_of, size_of, MaybeUninit};

use crate::status::{turncoat_status, Failure};

/// Checks that `ptr` may address `len` elements of `T`: not NULL (unless `len` is 0),
/// aligned, and no more than `isize::MAX` bytes. Returns whether the pointer is NULL.
pub(crate) fn check_pointer<T>(ptr: *const T, len: usize, what: &str) -> Result<bool, Failure> {
    if ptr.is_null() {
        return if len == 0 { Ok(true) } else { Err(Failure::null(what)) };
    }
    if !ptr.is_aligned() {
        return Err(Failure::new(
            turncoat_status::InvalidArgument,
            format_args!("{what} is not aligned to {} bytes", align_of::<T>()),
        ));
    }
    if len.checked_mul(size_of::<T>()).is_none_or(|bytes| bytes > isize::MAX as usize) {
        return Err(Failure::argument(format_args!("{what}: length {len} is too large")));
    }
    Ok(false)
}

/// An input array of `len` elements.
///
/// # Safety
/// Unless NULL, `ptr` must point to `len` initialised elements that stay valid and unchanged
/// for `'a`.
pub(crate) unsafe fn input_slice<'a, T>(ptr: *const T, len: usize, what: &str) -> Result<&'a [T], Failure> {
    if check_pointer(ptr, len, what)? {
        return Ok(&[]);
    }
    // SAFETY: checked non-NULL, aligned and within isize::MAX bytes; validity is the caller's
    // contract.
    Ok(unsafe { std::slice::from_raw_parts(ptr, len) })
}

/// An input array that must hold exactly `expected` elements.
///
/// # Safety
/// As [`input_slice`].
pub(crate) unsafe fn input_exact<'a, T>(
    ptr: *const T,
    len: usize,
    expected: usize,
    what: &str,
) -> Result<&'a [T], Failure> {
    // SAFETY: forwarded contract.
    let slice = unsafe { input_slice(ptr, len, what)? };
    if slice.len() != expected {
        return Err(Failure::wrong_length(what, len, expected));
    }
    Ok(slice)
}

/// An optional input byte buffer (a weight blob): `NULL` with length 0 means "none".
///
/// # Safety
/// As [`input_slice`].
pub(crate) unsafe fn optional_bytes<'a>(ptr: *const u8, len: usize, what: &str) -> Result<Option<&'a [u8]>, Failure> {
    if check_pointer(ptr, len, what)? {
        return Ok(None);
    }
    // SAFETY: forwarded contract.
    Ok(Some(unsafe { input_slice(ptr, len, what)? }))
}

/// Element types that every bit pattern inhabits, so a caller's buffer of them may be
/// viewed as a Rust slice before it is written (floats, bytes, C chars).
pub(crate) trait AnyBits: Copy {}
impl AnyBits for f32 {}
impl AnyBits for u8 {}
impl AnyBits for i8 {}

/// The first `needed` elements of an output array of `len` elements.
///
/// # Safety
/// Unless NULL, `ptr` must point to `len` writable elements, not aliased by any other
/// argument, valid for `'a`.
pub(crate) unsafe fn output_prefix<'a, T: AnyBits>(
    ptr: *mut T,
    len: usize,
    needed: usize,
    what: &str,
) -> Result<&'a mut [T], Failure> {
    let is_null = check_pointer(ptr.cast_const(), len, what)?;
    if len < needed {
        return Err(Failure::too_small(what, len, needed));
    }
    if is_null {
        return Ok(&mut []);
    }
    // SAFETY: checked as above; `needed <= len`; every bit pattern is a valid `T`.
    Ok(unsafe { std::slice::from_raw_parts_mut(ptr, needed) })
}

/// The first `needed` slots of an output array of records (structs, status codes), which
/// are written and never read.
///
/// # Safety
/// As [`output_prefix`].
pub(crate) unsafe fn output_records<'a, T>(
    ptr: *mut T,
    len: usize,
    needed: usize,
    what: &str,
) -> Result<&'a mut [MaybeUninit<T>], Failure> {
    let is_null = check_pointer(ptr.cast_const(), len, what)?;
    if len < needed {
        return Err(Failure::too_small(what, len, needed));
    }
    if is_null {
        return Ok(&mut []);
    }
    // SAFETY: checked as above; `MaybeUninit` makes no claim on the current contents.
    Ok(unsafe { std::slice::from_raw_parts_mut(ptr.cast::<MaybeUninit<T>>(), needed) })
}

/// A required output value, to be written (never read).
///
/// # Safety
/// Unless NULL, `ptr` must point to a writable `T`, valid for `'a` and not aliased.
pub(crate) unsafe fn output<'a, T>(ptr: *mut T, what: &str) -> Result<&'a mut MaybeUninit<T>, Failure> {
    if check_pointer(ptr.cast_const(), 1, what)? {
        return Err(Failure::null(what));
    }
    // SAFETY: checked non-NULL and aligned; `MaybeUninit` makes no claim on the contents.
    Ok(unsafe { &mut *ptr.cast::<MaybeUninit<T>>() })
}

/// An output value the caller may leave out with `NULL`.
///
/// # Safety
/// As [`output`].
pub(crate) unsafe fn optional_output<'a, T>(
    ptr: *mut T,
    what: &str,
) -> Result<Option<&'a mut MaybeUninit<T>>, Failure> {
    if ptr.is_null() {
        return Ok(None);
    }
    // SAFETY: forwarded contract.
    Ok(Some(unsafe { output(ptr, what)? }))
}

/// A required input value.
///
/// # Safety
/// Unless NULL, `ptr` must point to an initialised `T` valid for `'a`.
pub(crate) unsafe fn input<'a, T>(ptr: *const T, what: &str) -> Result<&'a T, Failure> {
    if check_pointer(ptr, 1, what)? {
        return Err(Failure::null(what));
    }
    // SAFETY: checked non-NULL and aligned.
    Ok(unsafe { &*ptr })
}

/// The bytes before the NUL of a string read one byte at a time, at most `max` bytes with
/// the NUL; `None` when no NUL comes within them (a longer string is refused rather than
/// scanned on, so a missing terminator costs at most `max` bytes read).
///
/// # Safety
/// `ptr` must be non-NULL and readable up to its NUL or `max` bytes, whichever comes first.
pub(crate) unsafe fn bounded_c_string(ptr: *const c_char, max: usize) -> Option<Vec<u8>> {
    let mut bytes = Vec::with_capacity(max);
    for offset in 0..max {
        // SAFETY: bytes before the NUL are readable by the contract; we stop at the NUL.
        let byte = unsafe { *ptr.add(offset) } as u8;
        if byte == 0 {
            return Some(bytes);
        }
        bytes.push(byte);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn null_pointers() {
        assert!(check_pointer::<f32>(std::ptr::null(), 0, "x").unwrap());
        let e = check_pointer::<f32>(std::ptr::null(), 3, "obs").unwrap_err();
        assert_eq!(e.status, turncoat_status::NullParameter);
        assert_eq!(e.message, "obs is NULL");
    }

    #[test]
    fn misaligned_and_oversized() {
        let data = [0u32; 4];
        let odd = (data.as_ptr() as usize + 1) as *const u32;
        let e = check_pointer(odd, 1, "buf").unwrap_err();
        assert_eq!(e.status, turncoat_status::InvalidArgument);
        let e = check_pointer(data.as_ptr(), usize::MAX / 2, "buf").unwrap_err();
        assert_eq!(e.status, turncoat_status::InvalidArgument);
    }

    #[test]
    fn output_lengths() {
        let mut buf = [0.0f32; 4];
        // SAFETY: `buf` is a live local array of 4.
        unsafe {
            assert_eq!(output_prefix(buf.as_mut_ptr(), 4, 3, "b").unwrap().len(), 3);
            let e = output_prefix(buf.as_mut_ptr(), 2, 3, "b").unwrap_err();
            assert_eq!(e.status, turncoat_status::BufferTooSmall);
            let e = output_prefix::<f32>(std::ptr::null_mut(), 0, 3, "b").unwrap_err();
            assert_eq!(e.status, turncoat_status::BufferTooSmall);
            let e = input_exact(buf.as_ptr(), 4, 3, "a").unwrap_err();
            assert_eq!(e.status, turncoat_status::WrongLength);
        }
    }
}
