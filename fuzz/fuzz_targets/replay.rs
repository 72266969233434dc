//! Replay parse and verify: any bytes are refused, or decode to a replay whose check ends in
//! `Ok` or a typed error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use turncoat_host::replay::Replay;
use turncoat_host::verify::verify;

fuzz_target!(|data: &[u8]| {
    if let Ok(replay) = Replay::from_bytes(data) {
        let _ = verify(&replay);
    }
});
