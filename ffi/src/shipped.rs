//! The shipped victims (`assets/victims/`), embedded in the library so that a caller with the
//! library alone (a Python wheel, say) can attack a trained victim: `turncoat_shipped_victim`
//! gives a name's blob, ready for `turncoat_traitor_env_new`, and
//! `turncoat_shipped_victim_name` lists the names.

use std::ffi::{c_char, CString};
use std::sync::OnceLock;

use crate::check::{bounded_c_string, output};
use crate::guard::{guard, guard_value};
use crate::status::{turncoat_status, Failure};

/// `(name, blob)` of every shipped victim, the one list the host embeds too.
const SHIPPED_VICTIMS: &[(&str, &[u8])] = include!("../../assets/victims/shipped.rs");

/// The shipped victim called `name`.
fn shipped_victim(name: &[u8]) -> Option<&'static [u8]> {
    SHIPPED_VICTIMS.iter().find(|(known, _)| known.as_bytes() == name).map(|(_, blob)| *blob)
}

/// Longest name read, NUL included: longer than every shipped name, so a string that has no
/// NUL within it is no shipped name and is not scanned on.
const MAX_NAME: usize = 64;

/// The unknown-name failure, listing the names there are.
fn unknown(name: &[u8]) -> Failure {
    let names: Vec<&str> = SHIPPED_VICTIMS.iter().map(|(name, _)| *name).collect();
    Failure::argument(format_args!(
        "no shipped victim is named {:?} (shipped victims: {})",
        String::from_utf8_lossy(name),
        names.join(", ")
    ))
}

/// Looks up the shipped victim `name` (`"qmix-6m"`, ...; `turncoat_shipped_victim_name`
/// lists them) and stores its weight blob in `*blob` and `*len` (bytes). The blob is static
/// data of the library: never free it. An unknown name is INVALID_ARGUMENT, with a message
/// listing the shipped names; the outputs are then untouched.
///
/// # Safety
/// `name` must be a NUL-terminated string (at most 64 bytes are read); `blob` and `len`
/// writable.
#[no_mangle]
pub unsafe extern "C" fn turncoat_shipped_victim(
    name: *const c_char,
    blob: *mut *const u8,
    len: *mut usize,
) -> turncoat_status {
    guard(|| {
        if name.is_null() {
            return Err(Failure::null("name"));
        }
        // SAFETY: the caller's contract; `name` is not NULL.
        let bytes = unsafe { bounded_c_string(name, MAX_NAME) }
            .ok_or_else(|| Failure::argument(format_args!("name is not NUL-terminated within {MAX_NAME} bytes")))?;
        // SAFETY: the caller's contract; checked through `output`.
        let (blob, len) = unsafe { (output(blob, "blob")?, output(len, "len")?) };
        let found = shipped_victim(&bytes).ok_or_else(|| unknown(&bytes))?;
        blob.write(found.as_ptr());
        len.write(found.len());
        Ok(())
    })
}

/// The name of shipped victim `index` (from 0), a static NUL-terminated string; NULL past
/// the last, so names can be listed by counting up to the first NULL.
#[no_mangle]
pub extern "C" fn turncoat_shipped_victim_name(index: usize) -> *const c_char {
    guard_value(std::ptr::null(), || {
        static NAMES: OnceLock<Vec<CString>> = OnceLock::new();
        let names = NAMES.get_or_init(|| {
            let name = |(name, _): &(&str, &[u8])| CString::new(*name).expect("shipped names hold no NUL");
            SHIPPED_VICTIMS.iter().map(name).collect()
        });
        names.get(index).map_or(std::ptr::null(), |name| name.as_ptr())
    })
}

#[cfg(test)]
mod tests {
    use std::ffi::CStr;
    use std::path::{Path, PathBuf};
    use std::ptr;

    use super::*;
    use crate::status::copy_last_error;
    use crate::*;

    fn victims_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/victims")
    }

    /// Every name the library lists, through the C calls.
    fn listed_names() -> Vec<String> {
        let mut names = Vec::new();
        while let Some(name) = {
            let ptr = turncoat_shipped_victim_name(names.len());
            // SAFETY: a non-NULL result is a static NUL-terminated string.
            (!ptr.is_null()).then(|| unsafe { CStr::from_ptr(ptr) }.to_str().unwrap().to_owned())
        } {
            names.push(name);
        }
        names
    }

    /// `turncoat_shipped_victim(name)` as a status and the blob it points at.
    fn look_up(name: &CStr) -> (turncoat_status, Option<&'static [u8]>) {
        let (mut blob, mut len) = (ptr::null(), usize::MAX);
        // SAFETY: a NUL-terminated name and two local outputs.
        let status = unsafe { turncoat_shipped_victim(name.as_ptr(), &mut blob, &mut len) };
        // SAFETY: on success the library stored a static blob of `len` bytes.
        (status, (status == turncoat_status::Ok).then(|| unsafe { std::slice::from_raw_parts(blob, len) }))
    }

    fn last_error() -> String {
        let mut buf = [0 as c_char; 512];
        let n = copy_last_error(&mut buf);
        buf[..n].iter().map(|&c| c as u8 as char).collect()
    }

    #[test]
    fn every_blob_in_assets_is_listed_and_resolves_to_its_file() {
        let mut on_disk: Vec<String> = std::fs::read_dir(victims_dir())
            .unwrap()
            .filter_map(|entry| {
                let path = entry.unwrap().path();
                let stem = path.file_stem()?.to_str()?.to_owned();
                (path.extension()? == "blob").then_some(stem)
            })
            .collect();
        let mut listed = listed_names();
        assert_eq!(listed.len(), 11, "{listed:?}");
        assert_eq!(listed[0], "qmix-6m");
        listed.sort();
        on_disk.sort();
        assert_eq!(listed, on_disk);
        for name in &listed {
            let file = std::fs::read(victims_dir().join(format!("{name}.blob"))).unwrap();
            let (status, blob) = look_up(&CString::new(name.as_str()).unwrap());
            assert_eq!(status, turncoat_status::Ok, "{name}: {}", last_error());
            assert_eq!(blob.unwrap(), &file[..], "{name}");
            assert!(victims_dir().join(format!("{name}.md")).is_file(), "{name} has no provenance");
        }
    }

    #[test]
    fn names_end_with_null() {
        let count = listed_names().len();
        assert!(turncoat_shipped_victim_name(count).is_null());
        assert!(turncoat_shipped_victim_name(usize::MAX).is_null());
    }

    #[test]
    fn every_shipped_victim_builds_a_traitor_env_on_its_map() {
        for name in listed_names() {
            let (_, blob) = look_up(&CString::new(name.as_str()).unwrap());
            let blob = blob.unwrap();
            let map = CString::new(name.rsplit('-').next().unwrap()).unwrap();
            let desc = turncoat_scenario { map: map.as_ptr(), victims: 0, enemies: 0, ..Default::default() };
            let (mut env, none) = (ptr::null_mut(), ptr::null());
            // SAFETY: a local description, a static blob and a local output.
            let status =
                unsafe { turncoat_traitor_env_new(&desc, blob.as_ptr(), blob.len(), none, 0, none, 0, &mut env) };
            assert_eq!(status, turncoat_status::Ok, "{name}: {}", last_error());
            // SAFETY: a live handle made above, freed once.
            unsafe { turncoat_traitor_env_free(env) };
        }
    }

    #[test]
    fn an_unknown_name_is_refused_with_the_shipped_names_and_outputs_untouched() {
        let (mut blob, mut len) = (ptr::null(), 7usize);
        // SAFETY: a NUL-terminated name and two local outputs.
        let status = unsafe { turncoat_shipped_victim(c"qmix-9m".as_ptr(), &mut blob, &mut len) };
        assert_eq!(status, turncoat_status::InvalidArgument);
        assert!(blob.is_null() && len == 7);
        let message = last_error();
        assert!(message.contains("\"qmix-9m\""), "{message}");
        assert!(message.contains("qmix-6m, vdn-6m, mappo-6m"), "{message}");
        assert!(message.contains("mappo-rnn-8m"), "{message}");
        // A prefix or a different case is no name.
        assert_eq!(look_up(c"qmix").0, turncoat_status::InvalidArgument);
        assert_eq!(look_up(c"QMIX-6M").0, turncoat_status::InvalidArgument);
        assert_eq!(look_up(c"").0, turncoat_status::InvalidArgument);
    }

    #[test]
    fn null_pointers_and_an_unterminated_name_are_refused() {
        let (mut blob, mut len) = (ptr::null(), 0usize);
        // SAFETY: NULL is allowed and refused; the other pointers are local.
        unsafe {
            assert_eq!(turncoat_shipped_victim(ptr::null(), &mut blob, &mut len), turncoat_status::NullParameter);
            assert_eq!(last_error(), "name is NULL");
            let name = c"qmix-6m".as_ptr();
            assert_eq!(turncoat_shipped_victim(name, ptr::null_mut(), &mut len), turncoat_status::NullParameter);
            assert_eq!(last_error(), "blob is NULL");
            assert_eq!(turncoat_shipped_victim(name, &mut blob, ptr::null_mut()), turncoat_status::NullParameter);
            assert_eq!(last_error(), "len is NULL");
        }
        assert!(blob.is_null() && len == 0);
        // 64 bytes without a NUL: only those are read, then the name is refused.
        let long = [b'a' as c_char; MAX_NAME];
        // SAFETY: `long` holds the MAX_NAME bytes that are read.
        let status = unsafe { turncoat_shipped_victim(long.as_ptr(), &mut blob, &mut len) };
        assert_eq!(status, turncoat_status::InvalidArgument);
        assert!(last_error().contains("not NUL-terminated within 64 bytes"));
    }
}
