//! The detector: one small network shared by every allied unit, reading the unit's features
//! beside the mean and the maximum of the team's (over every allied unit), and giving the
//! unit's probability of being a traitor. The pooling is symmetric, so the scores of a
//! permuted team are the permuted scores; the recurrence is the features' running mean
//! (see [`features`](super::features)), so a step's scores need only that step's rows.
//!
//! # Blob format (version [`DETECTOR_VERSION`])
//!
//! | field | encoding |
//! |---|---|
//! | magic `b"TCDT"` | 4 bytes |
//! | version | `u16`, little-endian |
//! | unit features `F` | `u16`, little-endian |
//! | hidden width `H` | `u16`, little-endian |
//! | threshold (5% false positives on traitor-free episodes) | `f32`, little-endian |
//! | `w1` (`3F x H`, row-major), `b1` (`H`), `w2` (`H x H`), `b2` (`H`), `w3` (`H`), `b3` (1) | `f32`s, little-endian |
//!
//! A blob must be exactly that long, hold `F` equal to this build's [`UNIT_FEATURES`], a
//! width in `1..=MAX_HIDDEN`, and finite numbers only.

use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};

use super::features::UNIT_FEATURES;
use crate::read_capped::{read_capped, BLOB_CAP};

/// First bytes of a detector blob.
pub const DETECTOR_MAGIC: [u8; 4] = *b"TCDT";
/// Bumped whenever the layout or the features change.
pub const DETECTOR_VERSION: u16 = 1;
/// The widest hidden layer a blob may declare.
pub const MAX_HIDDEN: usize = 1024;
const HEADER_BYTES: usize = 4 + 2 + 2 + 2 + 4;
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

/// The detector's weights and its decision threshold.
#[derive(Clone, Debug, PartialEq)]
pub struct Detector {
    pub hidden: usize,
    /// Probabilities above this flag a unit (fixed at 5% false positives on victims of
    /// traitor-free episodes when trained; see `docs/DEFENCE.md`).
    pub threshold: f32,
    pub w1: Vec<f32>,
    pub b1: Vec<f32>,
    pub w2: Vec<f32>,
    pub b2: Vec<f32>,
    pub w3: Vec<f32>,
    pub b3: f32,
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

impl Detector {
    /// The number of weights of a detector of width `hidden`.
    pub fn parameter_count(hidden: usize) -> usize {
        let input = input_width(UNIT_FEATURES);
        input * hidden + hidden + hidden * hidden + hidden + hidden + 1
    }

    /// Every unit's traitor probability at one step, from the units' features.
    pub fn scores(&self, units: &[[f32; UNIT_FEATURES]]) -> Vec<f32> {
        pooled_inputs(units).iter().map(|row| self.probability(row)).collect()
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

    /// The detector's blob (see the module's table).
    pub fn to_blob(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(HEADER_BYTES + 4 * Self::parameter_count(self.hidden));
        out.extend_from_slice(&DETECTOR_MAGIC);
        out.extend_from_slice(&DETECTOR_VERSION.to_le_bytes());
        out.extend_from_slice(&(UNIT_FEATURES as u16).to_le_bytes());
        out.extend_from_slice(&(self.hidden as u16).to_le_bytes());
        out.extend_from_slice(&self.threshold.to_le_bytes());
        for part in [&self.w1, &self.b1, &self.w2, &self.b2, &self.w3] {
            for v in part.iter() {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        out.extend_from_slice(&self.b3.to_le_bytes());
        out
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
            bytes.len() >= HEADER_BYTES,
            "detector blob truncated: {} bytes, the header alone is {HEADER_BYTES}",
            bytes.len()
        );
        ensure!(bytes[..4] == DETECTOR_MAGIC, "not a detector blob (magic {:?}, expected \"TCDT\")", &bytes[..4]);
        let u16_at = |at: usize| u16::from_le_bytes([bytes[at], bytes[at + 1]]);
        let version = u16_at(4);
        ensure!(version == DETECTOR_VERSION, "detector blob of version {version}, this build reads {DETECTOR_VERSION}");
        let features = usize::from(u16_at(6));
        ensure!(
            features == UNIT_FEATURES,
            "detector blob reads {features} features per unit, this build computes {UNIT_FEATURES}"
        );
        let hidden = usize::from(u16_at(8));
        ensure!((1..=MAX_HIDDEN).contains(&hidden), "detector blob's hidden width {hidden} is not in 1..={MAX_HIDDEN}");
        let expected = HEADER_BYTES + 4 * Self::parameter_count(hidden);
        if bytes.len() != expected {
            bail!(
                "detector blob of hidden width {hidden} must be {expected} bytes, it is {} ({})",
                bytes.len(),
                if bytes.len() < expected { "truncated" } else { "trailing bytes" }
            );
        }
        let values: Vec<f32> =
            bytes[HEADER_BYTES - 4..].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        ensure!(values.iter().all(|v| v.is_finite()), "detector blob holds a non-finite number");
        let input = input_width(UNIT_FEATURES);
        let mut rest = &values[1..];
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
        Ok(Self { hidden, threshold: values[0], w1, b1, w2, b2, w3, b3 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Detector {
        let hidden = 3;
        let n = input_width(UNIT_FEATURES);
        let ramp = |len: usize, scale: f32| (0..len).map(|k| ((k % 7) as f32 - 3.0) * scale).collect::<Vec<_>>();
        Detector {
            hidden,
            threshold: 0.25,
            w1: ramp(n * hidden, 0.01),
            b1: ramp(hidden, 0.1),
            w2: ramp(hidden * hidden, 0.2),
            b2: ramp(hidden, 0.05),
            w3: ramp(hidden, 0.3),
            b3: -0.5,
        }
    }

    #[test]
    fn a_blob_round_trips() {
        let d = tiny();
        assert_eq!(Detector::from_blob(&d.to_blob()).unwrap(), d);
    }

    #[test]
    fn wrong_blobs_are_refused_with_a_reason() {
        let blob = tiny().to_blob();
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
        let mut width = blob.clone();
        width[8..10].copy_from_slice(&0u16.to_le_bytes());
        assert!(message(&width).contains("hidden width 0"));
        let mut nan = blob;
        let at = nan.len() - 4;
        nan[at..].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(message(&nan).contains("non-finite"));
    }

    #[test]
    fn one_hidden_unit_gives_the_hand_computed_probability() {
        // One hidden unit, every weight zero but w1[0] = 2, w2 = 0.5, w3 = 3, b3 = -1: a
        // unit whose first feature is 1 has h1 = 2, h2 = 1, z = 3 - 1 = 2.
        let n = input_width(UNIT_FEATURES);
        let mut w1 = vec![0.0; n];
        w1[0] = 2.0;
        let d = Detector {
            hidden: 1,
            threshold: 0.5,
            w1,
            b1: vec![0.0],
            w2: vec![0.5],
            b2: vec![0.0],
            w3: vec![3.0],
            b3: -1.0,
        };
        let mut row = vec![0.0; n];
        row[0] = 1.0;
        let expected = 1.0 / (1.0 + (-2.0f32).exp());
        assert!((d.probability(&row) - expected).abs() < 1e-6);
    }
}
