//! Checkpoints: a safetensors file of every network and optimiser moment, and a small JSON
//! of everything else (counters, generator, reward statistics, the curve so far).
//!
//! The JSON is the commit point. A save writes `weights-<steps>.safetensors` (via a
//! temporary name), then `checkpoint.json` atomically, and only then deletes older weight
//! files: a kill at any moment leaves a `checkpoint.json` whose weights file exists.

use std::collections::HashMap;
use std::path::Path;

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
    state: T,
}

const FORMAT: u32 = 1;

/// Saves `state` and `tensors` into `dir` (see the module docs for the order).
pub fn save<T: Serialize>(dir: &Path, steps: u64, state: &T, tensors: &HashMap<String, Tensor>) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let weights = format!("weights-{steps}.safetensors");
    let path = dir.join(&weights);
    let temp = temp_path(&path);
    candle_core::safetensors::save(tensors, &temp).with_context(|| format!("cannot write {}", temp.display()))?;
    std::fs::File::open(&temp)?.sync_all()?;
    std::fs::rename(&temp, &path)?;
    let envelope = Envelope { format: FORMAT, weights: weights.clone(), state };
    write_atomic(&dir.join(CHECKPOINT_JSON), serde_json::to_string_pretty(&envelope)?.as_bytes())?;
    for entry in std::fs::read_dir(dir)? {
        let name = entry?.file_name().to_string_lossy().into_owned();
        if name.starts_with("weights-") && name.ends_with(".safetensors") && name != weights {
            // A stale file left behind costs disk only; failing the run for it would not help.
            let _ = std::fs::remove_file(dir.join(name));
        }
    }
    Ok(())
}

/// Whether `dir` holds a committed checkpoint.
pub fn exists(dir: &Path) -> bool {
    dir.join(CHECKPOINT_JSON).is_file()
}

/// Loads the state and tensors of the checkpoint in `dir`.
pub fn load<T: DeserializeOwned>(dir: &Path) -> Result<(T, HashMap<String, Tensor>)> {
    let json_path = dir.join(CHECKPOINT_JSON);
    let text =
        std::fs::read_to_string(&json_path).with_context(|| format!("no checkpoint at {}", json_path.display()))?;
    let envelope: Envelope<T> =
        serde_json::from_str(&text).with_context(|| format!("cannot parse {}", json_path.display()))?;
    anyhow::ensure!(envelope.format == FORMAT, "checkpoint format {} (this build reads {FORMAT})", envelope.format);
    let weights = dir.join(&envelope.weights);
    let tensors = candle_core::safetensors::load(&weights, &Device::Cpu)
        .with_context(|| format!("cannot read {}", weights.display()))?;
    Ok((envelope.state, tensors))
}
