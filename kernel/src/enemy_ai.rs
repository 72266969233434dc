//! The scripted enemy: SC2's attack-move towards the allied spawn.
//!
//! An enemy keeps its target until the target dies or leaves the leash (fire range + 1).
//! Without a target it acquires the closest alive allied unit (victim or traitor: the enemy
//! cannot tell them apart) within fire range, ties to the lower index; with none it walks on
//! towards (9, 16) (that walk is `decide`'s fallback).

use crate::consts::{FIRE_RANGE, LEASH_RANGE};
use crate::geometry::sq_bits;
use crate::world::World;

impl World {
    /// Stage 1 of a tick.
    pub(crate) fn enemy_targeting(&mut self) {
        let first_enemy = self.first_enemy();
        let leash = sq_bits(LEASH_RANGE);
        let acquire = sq_bits(FIRE_RANGE);
        for e in first_enemy..self.units.len() {
            let enemy = self.units[e];
            if !enemy.is_alive() {
                continue;
            }
            let kept = enemy.target.map(usize::from).filter(|&t| {
                let target = &self.units[t];
                target.is_alive() && enemy.pos.dist_sq_bits(target.pos) <= leash
            });
            let target = kept.or_else(|| {
                let mut best: Option<(i64, usize)> = None;
                for (a, ally) in self.units[..first_enemy].iter().enumerate() {
                    // Cheap axis rejection first: most allies are far along x.
                    let dx = (ally.pos.x.to_bits() - enemy.pos.x.to_bits()).abs();
                    if !ally.is_alive() || dx > FIRE_RANGE.to_bits() {
                        continue;
                    }
                    let d = enemy.pos.dist_sq_bits(ally.pos);
                    // Strict `<` keeps the lower index on ties.
                    if d <= acquire && best.is_none_or(|(best_d, _)| d < best_d) {
                        best = Some((d, a));
                    }
                }
                best.map(|(_, a)| a)
            });
            self.units[e].target = target.map(|t| t as u8);
        }
    }
}
