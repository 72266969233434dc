#![no_std]
#![forbid(unsafe_code)]

pub mod capacity;
pub mod nn;
pub mod rng;
pub mod sim;
pub mod tmdp;

#[cfg(feature = "collision-tape")]
pub mod collision_tape;

// The flat paths every caller has used (`turncoat_kernel::world::World`, ...), kept so the
// host, the ffi crate, the tests and the benches need no change.
pub use nn::{blob, mlp};
pub use sim::{action, consts, geometry, heuristic, observe, reward, scenario, snapshot, unit, world};
pub use tmdp::{rnd, shaping, traitor_env, victim_policy};

#[cfg(feature = "collision-tape")]
pub use sim::overlap_push_checked;

pub use action::{Action, Direction, SliceError, StepError};
pub use geometry::{Fix, Point};
pub use heuristic::Behaviour;
pub use scenario::{Scenario, ScenarioError, Team};
pub use world::{Outcome, PlaceError, StepReport, World};
