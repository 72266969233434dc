//! Victims shipped with turncoat (`assets/victims/`, embedded in the binary), so a new user
//! attacks at once: `--victim-policy qmix-6m` names one, any other value is a path. Each
//! blob has a provenance file beside it (command, seed, commit, win rate).

use std::path::Path;

use anyhow::{Context, Result};

/// `(name, blob)` of every shipped victim: the list the C library embeds too.
pub const SHIPPED_VICTIMS: &[(&str, &[u8])] = include!("../../assets/victims/shipped.rs");

/// The shipped victim called `name`.
pub fn shipped_victim(name: &str) -> Option<&'static [u8]> {
    SHIPPED_VICTIMS.iter().find(|(n, _)| *n == name).map(|(_, blob)| *blob)
}

/// The blob `arg` names: a shipped victim's name, or a file. An existing file wins over a
/// shipped name.
pub fn read_victim_arg(arg: &Path) -> Result<Vec<u8>> {
    read_victim_in(Path::new(""), arg)
}

/// [`read_victim_arg`] with a file path relative to `dir` (a study folder, where the runs of
/// its plan name their victims).
pub fn read_victim_in(dir: &Path, arg: &Path) -> Result<Vec<u8>> {
    let path = dir.join(arg);
    if !path.exists() {
        if let Some(blob) = arg.to_str().and_then(shipped_victim) {
            return Ok(blob.to_vec());
        }
    }
    let names: Vec<&str> = SHIPPED_VICTIMS.iter().map(|(n, _)| *n).collect();
    crate::read_capped::read_capped(&path, crate::read_capped::BLOB_CAP, "victim policy")
        .with_context(|| format!("shipped victims: {}", names.join(", ")))
}
