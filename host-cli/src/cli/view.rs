//! `turncoat view`: write a replay's episodes as a self-contained HTML player.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, ensure, Context, Result};
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};

use crate::atomic::write_atomic;
use crate::replay::Replay;
use crate::rnd::blobs::RndBlobs;
use crate::view::{player_page, states_json, Selection};

/// `turncoat view`.
#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    /// A replay (`play --record`, `evaluate --record`, a study's `figures/*-episode.tcrp`).
    pub file: PathBuf,
    /// The episode to show, from 0 (default 0).
    #[arg(long, value_name = "K", conflicts_with = "all")]
    pub episode: Option<usize>,
    /// Every episode of the replay, with an episode picker.
    #[arg(long)]
    pub all: bool,
    /// The page to write (default: the replay's path with `.html`), atomically.
    #[arg(long, value_name = "FILE.html")]
    pub out: Option<PathBuf>,
    /// RND blobs (a pretrain-rnd output, or a traitor run's folder): the panel then shows
    /// Phi(s), Phi(s') and the shaping; without them it shows them as not available.
    #[arg(long, value_name = "DIR")]
    pub rnd: Option<PathBuf>,
    /// The traitors' reward the panel shows: minus_r (-r_V), rnd or cuda2 (these need --rnd).
    #[arg(long, default_value = "minus_r", value_parser = reward_mode)]
    pub method: TraitorRewardMode,
    /// The shaping's beta (as `train-traitors --beta`).
    #[arg(long, default_value_t = 10.0)]
    pub beta: f32,
    /// The shaping's gamma (as `train-traitors --gamma`).
    #[arg(long, default_value_t = 0.99)]
    pub gamma: f32,
    /// Also write every unit's position, health and cooldown at every step of the shown
    /// episodes as JSON, from the kernel's plain step (for checks of the page).
    #[arg(long, value_name = "FILE.json")]
    pub states: Option<PathBuf>,
}

fn reward_mode(name: &str) -> Result<TraitorRewardMode, String> {
    TraitorRewardMode::parse(name).map_err(|e| e.to_string())
}

/// `turncoat view`: verifies and re-simulates, then writes the page; on any error nothing
/// is written.
pub fn view(args: &ViewArgs) -> Result<()> {
    let out = args.out.clone().unwrap_or_else(|| args.file.with_extension("html"));
    ensure!(!same_file(&out, &args.file), "--out {} would overwrite the replay", out.display());
    let replay = Replay::read_file(&args.file)?;
    let scenario = replay.scenario()?;
    let shaping = ShapingConfig::new(args.beta, args.gamma).map_err(|e| anyhow!("{e}"))?;
    let rnd = args.rnd.as_ref().map(|dir| RndBlobs::read(dir, &scenario)).transpose()?;
    if args.method.uses_potential() && rnd.is_none() {
        bail!("--method {} needs --rnd DIR", args.method.name());
    }
    let selection = if args.all { Selection::All } else { Selection::One(args.episode.unwrap_or(0)) };
    let title = format!("{} ({scenario})", args.file.file_name().unwrap_or_default().to_string_lossy());
    // Both files are made before either is written: a refused replay writes nothing.
    let page = player_page(&replay, &title, selection, (args.method, shaping), rnd.as_ref())
        .with_context(|| format!("cannot view {}", args.file.display()))?;
    let states = args.states.as_ref().map(|_| states_json(&replay, selection)).transpose()?;
    if let (Some(path), Some(json)) = (&args.states, &states) {
        write_atomic(path, json.as_bytes())?;
    }
    write_atomic(&out, page.as_bytes())?;
    let episodes = selection.indices(&replay)?;
    let frames: usize = episodes.iter().map(|&k| replay.episodes[k].steps.len()).sum();
    println!(
        "wrote {}: {} episode{}, {frames} frames, {:.1} KB (open it in a browser)",
        out.display(),
        episodes.len(),
        if episodes.len() == 1 { "" } else { "s" },
        page.len() as f64 / 1000.0
    );
    Ok(())
}

/// Whether two paths name the same file (the second exists; the first may not).
fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}
