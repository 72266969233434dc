//! The run around the learners, as `turncoat train-victims` drives it: the session loop and
//! its options, greedy evaluation, the metrics CSV and plots, and checkpoints.

pub mod checkpoint;
pub mod csv_records;
pub mod metrics;
pub mod options;
pub mod plot;
pub mod session;
pub mod victim_evaluation;
