//! The deterministic simulation kernel of turncoat: the SMAC marine battle without
//! StarCraft II, the networks that play in it, and the Traitor MDP built on both.
//!
//! The kernel is built in three parts, one folder each, every later part reading the
//! earlier ones and never the other way round. The folders are the module paths
//! (`sim::world`, `nn::mlp`, `tmdp::traitor_env`); the root re-exports only the headline
//! types ([`World`], [`Scenario`], [`Team`], [`Action`], [`Behaviour`] and their errors).
//!
//! # The simulation (`sim`)
//!
//! [`World`] holds every marine (victims, then traitors, then enemies), the seeded
//! generator, the step counter and the outcome. One env step holds the allied actions for
//! eight ticks; one tick runs named stages in a fixed order (enemy targeting, decisions,
//! movement, push-apart collisions, damage, cooldowns). [`sim::observe`] writes SMAC's
//! observations, global states and availability masks into caller slices, [`sim::reward`]
//! the victims' SMAC reward, and [`sim::snapshot`] the whole world as versioned postcard
//! bytes with an FNV-1a hash. [`sim::heuristic`] has the scripted allied behaviours (stop,
//! random, focus fire).
//!
//! # The networks (`nn`)
//!
//! Inference only: the host trains, the kernel runs. [`nn::blob`] is the versioned weight
//! format through which networks cross the boundary, [`nn::mlp`] a multilayer perceptron
//! whose parameters live in a buffer sized at compile time, with a forward pass whose sums
//! run in a fixed order, [`nn::gru`] EPyMARL's recurrent agent (fc1, GRU cell, fc2) on the
//! same layer code, and [`nn::select`] the masked greedy and sampled action choice.
//!
//! # The Traitor MDP (`tmdp`)
//!
//! [`tmdp::traitor_env::TraitorEnv`] is the paper's TMDP as an environment: the caller acts
//! for the traitors, the kernel runs the frozen [`tmdp::policy`] on the victims'
//! observations, steps the world and returns the traitors' reward. [`tmdp::rnd`] is the
//! Random Network Distillation potential over the victims' positions and [`tmdp::shaping`]
//! turns it into the potential-based shaping term of CuDA2.
//!
//! # What the kernel never does
//!
//! It never allocates (`#![no_std]`, no `alloc`: every buffer is sized by a constant in
//! [`capacity`], or handed in by the caller as a slice), never reads a clock (time is the
//! step counter), never spawns a thread, and never uses `unsafe` (`#![forbid(unsafe_code)]`).
//! Every randomness comes from [`rng::KernelRng`], a PCG32 seeded by the caller and owned
//! by the world. Errors are small `Copy` enums; a forbidden action or a wrong slice length
//! is an error that leaves the state untouched, never a silent substitution. The kernel
//! has no global state.
//!
//! # The determinism contract
//!
//! The same scenario, seed and action sequence give the same bytes of every snapshot, and
//! the same bits of every observation, reward and network output, on every target, in
//! debug and release. To that end positions are I16F16 fixed point and health and
//! cooldowns integers; the only float arithmetic in the state update is IEEE
//! `+ - * / sqrt` in `f64`, correctly rounded everywhere; every transcendental goes through
//! `libm`; nothing uses `mul_add` or iterates a hash map; network sums run in input order
//! with the bias last; and every pass over units runs in index order. The golden tests of
//! the `tests` crate (`bit_identity_golden.rs`, `replay_golden.rs`) pin digests of all of
//! it. `docs/DESIGN.md` at the repository root is the model this code implements.
//!
//! # Minimum supported Rust version
//!
//! Rust 1.85 (the workspace's `rust-version`).

#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod capacity;
pub mod nn;
pub mod rng;
pub mod sim;
pub mod tmdp;

// The push-apart pass's probe, for the benches' collision tape (never on by default).
#[cfg(feature = "collision-tape")]
pub use sim::{overlap_push_checked, CollisionProbe, Physics};

pub use sim::action::{Action, Direction, SliceError, StepError};
pub use sim::geometry::{Fix, Point};
pub use sim::heuristic::Behaviour;
pub use sim::scenario::{Scenario, ScenarioError, Team};
pub use sim::world::{Outcome, PlaceError, StepReport, World};
