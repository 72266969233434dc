//! Training the victims: QMIX, VDN and MAPPO with EPyMARL's benchmark settings, on candle.
//!
//! Layers, bottom up:
//! - [`params`], [`agent_net`], [`mixer`]: the networks (seeded initialisation, kernel-blob
//!   export of the agent);
//! - [`adam`], [`running_stats`]: the optimiser (with checkpointable state) and reward
//!   standardisation;
//! - [`episode`], [`replay_buffer`], [`runner`], [`chooser`]: experience: many kernel worlds
//!   stepped in lockstep with one batched action choice per step, episodes padded into
//!   tensors;
//! - [`q_learner`], [`q_algorithm`], [`mappo`]: the learners;
//! - [`evaluate`], [`metrics`], [`plot`], [`checkpoint`], [`atomic`], [`session`]: the run
//!   around them, as `turncoat train-victims` drives it.
//!
//! Victims train without traitors (`Scenario::from_map(map, 0)`); the trained agent network
//! is what the kernel's victim policy and the traitor environment load.

pub mod adam;
pub mod agent_net;
pub mod atomic;
pub mod checkpoint;
pub mod chooser;
pub mod episode;
pub mod evaluate;
pub mod mappo;
pub mod metrics;
pub mod mixer;
pub mod options;
pub mod params;
pub mod plot;
pub mod q_algorithm;
pub mod q_learner;
pub mod replay_buffer;
pub mod runner;
pub mod running_stats;
pub mod session;
