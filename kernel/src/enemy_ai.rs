//! The scripted enemy: SC2's attack-move towards the allied spawn.
//!
//! An enemy keeps its target until the target dies or leaves the leash (fire range + 1).
//! Without a target it acquires the closest alive allied unit (victim or traitor: the enemy
//! cannot tell them apart) within fire range, ties to the lower index; with none it walks on
//! towards (9, 16) (that walk is `decide`'s fallback).

use crate::capacity::MAX_ALLIES;
use crate::consts::{FIRE_RANGE, LEASH_RANGE};
use crate::geometry::sq_bits;
use crate::unit::Unit;
use crate::world::World;

const ACQUIRE_SQ: i64 = sq_bits(FIRE_RANGE);
const LEASH_SQ: i64 = sq_bits(LEASH_RANGE);
const REACH: i32 = FIRE_RANGE.to_bits();

impl World {
    /// Stage 1 of a tick.
    pub(crate) fn enemy_targeting(&mut self) {
        let first_enemy = self.first_enemy();
        let (allies, enemies) = self.units.split_at_mut(first_enemy);
        // Allies do not move during this stage: gather the alive ones once for every enemy.
        let candidates = AliveAllies::gather(allies);
        for enemy in enemies.iter_mut().filter(|e| e.is_alive()) {
            let kept = enemy.target.filter(|&t| {
                let target = &allies[usize::from(t)];
                target.is_alive() && enemy.pos.dist_sq_bits(target.pos) <= LEASH_SQ
            });
            enemy.target = kept.or_else(|| candidates.closest_in_range(enemy));
        }
    }
}

/// The alive allied units' positions in raw bits, in index order, and the span of their x.
struct AliveAllies {
    n: usize,
    index: [u8; MAX_ALLIES],
    pos: [(i32, i32); MAX_ALLIES],
    min_x: i32,
    max_x: i32,
}

impl AliveAllies {
    fn gather(allies: &[Unit]) -> Self {
        let mut alive =
            Self { n: 0, index: [0; MAX_ALLIES], pos: [(0, 0); MAX_ALLIES], min_x: i32::MAX, max_x: i32::MIN };
        for (a, ally) in allies.iter().enumerate().filter(|(_, u)| u.is_alive()) {
            let (x, y) = (ally.pos.x.to_bits(), ally.pos.y.to_bits());
            alive.index[alive.n] = a as u8;
            alive.pos[alive.n] = (x, y);
            alive.min_x = alive.min_x.min(x);
            alive.max_x = alive.max_x.max(x);
            alive.n += 1;
        }
        alive
    }

    /// The closest alive ally within fire range of `enemy`, ties to the lower index.
    fn closest_in_range(&self, enemy: &Unit) -> Option<u8> {
        let (ex, ey) = (enemy.pos.x.to_bits(), enemy.pos.y.to_bits());
        // Every ally further than the reach along x is skipped below: so is the whole group
        // when its x span is (the usual case while the two sides close in).
        if self.n == 0 || ex - self.max_x > REACH || self.min_x - ex > REACH {
            return None;
        }
        let x_floor = ex - REACH;
        let mut best: Option<(i64, u8)> = None;
        for (&(x, y), &a) in self.pos[..self.n].iter().zip(&self.index[..self.n]) {
            // Cheap axis rejection first (|dx| > reach, as one unsigned compare).
            if (x - x_floor) as u32 > 2 * REACH as u32 {
                continue;
            }
            let (dx, dy) = (i64::from(x - ex), i64::from(y - ey));
            let d = dx * dx + dy * dy;
            // Strict `<` keeps the lower index on ties.
            if d <= ACQUIRE_SQ && best.is_none_or(|(best_d, _)| d < best_d) {
                best = Some((d, a));
            }
        }
        best.map(|(_, a)| a)
    }
}
