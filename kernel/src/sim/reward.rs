//! SMAC's victim reward (`reward_only_positive`, scaled so the best return is 20).

use super::consts::{REWARD_DEATH_VALUE, REWARD_SCALE_RATE, REWARD_WIN};
use super::scenario::Scenario;

/// Enemy health lost, plus 10 per kill, plus 200 on a win, divided by `max_reward / 20`.
pub fn victim_reward(scenario: &Scenario, enemy_damage: i32, enemies_killed: u8, won: bool) -> f32 {
    let mut raw = enemy_damage as f32 + REWARD_DEATH_VALUE * f32::from(enemies_killed);
    if won {
        raw += REWARD_WIN;
    }
    raw / (scenario.max_reward() / REWARD_SCALE_RATE)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 6m kill (45 damage + 10) is worth 55 / 26.5.
    #[test]
    fn one_kill_on_6m() {
        let s = Scenario::from_map("6m", 0).unwrap();
        assert!((victim_reward(&s, 45, 1, false) - 55.0 / 26.5).abs() < 1e-6);
        let s = Scenario::from_map("8m", 0).unwrap();
        assert_eq!(victim_reward(&s, 0, 0, true), 200.0 / 32.0);
    }
}
