//! Experience: many kernel worlds stepped in lockstep with one batched action choice per step,
//! the episodes they produce padded into tensors, and the replay buffer that holds them.

pub mod chooser;
pub mod episode;
pub mod replay_buffer;
pub mod replay_file;
pub mod runner;
