//! Writing files so that a kill never leaves a half-written one: write `NAME.tmp`, flush it
//! to disk, then rename over `NAME` (a rename within a folder is atomic on POSIX).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

/// The temporary sibling `write_atomic` writes first.
pub fn temp_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Creates the output folder `dir` (and its parents); the error names it.
pub fn create_folder(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create output folder {}", dir.display()))
}

/// Removes what a kill between a `write_atomic`'s write and its rename leaves in `dir`:
/// `NAME.tmp` files (never read; the rename had not happened, so `NAME` is the last whole
/// version). Returns how many were removed.
pub fn remove_leftover_temps(dir: &Path) -> Result<usize> {
    let mut removed = 0;
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(0) };
    for entry in entries {
        let entry = entry?;
        let is_temp = entry.file_name().to_str().is_some_and(|name| name.ends_with(".tmp"));
        if is_temp && entry.file_type()?.is_file() {
            std::fs::remove_file(entry.path())
                .with_context(|| format!("cannot remove the leftover {}", entry.path().display()))?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// Replaces `path` by `bytes` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, |out| Ok(out.write_all(bytes)?))
}

/// Replaces `path` atomically by what `write` streams into it (through a buffer: a file of
/// hundreds of MB is never held in memory whole).
pub fn write_atomic_with(path: &Path, write: impl FnOnce(&mut dyn Write) -> Result<()>) -> Result<()> {
    let temp = temp_path(path);
    let file = File::create(&temp).with_context(|| format!("cannot create {}", temp.display()))?;
    let mut out = BufWriter::with_capacity(1 << 20, file);
    write(&mut out).and_then(|()| Ok(out.flush()?)).with_context(|| format!("cannot write {}", temp.display()))?;
    let file = out.into_inner().map_err(|e| e.into_error())?;
    file.sync_all()?;
    drop(file);
    std::fs::rename(&temp, path).with_context(|| format!("cannot rename {} to {}", temp.display(), path.display()))
}
