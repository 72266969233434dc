//! The Traitor MDP: the traitors' side of the battle as an environment of its own, with the
//! frozen victim policy inside it and the traitors' reward (negated victim reward, optionally
//! shaped by an RND potential).
//!
//! [`traitor_env`] is the environment, [`policy`] the frozen agent policy (the victims inside
//! the environment, trained traitors outside it), [`rnd`] the novelty potential (read under a
//! recipe's [`rnd_rules`]) and [`shaping`] the traitors' reward built from them.

pub mod policy;
pub mod rnd;
pub mod rnd_rules;
pub mod shaping;
pub mod traitor_env;
