//! What the allies' commander sees of each allied unit at a step, without being told who is
//! who: its own state (position, health, cooldown, alive, last action, movement) and its
//! relation to the others (nearest ally, nearest enemy, allies in contact), and the running
//! mean of those over the unit's life so far.
//!
//! Nothing here reads a unit's index for its meaning: the features of a unit are a function
//! of its own state and of the *set* of the other units, so permuting the allies permutes
//! the feature rows and nothing else. The world's allied units are read as one list; which
//! of them are victims and which are traitors is never looked at.

use turncoat_kernel::sim::consts::{
    COOLDOWN_NORMALISER, MARINE_HEALTH, MARINE_SPEED_PER_TICK, SIGHT_RANGE, TICKS_PER_STEP,
};
use turncoat_kernel::sim::unit::Unit;
use turncoat_kernel::Action;

/// Features of a unit at one step.
pub const STEP_FEATURES: usize = 22;
/// Features of a unit as the detector reads it: this step's, then their running mean.
pub const UNIT_FEATURES: usize = 2 * STEP_FEATURES;

/// Two allies closer than this (centre to centre, in map units) are in contact: marines
/// have radius 0.375, so this is a gap of at most a quarter of a unit.
const CONTACT_DISTANCE: f32 = 1.0;
/// Distances are read in sight ranges and capped at two of them.
const DISTANCE_CAP: f32 = 2.0;

/// A unit's position in map units.
fn position(u: &Unit) -> (f32, f32) {
    (u.pos.x.to_num::<f32>(), u.pos.y.to_num::<f32>())
}

fn distance(a: (f32, f32), b: (f32, f32)) -> f32 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

/// The slot of an action in the one-hot block: no-op, stop, the four moves, any attack.
fn action_slot(action: u8) -> usize {
    match Action::decode(action, turncoat_kernel::capacity::MAX_ENEMIES) {
        Some(Action::NoOp) | None => 0,
        Some(Action::Stop) => 1,
        Some(Action::Move(d)) => 2 + d as usize,
        Some(Action::Attack(_)) => 6,
    }
}

/// Follows the allied units of one episode step by step and gives each its features.
#[derive(Clone, Debug)]
pub struct FeatureTracker {
    allies: usize,
    /// Each ally's position and health at the previous step (none before the first).
    previous: Option<Vec<((f32, f32), i16)>>,
    /// Each ally's sum of step features over its steps alive, and their count.
    sums: Vec<[f32; STEP_FEATURES]>,
    counts: Vec<u32>,
}

impl FeatureTracker {
    /// A tracker of `allies` allied units (the first `allies` units of every world read).
    pub fn new(allies: usize) -> Self {
        Self { allies, previous: None, sums: vec![[0.0; STEP_FEATURES]; allies], counts: vec![0; allies] }
    }

    /// The features of every allied unit at this step (`units`: allies first, then
    /// enemies, as the world holds them), in the order of `units`.
    pub fn observe(&mut self, units: &[Unit]) -> Vec<[f32; UNIT_FEATURES]> {
        let (allies, enemies) = units.split_at(self.allies);
        let pos: Vec<(f32, f32)> = allies.iter().map(position).collect();
        let enemy_pos: Vec<(f32, f32)> = enemies.iter().filter(|e| e.is_alive()).map(position).collect();
        let alive: Vec<usize> = (0..allies.len()).filter(|&i| allies[i].is_alive()).collect();
        let centroid = if alive.is_empty() {
            (0.0, 0.0)
        } else {
            let n = alive.len() as f32;
            (alive.iter().map(|&i| pos[i].0).sum::<f32>() / n, alive.iter().map(|&i| pos[i].1).sum::<f32>() / n)
        };
        let sight = SIGHT_RANGE.to_num::<f32>();
        let per_step = MARINE_SPEED_PER_TICK.to_num::<f32>() * f32::from(TICKS_PER_STEP);
        let fire_range = turncoat_kernel::sim::consts::FIRE_RANGE.to_num::<f32>();
        let mut out = Vec::with_capacity(allies.len());
        for (i, unit) in allies.iter().enumerate() {
            let mut f = [0.0f32; STEP_FEATURES];
            if unit.is_alive() {
                let p = pos[i];
                let nearest = |others: &mut dyn Iterator<Item = (f32, f32)>| {
                    others.map(|q| distance(p, q)).fold(f32::INFINITY, f32::min)
                };
                let ally_d = nearest(&mut alive.iter().filter(|&&j| j != i).map(|&j| pos[j]));
                let enemy_d = nearest(&mut enemy_pos.iter().copied());
                let contact = alive.iter().filter(|&&j| j != i && distance(p, pos[j]) < CONTACT_DISTANCE).count();
                let in_range = enemy_pos.iter().filter(|&&q| distance(p, q) <= fire_range).count();
                // Change of a distance since the previous step (positive: closer now).
                let approach =
                    |before: f32, now: f32| if before.is_finite() && now.is_finite() { before - now } else { 0.0 };
                let (moved, lost, to_enemy, to_ally) = match &self.previous {
                    Some(prev) => {
                        let (q, health) = prev[i];
                        let enemy_before = enemy_pos.iter().map(|&e| distance(q, e)).fold(f32::INFINITY, f32::min);
                        let ally_before = alive
                            .iter()
                            .filter(|&&j| j != i)
                            .map(|&j| distance(q, prev[j].0))
                            .fold(f32::INFINITY, f32::min);
                        (
                            (p.0 - q.0, p.1 - q.1),
                            f32::from(health - unit.health),
                            approach(enemy_before, enemy_d),
                            approach(ally_before, ally_d),
                        )
                    }
                    None => ((0.0, 0.0), 0.0, 0.0, 0.0),
                };
                f[0] = p.0 / 32.0;
                f[1] = p.1 / 32.0;
                f[2] = f32::from(unit.health) / f32::from(MARINE_HEALTH);
                f[3] = f32::from(unit.cooldown) / COOLDOWN_NORMALISER;
                f[4] = 1.0;
                f[5 + action_slot(unit.action)] = 1.0;
                f[12] = moved.0 / per_step;
                f[13] = moved.1 / per_step;
                f[14] = (ally_d / sight).min(DISTANCE_CAP);
                f[15] = (enemy_d / sight).min(DISTANCE_CAP);
                f[16] = contact as f32 / 3.0;
                f[17] = (distance(p, centroid) / sight).min(DISTANCE_CAP);
                f[18] = lost / f32::from(turncoat_kernel::sim::consts::MARINE_DAMAGE);
                f[19] = in_range as f32 / 6.0;
                f[20] = to_enemy / per_step;
                f[21] = to_ally / per_step;
                for (sum, v) in self.sums[i].iter_mut().zip(&f) {
                    *sum += v;
                }
                self.counts[i] += 1;
            }
            let mut row = [0.0f32; UNIT_FEATURES];
            row[..STEP_FEATURES].copy_from_slice(&f);
            let count = self.counts[i].max(1) as f32;
            for (mean, sum) in row[STEP_FEATURES..].iter_mut().zip(&self.sums[i]) {
                *mean = sum / count;
            }
            out.push(row);
        }
        self.previous = Some(allies.iter().map(|u| (position(u), u.health)).collect());
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_slots_follow_the_smac_layout() {
        assert_eq!(action_slot(0), 0);
        assert_eq!(action_slot(1), 1);
        assert_eq!(action_slot(2), 2);
        assert_eq!(action_slot(5), 5);
        assert_eq!(action_slot(6), 6);
        assert_eq!(action_slot(11), 6);
    }
}
