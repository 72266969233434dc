//! Detecting traitors: a monitor that watches the allied team step by step and says which of
//! its units are traitors, without being told who is who.
//!
//! - [`features`]: what the commander sees of each allied unit at a step (its own state,
//!   its relation to the others, the running mean of both), by unit, never by index;
//! - [`model`]: the detector, one small network shared by every unit beside the team's
//!   mean and maximum (so a permuted team gets permuted scores), and its blob;
//! - [`formation`]: where the allies start (the kernel's slots, or dealt at random, so that
//!   the traitors' back-row slot cannot be learned);
//! - [`episodes`]: labelled episodes with traitors (blobs or scripts) and traitor-free ones;
//! - [`train`]: training in candle and the threshold at 5% false positives;
//! - [`metrics`]: ROC AUC by step and the detection delay;
//! - [`benchmark`]: leave-one-attacker-family-out, with its table and figure.

pub mod benchmark;
pub mod episodes;
pub mod features;
pub mod formation;
pub mod metrics;
pub mod model;
pub mod train;

pub use model::Detector;
