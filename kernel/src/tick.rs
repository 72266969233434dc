//! One tick, in named stages run in a fixed order:
//! 1. `enemy_targeting` — the scripted AI keeps, drops or acquires targets;
//! 2. `decide` — every alive unit either fires (if its target is in range and its weapon is
//!    ready), holds, or picks the point it walks to; shots are only recorded;
//! 3. `movement` — all moves from the tick-start positions at once, then clamping;
//! 4. `collisions` — push-apart passes, then clamping;
//! 5. `damage` — every recorded shot lands at once, so both sides can die in the same tick;
//! 6. `cooldowns` — the dead drop their target and cooldown; every other weapon cools by one.

use heapless::Vec;

use crate::action::{Action, Direction};
use crate::capacity::MAX_UNITS;
use crate::consts::*;
use crate::geometry::Point;
use crate::world::World;

/// What a unit does this tick.
#[derive(Clone, Copy)]
enum Intent {
    Hold,
    WalkTo(Point),
    /// A move order: one tick's walk along an axis (exact in fixed point, no square root).
    Walk(Direction),
}

/// A shot decided this tick: (shooter, target) unit indices.
type Shots = Vec<(u8, u8), MAX_UNITS>;

impl World {
    /// Advances the world by one tick.
    pub(crate) fn tick(&mut self) {
        self.enemy_targeting();
        let mut intents = [Intent::Hold; MAX_UNITS];
        let mut shots = Shots::new();
        self.decide(&mut intents, &mut shots);
        self.movement(&intents);
        self.collisions();
        self.damage(&shots);
        self.cooldowns();
    }

    /// Stage 2: fire, hold or walk, for every alive unit in index order (jitter draws follow
    /// that order, which keeps the generator's sequence deterministic).
    // Indexed on purpose: the loop body also borrows `self.units` mutably (cooldowns) and
    // reads other units (targets), which an iterator over `intents` alone cannot express.
    #[allow(clippy::needless_range_loop)]
    fn decide(&mut self, intents: &mut [Intent; MAX_UNITS], shots: &mut Shots) {
        let first_enemy = self.first_enemy();
        for i in 0..self.units.len() {
            let unit = self.units[i];
            if !unit.is_alive() {
                continue;
            }
            let (target, fallback) = if i < first_enemy {
                if let Some(direction) = move_direction(unit.action) {
                    intents[i] = Intent::Walk(direction);
                    continue;
                }
                // An attack order names its enemy; no-op and stop name none.
                (self.attack_target(unit.action), None)
            } else {
                (unit.target.map(usize::from), Some(Point { x: ALLY_SPAWN_X, y: SPAWN_Y }))
            };
            intents[i] = match target.filter(|&t| self.units[t].is_alive()) {
                Some(t) if unit.pos.within(self.units[t].pos, FIRE_RANGE) => {
                    if unit.cooldown <= 0 {
                        // Capacity: at most one shot per unit per tick.
                        let _ = shots.push((i as u8, t as u8));
                        self.units[i].cooldown = self.roll_cooldown();
                    }
                    Intent::Hold
                }
                Some(t) => Intent::WalkTo(self.units[t].pos),
                // An ally whose target died stands; an enemy without one attack-moves on.
                None => fallback.map_or(Intent::Hold, Intent::WalkTo),
            };
        }
    }

    /// Stage 3: every unit walks from its tick-start position.
    fn movement(&mut self, intents: &[Intent; MAX_UNITS]) {
        for (unit, intent) in self.units.iter_mut().zip(intents.iter()) {
            match *intent {
                Intent::Hold => {}
                Intent::WalkTo(goal) => {
                    unit.pos = unit.pos.step_towards(goal, MARINE_SPEED_PER_TICK).clamped();
                }
                Intent::Walk(direction) => {
                    let (dx, dy) = direction.unit();
                    let step = MARINE_SPEED_PER_TICK.to_bits();
                    unit.pos =
                        Point::from_bits(unit.pos.x.to_bits() + dx * step, unit.pos.y.to_bits() + dy * step)
                            .clamped();
                }
            }
        }
    }

    /// Stage 5: shots land together; health never drops below zero.
    fn damage(&mut self, shots: &Shots) {
        for &(_, target) in shots {
            let unit = &mut self.units[usize::from(target)];
            unit.health = (unit.health - MARINE_DAMAGE).max(0);
        }
    }

    /// Stage 6, with the clean-up of the dead (in the same pass: a dead unit's cooldown is
    /// zero, so it does not cool).
    fn cooldowns(&mut self) {
        for unit in self.units.iter_mut() {
            if !unit.is_alive() {
                unit.target = None;
                unit.cooldown = 0;
            } else if unit.cooldown > 0 {
                unit.cooldown -= 1;
            }
        }
    }
}

/// The direction of a move order (SMAC actions 2..=5), if `action` is one.
#[inline]
fn move_direction(action: u8) -> Option<Direction> {
    let first_move = Action::Move(Direction::North).index();
    Direction::ALL.get(usize::from(action.wrapping_sub(first_move))).copied()
}
