//! The world: every unit, the generator, the step counter and the outcome, stepped tick by
//! tick. One env step holds the allied actions for `TICKS_PER_STEP` ticks.

use heapless::Vec;
use serde::{Deserialize, Serialize};

use super::action::{Action, ActionMask, Direction, StepError};
use super::collision::{CollisionProbe, Physics};
use super::consts::*;
use super::geometry::{Fix, Point};
use super::reward::victim_reward;
use super::scenario::Scenario;
use super::unit::Unit;
use crate::capacity::{EPISODE_LIMIT, MAX_UNITS, N_NON_ATTACK_ACTIONS};
use crate::rng::KernelRng;

/// How an episode stands after a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Outcome {
    /// The episode goes on.
    Running = 0,
    /// Every enemy dead, some allied unit alive.
    Won = 1,
    /// Every allied unit dead, some enemy alive.
    Lost = 2,
    /// Both sides died in the same tick.
    Draw = 3,
    /// The step limit was reached: not a terminal state (learners bootstrap through it).
    Truncated = 4,
}

impl Outcome {
    /// Every outcome, in the order of their codes (`as u8`).
    pub const ALL: [Outcome; 5] = [Self::Running, Self::Won, Self::Lost, Self::Draw, Self::Truncated];

    /// Won, lost or draw: the episode ended in a terminal state.
    pub fn is_terminal(self) -> bool {
        matches!(self, Self::Won | Self::Lost | Self::Draw)
    }
    /// Terminal or truncated: no further step is allowed.
    pub fn is_done(self) -> bool {
        self != Self::Running
    }
}

impl TryFrom<u8> for Outcome {
    /// The code no outcome has.
    type Error = u8;
    /// The outcome whose code (`as u8`) is `code`.
    fn try_from(code: u8) -> Result<Self, u8> {
        Self::ALL.into_iter().find(|&outcome| outcome as u8 == code).ok_or(code)
    }
}

/// What one step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    /// The victims' SMAC reward for the step (the traitors' base reward is its negative).
    pub victim_reward: f32,
    /// How the episode stands after the step.
    pub outcome: Outcome,
    /// Health the enemies lost this step.
    pub enemy_damage: i32,
    /// Enemies that died this step.
    pub enemies_killed: u8,
    /// Victims that died this step.
    pub victims_killed: u8,
    /// Traitors that died this step.
    pub traitors_killed: u8,
}

/// A battle in progress.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct World {
    pub(crate) scenario: Scenario,
    /// Allies (victims, then traitors), then enemies.
    pub(crate) units: Vec<Unit, MAX_UNITS>,
    pub(crate) rng: KernelRng,
    pub(crate) steps: u16,
    pub(crate) outcome: Outcome,
}

impl World {
    /// A new episode of `scenario` from `seed`.
    pub fn new(scenario: Scenario, seed: u64) -> Self {
        let mut world =
            Self { scenario, units: Vec::new(), rng: KernelRng::new(seed, 0), steps: 0, outcome: Outcome::Running };
        world.reset(seed);
        world
    }

    /// Starts a new episode from `seed`: units spawn in rows of three, jittered.
    pub fn reset(&mut self, seed: u64) {
        self.rng = KernelRng::new(seed, 0);
        self.units.clear();
        self.steps = 0;
        self.outcome = Outcome::Running;
        let allies = self.scenario.allies();
        let enemies = self.scenario.enemies();
        for k in 0..allies {
            let pos = self.spawn_point(k, allies, ALLY_SPAWN_X, 1);
            // Capacity holds by Scenario's checks: allies + enemies <= MAX_UNITS.
            let pushed = self.units.push(Unit::spawn(pos));
            debug_assert!(pushed.is_ok(), "unit {k} past the capacity MAX_UNITS");
        }
        for k in 0..enemies {
            let pos = self.spawn_point(k, enemies, ENEMY_SPAWN_X, -1);
            let pushed = self.units.push(Unit::spawn(pos));
            debug_assert!(pushed.is_ok(), "enemy {k} past the capacity MAX_UNITS");
        }
    }

    /// Slot `k` of a group of `count` packed in rows of three around (`centre_x`, 16); row 0
    /// faces the other side (`facing` +1 for allies looking east, -1 for enemies).
    fn spawn_point(&mut self, k: usize, count: usize, centre_x: Fix, facing: i32) -> Point {
        let rows = count.div_ceil(SPAWN_ROW_LENGTH) as i32;
        let row = (k / SPAWN_ROW_LENGTH) as i32;
        let col = (k % SPAWN_ROW_LENGTH) as i32;
        let in_row = (count - (k / SPAWN_ROW_LENGTH) * SPAWN_ROW_LENGTH).min(SPAWN_ROW_LENGTH) as i32;
        let spacing = SPAWN_SPACING.to_bits();
        // Offsets in half-spacings keep odd and even counts exactly centred.
        let x_half = (rows - 1 - 2 * row) * facing;
        let y_half = 2 * col - (in_row - 1);
        let jitter_x = self.rng.in_range(-SPAWN_JITTER_BITS, SPAWN_JITTER_BITS);
        let jitter_y = self.rng.in_range(-SPAWN_JITTER_BITS, SPAWN_JITTER_BITS);
        Point::from_bits(
            centre_x.to_bits() + x_half * spacing / 2 + jitter_x,
            SPAWN_Y.to_bits() + y_half * spacing / 2 + jitter_y,
        )
        .clamped()
    }

    /// The scenario the world was built for.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }
    /// How the episode stands.
    pub fn outcome(&self) -> Outcome {
        self.outcome
    }
    /// Env steps taken in this episode.
    pub fn steps(&self) -> u16 {
        self.steps
    }
    /// Every unit: allies (victims, traitors), then enemies.
    pub fn units(&self) -> &[Unit] {
        &self.units
    }
    /// Enemy `i`.
    pub fn enemy(&self, i: usize) -> &Unit {
        &self.units[self.scenario.allies() + i]
    }

    /// Moves unit `unit` (any team) to `pos` before the first step, for custom layouts and
    /// tests of the mechanics. Refused once the episode has started or off the walkable strip.
    pub fn place_unit(&mut self, unit: usize, pos: Point) -> Result<(), PlaceError> {
        if self.steps > 0 {
            return Err(PlaceError::EpisodeStarted);
        }
        if !pos.is_walkable() {
            return Err(PlaceError::NotWalkable);
        }
        let slot = self.units.get_mut(unit).ok_or(PlaceError::NoSuchUnit)?;
        slot.pos = pos;
        Ok(())
    }

    /// Whether allied unit `ally` may take action `index` now (SMAC's availability rules).
    pub fn is_available(&self, ally: usize, index: u8) -> bool {
        if ally >= self.scenario.allies() {
            return false;
        }
        let unit = &self.units[ally];
        let index = usize::from(index);
        if !unit.is_alive() {
            return index == usize::from(Action::NoOp.index());
        }
        match index {
            0 => false,
            1 => true,
            2..=5 => move_probe(unit.pos, Direction::ALL[index - 2]).is_walkable(),
            _ => {
                let i = index - N_NON_ATTACK_ACTIONS;
                i < self.scenario.enemies() && attack_in_reach(unit, self.enemy(i))
            }
        }
    }

    /// Every action allied unit `ally` may take now, at once: the same rules as
    /// `is_available` for each index, without decoding each index again.
    pub fn available_actions(&self, ally: usize) -> ActionMask {
        if ally >= self.scenario.allies() {
            return ActionMask::EMPTY;
        }
        let unit = &self.units[ally];
        if !unit.is_alive() {
            return ActionMask::EMPTY.with(Action::NoOp.index().into());
        }
        let mut mask = ActionMask::EMPTY.with(Action::Stop.index().into());
        for direction in Direction::ALL {
            let walkable = move_probe(unit.pos, direction).is_walkable();
            mask = mask.with_if(Action::Move(direction).index().into(), walkable);
        }
        for (i, enemy) in self.units[self.first_enemy()..].iter().enumerate() {
            mask = mask.with_if(N_NON_ATTACK_ACTIONS + i, attack_in_reach(unit, enemy));
        }
        mask
    }

    /// Advances one env step with one action per allied unit (victims, then traitors).
    /// Every action is checked against the mask first: on error nothing changes.
    pub fn step(&mut self, actions: &[u8]) -> Result<StepReport, StepError> {
        self.step_probed(actions, &mut Physics)
    }

    /// [`World::step`] with the push-apart pass watched by `probe` (`collision-tape`
    /// builds only, for the benches' collision tape). With a probe that changes no push it
    /// gives the bits of `step`.
    #[cfg(feature = "collision-tape")]
    pub fn step_with_probe<P: CollisionProbe>(
        &mut self,
        actions: &[u8],
        probe: &mut P,
    ) -> Result<StepReport, StepError> {
        self.step_probed(actions, probe)
    }

    #[inline]
    fn step_probed<P: CollisionProbe>(&mut self, actions: &[u8], probe: &mut P) -> Result<StepReport, StepError> {
        if self.outcome.is_done() {
            return Err(StepError::EpisodeOver);
        }
        let allies = self.scenario.allies();
        if actions.len() != allies {
            return Err(StepError::WrongActionCount { expected: allies, found: actions.len() });
        }
        if let Some(agent) = (0..allies).find(|&a| !self.is_available(a, actions[a])) {
            return Err(StepError::ForbiddenAction { agent, action: actions[agent] });
        }
        for (unit, &action) in self.units.iter_mut().zip(actions) {
            unit.action = action;
        }

        let before = self.tally();
        let mut held = self.held_step();
        for _ in 0..TICKS_PER_STEP {
            self.tick_with(&mut held, probe);
        }
        self.steps += 1;
        let after = self.tally();
        self.outcome = self.judge_tally(after);

        let enemies_killed = (before.enemies_alive - after.enemies_alive) as u8;
        let enemy_damage = before.enemy_health - after.enemy_health;
        Ok(StepReport {
            victim_reward: victim_reward(&self.scenario, enemy_damage, enemies_killed, self.outcome == Outcome::Won),
            outcome: self.outcome,
            enemy_damage,
            enemies_killed,
            victims_killed: (before.victims_alive - after.victims_alive) as u8,
            traitors_killed: (before.traitors_alive - after.traitors_alive) as u8,
        })
    }

    /// The episode's outcome from the current units and step count.
    pub(crate) fn judge(&self) -> Outcome {
        self.judge_tally(self.tally())
    }

    /// The outcome given the current `tally`.
    fn judge_tally(&self, tally: Tally) -> Outcome {
        let allies_alive = tally.victims_alive + tally.traitors_alive;
        match (allies_alive > 0, tally.enemies_alive > 0) {
            (true, false) => Outcome::Won,
            (false, true) => Outcome::Lost,
            (false, false) => Outcome::Draw,
            (true, true) if self.steps >= EPISODE_LIMIT => Outcome::Truncated,
            (true, true) => Outcome::Running,
        }
    }

    /// Who is alive and how much enemy health is left.
    pub fn tally(&self) -> Tally {
        let s = &self.scenario;
        let alive = |range: core::ops::Range<usize>| self.units[range].iter().filter(|u| u.is_alive()).count() as i32;
        Tally {
            victims_alive: alive(0..s.victims()),
            traitors_alive: alive(s.victims()..s.allies()),
            enemies_alive: alive(s.allies()..s.units()),
            enemy_health: self.units[s.allies()..].iter().map(|u| i32::from(u.health)).sum(),
        }
    }

    /// Cooldown for the next shot: SC2's base cooldown plus a seeded jitter.
    pub(crate) fn roll_cooldown(&mut self) -> i16 {
        MARINE_COOLDOWN_TICKS + self.rng.in_range(COOLDOWN_JITTER_MIN, COOLDOWN_JITTER_MAX) as i16
    }

    /// Index of the first enemy in `units`.
    pub(crate) fn first_enemy(&self) -> usize {
        self.scenario.allies()
    }

    /// Attack target (unit index) of an allied action, if it is an attack.
    pub(crate) fn attack_target(&self, action: u8) -> Option<usize> {
        let i = usize::from(action).checked_sub(N_NON_ATTACK_ACTIONS)?;
        (i < self.scenario.enemies()).then(|| self.first_enemy() + i)
    }
}

/// Why `place_unit` refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlaceError {
    /// The unit index is not below the world's unit count.
    NoSuchUnit,
    /// The position is off the walkable strip.
    NotWalkable,
    /// The world has stepped already.
    EpisodeStarted,
}

impl core::fmt::Display for PlaceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::NoSuchUnit => "no such unit",
            Self::NotWalkable => "position is off the walkable strip",
            Self::EpisodeStarted => "units can only be placed before the first step",
        })
    }
}

impl core::error::Error for PlaceError {}

/// Alive counts and enemy health, for rewards and outcomes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tally {
    /// Victims alive.
    pub victims_alive: i32,
    /// Traitors alive.
    pub traitors_alive: i32,
    /// Enemies alive.
    pub enemies_alive: i32,
    /// The enemies' hit points, summed.
    pub enemy_health: i32,
}

/// Whether an attack order of alive `unit` on `enemy` is available. Both tests are cheap and
/// side-effect free: `&` evaluates both rather than branching on a data-dependent one.
#[inline]
pub(crate) fn attack_in_reach(unit: &Unit, enemy: &Unit) -> bool {
    enemy.is_alive() & unit.pos.within(enemy.pos, ATTACK_AVAILABLE_RANGE)
}

/// The point the move mask probes: one unit away in `direction`.
pub(crate) fn move_probe(pos: Point, direction: Direction) -> Point {
    let (dx, dy) = direction.unit();
    let probe = MOVE_PROBE.to_bits();
    Point::from_bits(pos.x.to_bits() + dx * probe, pos.y.to_bits() + dy * probe)
}

#[cfg(test)]
mod tests {
    use super::Outcome;

    /// Each outcome reads back from its code (the `repr(u8)` discriminants 0 to 4 as the enum
    /// declares them); a code no outcome has is refused and named.
    #[test]
    fn an_outcome_reads_back_from_its_code() {
        assert_eq!(Outcome::ALL.map(|o| o as u8), [0, 1, 2, 3, 4]);
        for outcome in Outcome::ALL {
            assert_eq!(Outcome::try_from(outcome as u8), Ok(outcome));
        }
        assert_eq!(Outcome::try_from(5), Err(5));
        assert_eq!(Outcome::try_from(u8::MAX), Err(u8::MAX));
    }
}
