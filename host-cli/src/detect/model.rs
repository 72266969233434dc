//! The detector: a network shared by every allied unit that reads the unit's features beside
//! the mean and the maximum of the team's (over every allied unit) and gives the unit's
//! probability of being a traitor at every state of an episode. The pooling is symmetric
//! and each unit's memory is its own, so the scores of a permuted team are the permuted
//! scores. Two models ([`DetectorModel`]):
//!
//! - `mean`: two ReLU layers and a logit on each state's rows alone; its memory of the
//!   episode is the features' running mean (see [`features`](super::features));
//! - `gru`: EPyMARL's recurrent agent (a ReLU layer, a GRU cell of 64, a logit), run by the
//!   kernel's `AgentGru` with one hidden state per unit, so it learns its own memory.
//!
//! # Blob format (version [`DETECTOR_VERSION`])
//!
//! | field | encoding |
//! |---|---|
//! | magic `b"TCDT"` | 4 bytes |
//! | version | `u16`, little-endian |
//! | unit features `F` | `u16`, little-endian |
//! | model (0 `mean`, 1 `gru`) | `u16`, little-endian |
//! | hidden width `H` | `u16`, little-endian |
//! | threshold (5% false positives on traitor-free episodes) | `f32`, little-endian |
//! | `mean`: `w1` (`3F x H`, row-major), `b1` (`H`), `w2` (`H x H`), `b2` (`H`), `w3` (`H`), `b3` (1) | `f32`s, little-endian |
//! | `gru`: the kernel's GRU weight blob, `3F -> H -> 1` | its own format (`turncoat_kernel::nn::blob`) |
//!
//! A blob must be exactly that long, hold `F` equal to this build's [`UNIT_FEATURES`], a
//! width in `1..=MAX_HIDDEN` (the GRU's: the kernel's), and finite numbers only. Version 1
//! blobs (the `mean` model before the model field) are read too: the same without the
//! model field.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use turncoat_kernel::nn::gru::AgentGru;

use super::features::UNIT_FEATURES;
use crate::read_capped::{read_capped, BLOB_CAP};

/// First bytes of a detector blob.
pub const DETECTOR_MAGIC: [u8; 4] = *b"TCDT";
/// Bumped whenever the layout or the features change.
pub const DETECTOR_VERSION: u16 = 2;
/// The widest hidden layer a `mean` blob may declare.
pub const MAX_HIDDEN: usize = 1024;
const HEADER_BYTES: usize = 4 + 2 + 2 + 2 + 2 + 4;
/// Version 1's header: no model field.
const V1_HEADER_BYTES: usize = HEADER_BYTES - 2;
/// The file a detector folder holds.
pub const DETECTOR_BLOB: &str = "detector.blob";

/// The blob file a detector argument `D` names: a `.blob` file, or `D/detector.blob`.
pub fn blob_path(d: &Path) -> PathBuf {
    if d.extension().is_some_and(|e| e == "blob") {
        d.to_path_buf()
    } else {
        d.join(DETECTOR_BLOB)
    }
}

/// The width of the network's input: a unit's features, the team's mean and maximum.
pub const fn input_width(features: usize) -> usize {
    3 * features
}

/// Which network reads a unit's rows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum DetectorModel {
    /// Two ReLU layers on each state alone (memory: the features' running mean).
    #[default]
    Mean,
    /// A ReLU layer and a GRU cell of 64 carried through the episode, per unit.
    Gru,
}

impl DetectorModel {
    pub fn name(self) -> &'static str {
        match self {
            Self::Mean => "mean",
            Self::Gru => "gru",
        }
    }

    fn code(self) -> u16 {
        match self {
            Self::Mean => 0,
            Self::Gru => 1,
        }
    }
}

/// The `mean` model's weights.
#[derive(Clone, Debug, PartialEq)]
pub struct MeanNet {
    pub hidden: usize,
    pub w1: Vec<f32>,
    pub b1: Vec<f32>,
    pub w2: Vec<f32>,
    pub b2: Vec<f32>,
    pub w3: Vec<f32>,
    pub b3: f32,
}

/// The detector's network.
#[derive(Clone, Debug, PartialEq)]
pub enum DetectorNet {
    Mean(MeanNet),
    /// The kernel's recurrent agent, `3F -> H -> 1` (on the heap: it is large inline).
    Gru(Box<AgentGru>),
}

/// The detector's network and its decision threshold.
#[derive(Clone, Debug, PartialEq)]
pub struct Detector {
    /// Probabilities above this flag a unit (fixed at 5% false positives on victims of
    /// traitor-free episodes when trained; see `docs/DEFENCE.md`).
    pub threshold: f32,
    pub net: DetectorNet,
}

/// The network's input rows of one step: per unit, its features, then the mean and the
/// maximum of every allied unit's.
pub fn pooled_inputs(units: &[[f32; UNIT_FEATURES]]) -> Vec<Vec<f32>> {
    let n = units.len().max(1) as f32;
    let mut mean = [0.0f32; UNIT_FEATURES];
    let mut max = [f32::NEG_INFINITY; UNIT_FEATURES];
    for u in units {
        for k in 0..UNIT_FEATURES {
            mean[k] += u[k] / n;
            max[k] = max[k].max(u[k]);
        }
    }
    units
        .iter()
        .map(|u| {
            let mut row = Vec::with_capacity(input_width(UNIT_FEATURES));
            row.extend_from_slice(u);
            row.extend_from_slice(&mean);
            row.extend_from_slice(&max);
            row
        })
        .collect()
}

fn sigmoid(z: f32) -> f32 {
    1.0 / (1.0 + (-z).exp())
}

impl MeanNet {
    /// The number of weights of a `mean` network of width `hidden`.
    pub fn parameter_count(hidden: usize) -> usize {
        let input = input_width(UNIT_FEATURES);
        input * hidden + hidden + hidden * hidden + hidden + hidden + 1
    }

    /// One input row's probability.
    pub fn probability(&self, row: &[f32]) -> f32 {
        let h = self.hidden;
        let layer = |input: &[f32], w: &[f32], b: &[f32]| -> Vec<f32> {
            let mut out = b.to_vec();
            for (x, w_row) in input.iter().zip(w.chunks_exact(h)) {
                for (o, w) in out.iter_mut().zip(w_row) {
                    *o += x * w;
                }
            }
            out.iter().map(|v| v.max(0.0)).collect()
        };
        let h1 = layer(row, &self.w1, &self.b1);
        let h2 = layer(&h1, &self.w2, &self.b2);
        sigmoid(self.b3 + h2.iter().zip(&self.w3).map(|(a, b)| a * b).sum::<f32>())
    }

    fn append_blob(&self, out: &mut Vec<u8>) {
        for part in [&self.w1, &self.b1, &self.w2, &self.b2, &self.w3] {
            for v in part.iter() {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        out.extend_from_slice(&self.b3.to_le_bytes());
    }

    /// The network of width `hidden` from its weights' bytes (exactly that many).
    fn from_bytes(hidden: usize, bytes: &[u8]) -> Result<Self> {
        ensure!((1..=MAX_HIDDEN).contains(&hidden), "detector blob's hidden width {hidden} is not in 1..={MAX_HIDDEN}");
        let expected = 4 * Self::parameter_count(hidden);
        if bytes.len() != expected {
            bail!(
                "detector blob of hidden width {hidden} must hold {expected} bytes of weights, it holds {} ({})",
                bytes.len(),
                if bytes.len() < expected { "truncated" } else { "trailing bytes" }
            );
        }
        let values: Vec<f32> = bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        ensure!(values.iter().all(|v| v.is_finite()), "detector blob holds a non-finite number");
        let input = input_width(UNIT_FEATURES);
        let mut rest = &values[..];
        let mut take = |n: usize| {
            let (head, tail) = rest.split_at(n);
            rest = tail;
            head.to_vec()
        };
        let w1 = take(input * hidden);
        let b1 = take(hidden);
        let w2 = take(hidden * hidden);
        let b2 = take(hidden);
        let w3 = take(hidden);
        let b3 = take(1)[0];
        Ok(Self { hidden, w1, b1, w2, b2, w3, b3 })
    }
}

/// The GRU detector's network from a kernel blob, which must be `3F -> H -> 1`.
fn gru_from_blob(hidden: usize, bytes: &[u8]) -> Result<Box<AgentGru>> {
    let gru = Box::new(AgentGru::from_blob(bytes).map_err(|e| anyhow!("detector blob's GRU: {e}"))?);
    let (inputs, width, outputs) = (gru.input_width(), gru.hidden_width(), gru.output_width());
    ensure!(
        inputs == input_width(UNIT_FEATURES) && width == hidden && outputs == 1,
        "detector blob's GRU is {inputs} -> {width} -> {outputs}, a detector's is {} -> {hidden} -> 1",
        input_width(UNIT_FEATURES)
    );
    Ok(gru)
}

impl Detector {
    pub fn model(&self) -> DetectorModel {
        match self.net {
            DetectorNet::Mean(_) => DetectorModel::Mean,
            DetectorNet::Gru(_) => DetectorModel::Gru,
        }
    }

    /// The width of the network's hidden layers (the GRU's state).
    pub fn hidden(&self) -> usize {
        match &self.net {
            DetectorNet::Mean(net) => net.hidden,
            DetectorNet::Gru(gru) => gru.hidden_width(),
        }
    }

    /// Every unit's traitor probability at every state of an episode (`states[t][unit]`:
    /// the units' features at state `t`, the units in the same order at every state).
    pub fn score_episode(&self, states: &[Vec<[f32; UNIT_FEATURES]>]) -> Vec<Vec<f32>> {
        match &self.net {
            DetectorNet::Mean(net) => {
                states.iter().map(|s| pooled_inputs(s).iter().map(|row| net.probability(row)).collect()).collect()
            }
            DetectorNet::Gru(gru) => {
                let units = states.first().map_or(0, Vec::len);
                let mut hidden = vec![vec![0.0f32; gru.hidden_width()]; units];
                let mut out = [0.0f32];
                states
                    .iter()
                    .map(|s| {
                        pooled_inputs(s)
                            .iter()
                            .zip(hidden.iter_mut())
                            .map(|(row, h)| {
                                // Features are finite and bounded, so the pass cannot fail
                                // but for a hidden state that overflows; such a unit keeps
                                // its last state and scores as certain.
                                match gru.forward(row, h, &mut out) {
                                    Ok(()) => sigmoid(out[0]),
                                    Err(_) => 1.0,
                                }
                            })
                            .collect()
                    })
                    .collect()
            }
        }
    }

    /// The detector's blob (see the module's table).
    pub fn to_blob(&self) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        out.extend_from_slice(&DETECTOR_MAGIC);
        out.extend_from_slice(&DETECTOR_VERSION.to_le_bytes());
        out.extend_from_slice(&(UNIT_FEATURES as u16).to_le_bytes());
        out.extend_from_slice(&self.model().code().to_le_bytes());
        out.extend_from_slice(&(self.hidden() as u16).to_le_bytes());
        out.extend_from_slice(&self.threshold.to_le_bytes());
        match &self.net {
            DetectorNet::Mean(net) => net.append_blob(&mut out),
            DetectorNet::Gru(gru) => {
                let mut blob = vec![0u8; turncoat_kernel::capacity::MAX_BLOB_BYTES];
                let len = gru.to_blob(&mut blob).map_err(|e| anyhow!("{e}"))?;
                out.extend_from_slice(&blob[..len]);
            }
        }
        Ok(out)
    }

    /// The detector `d` names (see [`blob_path`]), naming the file in every error.
    pub fn read(d: &Path) -> Result<Self> {
        let path = blob_path(d);
        let bytes = read_capped(&path, BLOB_CAP, "detector")?;
        Self::from_blob(&bytes).with_context(|| format!("detector {} refused", path.display()))
    }

    /// A detector from its blob, refusing a wrong magic, version, shape, length or a
    /// non-finite number with a message that says which.
    pub fn from_blob(bytes: &[u8]) -> Result<Self> {
        ensure!(
            bytes.len() >= V1_HEADER_BYTES,
            "detector blob truncated: {} bytes, the header alone is {V1_HEADER_BYTES}",
            bytes.len()
        );
        ensure!(bytes[..4] == DETECTOR_MAGIC, "not a detector blob (magic {:?}, expected \"TCDT\")", &bytes[..4]);
        let u16_at = |at: usize| u16::from_le_bytes([bytes[at], bytes[at + 1]]);
        let version = u16_at(4);
        ensure!(
            version == 1 || version == DETECTOR_VERSION,
            "detector blob of version {version}, this build reads 1 and {DETECTOR_VERSION}"
        );
        let features = usize::from(u16_at(6));
        ensure!(
            features == UNIT_FEATURES,
            "detector blob reads {features} features per unit, this build computes {UNIT_FEATURES}"
        );
        let (model, at) = if version == 1 {
            (0, 8)
        } else {
            ensure!(
                bytes.len() >= HEADER_BYTES,
                "detector blob truncated: {} bytes, the header alone is {HEADER_BYTES}",
                bytes.len()
            );
            (u16_at(8), 10)
        };
        let hidden = usize::from(u16_at(at));
        let threshold = f32::from_le_bytes([bytes[at + 2], bytes[at + 3], bytes[at + 4], bytes[at + 5]]);
        ensure!(threshold.is_finite(), "detector blob holds a non-finite number (its threshold)");
        let weights = &bytes[at + 6..];
        let net = match model {
            0 => DetectorNet::Mean(MeanNet::from_bytes(hidden, weights)?),
            1 => DetectorNet::Gru(gru_from_blob(hidden, weights)?),
            other => bail!("detector blob of model {other}, this build knows 0 (mean) and 1 (gru)"),
        };
        Ok(Self { threshold, net })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(len: usize, scale: f32) -> Vec<f32> {
        (0..len).map(|k| ((k % 7) as f32 - 3.0) * scale).collect()
    }

    fn tiny_net() -> MeanNet {
        let hidden = 3;
        let n = input_width(UNIT_FEATURES);
        MeanNet {
            hidden,
            w1: ramp(n * hidden, 0.01),
            b1: ramp(hidden, 0.1),
            w2: ramp(hidden * hidden, 0.2),
            b2: ramp(hidden, 0.05),
            w3: ramp(hidden, 0.3),
            b3: -0.5,
        }
    }

    fn tiny() -> Detector {
        Detector { threshold: 0.25, net: DetectorNet::Mean(tiny_net()) }
    }

    /// A GRU detector `3F -> hidden -> outputs` with small weights.
    fn tiny_gru(hidden: u16, outputs: u16) -> Detector {
        let inputs = input_width(UNIT_FEATURES) as u16;
        let (i, h, o) = (usize::from(inputs), usize::from(hidden), usize::from(outputs));
        let count = i * h + h + 3 * h * h + 3 * h * h + 6 * h + o * h + o;
        let gru = AgentGru::from_parts(inputs, hidden, outputs, &ramp(count, 0.01)).unwrap();
        Detector { threshold: 0.4, net: DetectorNet::Gru(Box::new(gru)) }
    }

    #[test]
    fn a_blob_round_trips() {
        for d in [tiny(), tiny_gru(4, 1)] {
            assert_eq!(Detector::from_blob(&d.to_blob().unwrap()).unwrap(), d);
        }
    }

    #[test]
    fn a_version_1_blob_reads_as_the_mean_model() {
        // Version 1: magic, version, features, hidden, threshold, weights (no model field).
        let mut v1 = Vec::new();
        v1.extend_from_slice(b"TCDT");
        v1.extend_from_slice(&1u16.to_le_bytes());
        v1.extend_from_slice(&(UNIT_FEATURES as u16).to_le_bytes());
        v1.extend_from_slice(&3u16.to_le_bytes());
        v1.extend_from_slice(&0.25f32.to_le_bytes());
        tiny_net().append_blob(&mut v1);
        assert_eq!(Detector::from_blob(&v1).unwrap(), tiny());
    }

    #[test]
    fn wrong_blobs_are_refused_with_a_reason() {
        let blob = tiny().to_blob().unwrap();
        let message = |bytes: &[u8]| format!("{:#}", Detector::from_blob(bytes).unwrap_err());
        assert!(message(&blob[..blob.len() - 1]).contains("truncated"), "{}", message(&blob[..blob.len() - 1]));
        assert!(message(&blob[..5]).contains("truncated"));
        let mut longer = blob.clone();
        longer.extend_from_slice(&[0; 4]);
        assert!(message(&longer).contains("trailing"));
        let mut magic = blob.clone();
        magic[0] = b'X';
        assert!(message(&magic).contains("not a detector blob"));
        let mut features = blob.clone();
        features[6..8].copy_from_slice(&(UNIT_FEATURES as u16 + 1).to_le_bytes());
        assert!(message(&features).contains("features per unit"));
        let mut version = blob.clone();
        version[4..6].copy_from_slice(&9u16.to_le_bytes());
        assert!(message(&version).contains("version 9"));
        let mut model = blob.clone();
        model[8..10].copy_from_slice(&7u16.to_le_bytes());
        assert!(message(&model).contains("model 7"));
        let mut width = blob.clone();
        width[10..12].copy_from_slice(&0u16.to_le_bytes());
        assert!(message(&width).contains("hidden width 0"));
        let mut nan = blob;
        let at = nan.len() - 4;
        nan[at..].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(message(&nan).contains("non-finite"));
    }

    #[test]
    fn a_gru_of_the_wrong_shape_is_refused() {
        let two_outputs = tiny_gru(4, 2).to_blob().unwrap();
        let message = format!("{:#}", Detector::from_blob(&two_outputs).unwrap_err());
        assert!(message.contains("-> 4 -> 2"), "{message}");
        // The header's width must be the GRU's.
        let mut width = tiny_gru(4, 1).to_blob().unwrap();
        width[10..12].copy_from_slice(&5u16.to_le_bytes());
        let message = format!("{:#}", Detector::from_blob(&width).unwrap_err());
        assert!(message.contains("a detector's is"), "{message}");
        let truncated = tiny_gru(4, 1).to_blob().unwrap();
        assert!(Detector::from_blob(&truncated[..truncated.len() - 3]).is_err());
    }

    #[test]
    fn one_hidden_unit_gives_the_hand_computed_probability() {
        // One hidden unit, every weight zero but w1[0] = 2, w2 = 0.5, w3 = 3, b3 = -1: a
        // unit whose first feature is 1 has h1 = 2, h2 = 1, z = 3 - 1 = 2.
        let n = input_width(UNIT_FEATURES);
        let mut w1 = vec![0.0; n];
        w1[0] = 2.0;
        let net = MeanNet { hidden: 1, w1, b1: vec![0.0], w2: vec![0.5], b2: vec![0.0], w3: vec![3.0], b3: -1.0 };
        let mut row = vec![0.0; n];
        row[0] = 1.0;
        let expected = 1.0 / (1.0 + (-2.0f32).exp());
        assert!((net.probability(&row) - expected).abs() < 1e-6);
    }

    #[test]
    fn the_gru_carries_each_units_state_through_the_episode() {
        // Two units whose features swap places between two states: a GRU's score at the
        // second state depends on what the unit saw at the first, so the unit that saw the
        // first row scores the second differently from one that saw the second (hand
        // check: with a zero input the first pass of a zero state gives the same output for
        // both units, so any difference comes from the carried state).
        let d = tiny_gru(4, 1);
        let a = [0.5f32; UNIT_FEATURES];
        let mut b = [0.0f32; UNIT_FEATURES];
        b[0] = 1.0;
        let states = vec![vec![a, b], vec![b, a], vec![b, a]];
        let scores = d.score_episode(&states);
        assert_eq!(scores.len(), 3);
        // Same team at states 1 and 2, but each unit's memory grew by one state.
        assert_ne!(scores[1], scores[2]);
        // A fresh episode that starts at state 1 scores it as a first state: unit 0 there
        // reads `b` from a zero state, which is unit 1's first pass.
        let fresh = d.score_episode(&states[1..2]);
        assert_eq!(fresh[0][0], scores[0][1]);
        assert_eq!(fresh[0][1], scores[0][0]);
    }
}
