//! The networks: seeded parameter initialisation, the agent network (exported as a kernel
//! blob) and the QMIX/VDN mixers.

pub mod agent_net;
pub mod gru;
pub mod mixer;
pub mod ops;
pub mod params;
