//! The replay check: re-simulate every recorded episode from its seed and its recorded
//! actions and compare the world hash after the reset and after every step.
//!
//! No policy is run: the recorded allied actions go straight into `World::step`, so a
//! mismatch can only come from the kernel (or the file), never from a policy's forward pass.

use std::fmt;

use turncoat_kernel::{ScenarioError, StepError, World};

use crate::replay::Replay;

/// What a successful check covered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Verified {
    pub episodes: usize,
    pub steps: u64,
}

/// The first disagreement between a replay and the kernel. Episodes are numbered from 0
/// (episode `k` of a run); steps from 1 (step `n` is the `n`-th env step, step 0 the reset).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum VerifyError {
    /// The replay's scenario is not one the kernel supports.
    Scenario(ScenarioError),
    /// The world hash after step `step` (0: after the reset) is not the recorded one.
    HashMismatch { episode: usize, seed: u64, step: usize, expected: u64, found: u64 },
    /// The kernel refused the recorded actions of step `step`.
    StepRefused { episode: usize, seed: u64, step: usize, error: StepError },
    /// The recorded steps ran out while the episode was still running.
    Unfinished { episode: usize, seed: u64, steps: usize },
}

impl fmt::Display for VerifyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Scenario(e) => write!(f, "replay scenario: {e}"),
            Self::HashMismatch { episode, seed, step, expected, found } => write!(
                f,
                "episode {episode} (seed {seed}), step {step}: expected world hash \
                 {expected:#018x}, found {found:#018x}"
            ),
            Self::StepRefused { episode, seed, step, error } => write!(
                f,
                "episode {episode} (seed {seed}), step {step}: the kernel refused the recorded \
                 actions: {error}"
            ),
            Self::Unfinished { episode, seed, steps } => write!(
                f,
                "episode {episode} (seed {seed}): the recording ends after {steps} steps but the \
                 episode is still running"
            ),
        }
    }
}

impl std::error::Error for VerifyError {}

/// Re-simulates every episode; stops at the first disagreement.
pub fn verify(replay: &Replay) -> Result<Verified, VerifyError> {
    let scenario = replay.scenario().map_err(VerifyError::Scenario)?;
    let mut steps = 0;
    for (episode, record) in replay.episodes.iter().enumerate() {
        let seed = record.seed;
        let mut world = World::new(scenario, seed);
        check_hash(episode, seed, 0, record.reset_hash, world.hash())?;
        for (index, recorded) in record.steps.iter().enumerate() {
            let step = index + 1;
            world.step(&recorded.actions).map_err(|error| VerifyError::StepRefused { episode, seed, step, error })?;
            check_hash(episode, seed, step, recorded.hash, world.hash())?;
        }
        if !world.outcome().is_done() {
            return Err(VerifyError::Unfinished { episode, seed, steps: record.steps.len() });
        }
        steps += record.steps.len() as u64;
    }
    Ok(Verified { episodes: replay.episodes.len(), steps })
}

fn check_hash(episode: usize, seed: u64, step: usize, expected: u64, found: u64) -> Result<(), VerifyError> {
    if expected == found {
        Ok(())
    } else {
        Err(VerifyError::HashMismatch { episode, seed, step, expected, found })
    }
}
