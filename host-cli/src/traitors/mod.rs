//! Traitors: the paper's experiment. Traitors are trained by the victims' own learners
//! (QMIX, VDN, MAPPO) through the traitors' team environment of [`crate::env`], with the reward of a
//! method (`minus_r`, `rnd`, `cuda2`), against a frozen victim network; the scripted methods
//! (`stop`, `random`) are evaluated on the same test episodes so that every method compares.
//!
//! - [`setup`]: what a traitor environment is built from (victim blob, RND blobs, method,
//!   shaping), checked with errors that name the file;
//! - [`method`]: the five methods;
//! - [`evaluation`]: greedy test episodes on the fixed test seeds, the paper's metrics, replay
//!   recording and position heat-maps;
//! - [`metrics`]: `metrics.csv` and the curve figure of a traitor run;
//! - [`training`]: the traitors as the [`Trainee`](crate::train::session::Trainee) of a training session,
//!   with the online RND predictor of `rnd` and `cuda2`.

pub mod evaluation;
pub mod method;
pub mod metrics;
pub mod pretrain_rnd;
pub mod setup;
pub mod training;

pub use method::Method;
pub use setup::TraitorSetup;
