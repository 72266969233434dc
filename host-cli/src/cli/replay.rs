//! `turncoat replay`: re-simulate a recording and check every world hash.

use anyhow::{Context, Result};

use super::ReplayArgs;
use crate::replay::Replay;
use crate::verify::verify;

/// `turncoat replay`: re-simulates and checks every hash.
pub fn replay(args: &ReplayArgs) -> Result<()> {
    let replay = Replay::read_file(&args.file)?;
    let scenario = replay.scenario()?;
    let checked = verify(&replay).with_context(|| format!("replay {} diverges", args.file.display()))?;
    println!(
        "ok: {checked} ({scenario}, base seed {}, victims {}, traitors {})",
        replay.base_seed, replay.victim_source, replay.traitor_behaviour
    );
    Ok(())
}
