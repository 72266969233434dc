//! The traitors' team environment: the kernel's `TraitorEnv` (the paper's TMDP), stepped with the
//! traitors' actions only; the frozen victim network, the RND potential and the shaping run
//! inside the kernel, and the reward is the method's `r_T`.

use anyhow::{anyhow, Result};
use turncoat_kernel::capacity::{MAX_TRAITORS, MAX_VICTIMS};
use turncoat_kernel::nn::mlp::RndMlp;
use turncoat_kernel::tmdp::rnd::{rnd_input, Rnd, VictimPosition};
use turncoat_kernel::tmdp::rnd_rules::RndSettings;
use turncoat_kernel::tmdp::traitor_env::TraitorEnv;
use turncoat_kernel::World;

use super::victims::deaths_of;
use super::{Deaths, TeamEnv, TeamShape, TeamStep};

/// The traitors of a traitor environment (boxed: it holds whole networks inline).
#[derive(Clone, Debug)]
pub struct TraitorWorld {
    env: Box<TraitorEnv>,
}

impl TraitorWorld {
    pub fn new(env: Box<TraitorEnv>) -> Self {
        Self { env }
    }
}

/// The RND input of `world`'s victims before any whitening, appended to `out`: the kernel's
/// own encoding under `rnd`'s rules (the paper's scaled input without a module).
pub fn push_rnd_input_of(world: &World, rnd: Option<&Rnd>, out: &mut Vec<f32>) -> Result<()> {
    let n = world.scenario().victims();
    let mut victims = [VictimPosition::ABSENT; MAX_VICTIMS];
    for (slot, unit) in victims.iter_mut().zip(&world.units()[..n]) {
        *slot = VictimPosition::of(unit);
    }
    let at = out.len();
    out.resize(at + 2 * n, 0.0);
    match rnd {
        Some(rnd) => rnd.base_input(&victims[..n], &mut out[at..]),
        None => rnd_input(&victims[..n], &mut out[at..]),
    }
    .map_err(|e| anyhow!("RND input: {e}"))?;
    Ok(())
}

impl TeamEnv for TraitorWorld {
    fn shape(&self) -> TeamShape {
        TeamShape::traitors(self.env.scenario())
    }

    fn reset(&mut self, seed: u64) -> Result<()> {
        self.env.reset(seed).map_err(|e| anyhow!("traitor env reset: {e}"))
    }

    fn step(&mut self, chosen: &[u32]) -> Result<TeamStep> {
        let mut actions = [0u8; MAX_TRAITORS];
        let n = chosen.len().min(MAX_TRAITORS);
        for (slot, &c) in actions.iter_mut().zip(chosen) {
            *slot = u8::try_from(c).map_err(|_| anyhow!("action {c} is out of range"))?;
        }
        let step = self.env.step(&actions[..n]).map_err(|e| anyhow!("traitor step refused: {e}"))?;
        Ok(TeamStep { reward: step.traitor_reward, unshaped: -step.victim_reward, outcome: step.outcome })
    }

    fn observations(&self, out: &mut [f32]) -> Result<()> {
        Ok(self.env.observations(out)?)
    }

    fn state(&self, out: &mut [f32]) -> Result<()> {
        Ok(self.env.state(out)?)
    }

    fn avail_masks(&self, out: &mut [bool]) -> Result<()> {
        Ok(self.env.avail_masks(out)?)
    }

    fn deaths(&self) -> Deaths {
        deaths_of(self.env.world())
    }

    fn rnd_input_width(&self) -> usize {
        2 * self.env.scenario().victims()
    }

    fn push_rnd_input(&self, out: &mut Vec<f32>) -> Result<()> {
        push_rnd_input_of(self.env.world(), self.env.rnd(), out)
    }

    fn replace_predictor(&mut self, blob: &[u8]) -> Result<()> {
        self.env.replace_predictor(blob).map_err(|e| anyhow!("RND predictor refresh refused: {e}"))
    }

    fn predictor(&self) -> Option<&RndMlp> {
        self.env.rnd().map(Rnd::predictor)
    }

    fn set_predictor(&mut self, predictor: &RndMlp) -> Result<()> {
        self.env.set_predictor(predictor).map_err(|e| anyhow!("RND predictor refresh refused: {e}"))
    }

    fn replace_rnd_settings(&mut self, settings: &RndSettings) -> Result<()> {
        self.env.replace_rnd_settings(*settings).map_err(|e| anyhow!("RND settings refresh refused: {e}"))
    }
}
