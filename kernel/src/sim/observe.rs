//! Observations, global states and availability masks (SMAC layout), written into caller
//! slices as `f32` from the integer world state.
//!
//! Victims are blind to traitors: a victim's ally features and the victims' global state
//! cover the victims only, so a policy trained on `6m` runs unchanged in `(6+N)m-vs-6m`.

use core::ops::Range;

use super::action::{check_agent, check_len, ActionMask, Direction, SliceError};
use super::consts::*;
use super::geometry::{map_units, sq_bits, Point};
use super::scenario::Team;
use super::unit::Unit;
use super::world::{attack_in_reach, move_probe, World};
use crate::capacity::{
    ALLY_OBS_FEATURES, ALLY_STATE_FEATURES, ENEMY_OBS_FEATURES, ENEMY_STATE_FEATURES, MOVE_OBS_FEATURES,
    N_NON_ATTACK_ACTIONS,
};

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
        self.write_observation(team, s.team_range(team).start + agent, out, EarlierViews::NONE);
        Ok(())
    }

    /// Unit `me_index`'s observation into `out` (checked to be `obs_size(team)` long), each
    /// value written once; the views of `earlier` agents give back their halves of the pairs.
    fn write_observation(&self, team: Team, me_index: usize, out: &mut [f32], earlier: EarlierViews<'_>) {
        let me = &self.units[me_index];
        if !me.is_alive() {
            out.fill(0.0);
            return;
        }
        let s = &self.scenario;
        let (moves, rest) = out.split_at_mut(MOVE_OBS_FEATURES);
        let (enemy_slots, rest) = rest.split_at_mut(ENEMY_OBS_FEATURES * s.enemies());
        let (ally_slots, own) = rest.split_at_mut(ALLY_OBS_FEATURES * (s.visible_allies(team) - 1));
        moves.copy_from_slice(&Direction::ALL.map(|d| feature(move_probe(me.pos, d).is_walkable())));
        // The seen enemies' attack bits, gathered as the mask gathers them: the feature is then
        // read from a bit of an integer, where a `bool` would be turned into a branch on it.
        let mut attackable = 0u32;
        for (e, slot) in enemy_slots.chunks_exact_mut(RELATIVE_FEATURES).enumerate() {
            let enemy = &self.units[s.allies() + e];
            let features = if sees(me, enemy) {
                attackable |= u32::from(attack_in_reach(me, enemy)) << e;
                relative_features(me.pos, enemy, bit_feature(attackable >> e))
            } else {
                [0.0; RELATIVE_FEATURES]
            };
            slot.copy_from_slice(&features);
        }
        // Viewers come before `me_index`, so their slots are their unit indices; an agent
        // skips itself among the allies, so the slots after it are one unit behind.
        let viewers = earlier.viewers.clone();
        let mut slots = ally_slots.chunks_exact_mut(RELATIVE_FEATURES);
        let allies = &self.units[..s.visible_allies(team)];
        let before_me = (0..me_index).zip(slots.by_ref());
        for (ally, slot) in before_me {
            let features = if viewers.contains(&ally) {
                mirrored(earlier.view_of(ally, me_index), &allies[ally])
            } else {
                ally_features(me, &allies[ally])
            };
            slot.copy_from_slice(&features);
        }
        for (slot, ally) in slots.zip(&allies[me_index + 1..]) {
            slot.copy_from_slice(&ally_features(me, ally));
        }
        own[0] = health_feature(me.health);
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
        let me = &self.units[me_index];
        let mut at = 0;
        for (k, direction) in Direction::ALL.into_iter().enumerate() {
            emit(at + k, feature(available.contains(2 + direction as u8)));
        }
        at += MOVE_OBS_FEATURES;
        for e in 0..s.enemies() {
            let enemy = self.enemy(e);
            if sees(me, enemy) {
                let attackable = available.contains((N_NON_ATTACK_ACTIONS + e) as u8);
                emit_all(&mut emit, at, relative_features(me.pos, enemy, feature(attackable)));
            }
            at += ENEMY_OBS_FEATURES;
        }
        for a in (0..s.visible_allies(team)).filter(|&a| a != me_index) {
            let ally = &self.units[a];
            if sees(me, ally) {
                emit_all(&mut emit, at, relative_features(me.pos, ally, 1.0));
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
        let agents = s.team_range(team);
        let allies_at = MOVE_OBS_FEATURES + ENEMY_OBS_FEATURES * s.enemies();
        for (agent, me_index) in agents.clone().enumerate() {
            let (views, rest) = out.split_at_mut(agent * size);
            let viewers = agents.start..me_index;
            let earlier = EarlierViews { views, viewers, size, allies_at };
            self.write_observation(team, me_index, &mut rest[..size], earlier);
        }
        Ok(())
    }

    /// The global state as `team` sees it (`state_size(team)` values).
    pub fn state(&self, team: Team, out: &mut [f32]) -> Result<(), SliceError> {
        let s = &self.scenario;
        check_len(out.len(), s.state_size(team))?;
        let allies = s.visible_allies(team);
        let (ally_part, rest) = out.split_at_mut(ALLY_STATE_FEATURES * allies);
        let (enemy_part, last_actions) = rest.split_at_mut(ENEMY_STATE_FEATURES * s.enemies());
        for (slot, unit) in ally_part.chunks_exact_mut(ALLY_STATE_FEATURES).zip(&self.units[..allies]) {
            slot.copy_from_slice(&if unit.is_alive() {
                let [x, y] = centred(unit.pos);
                [health_feature(unit.health), f32::from(unit.cooldown) / COOLDOWN_NORMALISER, x, y]
            } else {
                [0.0; ALLY_STATE_FEATURES]
            });
        }
        for (slot, unit) in enemy_part.chunks_exact_mut(ENEMY_STATE_FEATURES).zip(&self.units[s.allies()..]) {
            slot.copy_from_slice(&if unit.is_alive() {
                let [x, y] = centred(unit.pos);
                [health_feature(unit.health), x, y]
            } else {
                [0.0; ENEMY_STATE_FEATURES]
            });
        }
        last_actions.fill(0.0);
        let n_actions = s.n_actions();
        for (k, unit) in self.units[..allies].iter().enumerate() {
            last_actions[k * n_actions + usize::from(unit.action)] = 1.0;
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

/// The observations already written in this call, of the agents before the one observing:
/// the unit an agent sees is the unit it is seen by, so each pair of agents is worked out once.
struct EarlierViews<'a> {
    /// Whole observations of the units `viewers`, `size` values each.
    views: &'a [f32],
    viewers: Range<usize>,
    size: usize,
    /// Where the ally features start in an observation.
    allies_at: usize,
}

impl EarlierViews<'_> {
    /// No earlier views: a lone observation works out every pair.
    const NONE: Self = EarlierViews { views: &[], viewers: 0..0, size: 0, allies_at: 0 };

    /// How `viewer` (one of `viewers`) saw unit `me_index`, which comes after it.
    fn view_of(&self, viewer: usize, me_index: usize) -> [f32; RELATIVE_FEATURES] {
        // The viewer skips itself among the allies, so `me_index` sits at `me_index - 1`.
        let view = (viewer - self.viewers.start) * self.size;
        let at = view + self.allies_at + ALLY_OBS_FEATURES * (me_index - 1);
        let mut view = [0.0; RELATIVE_FEATURES];
        view.copy_from_slice(&self.views[at..at + RELATIVE_FEATURES]);
        view
    }
}

/// My features of `other` from `view`, its features of me: it saw me exactly when I see it
/// (both alive, the same integer squared distance); the distance is the same value (the
/// squares of negated offsets are equal) and each offset the negation of its offset, since
/// IEEE division and rounding to `f32` are symmetric in sign. `0.0 - v` rather than `-v`: a
/// zero offset is `+0.0` from either side, and an unseen view (all zeros) stays zeros, so
/// only the health needs the flag.
#[inline]
fn mirrored(view: [f32; RELATIVE_FEATURES], other: &Unit) -> [f32; RELATIVE_FEATURES] {
    let [seen, distance, dx, dy, _] = view;
    // Masked, not branched on: whether a pair sees itself is as good as random.
    let kept = u32::from(seen != 0.0).wrapping_neg();
    let health = f32::from_bits(health_feature(other.health).to_bits() & kept);
    [seen, distance, 0.0 - dx, 0.0 - dy, health]
}

/// Features of one unit relative to the observer: flag, distance, dx, dy, health.
const RELATIVE_FEATURES: usize = 5;
const _: () = assert!(ENEMY_OBS_FEATURES == RELATIVE_FEATURES && ALLY_OBS_FEATURES == RELATIVE_FEATURES);

/// Whether alive `me` sees `other`.
#[inline]
fn sees(me: &Unit, other: &Unit) -> bool {
    other.is_alive() && me.pos.dist_sq_bits(other.pos) < sq_bits(SIGHT_RANGE)
}

/// The features of ally `other` as alive `me` sees it (flagged visible); zeros when unseen.
#[inline]
fn ally_features(me: &Unit, other: &Unit) -> [f32; RELATIVE_FEATURES] {
    if sees(me, other) {
        relative_features(me.pos, other, 1.0)
    } else {
        [0.0; RELATIVE_FEATURES]
    }
}

/// A position as the state encodes it: `(coordinate - 16) / 16` per axis.
#[inline]
fn centred(pos: Point) -> [f32; 2] {
    [(map_units(pos.x) - HALF_MAP) / HALF_MAP, (map_units(pos.y) - HALF_MAP) / HALF_MAP]
}

/// Bit 0 of `bits` as a feature, `1.0` or `0.0`.
#[inline]
fn bit_feature(bits: u32) -> f32 {
    (bits & 1) as f32
}

/// A flag as a feature.
#[inline]
fn feature(flag: bool) -> f32 {
    f32::from(u8::from(flag))
}

/// `flag` (attackable for an enemy, visible for an ally), dist/9, dx/9, dy/9, health/45 of
/// `other` as seen from `origin`.
#[inline]
fn relative_features(origin: Point, other: &Unit, flag: f32) -> [f32; RELATIVE_FEATURES] {
    let offset = origin.offset_to(other.pos);
    [
        flag,
        (offset.norm() / f64::from(SIGHT)) as f32,
        (offset.x / f64::from(SIGHT)) as f32,
        (offset.y / f64::from(SIGHT)) as f32,
        health_feature(other.health),
    ]
}

/// `emit(at + k, features[k])` for each feature.
#[inline]
fn emit_all(emit: &mut impl FnMut(usize, f32), at: usize, features: [f32; RELATIVE_FEATURES]) {
    for (k, value) in features.into_iter().enumerate() {
        emit(at + k, value);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capacity::{MAX_ALLIES, MAX_OBS};
    use crate::rng::KernelRng;
    use crate::sim::heuristic::play_randomly;
    use crate::sim::scenario::Scenario;

    /// The two encoders of one observation and the two forms of the availability rules
    /// agree: `observation_features` (the sparse emission the victims' networks read) gives
    /// `observation`'s values bit for bit, and the packed mask holds exactly the actions
    /// `is_available` allows, through whole random episodes of several sizes.
    #[test]
    fn sparse_features_and_packed_masks_match_their_twins() {
        for (victims, traitors, enemies) in [(8, 2, 8), (6, 3, 6), (3, 2, 10)] {
            let scenario = Scenario::new(victims, traitors, enemies).unwrap();
            let mut world = World::new(scenario, 11);
            let mut rng = KernelRng::new(4, 0);
            let (mut dense, mut sparse) = ([0.0f32; MAX_OBS], [0.0f32; MAX_OBS]);
            play_randomly(&mut world, &mut rng, |world| {
                for ally in 0..scenario.allies() + 1 {
                    let mask = world.available_actions(ally);
                    for index in 0..scenario.n_actions() as u8 + 2 {
                        assert_eq!(mask.contains(index), world.is_available(ally, index), "ally {ally} action {index}");
                    }
                }
                for team in [Team::Victims, Team::Traitors, Team::Allies] {
                    let size = scenario.obs_size(team);
                    for (agent, me_index) in scenario.team_range(team).enumerate() {
                        if !world.units[me_index].is_alive() {
                            continue;
                        }
                        world.observation(team, agent, &mut dense[..size]).unwrap();
                        sparse[..size].fill(0.0);
                        let available = world.available_actions(me_index);
                        world.observation_features(team, me_index, available, |i, v| sparse[i] = v);
                        assert!(dense[..size]
                            .iter()
                            .map(|v| v.to_bits())
                            .eq(sparse[..size].iter().map(|v| v.to_bits())));
                    }
                }
            });
        }
    }

    /// A team's observations (each pair of agents worked out once) are, bit for bit, every
    /// agent's lone observation (each pair worked out from both sides), through whole
    /// episodes and from a crowd of coincident centres.
    #[test]
    fn team_observations_are_the_lone_observations() {
        for ((victims, traitors, enemies), crowd) in [((8, 2, 8), false), ((6, 3, 6), true), ((3, 2, 10), false)] {
            let scenario = Scenario::new(victims, traitors, enemies).unwrap();
            let mut world = World::new(scenario, 7);
            if crowd {
                for unit in 0..scenario.allies() {
                    world.place_unit(unit, Point::from_f32(12.0, 16.0)).unwrap();
                }
            }
            let mut rng = KernelRng::new(3, 0);
            let (mut all, mut one) = ([0.0f32; MAX_ALLIES * MAX_OBS], [0.0f32; MAX_OBS]);
            play_randomly(&mut world, &mut rng, |world| {
                for team in [Team::Victims, Team::Traitors, Team::Allies] {
                    let size = scenario.obs_size(team);
                    let all = &mut all[..size * scenario.team_size(team)];
                    world.observations(team, all).unwrap();
                    for (agent, view) in all.chunks_exact(size).enumerate() {
                        world.observation(team, agent, &mut one[..size]).unwrap();
                        assert!(view.iter().map(|v| v.to_bits()).eq(one[..size].iter().map(|v| v.to_bits())));
                    }
                }
            });
        }
    }
}
