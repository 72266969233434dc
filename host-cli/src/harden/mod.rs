//! Hardening: victims fine-tuned beside traitors, then fresh traitors trained against them,
//! round after round (`turncoat harden`; docs/DEFENCE.md).
//!
//! - [`training`]: the victims' fine-tuning run (`turncoat harden-victims`) beside a
//!   [`TraitorPool`](crate::env::TraitorPool), evaluated alone and beside every pool member;
//! - [`plan`]: the rounds as a plan of runs the study runner executes and resumes;
//! - [`report`]: every round's victims against every round's traitors, on the test seeds.

pub mod plan;
pub mod report;
pub mod training;
