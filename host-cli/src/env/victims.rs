//! The victims' team environment: a bare kernel world without traitors, stepped with every victim's
//! action; the reward is SMAC's.

use anyhow::{anyhow, Result};
use turncoat_kernel::capacity::MAX_ALLIES;
use turncoat_kernel::{Scenario, Team, World};

use super::{Deaths, TeamEnv, TeamShape, TeamStep};

/// The victims of a world (the scenario's traitors, if any, would stand still: training
/// uses scenarios without them).
#[derive(Clone, Debug)]
pub struct VictimWorld {
    world: World,
}

impl VictimWorld {
    pub fn new(scenario: Scenario) -> Self {
        Self { world: World::new(scenario, 0) }
    }
}

impl TeamEnv for VictimWorld {
    fn shape(&self) -> TeamShape {
        TeamShape::victims(self.world.scenario())
    }

    fn reset(&mut self, seed: u64) -> Result<()> {
        self.world.reset(seed);
        Ok(())
    }

    fn step(&mut self, chosen: &[u32]) -> Result<TeamStep> {
        let s = *self.world.scenario();
        let mut actions = [0u8; MAX_ALLIES];
        for (slot, &c) in actions.iter_mut().zip(chosen) {
            *slot = u8::try_from(c).map_err(|_| anyhow!("action {c} is out of range"))?;
        }
        let report = self.world.step(&actions[..s.allies()]).map_err(|e| anyhow!("victim step refused: {e}"))?;
        Ok(TeamStep { reward: report.victim_reward, unshaped: report.victim_reward, outcome: report.outcome })
    }

    fn observations(&self, out: &mut [f32]) -> Result<()> {
        Ok(self.world.observations(Team::Victims, out)?)
    }

    fn state(&self, out: &mut [f32]) -> Result<()> {
        Ok(self.world.state(Team::Victims, out)?)
    }

    fn avail_masks(&self, out: &mut [bool]) -> Result<()> {
        Ok(self.world.avail_masks(Team::Victims, out)?)
    }

    fn deaths(&self) -> Deaths {
        deaths_of(&self.world)
    }
}

/// Units of each team dead in `world`.
pub fn deaths_of(world: &World) -> Deaths {
    let s = world.scenario();
    let t = world.tally();
    Deaths {
        victims: (s.victims() as i32 - t.victims_alive) as u32,
        traitors: (s.traitors() as i32 - t.traitors_alive) as u32,
        enemies: (s.enemies() as i32 - t.enemies_alive) as u32,
    }
}
