//! The balance table: win rate, returns, deaths and speed over a run of episodes.

use std::fmt;
use std::time::Duration;

use serde::Serialize;
use turncoat_kernel::Outcome;

use crate::play::EpisodeStats;

/// Running sums over the episodes of a run.
#[derive(Clone, Debug, Default)]
pub struct Totals {
    episodes: u32,
    wins: u32,
    victim_return: f64,
    allied_deaths: u64,
    enemy_deaths: u64,
    steps: u64,
}

impl Totals {
    /// Adds one episode.
    pub fn add(&mut self, episode: &EpisodeStats) {
        self.episodes += 1;
        self.wins += u32::from(episode.outcome == Outcome::Won);
        self.victim_return += f64::from(episode.victim_return);
        self.allied_deaths += u64::from(episode.allied_deaths);
        self.enemy_deaths += u64::from(episode.enemy_deaths);
        self.steps += u64::from(episode.steps);
    }

    /// Env steps so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The means, with `elapsed` the wall time of the simulation loop.
    pub fn summary(&self, scenario: String, victims: String, traitors: String, elapsed: Duration) -> Summary {
        let n = f64::from(self.episodes.max(1));
        let seconds = elapsed.as_secs_f64();
        Summary {
            scenario,
            victims,
            traitors,
            episodes: self.episodes,
            wins: self.wins,
            win_rate: f64::from(self.wins) / n,
            mean_victim_return: self.victim_return / n,
            mean_allied_deaths: self.allied_deaths as f64 / n,
            mean_enemy_deaths: self.enemy_deaths as f64 / n,
            mean_episode_length: self.steps as f64 / n,
            steps: self.steps,
            seconds,
            steps_per_second: if seconds > 0.0 { self.steps as f64 / seconds } else { 0.0 },
        }
    }
}

/// A run's results, printed as a table or as JSON.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// The scenario's paper name, e.g. `(8+2)m-vs-8m`.
    pub scenario: String,
    /// Who played the victims (`focus-fire`, `network FILE`, ...).
    pub victims: String,
    /// The traitors' behaviour (`-` without traitors).
    pub traitors: String,
    pub episodes: u32,
    pub wins: u32,
    pub win_rate: f64,
    pub mean_victim_return: f64,
    /// Victims and traitors.
    pub mean_allied_deaths: f64,
    pub mean_enemy_deaths: f64,
    pub mean_episode_length: f64,
    pub steps: u64,
    /// Wall time of the simulation loop (recording included, start-up and printing not).
    pub seconds: f64,
    pub steps_per_second: f64,
}

/// A header line and one row, columns aligned.
impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<14} {:<12} {:<8} {:>8} {:>8} {:>13} {:>13} {:>12} {:>10} {:>11}",
            "scenario",
            "victims",
            "traitors",
            "episodes",
            "win rate",
            "victim return",
            "allied deaths",
            "enemy deaths",
            "ep length",
            "env steps/s"
        )?;
        write!(
            f,
            "{:<14} {:<12} {:<8} {:>8} {:>8.3} {:>13.3} {:>13.3} {:>12.3} {:>10.2} {:>11.0}",
            self.scenario,
            self.victims,
            self.traitors,
            self.episodes,
            self.win_rate,
            self.mean_victim_return,
            self.mean_allied_deaths,
            self.mean_enemy_deaths,
            self.mean_episode_length,
            self.steps_per_second,
        )
    }
}
