//! The learners: the value-based QMIX/VDN learner and its training loop, and MAPPO, behind
//! one [`contract`] with the run around them.

pub mod contract;
pub mod mappo;
pub mod q_algorithm;
pub mod q_learner;
