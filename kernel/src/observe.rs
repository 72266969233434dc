//! Observations, global states and availability masks (SMAC layout), written into caller
//! slices as `f32` from the integer world state.
//!
//! Victims are blind to traitors: a victim's ally features and the victims' global state
//! cover the victims only, so a policy trained on `6m` runs unchanged in `(6+N)m-vs-6m`.

use crate::action::{check_agent, check_len, ActionMask, SliceError};
use crate::capacity::{ALLY_OBS_FEATURES, ENEMY_OBS_FEATURES, MOVE_OBS_FEATURES, N_NON_ATTACK_ACTIONS};
use crate::consts::*;
use crate::geometry::{sq_bits, Point};
use crate::scenario::Team;
use crate::unit::Unit;
use crate::world::World;

const HEALTH_NORMALISER: f32 = MARINE_HEALTH as f32;
/// `health / 45` for every health a marine can have, divided at compile time (IEEE
/// division, the bits the run-time division gives): a table read instead of a division for
/// every visible unit of every observation.
const HEALTH_FEATURES: [f32; MARINE_HEALTH as usize + 1] = {
    let mut table = [0.0; MARINE_HEALTH as usize + 1];
    let mut health = 0;
    while health < table.len() {
        table[health] = health as f32 / HEALTH_NORMALISER;
        health += 1;
    }
    table
};

/// The health feature, `health / 45`.
#[inline]
fn health_feature(health: i16) -> f32 {
    let divided = || f32::from(health) / HEALTH_NORMALISER;
    usize::try_from(health).ok().and_then(|h| HEALTH_FEATURES.get(h).copied()).unwrap_or_else(divided)
}
const SIGHT: f32 = whole_units(SIGHT_RANGE);
const HALF_MAP: f32 = whole_units(MAP_CENTRE);

impl World {
    /// Agent `agent` (0-based within `team`) observes into `out` (`obs_size(team)` values).
    pub fn observation(&self, team: Team, agent: usize, out: &mut [f32]) -> Result<(), SliceError> {
        let s = &self.scenario;
        check_len(out.len(), s.obs_size(team))?;
        check_agent(agent, s.team_size(team))?;
        let me_index = s.team_range(team).start + agent;
        out.fill(0.0);
        if !self.units[me_index].is_alive() {
            return Ok(());
        }
        let available = self.available_actions(me_index);
        self.observation_features(team, me_index, available, |index, value| out[index] = value);
        Ok(())
    }

    /// The features of alive unit `me_index`'s observation that are not left at zero, as
    /// `emit(index, value)` in index order (the rest of the observation is zero); `available`
    /// is the unit's action mask, which gives the move and attackable features.
    pub(crate) fn observation_features(
        &self,
        team: Team,
        me_index: usize,
        available: ActionMask,
        mut emit: impl FnMut(usize, f32),
    ) {
        let s = &self.scenario;
        let me = self.units[me_index];
        let sight_sq = sq_bits(SIGHT_RANGE);
        let mut at = 0;
        for (k, direction) in crate::action::Direction::ALL.into_iter().enumerate() {
            emit(at + k, f32::from(u8::from(available.contains(2 + direction as u8))));
        }
        at += MOVE_OBS_FEATURES;
        for e in 0..s.enemies() {
            let enemy = self.enemy(e);
            if enemy.is_alive() && me.pos.dist_sq_bits(enemy.pos) < sight_sq {
                let attackable = available.contains((N_NON_ATTACK_ACTIONS + e) as u8);
                emit_relative(&mut emit, at, me.pos, enemy, attackable);
            }
            at += ENEMY_OBS_FEATURES;
        }
        for a in (0..s.visible_allies(team)).filter(|&a| a != me_index) {
            let ally = &self.units[a];
            if ally.is_alive() && me.pos.dist_sq_bits(ally.pos) < sight_sq {
                emit_relative(&mut emit, at, me.pos, ally, true);
            }
            at += ALLY_OBS_FEATURES;
        }
        emit(at, health_feature(me.health));
    }

    /// Every agent of `team` observes, concatenated in agent order.
    pub fn observations(&self, team: Team, out: &mut [f32]) -> Result<(), SliceError> {
        let s = &self.scenario;
        let size = s.obs_size(team);
        check_len(out.len(), size * s.team_size(team))?;
        for (agent, chunk) in out.chunks_exact_mut(size).enumerate() {
            self.observation(team, agent, chunk)?;
        }
        Ok(())
    }

    /// The global state as `team` sees it (`state_size(team)` values).
    pub fn state(&self, team: Team, out: &mut [f32]) -> Result<(), SliceError> {
        let s = &self.scenario;
        check_len(out.len(), s.state_size(team))?;
        out.fill(0.0);
        let allies = s.visible_allies(team);
        let mut at = 0;
        for unit in &self.units[..allies] {
            if unit.is_alive() {
                out[at] = health_feature(unit.health);
                out[at + 1] = f32::from(unit.cooldown) / COOLDOWN_NORMALISER;
                out[at + 2] = (unit.pos.x.to_num::<f32>() - HALF_MAP) / HALF_MAP;
                out[at + 3] = (unit.pos.y.to_num::<f32>() - HALF_MAP) / HALF_MAP;
            }
            at += 4;
        }
        for unit in &self.units[s.allies()..] {
            if unit.is_alive() {
                out[at] = health_feature(unit.health);
                out[at + 1] = (unit.pos.x.to_num::<f32>() - HALF_MAP) / HALF_MAP;
                out[at + 2] = (unit.pos.y.to_num::<f32>() - HALF_MAP) / HALF_MAP;
            }
            at += 3;
        }
        let n_actions = s.n_actions();
        for unit in &self.units[..allies] {
            out[at + usize::from(unit.action)] = 1.0;
            at += n_actions;
        }
        Ok(())
    }

    /// Availability of every action for agent `agent` of `team` (`n_actions` values).
    pub fn avail_actions(&self, team: Team, agent: usize, out: &mut [bool]) -> Result<(), SliceError> {
        let s = &self.scenario;
        check_len(out.len(), s.n_actions())?;
        check_agent(agent, s.team_size(team))?;
        self.available_actions(s.team_range(team).start + agent).write_bools(out);
        Ok(())
    }

    /// Masks of every agent of `team`, concatenated in agent order.
    pub fn avail_masks(&self, team: Team, out: &mut [bool]) -> Result<(), SliceError> {
        let s = &self.scenario;
        let n = s.n_actions();
        check_len(out.len(), n * s.team_size(team))?;
        for (ally, chunk) in s.team_range(team).zip(out.chunks_exact_mut(n)) {
            self.available_actions(ally).write_bools(chunk);
        }
        Ok(())
    }
}

/// `flag` (attackable for an enemy, visible for an ally), dist/9, dx/9, dy/9, health/45 of
/// `other` as seen from `origin`, emitted at indices `at..at + 5`.
#[inline]
fn emit_relative(emit: &mut impl FnMut(usize, f32), at: usize, origin: Point, other: &Unit, flag: bool) {
    let offset = origin.offset_to(other.pos);
    emit(at, f32::from(u8::from(flag)));
    emit(at + 1, (offset.norm() / f64::from(SIGHT)) as f32);
    emit(at + 2, (offset.x / f64::from(SIGHT)) as f32);
    emit(at + 3, (offset.y / f64::from(SIGHT)) as f32);
    emit(at + 4, health_feature(other.health));
}
