//! Random Network Distillation on the host: the networks in candle, the predictor's
//! training, and `turncoat pretrain-rnd`.
//!
//! The kernel computes the potential `Phi(s) = ||f_hat(s) - f(s)||^2` inside the traitor
//! environment from two weight blobs; this module draws the target `f` (a seeded random
//! initialisation, never trained), trains the predictor `f_hat` by Adam (lr 1e-4) on the mean
//! squared error over the 64 outputs, and exports both as the kernel's RND blobs.
//!
//! One update sees a minibatch of [`RND_MINIBATCH`] visited states: a round's states are
//! shuffled and cut into such minibatches, each visited state is used once, in pre-training
//! and during traitor training alike. That is the paper's recipe; [`recipe`] names the
//! others (the released code's single-state updates in [`step_trainer`], Burda's input and
//! potential scaling in [`normaliser`]).

pub mod blobs;
pub mod learner;
pub mod net;
pub mod normaliser;
pub mod recipe;
pub mod step_trainer;
pub mod trainer;

pub use net::RndNet;
pub use recipe::RndRecipe;
pub use trainer::{RndTrainer, RND_LR, RND_MINIBATCH};

/// File names of a `pretrain-rnd` output folder (and of a traitor run's refreshed predictor).
pub const TARGET_BLOB: &str = "rnd-target.blob";
pub const PREDICTOR_BLOB: &str = "rnd-predictor.blob";
/// The recipe's rules, input statistics and potential scale (absent: the paper's recipe).
pub const SETTINGS_BLOB: &str = "rnd-settings.blob";
/// The running statistics of a recipe that whitens or scales (JSON).
pub const NORMALISER_FILE: &str = "rnd-normaliser.json";
/// The recipe's text, for the reader.
pub const RECIPE_FILE: &str = "rnd-recipe.txt";
