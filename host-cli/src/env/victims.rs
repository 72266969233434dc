//! The victims' team environment: a kernel world stepped with every victim's action; the
//! reward is SMAC's. Without traitors (`train-victims`) the world is the bare map; beside
//! traitors (hardening), the traitors of each episode act by one frozen policy drawn from a
//! pool. The victims stay blind to the traitors, as in the paper's TMDP: their observations
//! and state are those of the map without traitors.

use anyhow::{anyhow, Result};
use turncoat_kernel::capacity::MAX_ALLIES;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::AgentMemory;
use turncoat_kernel::{Scenario, Team, World};

use super::pool::TraitorPool;
use super::{Deaths, TeamEnv, TeamShape, TeamStep};
use crate::play::SCRIPT_RNG_STREAM;

/// The victims of a world (a scenario's traitors stand still unless a pool plays them).
#[derive(Clone, Debug)]
pub struct VictimWorld {
    world: World,
    traitors: Option<PooledTraitors>,
}

/// The traitors of a world beside which victims train.
#[derive(Clone, Debug)]
struct PooledTraitors {
    pool: TraitorPool,
    /// The pool member playing this episode's traitors.
    member: usize,
    /// The traitors' script generator (random traitors) and hidden states (recurrent ones).
    rng: KernelRng,
    memory: Box<AgentMemory>,
}

impl VictimWorld {
    pub fn new(scenario: Scenario) -> Self {
        Self { world: World::new(scenario, 0), traitors: None }
    }

    /// The victims of `scenario` beside traitors drawn from `pool` for each episode.
    pub fn beside(scenario: Scenario, pool: TraitorPool) -> Self {
        let traitors = PooledTraitors {
            pool,
            member: 0,
            rng: KernelRng::new(0, SCRIPT_RNG_STREAM),
            memory: Box::new(AgentMemory::new()),
        };
        Self { world: World::new(scenario, 0), traitors: Some(traitors) }
    }

    pub fn world(&self) -> &World {
        &self.world
    }
}

impl TeamEnv for VictimWorld {
    fn shape(&self) -> TeamShape {
        TeamShape::victims(self.world.scenario())
    }

    fn reset(&mut self, seed: u64) -> Result<()> {
        self.world.reset(seed);
        if let Some(t) = &mut self.traitors {
            t.member = t.pool.draw(seed);
            // The stream a traitor test episode's scripts draw from (`traitors::evaluation`).
            t.rng = KernelRng::new(seed, SCRIPT_RNG_STREAM);
            t.memory.reset();
        }
        Ok(())
    }

    fn step(&mut self, chosen: &[u32]) -> Result<TeamStep> {
        let s = *self.world.scenario();
        let mut actions = [0u8; MAX_ALLIES];
        for (slot, &c) in actions.iter_mut().zip(chosen) {
            *slot = u8::try_from(c).map_err(|_| anyhow!("action {c} is out of range"))?;
        }
        if let Some(t) = &mut self.traitors {
            let policy = &t.pool.members()[t.member].policy;
            policy
                .act(&self.world, Team::Traitors, &mut t.rng, &mut t.memory, &mut actions[s.victims()..s.allies()])
                .map_err(|e| anyhow!("traitor policy: {e}"))?;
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
