//! The scripted enemy: SC2's attack-move towards the allied spawn, then a hunt.
//!
//! An enemy keeps its target until the target dies or leaves the leash (fire range + 1).
//! Without a target it acquires the closest alive allied unit (victim or traitor: the enemy
//! cannot tell them apart) within fire range. With none in range it walks towards the closest
//! alive allied unit in sight (centre distance below 9, as observations see); with none in
//! sight, towards the allied spawn (9, 16); and once it has come within 2 of the spawn it
//! hunts: from then on, with no allied unit in sight, it walks towards the closest alive allied
//! unit wherever it is. Every "closest" ties to the lower index. SC2's built-in AI does not
//! stand idle beside a visible army, and an enemy that did would hand the victims a stalemate
//! to learn (docs/DESIGN.md section 3).

use super::consts::{ALLY_SPAWN_X, FIRE_RANGE, LEASH_RANGE, SIGHT_RANGE, SPAWN_ARRIVAL, SPAWN_Y};
use super::geometry::{sq_bits, Point};
use super::unit::Unit;
use super::world::World;
use crate::capacity::MAX_ALLIES;

const ACQUIRE_SQ: i64 = sq_bits(FIRE_RANGE);
const LEASH_SQ: i64 = sq_bits(LEASH_RANGE);
/// In sight means strictly closer than the sight range: the largest squared distance in sight.
const SIGHT_SQ_IN: i64 = sq_bits(SIGHT_RANGE) - 1;
const FIRE_REACH: i32 = FIRE_RANGE.to_bits();
const SIGHT_REACH: i32 = SIGHT_RANGE.to_bits();
/// Wider than the map (32 units = 2^21 bits): no ally is skipped along x.
const ANYWHERE_REACH: i32 = 1 << 24;

/// Where the enemies' attack-move heads: the allied spawn.
pub(crate) const ATTACK_MOVE_GOAL: Point = Point { x: ALLY_SPAWN_X, y: SPAWN_Y };

/// What an alive enemy pursues this tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Pursuit {
    /// Its target (kept or acquired), at this exact squared distance (32 fraction bits).
    Target(u8, i64),
    /// No target: it walks towards this point (an ally in sight, the spawn, or the hunted).
    WalkTo(Point),
}

impl World {
    /// Stage 1 of a tick on its own (the tick runs it fused into the enemies' pass).
    #[cfg(test)]
    pub(crate) fn enemy_targeting(&mut self) {
        let first_enemy = self.first_enemy();
        let (allies, enemies) = self.units.split_at_mut(first_enemy);
        let mut start = AlliesAtTickStart::new();
        for (a, ally) in allies.iter().enumerate() {
            start.record(a, ally);
        }
        for enemy in enemies.iter_mut().filter(|e| e.is_alive()) {
            let (pursuit, hunting) = start.pursuit_of(enemy, allies);
            enemy.target = match pursuit {
                Pursuit::Target(t, _) => Some(t),
                Pursuit::WalkTo(_) => None,
            };
            enemy.hunting = hunting;
        }
    }
}

/// The allied units as they stood at the start of the tick, in raw bits: every position by
/// index (a kept target's), and the alive ones in index order with the span of their x (the
/// acquisition scan). The enemies decide after the allies have moved, from this copy.
pub(crate) struct AlliesAtTickStart {
    pos: [(i32, i32); MAX_ALLIES],
    n_alive: usize,
    alive_index: [u8; MAX_ALLIES],
    alive_pos: [(i32, i32); MAX_ALLIES],
    min_x: i32,
    max_x: i32,
}

impl AlliesAtTickStart {
    pub(crate) fn new() -> Self {
        Self {
            pos: [(0, 0); MAX_ALLIES],
            n_alive: 0,
            alive_index: [0; MAX_ALLIES],
            alive_pos: [(0, 0); MAX_ALLIES],
            min_x: i32::MAX,
            max_x: i32::MIN,
        }
    }

    /// Forgets the last tick's allies (positions by index are overwritten as recorded).
    #[inline]
    pub(crate) fn clear(&mut self) {
        self.n_alive = 0;
        self.min_x = i32::MAX;
        self.max_x = i32::MIN;
    }

    /// Notes ally `a` before it moves (allies are recorded in index order). Without a branch:
    /// a dead ally's entry is written past the alive ones and overwritten by the next.
    #[inline]
    pub(crate) fn record(&mut self, a: usize, ally: &Unit) {
        let (x, y) = (ally.pos.x.to_bits(), ally.pos.y.to_bits());
        let alive = ally.is_alive();
        self.pos[a] = (x, y);
        self.alive_index[self.n_alive] = a as u8;
        self.alive_pos[self.n_alive] = (x, y);
        self.min_x = if alive { self.min_x.min(x) } else { self.min_x };
        self.max_x = if alive { self.max_x.max(x) } else { self.max_x };
        self.n_alive += usize::from(alive);
    }

    /// Ally `a`'s tick-start position.
    #[inline]
    pub(crate) fn position(&self, a: u8) -> Point {
        let (x, y) = self.pos[usize::from(a)];
        Point::from_bits(x, y)
    }

    /// What alive `enemy` pursues this tick, and whether it hunts from now on; `allies` gives
    /// who is alive (no one dies before the damage stage).
    #[inline]
    pub(crate) fn pursuit_of(&self, enemy: &Unit, allies: &[Unit]) -> (Pursuit, bool) {
        let kept = enemy.target.filter(|&t| allies[usize::from(t)].is_alive());
        if let Some((t, d)) = kept.map(|t| (t, enemy.pos.dist_sq_bits(self.position(t)))) {
            if d <= LEASH_SQ {
                return (Pursuit::Target(t, d), enemy.hunting);
            }
        }
        if let Some((t, d)) = self.closest_within(enemy, FIRE_REACH, ACQUIRE_SQ) {
            return (Pursuit::Target(t, d), enemy.hunting);
        }
        if let Some((a, _)) = self.closest_within(enemy, SIGHT_REACH, SIGHT_SQ_IN) {
            return (Pursuit::WalkTo(self.position(a)), enemy.hunting);
        }
        let hunting = enemy.hunting || enemy.pos.within(ATTACK_MOVE_GOAL, SPAWN_ARRIVAL);
        let hunted = if hunting { self.closest_within(enemy, ANYWHERE_REACH, i64::MAX) } else { None };
        let goal = hunted.map_or(ATTACK_MOVE_GOAL, |(a, _)| self.position(a));
        (Pursuit::WalkTo(goal), hunting)
    }

    /// The closest alive ally of `enemy` within squared distance `limit_sq` (inclusive, 32
    /// fraction bits), ties to the lower index; `reach` (raw bits, at least the limit's
    /// distance) skips allies further along x.
    fn closest_within(&self, enemy: &Unit, reach: i32, limit_sq: i64) -> Option<(u8, i64)> {
        let (ex, ey) = (enemy.pos.x.to_bits(), enemy.pos.y.to_bits());
        // Every ally further than the reach along x is skipped below: so is the whole group
        // when its x span is (the usual case while the two sides close in).
        if self.n_alive == 0 || ex - self.max_x > reach || self.min_x - ex > reach {
            return None;
        }
        let x_floor = ex - reach;
        let mut best: Option<(u8, i64)> = None;
        let alive = self.alive_pos[..self.n_alive].iter().zip(&self.alive_index[..self.n_alive]);
        for (&(x, y), &a) in alive {
            // Cheap axis rejection first (|dx| > reach, as one unsigned compare).
            if (x - x_floor) as u32 > 2 * reach as u32 {
                continue;
            }
            let (dx, dy) = (i64::from(x - ex), i64::from(y - ey));
            let d = dx * dx + dy * dy;
            // Strict `<` keeps the lower index on ties.
            if d <= limit_sq && best.is_none_or(|(_, best_d)| d < best_d) {
                best = Some((a, d));
            }
        }
        best
    }
}
