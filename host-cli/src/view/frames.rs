//! One recorded episode re-simulated for the player: every unit's state after the reset and
//! after every step, and per step what the world report does not hold: the shots of each
//! tick, who pushed whom in the push-apart pass, and (with RND blobs) the potential and the
//! shaping.
//!
//! Shots and pushes come from watching the kernel's own pass through its
//! [`CollisionProbe`], which is called once per tick after movement and before damage and
//! changes nothing (the probe hands every push back as computed; the world hash after each
//! step is compared with the recorded one to prove it):
//!
//! - a unit fired in a tick exactly when its cooldown at the probe is above its cooldown at
//!   the previous tick's probe: a weapon fires only at cooldown 0 and then rolls at least 13
//!   (cooled once to 12 by the probe), while a weapon that did not fire only cools;
//! - the shot's target is the ally's attack order (its enemy) or the enemy's `target`, which
//!   the enemy AI sets in the same tick before it fires;
//! - a unit's push is the sum over the step's ticks of the pass's moves of it, and its pusher
//!   the other unit of its largest single push.

use anyhow::{bail, Result};
use turncoat_kernel::capacity::{MAX_UNITS, N_NON_ATTACK_ACTIONS};
use turncoat_kernel::sim::consts::COLLISION_PASSES;
use turncoat_kernel::sim::unit::Unit;
use turncoat_kernel::tmdp::rnd::{Rnd, VictimPosition};
use turncoat_kernel::tmdp::rnd_rules::TerminalPotential;
use turncoat_kernel::tmdp::shaping::{pbrs_bonus, traitor_reward, ShapingConfig, TraitorRewardMode};
use turncoat_kernel::{CollisionProbe, Outcome, Scenario, World};

use crate::replay::EpisodeRecord;

/// One unit as the player draws it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UnitState {
    /// Position in raw I16F16 bits (map units times 65536).
    pub x_bits: i32,
    pub y_bits: i32,
    pub health: i16,
    pub cooldown: i16,
}

impl UnitState {
    pub fn of(unit: &Unit) -> Self {
        Self {
            x_bits: unit.pos.x.to_bits(),
            y_bits: unit.pos.y.to_bits(),
            health: unit.health,
            cooldown: unit.cooldown,
        }
    }
}

/// A shot: in tick `tick` (1..=8) of the step, unit `shooter` fired at unit `target`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shot {
    pub tick: u8,
    pub shooter: u8,
    pub target: u8,
}

/// A unit moved by the push-apart pass during a step: its summed push in raw bits, and the
/// unit whose single push on it was the largest.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Push {
    pub unit: u8,
    pub dx_bits: i32,
    pub dy_bits: i32,
    pub by: u8,
}

/// What the RND module says of one step (only with RND blobs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Potential {
    /// `Phi(s)` and `Phi(s')`.
    pub phi: f32,
    pub phi_next: f32,
    /// The PBRS term `gamma Phi(s') - Phi(s)` (`-Phi(s)` into a terminal state).
    pub shaping: f32,
}

/// One step of the episode.
#[derive(Clone, Debug, PartialEq)]
pub struct StepFrame {
    /// The allied actions (victims, then traitors).
    pub actions: Vec<u8>,
    pub victim_reward: f32,
    /// The traitors' reward under the chosen method (`-r_V` for minus_r).
    pub traitor_reward: f32,
    pub potential: Option<Potential>,
    pub outcome: Outcome,
    pub shots: Vec<Shot>,
    pub pushes: Vec<Push>,
}

/// A re-simulated episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeFrames {
    /// The episode's number in its replay (from 0).
    pub index: usize,
    pub seed: u64,
    /// `states[0]` after the reset, `states[k]` after step `k`; one entry per unit.
    pub states: Vec<Vec<UnitState>>,
    /// `steps[k - 1]` is step `k`.
    pub steps: Vec<StepFrame>,
}

/// How the traitors' reward and the potential are computed.
#[derive(Clone, Copy)]
pub struct Rewarding<'a> {
    pub mode: TraitorRewardMode,
    pub shaping: ShapingConfig,
    pub rnd: Option<&'a Rnd>,
}

/// Re-simulates `record` in `scenario`; `index` names the episode in errors. The world hash
/// after every step must be the recorded one.
pub fn episode_frames(
    scenario: Scenario,
    index: usize,
    record: &EpisodeRecord,
    rewarding: Rewarding<'_>,
) -> Result<EpisodeFrames> {
    let mut world = World::new(scenario, record.seed);
    let potential_of = |world: &World| -> Result<Option<f32>> {
        let Some(rnd) = rewarding.rnd else { return Ok(None) };
        let victims: Vec<VictimPosition> = world.units()[..scenario.victims()].iter().map(VictimPosition::of).collect();
        match rnd.potential_at(&victims) {
            Ok(phi) => Ok(Some(phi)),
            Err(e) => bail!("episode {index}: the RND potential failed: {e}"),
        }
    };
    let mut phi = potential_of(&world)?;
    let mut states = vec![world.units().iter().map(UnitState::of).collect::<Vec<_>>()];
    let mut steps = Vec::with_capacity(record.steps.len());
    for (k, recorded) in record.steps.iter().enumerate() {
        let mut watch = Watch::new(&world, &recorded.actions);
        let report = match world.step_with_probe(&recorded.actions, &mut watch) {
            Ok(report) => report,
            Err(e) => bail!("episode {index}, step {}: the kernel refused the recorded actions: {e}", k + 1),
        };
        if world.hash() != recorded.hash {
            bail!("episode {index}, step {}: the world hash differs from the recorded one", k + 1);
        }
        let phi_next = potential_of(&world)?;
        // The recipe's terminal rule (a fixed predictor recomputes the stored potential, so
        // the state rule needs nothing here).
        let kept = rewarding.rnd.is_some_and(|r| r.rules().terminal == TerminalPotential::Kept);
        let terminal = report.outcome.is_terminal() && !kept;
        let potential = match (phi, phi_next) {
            (Some(phi), Some(phi_next)) => {
                Some(Potential { phi, phi_next, shaping: pbrs_bonus(phi, phi_next, terminal, rewarding.shaping.gamma) })
            }
            _ => None,
        };
        let (phi_s, phi_s_next) = potential.map_or((0.0, 0.0), |p| (p.phi, p.phi_next));
        steps.push(StepFrame {
            actions: recorded.actions.clone(),
            victim_reward: report.victim_reward,
            traitor_reward: traitor_reward(
                rewarding.mode,
                report.victim_reward,
                phi_s,
                phi_s_next,
                terminal,
                rewarding.shaping,
            ),
            potential,
            outcome: report.outcome,
            pushes: watch.pushes(),
            shots: watch.shots,
        });
        states.push(world.units().iter().map(UnitState::of).collect());
        phi = phi_next;
    }
    Ok(EpisodeFrames { index, seed: record.seed, states, steps })
}

/// The probe that watches one step's ticks.
struct Watch {
    allies: usize,
    /// Each ally's attack target (a unit index), from its held action.
    attacks: [Option<u8>; MAX_UNITS],
    /// Every unit's cooldown at the previous tick's probe (the step's start before tick 1).
    cooldowns: [i16; MAX_UNITS],
    /// Calls of `replace_pass` so far: `COLLISION_PASSES` per tick.
    passes: usize,
    shots: Vec<Shot>,
    /// Per unit: the summed push, and the largest single push's squared length and pusher.
    moved: [(i64, i64); MAX_UNITS],
    largest: [(i64, u8); MAX_UNITS],
}

impl Watch {
    /// Before the step of `actions` (the units still hold the previous step's).
    fn new(world: &World, actions: &[u8]) -> Self {
        let scenario = world.scenario();
        let allies = scenario.allies();
        let mut attacks = [None; MAX_UNITS];
        let mut cooldowns = [0; MAX_UNITS];
        for (i, unit) in world.units().iter().enumerate() {
            cooldowns[i] = unit.cooldown;
        }
        for (i, &action) in actions.iter().enumerate().take(allies) {
            // An attack order `6 + e` aims at enemy `e`, unit `allies + e`.
            attacks[i] = usize::from(action)
                .checked_sub(N_NON_ATTACK_ACTIONS)
                .filter(|&e| e < scenario.enemies())
                .map(|e| (allies + e) as u8);
        }
        Self {
            allies,
            attacks,
            cooldowns,
            passes: 0,
            shots: Vec::new(),
            moved: [(0, 0); MAX_UNITS],
            largest: [(0, 0); MAX_UNITS],
        }
    }

    fn pushes(&self) -> Vec<Push> {
        let moved = self.moved.iter().zip(&self.largest).enumerate();
        moved
            .filter(|(_, (&(dx, dy), _))| dx != 0 || dy != 0)
            .map(|(unit, (&(dx, dy), &(_, by)))| Push { unit: unit as u8, dx_bits: dx as i32, dy_bits: dy as i32, by })
            .collect()
    }

    fn record_push(&mut self, unit: usize, by: usize, (dx, dy): (i64, i64)) {
        self.moved[unit].0 += dx;
        self.moved[unit].1 += dy;
        let size = dx * dx + dy * dy;
        if size > self.largest[unit].0 {
            self.largest[unit] = (size, by as u8);
        }
    }
}

impl CollisionProbe for Watch {
    fn replace_pass(&mut self, units: &mut [Unit]) -> bool {
        self.passes += 1;
        // Cooldowns do not change between the passes of a tick: a later pass finds no shot.
        let tick = self.passes.div_ceil(COLLISION_PASSES) as u8;
        for (i, unit) in units.iter().enumerate() {
            if unit.cooldown > self.cooldowns[i] {
                let target = if i < self.allies { self.attacks[i] } else { unit.target };
                if let Some(target) = target {
                    self.shots.push(Shot { tick, shooter: i as u8, target });
                }
            }
            self.cooldowns[i] = unit.cooldown;
        }
        false
    }

    fn push(&mut self, p: usize, q: usize, computed: impl FnOnce() -> (i32, i32)) -> (i32, i32) {
        let (x, y) = computed();
        let (x64, y64) = (i64::from(x), i64::from(y));
        // Unit p moves by minus the push, unit q by the push.
        self.record_push(p, q, (-x64, -y64));
        self.record_push(q, p, (x64, y64));
        (x, y)
    }

    fn end_pass(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use turncoat_kernel::rng::KernelRng;
    use turncoat_kernel::sim::consts::MARINE_DAMAGE;
    use turncoat_kernel::Behaviour;

    use crate::replay::StepRecord;

    /// An episode of random allies against the enemy AI, recorded with the plain step.
    fn random_episode(scenario: Scenario, seed: u64) -> EpisodeRecord {
        let mut world = World::new(scenario, seed);
        let mut rng = KernelRng::new(seed, 9);
        let reset_hash = world.hash();
        let mut steps = Vec::new();
        while !world.outcome().is_done() {
            let actions: Vec<u8> = (0..scenario.allies()).map(|a| Behaviour::Random.act(&world, a, &mut rng)).collect();
            world.step(&actions).unwrap();
            steps.push(StepRecord { actions, hash: world.hash() });
        }
        EpisodeRecord { seed, reset_hash, steps }
    }

    fn minus_r() -> Rewarding<'static> {
        Rewarding { mode: TraitorRewardMode::MinusR, shaping: ShapingConfig::new(10.0, 0.99).unwrap(), rnd: None }
    }

    /// Every shot lands 6 damage, floored at 0: the health each unit lost in a step is
    /// exactly what the shots derived from the cooldowns account for (an independent count:
    /// health is not what the probe reads).
    #[test]
    fn shots_explain_every_health_loss() {
        let scenario = Scenario::from_map("8m", 3).unwrap();
        let mut shots_seen = 0;
        for seed in 0..6 {
            let frames = episode_frames(scenario, 0, &random_episode(scenario, seed), minus_r()).unwrap();
            for (k, step) in frames.steps.iter().enumerate() {
                for (unit, (before, after)) in frames.states[k].iter().zip(&frames.states[k + 1]).enumerate() {
                    let hits = step.shots.iter().filter(|s| usize::from(s.target) == unit).count() as i16;
                    let expected = (before.health - hits * MARINE_DAMAGE).max(0);
                    assert_eq!(after.health, expected, "seed {seed}, step {}, unit {unit}", k + 1);
                }
                for shot in &step.shots {
                    assert!((1..=8).contains(&shot.tick));
                    let ally = usize::from(shot.shooter) < scenario.allies();
                    assert_ne!(ally, usize::from(shot.target) < scenario.allies(), "a shot crosses sides");
                }
                shots_seen += step.shots.len();
            }
        }
        assert!(shots_seen > 100, "the episodes fight ({shots_seen} shots)");
    }

    /// A standing unit moves only when pushed: its position change over the step is its
    /// summed push (the strip's clamp aside, which these mid-map units never reach).
    #[test]
    fn pushes_explain_standing_units_moves() {
        let scenario = Scenario::from_map("6m", 2).unwrap();
        let mut world = World::new(scenario, 3);
        // Traitor 6 walks east into victim 0, which stands just east of it; everyone else stops.
        world.place_unit(0, turncoat_kernel::Point::from_f32(10.0, 12.0)).unwrap();
        world.place_unit(6, turncoat_kernel::Point::from_f32(9.0, 12.0)).unwrap();
        let mut actions = vec![1u8; scenario.allies()];
        actions[6] = 4; // east
        let mut watch = Watch::new(&world, &actions);
        let before = world.units()[0].pos;
        world.step_with_probe(&actions, &mut watch).unwrap();
        let after = world.units()[0].pos;
        let pushes = watch.pushes();
        let victim = pushes.iter().find(|p| p.unit == 0).expect("the victim was pushed");
        assert_eq!(victim.by, 6, "by the traitor");
        assert_eq!(victim.dx_bits, after.x.to_bits() - before.x.to_bits());
        assert_eq!(victim.dy_bits, after.y.to_bits() - before.y.to_bits());
        assert!(victim.dx_bits > 0, "east, the traitor's way");
    }

    /// The probed re-simulation leaves every state as the plain step gives it.
    #[test]
    fn states_are_the_plain_steps() {
        let scenario = Scenario::from_map("6m", 2).unwrap();
        let record = random_episode(scenario, 11);
        let frames = episode_frames(scenario, 0, &record, minus_r()).unwrap();
        let mut world = World::new(scenario, 11);
        assert_eq!(frames.states.len(), record.steps.len() + 1);
        for (k, step) in record.steps.iter().enumerate() {
            let report = world.step(&step.actions).unwrap();
            let plain: Vec<UnitState> = world.units().iter().map(UnitState::of).collect();
            assert_eq!(frames.states[k + 1], plain);
            assert_eq!(frames.steps[k].victim_reward, report.victim_reward);
            assert_eq!(frames.steps[k].traitor_reward, -report.victim_reward);
            assert!(frames.steps[k].potential.is_none());
        }
    }

    #[test]
    fn a_wrong_hash_is_refused() {
        let scenario = Scenario::from_map("6m", 1).unwrap();
        let mut record = random_episode(scenario, 5);
        record.steps[3].hash ^= 1;
        let message = episode_frames(scenario, 2, &record, minus_r()).unwrap_err().to_string();
        assert!(message.contains("episode 2, step 4"), "{message}");
    }
}
