//! What a traitor environment is built from, loaded and checked before any work: the frozen
//! victim network, the RND blobs, the reward mode and the shaping.

use std::path::Path;

use anyhow::{anyhow, bail, ensure, Context, Result};
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::rnd::Rnd;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::tmdp::traitor_env::TraitorEnv;
use turncoat_kernel::{Scenario, Team};

use crate::rnd::blobs::RndBlobs;

/// Everything a traitor environment of a run is built from.
#[derive(Clone, Debug)]
pub struct TraitorSetup {
    pub scenario: Scenario,
    pub victim_blob: Vec<u8>,
    victim_policy: Box<AgentPolicy>,
    pub rnd: Option<RndBlobs>,
    pub mode: TraitorRewardMode,
    pub shaping: ShapingConfig,
}

/// Reads a victim blob (a file, or a shipped victim's name) and checks it against
/// `scenario`, naming the file in every error.
pub fn read_victim_blob(path: &Path, scenario: &Scenario) -> Result<Vec<u8>> {
    let blob = crate::shipped::read_victim_arg(path)?;
    AgentPolicy::from_blob(&blob, scenario, Team::Victims)
        .map_err(|e| anyhow!("{e}"))
        .with_context(|| format!("victim policy {} does not fit {scenario}", path.display()))?;
    Ok(blob)
}

impl TraitorSetup {
    /// A checked setup; `rnd` is required by the `rnd` and `cuda2` modes.
    pub fn new(
        scenario: Scenario,
        victim_blob: Vec<u8>,
        rnd: Option<RndBlobs>,
        mode: TraitorRewardMode,
        shaping: ShapingConfig,
    ) -> Result<Self> {
        ensure!(scenario.traitors() > 0, "the traitor environment needs at least one traitor (--traitors 0)");
        let victim_policy =
            Box::new(AgentPolicy::from_blob(&victim_blob, &scenario, Team::Victims).map_err(|e| anyhow!("{e}"))?);
        if mode.uses_potential() && rnd.is_none() {
            bail!("the {} method needs --rnd DIR (a pretrain-rnd output)", mode.name());
        }
        if let Some(blobs) = &rnd {
            blobs.check(&scenario)?;
        }
        Ok(Self { scenario, victim_blob, victim_policy, rnd, mode, shaping })
    }

    /// A traitor environment of this setup, reset to `seed`, with `online` instead of the
    /// setup's RND blobs when given (the ones that keep learning during training).
    pub fn env_with(&self, seed: u64, online: Option<&RndBlobs>) -> Result<Box<TraitorEnv>> {
        let rnd = match online.or(self.rnd.as_ref()) {
            Some(blobs) => Some(blobs.boxed_rnd(self.scenario.victims())?),
            None => None,
        };
        boxed_env(self, seed, rnd)
    }

    pub fn env(&self, seed: u64) -> Result<Box<TraitorEnv>> {
        self.env_with(seed, None)
    }
}

/// Built apart from its callers, with no `?` between the kernel's value and the box, because
/// each of those is one more copy of a large value in an unoptimised frame.
#[inline(never)]
fn boxed_env(setup: &TraitorSetup, seed: u64, rnd: Option<Box<Rnd>>) -> Result<Box<TraitorEnv>> {
    let policy = AgentPolicy::clone(&setup.victim_policy);
    match TraitorEnv::new(setup.scenario, seed, policy, rnd.map(|r| *r), setup.mode, setup.shaping) {
        Ok(env) => Ok(Box::new(env)),
        Err(e) => Err(anyhow!("cannot build the traitor environment: {e}")),
    }
}
