//! The binary has no Rust std runtime, so it links the C runtime for `_start`, `memcpy` and
//! `memset`.
fn main() {
    println!("cargo:rustc-link-arg=-lc");
}
