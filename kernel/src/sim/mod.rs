//! The combat simulation: SMAC's 8m-style marine battle with push-apart collisions, stepped
//! in integer (I16F16) state so that every target computes the same bits.
//!
//! [`world`] holds the state and the env step; `tick` runs one tick in named stages
//! (enemy targeting, decisions, damage, collisions, deaths); [`observe`] and [`reward`] read
//! the state for the learners; [`snapshot`] writes and restores it.

pub mod action;
mod collision;
pub mod consts;
mod enemy_ai;
pub mod geometry;
pub mod heuristic;
pub mod observe;
pub mod reward;
pub mod scenario;
pub mod snapshot;
mod tick;
pub mod unit;
pub mod world;

#[cfg(feature = "collision-tape")]
pub use collision::{overlap_push_checked, CollisionProbe, Physics};

#[cfg(test)]
mod mechanics_tests;
