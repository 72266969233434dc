//! The learners: the value-based QMIX/VDN learner and its training loop, and MAPPO.

pub mod mappo;
pub mod q_algorithm;
pub mod q_learner;
