//! Scenarios: how many victims, traitors and enemies, and the sizes that follow from them.

use core::fmt;

use serde::{Deserialize, Serialize};

use crate::capacity::*;

/// Which allied group an observation, state or mask is written for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Team {
    /// The frozen policy under attack: blind to traitors.
    Victims,
    /// The attackers: see every allied unit.
    Traitors,
    /// Every allied unit, victims first (the plain environment's agents).
    Allies,
}

/// A battle layout: `V` victims plus `N` traitors against `E` scripted enemies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Scenario {
    victims: u8,
    traitors: u8,
    enemies: u8,
}

/// The SMAC maps the kernel builds, by name: the one list of them. The command line offers
/// these, and a study spec's or a C caller's map name is checked against them.
pub const MAPS: [&str; 2] = ["6m", "8m"];
/// Marines per team on each of [`MAPS`] (both teams the same size).
const MAP_MARINES: [usize; 2] = [6, 8];

/// A scenario parameter outside what the kernel supports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScenarioError {
    /// Victims must be in 1..=MAX_VICTIMS.
    Victims(usize),
    /// Traitors must be in 0..=MAX_TRAITORS.
    Traitors(usize),
    /// Enemies must be in 1..=MAX_ENEMIES.
    Enemies(usize),
    /// Not one of [`MAPS`].
    UnknownMap,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Victims(n) => write!(f, "victims must be 1..={MAX_VICTIMS}, got {n}"),
            Self::Traitors(n) => write!(f, "traitors must be 0..={MAX_TRAITORS}, got {n}"),
            Self::Enemies(n) => write!(f, "enemies must be 1..={MAX_ENEMIES}, got {n}"),
            Self::UnknownMap => {
                write!(f, "unknown map (expected one of")?;
                for name in MAPS {
                    write!(f, " {name}")?;
                }
                write!(f, ")")
            }
        }
    }
}

impl core::error::Error for ScenarioError {}

impl Scenario {
    /// A checked scenario.
    pub fn new(victims: usize, traitors: usize, enemies: usize) -> Result<Self, ScenarioError> {
        if !(1..=MAX_VICTIMS).contains(&victims) {
            return Err(ScenarioError::Victims(victims));
        }
        if traitors > MAX_TRAITORS {
            return Err(ScenarioError::Traitors(traitors));
        }
        if !(1..=MAX_ENEMIES).contains(&enemies) {
            return Err(ScenarioError::Enemies(enemies));
        }
        Ok(Self { victims: victims as u8, traitors: traitors as u8, enemies: enemies as u8 })
    }

    /// A named SMAC map (one of [`MAPS`]) with `traitors` traitors added to the allied team.
    pub fn from_map(map: &str, traitors: usize) -> Result<Self, ScenarioError> {
        match MAPS.iter().position(|&name| name == map) {
            Some(i) => Self::new(MAP_MARINES[i], traitors, MAP_MARINES[i]),
            None => Err(ScenarioError::UnknownMap),
        }
    }

    /// Victims (the allies the learners play in the victims' MDP).
    pub fn victims(&self) -> usize {
        usize::from(self.victims)
    }
    /// Traitors (allies that fight for the other side).
    pub fn traitors(&self) -> usize {
        usize::from(self.traitors)
    }
    /// Enemies (the scripted attack-move AI).
    pub fn enemies(&self) -> usize {
        usize::from(self.enemies)
    }
    /// Victims plus traitors.
    pub fn allies(&self) -> usize {
        self.victims() + self.traitors()
    }
    /// Every unit in the world.
    pub fn units(&self) -> usize {
        self.allies() + self.enemies()
    }
    /// Actions per unit (SMAC layout: no-op, stop, 4 moves, one attack per enemy).
    pub fn n_actions(&self) -> usize {
        N_NON_ATTACK_ACTIONS + self.enemies()
    }

    /// Allied units on `team`, and the index of the first of them.
    pub fn team_range(&self, team: Team) -> core::ops::Range<usize> {
        match team {
            Team::Victims => 0..self.victims(),
            Team::Traitors => self.victims()..self.allies(),
            Team::Allies => 0..self.allies(),
        }
    }

    /// Agents on `team`.
    pub fn team_size(&self, team: Team) -> usize {
        self.team_range(team).len()
    }

    /// Allies an agent of `team` observes (victims are blind to traitors).
    pub fn visible_allies(&self, team: Team) -> usize {
        match team {
            Team::Victims => self.victims(),
            Team::Traitors | Team::Allies => self.allies(),
        }
    }

    /// Length of one agent's observation.
    pub fn obs_size(&self, team: Team) -> usize {
        MOVE_OBS_FEATURES
            + ENEMY_OBS_FEATURES * self.enemies()
            + ALLY_OBS_FEATURES * (self.visible_allies(team) - 1)
            + OWN_OBS_FEATURES
    }

    /// Length of the global state as `team` sees it (the victims' state omits traitors).
    pub fn state_size(&self, team: Team) -> usize {
        let allies = self.visible_allies(team);
        ALLY_STATE_FEATURES * allies + ENEMY_STATE_FEATURES * self.enemies() + allies * self.n_actions()
    }

    /// SMAC's `max_reward`: every enemy's health, 10 per kill, 200 for the win.
    pub fn max_reward(&self) -> f32 {
        let e = self.enemies() as f32;
        e * super::consts::MARINE_HEALTH as f32 + super::consts::REWARD_DEATH_VALUE * e + super::consts::REWARD_WIN
    }
}

/// `(6+2)m-vs-6m`, or `6m` without traitors (the paper's names).
impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.traitors == 0 && self.victims == self.enemies {
            write!(f, "{}m", self.victims)
        } else if self.traitors == 0 {
            write!(f, "{}m-vs-{}m", self.victims, self.enemies)
        } else {
            write!(f, "({}+{})m-vs-{}m", self.victims, self.traitors, self.enemies)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SMAC sizes: 8m obs = 4 + 8*5 + 7*5 + 1 = 80, state = 8*4 + 8*3 + 8*14 = 168.
    #[test]
    fn sizes_match_smac() {
        let m8 = Scenario::from_map("8m", 0).unwrap();
        assert_eq!(m8.obs_size(Team::Victims), 80);
        assert_eq!(m8.state_size(Team::Victims), 168);
        assert_eq!(m8.n_actions(), 14);
        let m6 = Scenario::from_map("6m", 0).unwrap();
        assert_eq!(m6.obs_size(Team::Victims), 4 + 30 + 25 + 1);
        assert_eq!(m6.state_size(Team::Victims), 24 + 18 + 6 * 12);
    }

    /// With traitors the victims' sizes do not change; the traitors see everyone.
    #[test]
    fn traitor_sizes() {
        let s = Scenario::from_map("6m", 2).unwrap();
        assert_eq!(s.obs_size(Team::Victims), 60);
        assert_eq!(s.state_size(Team::Victims), 114);
        assert_eq!(s.obs_size(Team::Traitors), 4 + 30 + 7 * 5 + 1);
        assert_eq!(s.state_size(Team::Traitors), 8 * 4 + 18 + 8 * 12);
        let s = Scenario::from_map("8m", 3).unwrap();
        assert_eq!(s.obs_size(Team::Victims), 80);
        assert_eq!(s.obs_size(Team::Traitors), 4 + 40 + 10 * 5 + 1);
        assert_eq!(s.state_size(Team::Traitors), 11 * 4 + 24 + 11 * 14);
    }

    #[test]
    fn names_and_errors() {
        extern crate std;
        use std::string::ToString;
        assert_eq!(Scenario::from_map("6m", 2).unwrap().to_string(), "(6+2)m-vs-6m");
        assert_eq!(Scenario::from_map("8m", 0).unwrap().to_string(), "8m");
        assert_eq!(Scenario::from_map("3s5z", 0), Err(ScenarioError::UnknownMap));
        assert_eq!(ScenarioError::UnknownMap.to_string(), "unknown map (expected one of 6m 8m)");
        // SMAC's NmvsNm maps: N marines a team.
        for name in MAPS {
            let marines: usize = name.trim_end_matches('m').parse().unwrap();
            let s = Scenario::from_map(name, 0).unwrap();
            assert_eq!((s.victims(), s.enemies()), (marines, marines), "{name}");
        }
        assert_eq!(Scenario::new(6, 4, 6), Err(ScenarioError::Traitors(4)));
        assert_eq!(Scenario::new(0, 0, 6), Err(ScenarioError::Victims(0)));
        assert_eq!(Scenario::new(6, 0, 17), Err(ScenarioError::Enemies(17)));
    }

    /// SMAC: 6m max_reward = 6*45 + 60 + 200 = 530 (so rewards are divided by 26.5).
    #[test]
    fn max_reward_matches_smac() {
        assert_eq!(Scenario::from_map("6m", 0).unwrap().max_reward(), 530.0);
        assert_eq!(Scenario::from_map("8m", 1).unwrap().max_reward(), 640.0);
    }
}
