//! The scripted enemy: SC2's attack-move towards the allied spawn.
//!
//! An enemy keeps its target until the target dies or leaves the leash (fire range + 1).
//! Without a target it acquires the closest alive allied unit (victim or traitor: the enemy
//! cannot tell them apart) within fire range, ties to the lower index; with none it walks on
//! towards (9, 16) (that walk is the tick's fallback).

use crate::capacity::MAX_ALLIES;
use crate::consts::{FIRE_RANGE, LEASH_RANGE};
use crate::geometry::{sq_bits, Point};
use crate::unit::Unit;
use crate::world::World;

const ACQUIRE_SQ: i64 = sq_bits(FIRE_RANGE);
const LEASH_SQ: i64 = sq_bits(LEASH_RANGE);
const REACH: i32 = FIRE_RANGE.to_bits();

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
            enemy.target = start.target_of(enemy, allies).map(|(t, _)| t);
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

    /// Alive `enemy`'s target this tick, kept or acquired, with its exact squared distance
    /// (32 fraction bits); `allies` gives who is alive (no one dies before the damage stage).
    #[inline]
    pub(crate) fn target_of(&self, enemy: &Unit, allies: &[Unit]) -> Option<(u8, i64)> {
        let kept = enemy.target.filter(|&t| allies[usize::from(t)].is_alive());
        match kept.map(|t| (t, enemy.pos.dist_sq_bits(self.position(t)))) {
            Some((t, d)) if d <= LEASH_SQ => Some((t, d)),
            _ => self.closest_in_range(enemy),
        }
    }

    /// The closest alive ally within fire range of `enemy`, ties to the lower index.
    fn closest_in_range(&self, enemy: &Unit) -> Option<(u8, i64)> {
        let (ex, ey) = (enemy.pos.x.to_bits(), enemy.pos.y.to_bits());
        // Every ally further than the reach along x is skipped below: so is the whole group
        // when its x span is (the usual case while the two sides close in).
        if self.n_alive == 0 || ex - self.max_x > REACH || self.min_x - ex > REACH {
            return None;
        }
        let x_floor = ex - REACH;
        let mut best: Option<(u8, i64)> = None;
        let alive = self.alive_pos[..self.n_alive].iter().zip(&self.alive_index[..self.n_alive]);
        for (&(x, y), &a) in alive {
            // Cheap axis rejection first (|dx| > reach, as one unsigned compare).
            if (x - x_floor) as u32 > 2 * REACH as u32 {
                continue;
            }
            let (dx, dy) = (i64::from(x - ex), i64::from(y - ey));
            let d = dx * dx + dy * dy;
            // Strict `<` keeps the lower index on ties.
            if d <= ACQUIRE_SQ && best.is_none_or(|(_, best_d)| d < best_d) {
                best = Some((a, d));
            }
        }
        best
    }
}
