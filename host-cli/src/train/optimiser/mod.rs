//! The optimiser (Adam, with checkpointable state) and the running statistics that
//! standardise rewards.

pub mod adam;
pub mod running_stats;
