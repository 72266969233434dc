//! The player page: one HTML file with its CSS, its script and the episodes' frames inline,
//! so it opens from disk with no network.
//!
//! The frames are one JSON object in a `<script type="application/json">` element. The bulky
//! per-unit arrays are little-endian typed arrays in base64 (positions as the kernel's raw
//! I16F16 bits, so the page holds exactly the kernel's values); the sparse per-step lists
//! (shots, pushes) and the per-step numbers are plain JSON.

use serde::Serialize;
use turncoat_kernel::sim::consts::{ATTACK_AVAILABLE_RANGE, FIRE_RANGE, MARINE_HEALTH, MARINE_RADIUS, SIGHT_RANGE};
use turncoat_kernel::{Fix, Outcome, Scenario};

use super::frames::EpisodeFrames;

const TEMPLATE: &str = include_str!("player.html");
const STYLE: &str = include_str!("player.css");
const SCRIPT: &str = include_str!("player.js");

/// What the page says about where the episodes come from.
pub struct PageInfo {
    pub title: String,
    pub scenario: Scenario,
    pub victim_source: String,
    pub traitor_behaviour: String,
    /// The traitors' reward method shown in the panel.
    pub method: &'static str,
    /// Whether `Phi` and the shaping are known (RND blobs were given).
    pub has_potential: bool,
}

#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct PageData<'a> {
    title: &'a str,
    scenario: String,
    victims: usize,
    traitors: usize,
    enemies: usize,
    victim_source: &'a str,
    traitor_behaviour: &'a str,
    method: &'a str,
    has_potential: bool,
    constants: Constants,
    episodes: Vec<EpisodeData>,
}

/// The kernel's ranges and sizes the page draws, in map units.
#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct Constants {
    sight: f32,
    attack: f32,
    fire: f32,
    radius: f32,
    health: i16,
}

#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct EpisodeData {
    index: usize,
    seed: u64,
    steps: usize,
    /// Per state (reset, then every step), per unit: x and y raw bits (`Int32`).
    positions: String,
    /// Per state, per unit (`Uint8`).
    health: String,
    cooldown: String,
    /// Per step, per allied unit (`Uint8`).
    actions: String,
    victim_reward: Vec<f32>,
    traitor_reward: Vec<f32>,
    /// `Phi` of every state (reset first), and the step's shaping term; null without RND.
    phi: Option<Vec<f32>>,
    shaping: Option<Vec<f32>>,
    /// The outcome after each step: running, won, lost, draw or truncated.
    outcome: Vec<&'static str>,
    /// Per step, flat triples `tick, shooter, target`.
    shots: Vec<Vec<u8>>,
    /// Per step, flat quadruples `unit, dx bits, dy bits, pusher`.
    pushes: Vec<Vec<i32>>,
}

/// The page for `episodes`.
pub fn render_page(info: &PageInfo, episodes: &[EpisodeFrames]) -> String {
    let data = PageData {
        title: &info.title,
        scenario: info.scenario.to_string(),
        victims: info.scenario.victims(),
        traitors: info.scenario.traitors(),
        enemies: info.scenario.enemies(),
        victim_source: &info.victim_source,
        traitor_behaviour: &info.traitor_behaviour,
        method: info.method,
        has_potential: info.has_potential,
        constants: Constants {
            sight: map_units(SIGHT_RANGE),
            attack: map_units(ATTACK_AVAILABLE_RANGE),
            fire: map_units(FIRE_RANGE),
            radius: map_units(MARINE_RADIUS),
            health: MARINE_HEALTH,
        },
        episodes: episodes.iter().map(episode_data).collect(),
    };
    // Plain data serializes; `<` is escaped so no string can close the script element.
    let json = serde_json::to_string(&data).expect("page data serializes").replace('<', "\\u003c");
    let title = html_text(&info.title);
    fill(TEMPLATE, &[("/*STYLE*/", STYLE), ("/*TITLE*/", &title), ("/*SCRIPT*/", SCRIPT), ("/*DATA*/", &json)])
}

/// `template` with every marker replaced by its value in one pass, so that a value (a
/// title, the data) is never searched for markers itself.
fn fill(template: &str, values: &[(&str, &str)]) -> String {
    let mut out = String::with_capacity(template.len() + values.iter().map(|(_, v)| v.len()).sum::<usize>());
    let mut rest = template;
    while let Some((at, marker, value)) =
        values.iter().filter_map(|&(m, v)| rest.find(m).map(|at| (at, m, v))).min_by_key(|&(at, _, _)| at)
    {
        out.push_str(&rest[..at]);
        out.push_str(value);
        rest = &rest[at + marker.len()..];
    }
    out.push_str(rest);
    out
}

fn episode_data(frames: &EpisodeFrames) -> EpisodeData {
    let mut positions = Vec::new();
    let (mut health, mut cooldown) = (Vec::new(), Vec::new());
    for state in &frames.states {
        for unit in state {
            positions.extend(unit.x_bits.to_le_bytes());
            positions.extend(unit.y_bits.to_le_bytes());
            // Health is 0..=45 and cooldowns 0..=16: a byte each.
            health.push(unit.health.clamp(0, 255) as u8);
            cooldown.push(unit.cooldown.clamp(0, 255) as u8);
        }
    }
    let steps = &frames.steps;
    let potential = |f: fn(&super::frames::Potential) -> f32| -> Option<Vec<f32>> {
        steps.iter().map(|s| s.potential.as_ref().map(f)).collect()
    };
    let phi = potential(|p| p.phi).zip(potential(|p| p.phi_next)).map(|(phi, next)| {
        let mut all = phi;
        all.extend(next.last());
        all
    });
    EpisodeData {
        index: frames.index,
        seed: frames.seed,
        steps: steps.len(),
        positions: base64(&positions),
        health: base64(&health),
        cooldown: base64(&cooldown),
        actions: base64(&steps.iter().flat_map(|s| s.actions.iter().copied()).collect::<Vec<u8>>()),
        victim_reward: steps.iter().map(|s| s.victim_reward).collect(),
        traitor_reward: steps.iter().map(|s| s.traitor_reward).collect(),
        phi,
        shaping: potential(|p| p.shaping),
        outcome: steps.iter().map(|s| outcome_name(s.outcome)).collect(),
        shots: steps.iter().map(|s| s.shots.iter().flat_map(|h| [h.tick, h.shooter, h.target]).collect()).collect(),
        pushes: steps
            .iter()
            .map(|s| s.pushes.iter().flat_map(|p| [i32::from(p.unit), p.dx_bits, p.dy_bits, i32::from(p.by)]).collect())
            .collect(),
    }
}

/// A kernel length in map units (exact: every constant has few fraction bits).
fn map_units(value: Fix) -> f32 {
    value.to_num()
}

/// The page's name of an outcome.
pub fn outcome_name(outcome: Outcome) -> &'static str {
    match outcome {
        Outcome::Running => "running",
        Outcome::Won => "won",
        Outcome::Lost => "lost",
        Outcome::Draw => "draw",
        Outcome::Truncated => "truncated",
    }
}

/// Text for an HTML element's content.
fn html_text(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Standard base64 with padding (RFC 4648), as the page's `atob` reads it.
pub fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [chunk[0], *chunk.get(1).unwrap_or(&0), *chunk.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RFC 4648's test vectors.
    #[test]
    fn base64_matches_the_rfc() {
        for (input, expected) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(input.as_bytes()), expected);
        }
    }

    #[test]
    fn fill_replaces_each_marker_once_in_one_pass() {
        let values = [("/*A*/", "x/*B*/"), ("/*B*/", "y")];
        assert_eq!(fill("/*A*/-/*B*/-/*A*/", &values), "x/*B*/-y-x/*B*/");
    }

    #[test]
    fn html_text_is_escaped() {
        assert_eq!(html_text("a<b>&c"), "a&lt;b&gt;&amp;c");
    }
}
