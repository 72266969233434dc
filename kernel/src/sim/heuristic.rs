//! Scripted allied behaviours: the baselines that need no learner (`stop`, `random`) and the
//! focus-fire heuristic used as the sanity check of the battle's balance.

use super::action::{Action, ActionMask, Direction};
use super::world::World;
use crate::capacity::N_NON_ATTACK_ACTIONS;
use crate::rng::KernelRng;

/// A scripted behaviour for allied units.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Behaviour {
    /// Stand still (dead units no-op).
    Stop,
    /// Uniform over the available actions.
    Random,
    /// Shoot the weakest enemy in attack range (ties to the lower index), else advance.
    FocusFire,
}

impl Behaviour {
    /// Parses `stop`, `random` or `focus-fire`.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "stop" => Some(Self::Stop),
            "random" => Some(Self::Random),
            "focus-fire" | "focus_fire" => Some(Self::FocusFire),
            _ => None,
        }
    }

    /// The behaviour's name as `parse` reads it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Stop => "stop",
            Self::Random => "random",
            Self::FocusFire => "focus-fire",
        }
    }

    /// The action of allied unit `ally` (an index into all allies); always available.
    pub fn act(self, world: &World, ally: usize, rng: &mut KernelRng) -> u8 {
        if !world.units()[ally].is_alive() {
            return Action::NoOp.index();
        }
        match self {
            Self::Stop => Action::Stop.index(),
            Self::Random => random_action(world, ally, rng),
            Self::FocusFire => focus_fire_action(world, ally),
        }
    }
}

/// Test support: plays `world` to the end of its episode with random allies drawn from
/// `rng`, showing `before_step` every state an action is chosen in.
#[cfg(test)]
pub(crate) fn play_randomly(world: &mut World, rng: &mut KernelRng, mut before_step: impl FnMut(&World)) {
    let allies = world.scenario().allies();
    let mut actions = [0u8; crate::capacity::MAX_ALLIES];
    while !world.outcome().is_done() {
        before_step(world);
        for (ally, action) in actions.iter_mut().enumerate().take(allies) {
            *action = Behaviour::Random.act(world, ally, rng);
        }
        world.step(&actions[..allies]).unwrap();
    }
}

/// Uniform over the actions available to `ally` now.
pub fn random_action(world: &World, ally: usize, rng: &mut KernelRng) -> u8 {
    sample_available(world.available_actions(ally), rng)
}

/// Uniform over the actions of `available` (a `bool` mask as `World::avail_actions` writes
/// it), as a learner samples from the mask it was given: for the mask of `ally` this is the
/// same action, from the same draw, as `random_action`.
pub fn random_from_mask(available: &[bool], rng: &mut KernelRng) -> u8 {
    sample_available(ActionMask::from_bools(available), rng)
}

/// One draw of `rng.below(count)` picks among the available actions in index order. Every
/// unit has one (no-op when dead, stop when alive); an empty mask still draws and gives 0.
pub fn sample_available(available: ActionMask, rng: &mut KernelRng) -> u8 {
    let k = rng.below(available.len().max(1) as u32) as usize;
    available.nth(k).unwrap_or(0)
}

/// Attack the lowest-health enemy in attack range; otherwise walk along the dominant axis
/// towards the closest alive enemy; otherwise stop.
pub fn focus_fire_action(world: &World, ally: usize) -> u8 {
    if !world.units()[ally].is_alive() {
        return Action::NoOp.index();
    }
    let s = world.scenario();
    let weakest = (0..s.enemies())
        .filter(|&e| world.is_available(ally, (N_NON_ATTACK_ACTIONS + e) as u8))
        .min_by_key(|&e| (world.enemy(e).health, e));
    if let Some(e) = weakest {
        return Action::Attack(e).index();
    }
    let me = world.units()[ally].pos;
    let closest = (0..s.enemies())
        .filter(|&e| world.enemy(e).is_alive())
        .min_by_key(|&e| (me.dist_sq_bits(world.enemy(e).pos), e));
    if let Some(e) = closest {
        let offset = me.offset_to(world.enemy(e).pos);
        let direction = if offset.x.abs() >= offset.y.abs() {
            if offset.x >= 0.0 {
                Direction::East
            } else {
                Direction::West
            }
        } else if offset.y >= 0.0 {
            Direction::North
        } else {
            Direction::South
        };
        let action = Action::Move(direction).index();
        if world.is_available(ally, action) {
            return action;
        }
    }
    Action::Stop.index()
}
