//! Reading a file the user names, never more than a cap: a path to an endless stream
//! (`/dev/zero`, a FIFO) or a huge file is refused with its size, not read until memory
//! runs out. A regular file's length is checked before a byte is read; anything else is
//! read up to one byte past the cap.

use std::io::Read;
use std::path::Path;

use anyhow::{bail, Context, Result};

/// Most bytes of a weight blob the kernel loads (`MAX_BLOB_BYTES`).
pub const BLOB_CAP: u64 = turncoat_kernel::capacity::MAX_BLOB_BYTES as u64;
/// Most bytes of a replay file: about 300,000 recorded (8+3)m steps, far above any run's
/// recording (100 test episodes of a study are under 0.5 MB).
pub const REPLAY_CAP: u64 = 64 << 20;
/// Most bytes of a text file the user names (a study spec, a metrics table).
pub const TEXT_CAP: u64 = 16 << 20;

/// The bytes of `path` (`what` names it in messages), refused past `cap` bytes.
pub fn read_capped(path: &Path, cap: u64, what: &str) -> Result<Vec<u8>> {
    let file = std::fs::File::open(path).with_context(|| format!("cannot read {what} {}", path.display()))?;
    let too_large = || format!("{what} {} is larger than {cap} bytes: not a {what}", path.display());
    let metadata = file.metadata().with_context(|| format!("cannot read {what} {}", path.display()))?;
    if metadata.is_dir() {
        bail!("{what} {} is a folder, not a file", path.display());
    }
    if metadata.is_file() && metadata.len() > cap {
        bail!(too_large());
    }
    let mut bytes = Vec::new();
    file.take(cap + 1).read_to_end(&mut bytes).with_context(|| format!("cannot read {what} {}", path.display()))?;
    if bytes.len() as u64 > cap {
        bail!(too_large());
    }
    Ok(bytes)
}

/// [`read_capped`] as UTF-8 text.
pub fn read_capped_text(path: &Path, cap: u64, what: &str) -> Result<String> {
    let bytes = read_capped(path, cap, what)?;
    String::from_utf8(bytes).with_context(|| format!("{what} {} is not UTF-8 text", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_stream_is_refused_at_the_cap() {
        let e = read_capped(Path::new("/dev/zero"), 1000, "replay").unwrap_err().to_string();
        assert_eq!(e, "replay /dev/zero is larger than 1000 bytes: not a replay");
    }

    #[test]
    fn a_file_within_the_cap_is_read_whole() {
        let path = std::env::temp_dir().join(format!("turncoat-read-capped-{}", std::process::id()));
        std::fs::write(&path, [7u8; 10]).unwrap();
        assert_eq!(read_capped(&path, 10, "blob").unwrap(), [7u8; 10]);
        let e = read_capped(&path, 9, "blob").unwrap_err().to_string();
        assert!(e.ends_with("is larger than 9 bytes: not a blob"), "{e}");
        std::fs::remove_file(&path).unwrap();
    }
}
