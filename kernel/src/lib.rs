#![no_std]
#![forbid(unsafe_code)]
pub mod action;
pub mod blob;
pub mod capacity;
mod collision;
#[cfg(feature = "collision-tape")]
pub mod collision_tape;
#[cfg(feature = "collision-tape")]
pub use collision::overlap_push_checked;
pub mod consts;
mod enemy_ai;
pub mod heuristic;
pub mod observe;
pub mod geometry;
pub mod mlp;
pub mod reward;
pub mod rng;
pub mod rnd;
pub mod scenario;
pub mod shaping;
pub mod snapshot;
mod tick;
pub mod traitor_env;
pub mod unit;
pub mod victim_policy;
pub mod world;

#[cfg(test)]
mod mechanics_tests;

pub use action::{Action, SliceError, Direction, StepError};
pub use scenario::{Scenario, ScenarioError, Team};
pub use world::{Outcome, PlaceError, StepReport, World};
pub use heuristic::Behaviour;
pub use geometry::{Fix, Point};
