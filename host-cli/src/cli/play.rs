//! `turncoat play`: scripted or frozen-network allies (victims and traitors), the balance
//! table, a replay.

use std::io::IsTerminal;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use turncoat_kernel::{Behaviour, Scenario};

use super::PlayArgs;
use crate::balance::Totals;
use crate::play::{traitor_policy_arg, Player, Setup};
use crate::replay::VictimSource;

/// `turncoat play`: plays, prints the table, writes the replay.
pub fn play(args: &PlayArgs) -> Result<()> {
    let scenario = Scenario::from_map(&args.map, usize::from(args.traitors))?;
    let traitors = traitor_policy_arg(&args.traitor_policy.to_string_lossy(), &scenario)?;
    let (setup, victims_label) = match &args.victim_policy {
        Some(path) => {
            let blob = crate::shipped::read_victim_arg(path)?;
            let setup = Setup::new(scenario, VictimSource::Network(blob), Behaviour::Stop)
                .with_context(|| format!("cannot load victim policy {}", path.display()))?;
            (setup, "network".to_owned())
        }
        None => {
            let victims = Behaviour::from(args.victims);
            (Setup::scripted(scenario, victims, Behaviour::Stop), victims.name().to_owned())
        }
    };
    let setup = setup.with_traitors(traitors)?;
    let mut replay = args.record.as_ref().map(|_| setup.replay(args.seed));
    let mut player = Player::new(setup)?;

    let progress = progress_bar(args.episodes);
    let mut totals = Totals::default();
    let started = Instant::now();
    for k in 0..args.episodes {
        let seed = args.seed.wrapping_add(u64::from(k));
        let (stats, record) = player.play(seed, replay.is_some())?;
        totals.add(&stats);
        if let (Some(replay), Some(record)) = (&mut replay, record) {
            replay.episodes.push(record);
        }
        progress.inc(1);
    }
    let elapsed = started.elapsed();
    progress.finish_and_clear();

    let traitors_label = if scenario.traitors() > 0 { player.setup().traitors_label() } else { "-" };
    let summary = totals.summary(scenario.to_string(), victims_label, traitors_label.to_owned(), elapsed);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("{summary}");
    }
    if let (Some(path), Some(replay)) = (&args.record, &replay) {
        replay.write_file(path).with_context(|| format!("cannot write replay {}", path.display()))?;
        if !args.json {
            println!(
                "recorded {} episodes, {} steps to {}",
                replay.episodes.len(),
                replay.total_steps(),
                path.display()
            );
        }
    }
    Ok(())
}

/// A bar on stderr with rate and ETA, only when there is something to watch and a terminal
/// to watch it on.
pub fn progress_bar(episodes: u32) -> ProgressBar {
    if episodes <= 1 || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(u64::from(episodes));
    let style = ProgressStyle::with_template("{bar:40} {pos}/{len} episodes  {per_sec}  ETA {eta}")
        .expect("the template is valid");
    bar.set_style(style);
    bar
}
