//! The committed C header `ffi/include/turncoat.h` must be what cbindgen generates from the
//! ffi crate now. Regenerate it with
//!
//! ```text
//! UPDATE_HEADER=1 cargo test -p turncoat-tests --test ffi_header
//! ```

use std::path::{Path, PathBuf};

fn ffi_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../ffi")
}

fn generated_header() -> String {
    let dir = ffi_dir();
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("ffi/cbindgen.toml should parse");
    let bindings = cbindgen::Builder::new()
        .with_crate(&dir)
        .with_config(config)
        .generate()
        .expect("cbindgen should parse the ffi crate");
    let mut bytes = Vec::new();
    bindings.write(&mut bytes);
    String::from_utf8(bytes).expect("cbindgen writes UTF-8")
}

#[test]
fn committed_header_is_current() {
    let path = ffi_dir().join("include/turncoat.h");
    let generated = generated_header();
    if std::env::var_os("UPDATE_HEADER").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &generated).unwrap();
        eprintln!("wrote {}", path.display());
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed != generated {
        let line = committed
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .map_or_else(|| "the end".to_string(), |n| format!("line {}", n + 1));
        panic!(
            "ffi/include/turncoat.h is stale (first difference at {line}); regenerate it with\n\
             \n    UPDATE_HEADER=1 cargo test -p turncoat-tests --test ffi_header\n\n\
             and commit the result"
        );
    }
}

/// The header spells every status code with the number the library uses.
#[test]
fn header_status_numbers_match_the_library() {
    let header = generated_header();
    for code in 0..14u32 {
        // SAFETY: turncoat_status_name returns a static NUL-terminated string.
        let name = unsafe { std::ffi::CStr::from_ptr(turncoat::turncoat_status_name(code)) };
        let name = name.to_str().unwrap();
        assert!(header.contains(&format!("{name} = {code},")), "{name} = {code} missing from the header");
    }
}

/// The reward method has one numbering: the kernel's. The C enum, the header and
/// `turncoat_method_name` (which Python reads) spell each mode with the kernel's number, and
/// the numbers past the last mode have no name.
#[test]
fn method_numbers_are_the_kernels_in_c_the_header_and_the_name_lookup() {
    use turncoat_kernel::tmdp::shaping::TraitorRewardMode;
    let header = generated_header();
    for mode in TraitorRewardMode::ALL {
        let code = u32::from(u8::from(mode));
        assert_eq!(turncoat::turncoat_method::from(mode) as u32, code, "{mode}");
        let constant = format!("TURNCOAT_METHOD_{} = {code},", mode.name().to_uppercase());
        assert!(header.contains(&constant), "{constant} missing from the header");
        let name = turncoat::turncoat_method_name(code);
        assert!(!name.is_null(), "{mode} has no name");
        // SAFETY: a non-NULL result is a static NUL-terminated string.
        assert_eq!(unsafe { std::ffi::CStr::from_ptr(name) }.to_str(), Ok(mode.name()));
    }
    // The header has exactly these methods.
    assert_eq!(header.matches("TURNCOAT_METHOD_").count(), TraitorRewardMode::ALL.len());
    let past = TraitorRewardMode::ALL.len() as u32;
    for code in [past, 255, 256, u32::MAX] {
        assert!(turncoat::turncoat_method_name(code).is_null(), "{code}");
    }
}
