//! One tick, in named stages with a fixed order of effects:
//! 1. `enemy_targeting` — the scripted AI keeps, drops or acquires targets, or picks where
//!    it walks without one (an ally in sight, the allied spawn, the hunted ally);
//! 2. `decide` — every alive unit either fires (if its target is in range and its weapon is
//!    ready), holds, or picks the point it walks to; shots are only recorded;
//! 3. `movement` — all moves from the tick-start positions at once, then clamping;
//! 4. `collisions` — push-apart passes, then clamping;
//! 5. `damage` — every recorded shot lands at once, so both sides can die in the same tick;
//! 6. `cooldowns` — the dead drop their target and cooldown; every other weapon cools by one.
//!
//! Stages 1 to 3 and the cooling of 6 run as one pass over the allies, then one over the
//! enemies, each unit decided and moved in turn: a unit's stages read only its own fields
//! and other units' health (unchanged before damage) and tick-start positions. Allies aim at
//! enemies, which have not moved yet during the allies' pass; enemies aim at allies, whose
//! tick-start positions the allies' pass records. Shots are decided in unit index order, so
//! the cooldown jitter draws keep their order. Neither collisions nor damage read cooldowns
//! or targets, so cooling before them and dropping a casualty's in `damage` is the same.

use heapless::Vec;

use super::action::{Action, Direction};
use super::collision::CollisionProbe;
use super::consts::*;
use super::enemy_ai::{AlliesAtTickStart, Pursuit};
use super::geometry::Point;
use super::unit::Unit;
use super::world::World;
use crate::capacity::{MAX_ALLIES, MAX_UNITS};

/// An allied action decoded once per step (it is held for every tick of the step).
#[derive(Clone, Copy)]
pub(crate) enum Order {
    /// No-op or stop.
    Hold,
    /// A move order: one tick's walk along an axis, in raw bits (exact, no square root).
    Walk(i32, i32),
    /// An attack order on the enemy with this unit index.
    Attack(u8),
}

/// One order per allied unit, by index.
type Orders = [Order; MAX_ALLIES];

/// What a step's ticks share: the allies' decoded orders, and the room where each tick
/// records the allies' tick-start positions (set up once per step, not per tick).
pub(crate) struct HeldStep {
    orders: Orders,
    start: AlliesAtTickStart,
}

/// A shot decided this tick: (shooter, target) unit indices.
type Shots = Vec<(u8, u8), MAX_UNITS>;

impl World {
    /// Advances the world by one tick with the allies' held actions.
    #[cfg(test)]
    pub(crate) fn tick(&mut self) {
        let mut held = self.held_step();
        self.tick_with(&mut held, &mut super::collision::Physics);
    }

    /// The allies' held actions, decoded for the step's ticks.
    pub(crate) fn held_step(&self) -> HeldStep {
        let mut orders = [Order::Hold; MAX_ALLIES];
        for (order, unit) in orders.iter_mut().zip(&self.units[..self.first_enemy()]) {
            *order = self.order(unit.action);
        }
        HeldStep { orders, start: AlliesAtTickStart::new() }
    }

    fn order(&self, action: u8) -> Order {
        if let Some(direction) = move_direction(action) {
            let (dx, dy) = direction.unit();
            let step = MARINE_SPEED_PER_TICK.to_bits();
            return Order::Walk(dx * step, dy * step);
        }
        // An attack order names its enemy; no-op and stop name none.
        self.attack_target(action).map_or(Order::Hold, |t| Order::Attack(t as u8))
    }

    /// Advances the world by one tick of `held`'s step, the collisions watched by `probe`.
    pub(crate) fn tick_with<P: CollisionProbe>(&mut self, held: &mut HeldStep, probe: &mut P) {
        let mut shots = Shots::new();
        self.allies_act(&held.orders, &mut held.start, &mut shots);
        self.enemies_act(&held.start, &mut shots);
        self.collisions(probe);
        self.damage(&shots);
    }

    /// Stages 1-3 and cooling for the allies, in index order: each fires, holds or walks.
    /// Records in `start` where they stood before moving, for the enemies.
    fn allies_act(&mut self, orders: &Orders, start: &mut AlliesAtTickStart, shots: &mut Shots) {
        start.clear();
        for (i, &order) in orders.iter().enumerate().take(self.first_enemy()) {
            let unit = self.units[i];
            start.record(i, &unit);
            if !unit.is_alive() {
                self.units[i] = unit.cleared();
                continue;
            }
            let mut cooldown = unit.cooldown;
            let pos = match order {
                Order::Hold => unit.pos,
                Order::Walk(dx, dy) => Point::from_bits(unit.pos.x.to_bits() + dx, unit.pos.y.to_bits() + dy).clamped(),
                Order::Attack(t) => {
                    let target = self.units[usize::from(t)];
                    if !target.is_alive() {
                        // An ally whose target died stands.
                        unit.pos
                    } else if unit.pos.within(target.pos, FIRE_RANGE) {
                        cooldown = self.fire(i, t, cooldown, shots);
                        unit.pos
                    } else {
                        walk(unit.pos, target.pos)
                    }
                }
            };
            self.units[i].pos = pos;
            self.units[i].cooldown = cooled(cooldown);
        }
    }

    /// Stages 1-3 and cooling for the enemies, in index order, against the allies as they
    /// stood at the tick's start.
    fn enemies_act(&mut self, start: &AlliesAtTickStart, shots: &mut Shots) {
        let first_enemy = self.first_enemy();
        for i in first_enemy..self.units.len() {
            let unit = self.units[i];
            if !unit.is_alive() {
                self.units[i] = unit.cleared();
                continue;
            }
            let mut cooldown = unit.cooldown;
            let (pursuit, hunting) = start.pursuit_of(&unit, &self.units[..first_enemy]);
            let (target, pos) = match pursuit {
                Pursuit::Target(t, d) if d <= FIRE_SQ => {
                    cooldown = self.fire(i, t, cooldown, shots);
                    (Some(t), unit.pos)
                }
                Pursuit::Target(t, _) => (Some(t), walk(unit.pos, start.position(t))),
                Pursuit::WalkTo(goal) => (None, walk(unit.pos, goal)),
            };
            let unit = &mut self.units[i];
            unit.target = target;
            unit.hunting = hunting;
            unit.pos = pos;
            unit.cooldown = cooled(cooldown);
        }
    }

    /// Unit `i`, whose target `t` is in range, shoots if its weapon is ready; returns the
    /// weapon's cooldown before this tick's cooling.
    #[inline]
    fn fire(&mut self, i: usize, t: u8, cooldown: i16, shots: &mut Shots) -> i16 {
        if cooldown > 0 {
            return cooldown;
        }
        // Capacity: at most one shot per unit per tick.
        let pushed = shots.push((i as u8, t));
        debug_assert!(pushed.is_ok(), "more shots than units in one tick");
        self.roll_cooldown()
    }

    /// Stage 5: shots land together; health never drops below zero. A unit killed here
    /// drops its target and cooldown (stage 6 for this tick's dead).
    fn damage(&mut self, shots: &Shots) {
        for &(_, target) in shots {
            let unit = &mut self.units[usize::from(target)];
            unit.health = (unit.health - MARINE_DAMAGE).max(0);
            if !unit.is_alive() {
                *unit = unit.cleared();
            }
        }
    }
}

/// Squared fire range, with 32 fraction bits.
const FIRE_SQ: i64 = super::geometry::sq_bits(FIRE_RANGE);

/// One tick's walk from `pos` towards `goal`, kept on the walkable strip.
#[inline]
fn walk(pos: Point, goal: Point) -> Point {
    pos.step_towards(goal, MARINE_SPEED_PER_TICK).clamped()
}

/// A weapon's cooldown after one tick of cooling.
#[inline]
fn cooled(cooldown: i16) -> i16 {
    if cooldown > 0 {
        cooldown - 1
    } else {
        cooldown
    }
}

impl Unit {
    /// A dead unit as stage 6 leaves it: no target, no cooldown.
    #[inline]
    fn cleared(self) -> Unit {
        Unit { target: None, cooldown: 0, ..self }
    }
}

/// The direction of a move order (SMAC actions 2..=5), if `action` is one.
#[inline]
fn move_direction(action: u8) -> Option<Direction> {
    let first_move = Action::Move(Direction::North).index();
    Direction::ALL.get(usize::from(action.wrapping_sub(first_move))).copied()
}
