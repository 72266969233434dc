//! The victims' team environment beside traitors: a kernel world of a traitor scenario,
//! stepped with the victims' actions while the traitors act by a frozen policy drawn from a
//! pool for each episode (hardening). The victims stay blind to the traitors, as in the
//! paper's TMDP: their observations and state are those of the map without traitors; the
//! reward is SMAC's.

use anyhow::{anyhow, Result};
use turncoat_kernel::capacity::MAX_ALLIES;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::AgentMemory;
use turncoat_kernel::{Scenario, Team, World};

use super::victims::deaths_of;
use super::{Deaths, TeamEnv, TeamShape, TeamStep};
use crate::harden::pool::TraitorPool;
use crate::play::SCRIPT_RNG_STREAM;

/// The victims of a world with traitors from `pool`.
#[derive(Clone, Debug)]
pub struct HardeningWorld {
    world: World,
    pool: TraitorPool,
    /// The pool member playing this episode's traitors.
    member: usize,
    /// The traitors' script generator (random traitors) and hidden states (recurrent ones).
    rng: KernelRng,
    memory: Box<AgentMemory>,
}

impl HardeningWorld {
    pub fn new(scenario: Scenario, pool: TraitorPool) -> Self {
        Self {
            world: World::new(scenario, 0),
            pool,
            member: 0,
            rng: KernelRng::new(0, SCRIPT_RNG_STREAM),
            memory: Box::new(AgentMemory::new()),
        }
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// The index in the pool of the traitors of the current episode.
    pub fn member(&self) -> usize {
        self.member
    }
}

impl TeamEnv for HardeningWorld {
    fn shape(&self) -> TeamShape {
        TeamShape::victims(self.world.scenario())
    }

    fn reset(&mut self, seed: u64) -> Result<()> {
        self.world.reset(seed);
        self.member = self.pool.draw(seed);
        // The stream a traitor test episode's scripts draw from (`traitors::evaluation`).
        self.rng = KernelRng::new(seed, SCRIPT_RNG_STREAM);
        self.memory.reset();
        Ok(())
    }

    fn step(&mut self, chosen: &[u32]) -> Result<TeamStep> {
        let s = *self.world.scenario();
        let mut actions = [0u8; MAX_ALLIES];
        for (slot, &c) in actions.iter_mut().zip(chosen) {
            *slot = u8::try_from(c).map_err(|_| anyhow!("action {c} is out of range"))?;
        }
        let policy = &self.pool.members()[self.member].policy;
        policy
            .act(&self.world, Team::Traitors, &mut self.rng, &mut self.memory, &mut actions[s.victims()..s.allies()])
            .map_err(|e| anyhow!("traitor policy: {e}"))?;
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
