//! `turncoat view`: a replay as one self-contained HTML player.
//!
//! The replay is checked first exactly as `turncoat replay` checks it ([`crate::verify`]),
//! then each chosen episode is re-simulated from its seed and recorded actions
//! ([`frames`]: states, the shots of every tick, the pushes of the push-apart pass, rewards)
//! and written into one page ([`page`]: inline CSS and script, the frames as JSON and
//! base64 typed arrays; no network). A replay holds no RND blobs: `Phi`, the shaping and a
//! shaped traitor reward are shown only when the caller gives the RND module; without it the
//! panel shows `Phi` as not available and the traitor reward as `-r_V` (minus_r).
//!
//! [`states_json`] writes every unit's state at every step from the plain `World::step`, a
//! path apart from the player's, so a test can compare what the page shows with the kernel.

pub mod frames;
pub mod page;

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::Serialize;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::World;

use crate::atomic::write_atomic;
use crate::replay::Replay;
use crate::rnd::blobs::RndBlobs;
use crate::verify::verify;
pub use frames::{episode_frames, EpisodeFrames, Rewarding};
pub use page::{render_page, PageInfo};

/// Which of a replay's episodes to show.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Selection {
    /// Episode `k` (from 0).
    One(usize),
    /// Every episode, with a picker.
    All,
}

impl Selection {
    /// The chosen episode numbers of `replay`; an episode it does not hold is an error.
    pub fn indices(self, replay: &Replay) -> Result<Vec<usize>> {
        let count = replay.episodes.len();
        match self {
            Self::One(k) if k < count => Ok(vec![k]),
            Self::One(k) => {
                bail!("the replay holds {count} episodes (0..={}); there is no episode {k}", count.max(1) - 1)
            }
            Self::All => Ok((0..count).collect()),
        }
    }
}

/// The player page of `replay`'s chosen episodes, after verifying the whole replay.
pub fn view_page(replay: &Replay, title: &str, selection: Selection, rewarding: Rewarding<'_>) -> Result<String> {
    let scenario = replay.scenario()?;
    verify(replay).context("the replay does not verify")?;
    let indices = selection.indices(replay)?;
    let episodes = indices
        .iter()
        .map(|&k| episode_frames(scenario, k, &replay.episodes[k], rewarding))
        .collect::<Result<Vec<_>>>()?;
    let info = PageInfo {
        title: title.to_owned(),
        scenario,
        victim_source: replay.victim_source.to_string(),
        traitor_behaviour: replay.traitor_behaviour.clone(),
        method: rewarding.mode.name(),
        has_potential: rewarding.rnd.is_some(),
    };
    Ok(render_page(&info, &episodes))
}

/// The player page of `replay`'s chosen episodes, the traitors' reward shown as `mode` with
/// `shaping`, and `Phi` when `rnd` is given.
pub fn player_page(
    replay: &Replay,
    title: &str,
    selection: Selection,
    (mode, shaping): (TraitorRewardMode, ShapingConfig),
    rnd: Option<&RndBlobs>,
) -> Result<String> {
    let scenario = replay.scenario()?;
    if mode.uses_potential() && rnd.is_none() {
        bail!("the {} reward needs RND blobs (--rnd DIR)", mode.name());
    }
    let rnd = rnd.map(|blobs| blobs.boxed_rnd(scenario.victims())).transpose()?;
    view_page(replay, title, selection, Rewarding { mode, shaping, rnd: rnd.as_deref() })
}

/// [`player_page`] written to `out` atomically; nothing is written when the replay is refused.
pub fn write_view(
    out: &Path,
    replay: &Replay,
    title: &str,
    selection: Selection,
    reward: (TraitorRewardMode, ShapingConfig),
    rnd: Option<&RndBlobs>,
) -> Result<()> {
    let page = player_page(replay, title, selection, reward, rnd)?;
    write_atomic(out, page.as_bytes())
}

#[derive(Serialize)]
struct StatesFile {
    episodes: Vec<EpisodeStates>,
}

#[derive(Serialize)]
struct EpisodeStates {
    index: usize,
    seed: u64,
    steps: usize,
    /// `states[k][unit] = [x bits, y bits, health, cooldown]` after step `k` (0: the reset).
    states: Vec<Vec<[i32; 4]>>,
}

/// Every unit's state after the reset and after every step of the chosen episodes, from
/// `World::step` with the recorded actions, as JSON.
pub fn states_json(replay: &Replay, selection: Selection) -> Result<String> {
    let scenario = replay.scenario()?;
    let mut episodes = Vec::new();
    for k in selection.indices(replay)? {
        let record = &replay.episodes[k];
        let mut world = World::new(scenario, record.seed);
        let state = |world: &World| -> Vec<[i32; 4]> {
            let units = world.units().iter();
            units.map(|u| [u.pos.x.to_bits(), u.pos.y.to_bits(), i32::from(u.health), i32::from(u.cooldown)]).collect()
        };
        let mut states = vec![state(&world)];
        for (step, recorded) in record.steps.iter().enumerate() {
            world.step(&recorded.actions).with_context(|| format!("episode {k}, step {}", step + 1))?;
            states.push(state(&world));
        }
        episodes.push(EpisodeStates { index: k, seed: record.seed, steps: record.steps.len(), states });
    }
    Ok(serde_json::to_string(&StatesFile { episodes })?)
}
