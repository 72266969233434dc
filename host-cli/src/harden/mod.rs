//! Hardening: victims fine-tuned beside traitors, then fresh traitors trained against them,
//! round after round (`turncoat harden`; docs/DEFENCE.md).
//!
//! - [`pool`]: the frozen traitors a round's victims train beside, one drawn per episode;
//! - [`training`]: the victims' fine-tuning run (`turncoat harden-victims`), evaluated alone
//!   and beside every pool member;
//! - [`plan`]: the rounds as a plan of runs the study runner executes and resumes;
//! - [`report`]: every round's victims against every round's traitors, on the test seeds.

pub mod plan;
pub mod pool;
pub mod report;
pub mod training;
