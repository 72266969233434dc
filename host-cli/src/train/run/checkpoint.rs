//! Checkpoints: a safetensors file of every network and optimiser moment, the replay buffer
//! where the learner keeps one (`replay-<steps>.bin`, [`replay_file`](crate::train::experience::replay_file)),
//! and a small JSON of everything else (counters, generator, reward statistics, the curve so far).
//!
//! The JSON is the commit point. A save writes `weights-<steps>.safetensors` and the replay
//! file (each via a temporary name), then `checkpoint.json` atomically, and only then deletes
//! older weight and replay files: a kill at any moment leaves a `checkpoint.json` whose files
//! exist.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use candle_core::{Device, Tensor};
use serde::{de::DeserializeOwned, Serialize};

use crate::atomic::{temp_path, write_atomic};

/// The commit file of a checkpoint.
pub const CHECKPOINT_JSON: &str = "checkpoint.json";

/// What the JSON wraps around the caller's state: the weights file's name.
#[derive(Serialize, serde::Deserialize)]
struct Envelope<T> {
    format: u32,
    weights: String,
    /// The replay buffer's file; absent for a learner without one, and in checkpoints
    /// written before buffers were saved.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    replay: Option<String>,
    state: T,
}

/// A loaded checkpoint.
pub struct Loaded<T> {
    pub state: T,
    pub tensors: HashMap<String, Tensor>,
    /// The replay buffer's file, when the checkpoint has one.
    pub replay: Option<PathBuf>,
}

/// The files of one checkpoint that older ones must give way to.
fn is_checkpoint_file(name: &str) -> bool {
    (name.starts_with("weights-") && name.ends_with(".safetensors")) || is_replay_file(name)
}

/// `replay-<steps>.bin`.
fn is_replay_file(name: &str) -> bool {
    name.starts_with("replay-") && name.ends_with(".bin")
}

const FORMAT: u32 = 1;

/// Saves `state` and `tensors` into `dir`, and the replay buffer through `write_replay`
/// when the learner keeps one (given the path to write atomically). See the module docs
/// for the order.
pub fn save<T: Serialize>(
    dir: &Path,
    steps: u64,
    state: &T,
    tensors: &HashMap<String, Tensor>,
    write_replay: Option<impl FnOnce(&Path) -> Result<()>>,
) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let weights = format!("weights-{steps}.safetensors");
    let path = dir.join(&weights);
    let temp = temp_path(&path);
    candle_core::safetensors::save(tensors, &temp).with_context(|| format!("cannot write {}", temp.display()))?;
    std::fs::File::open(&temp)?.sync_all()?;
    std::fs::rename(&temp, &path)?;
    let replay_name = format!("replay-{steps}.bin");
    let replay = match write_replay {
        Some(write) => {
            write(&dir.join(&replay_name))?;
            Some(replay_name)
        }
        None => None,
    };
    let keep = [Some(weights.clone()), replay.clone()];
    let envelope = Envelope { format: FORMAT, weights, replay, state };
    write_atomic(&dir.join(CHECKPOINT_JSON), serde_json::to_string_pretty(&envelope)?.as_bytes())?;
    for entry in std::fs::read_dir(dir)? {
        let name = entry?.file_name().to_string_lossy().into_owned();
        if is_checkpoint_file(&name) && !keep.iter().flatten().any(|k| *k == name) {
            // A stale file left behind costs disk only; failing the run for it would not help.
            let _ = std::fs::remove_file(dir.join(name));
        }
    }
    Ok(())
}

/// Deletes the replay buffer of the checkpoint in `dir` (a finished run of a study: the
/// largest file of a run folder, needed only to continue it bit for bit past its budget).
/// Returns the bytes freed.
pub fn drop_replay(dir: &Path) -> Result<u64> {
    let mut freed = 0;
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(0) };
    for entry in entries {
        let entry = entry?;
        let name = entry.file_name().to_string_lossy().into_owned();
        // A kill mid-write leaves `replay-<steps>.bin.tmp`: as large, and never read.
        if is_replay_file(name.strip_suffix(".tmp").unwrap_or(&name)) {
            freed += entry.metadata().map(|m| m.len()).unwrap_or(0);
            std::fs::remove_file(entry.path()).with_context(|| format!("cannot remove {}", entry.path().display()))?;
        }
    }
    Ok(freed)
}

/// Whether `dir` holds a committed checkpoint.
pub fn exists(dir: &Path) -> bool {
    dir.join(CHECKPOINT_JSON).is_file()
}

/// Loads the checkpoint in `dir`.
pub fn load<T: DeserializeOwned>(dir: &Path) -> Result<Loaded<T>> {
    let json_path = dir.join(CHECKPOINT_JSON);
    let text =
        std::fs::read_to_string(&json_path).with_context(|| format!("no checkpoint at {}", json_path.display()))?;
    let envelope: Envelope<T> =
        serde_json::from_str(&text).with_context(|| format!("cannot parse {}", json_path.display()))?;
    anyhow::ensure!(envelope.format == FORMAT, "checkpoint format {} (this build reads {FORMAT})", envelope.format);
    let weights = dir.join(&envelope.weights);
    let tensors = candle_core::safetensors::load(&weights, &Device::Cpu)
        .with_context(|| format!("cannot read {}", weights.display()))?;
    let replay = envelope.replay.map(|name| dir.join(name));
    if let Some(path) = &replay {
        anyhow::ensure!(path.is_file(), "the checkpoint's replay buffer {} is missing", path.display());
    }
    Ok(Loaded { state: envelope.state, tensors, replay })
}
