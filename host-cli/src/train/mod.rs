//! Training the victims: QMIX, VDN and MAPPO with EPyMARL's benchmark settings, on candle.
//!
//! One folder per layer, bottom up:
//! - [`nets`] ([`params`], [`agent_net`], [`gru`], [`mixer`]): the networks (seeded initialisation,
//!   kernel-blob export of the agent);
//! - [`optimiser`] ([`adam`], [`running_stats`]): the optimiser (with checkpointable state) and
//!   reward standardisation;
//! - [`experience`] ([`episode`], [`replay_buffer`], [`runner`], [`chooser`]): many kernel
//!   worlds stepped in lockstep with one batched action choice per step, episodes padded into
//!   tensors;
//! - [`learners`] ([`contract`], [`q_learner`], [`q_algorithm`], [`mappo`]): the learners
//!   behind one contract with the run, and their factory;
//! - [`run`] ([`session`], [`options`], [`victim_evaluation`], [`metrics`], [`plot`],
//!   [`checkpoint`]): the run around them, as `turncoat train-victims` drives it.
//!
//! Each module is also re-exported here, so `crate::train::<module>` names it whatever folder
//! it lives in; code outside `train` uses those short paths.
//!
//! Victims train without traitors (`Scenario::from_map(map, 0)`); the trained agent network
//! is what the kernel's victim policy and the traitor environment load.

pub mod experience;
pub mod learners;
pub mod nets;
pub mod optimiser;
pub mod run;

pub use experience::{chooser, episode, replay_buffer, runner};
pub use learners::{contract, mappo, q_algorithm, q_learner};
pub use nets::{agent_net, gru, mixer, params};
pub use optimiser::{adam, running_stats};
pub use run::{checkpoint, metrics, options, plot, session, victim_evaluation};
