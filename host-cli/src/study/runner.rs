//! The local executor of a plan: runs are child processes of this binary (`turncoat <args>`,
//! working directory the study folder, output in the run folder's `log.txt`), at most `jobs`
//! at a time, each started once the runs it depends on have finished.
//!
//! Each run's process dies with the runner and holds its folder's lock while it runs
//! ([`super::owner`]); a resume refuses while a run folder is still worked in.
//!
//! A run that succeeds gets its completion marker (`done.json`) written last, and its
//! replay buffer file is then deleted; a resumed study skips marked runs and resumes a
//! traitor or victim run from its checkpoint, bit for bit, so a kill loses at most one
//! checkpoint interval. A run that fails is recorded in `failed.json`
//! with the tail of its log, the runs that depend on it are not started, and the others go
//! on.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use super::owner::{check_no_live_runs, die_with_parent, write_lock, Owner, RUN_LOCK};
use super::plan::{Plan, PlannedRun, RunKind, DONE_MARKER};
use crate::atomic::write_atomic;
use crate::train::checkpoint::{self, CHECKPOINT_JSON};

/// The failure file of a run's folder.
pub const FAILED_MARKER: &str = "failed.json";

/// What a run's marker says.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunOutcome {
    pub id: String,
    pub ok: bool,
    pub seconds: f64,
    /// The error (the end of the run's log) of a failed run.
    #[serde(default)]
    pub error: String,
    /// What produced the result (absent in markers written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub made_by: Option<Provenance>,
}

/// The code and machine a run's result came from, so that results committed from several
/// machines can be told apart.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The commit the `turncoat` binary was built from.
    pub commit: String,
    /// The workspace version (the kernel's and the host's).
    pub version: String,
    /// Host name, CPU model and logical cores.
    pub machine: String,
    /// The UTC day it was made, `YYYY-MM-DD` (absent from markers written before it was
    /// recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub date: Option<String>,
}

impl Provenance {
    /// This binary on this machine.
    pub fn here() -> Self {
        let host = std::fs::read_to_string("/etc/hostname").map(|s| s.trim().to_owned()).unwrap_or_default();
        let cpu = crate::machine::cpu_model();
        let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
        let host = if host.is_empty() { "unnamed host".to_owned() } else { host };
        Self {
            commit: env!("TURNCOAT_COMMIT").to_owned(),
            version: env!("CARGO_PKG_VERSION").to_owned(),
            machine: format!("{host}, {cpu}, {cores} cores"),
            date: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .ok()
                .map(|since| utc_date(since.as_secs())),
        }
    }
}

/// The UTC calendar day of `seconds` since the Unix epoch, `YYYY-MM-DD` (the proleptic
/// Gregorian calendar, counted in 400-year eras of 146,097 days from 0000-03-01).
pub fn utc_date(seconds: u64) -> String {
    let days = seconds / 86_400 + 719_468;
    let era = days / 146_097;
    let day_of_era = days % 146_097;
    let year_of_era = (day_of_era - day_of_era / 1_460 + day_of_era / 36_524 - day_of_era / 146_096) / 365;
    let day_of_year = day_of_era - (365 * year_of_era + year_of_era / 4 - year_of_era / 100);
    let month_from_march = (5 * day_of_year + 2) / 153;
    let day = day_of_year - (153 * month_from_march + 2) / 5 + 1;
    let month = if month_from_march < 10 { month_from_march + 3 } else { month_from_march - 9 };
    let year = year_of_era + era * 400 + u64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}

struct Running {
    child: Child,
    started: Instant,
    log: PathBuf,
}

/// The arguments of `run`, resuming from its checkpoint when one exists.
fn arguments(dir: &Path, run: &PlannedRun) -> Vec<String> {
    let mut args = run.args.clone();
    let resumable = matches!(run.kind, RunKind::TrainTraitors | RunKind::TrainVictims | RunKind::HardenVictims);
    if resumable && dir.join(&run.id).join(CHECKPOINT_JSON).is_file() {
        args.extend(["--resume".to_owned(), run.id.clone()]);
    }
    args
}

/// The last `(N steps/s)` and `steps N` a run's log mentions.
fn progress_of(log: &Path) -> (u64, f64) {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let mut steps = 0;
    let mut rate = 0.0;
    for line in text.lines().rev().take(50) {
        let words: Vec<&str> = line.split_whitespace().collect();
        if steps == 0 {
            if let Some(i) = words.iter().position(|w| *w == "steps") {
                if i == 0 {
                    steps = words.get(1).and_then(|w| w.parse().ok()).unwrap_or(0);
                }
            }
        }
        if rate == 0.0 {
            if let Some(w) = words.iter().position(|w| w.starts_with("steps/s)")) {
                rate = words[w - 1].trim_start_matches('(').parse().unwrap_or(0.0);
            }
        }
    }
    (steps, rate)
}

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// The outcome `marker` (done.json or failed.json) of `run` records, if it has one.
fn read_marker(dir: &Path, run: &PlannedRun, marker: &str) -> Result<Option<RunOutcome>> {
    let path = dir.join(&run.id).join(marker);
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok(Some(serde_json::from_str(&text).with_context(|| format!("{}/{marker}", run.id))?))
}

/// The outcome `run`'s marker in study folder `dir` records (done.json, else failed.json),
/// or none when it has neither.
pub fn recorded_outcome(dir: &Path, run: &PlannedRun) -> Result<Option<RunOutcome>> {
    match read_marker(dir, run, DONE_MARKER)? {
        Some(outcome) => Ok(Some(outcome)),
        None => read_marker(dir, run, FAILED_MARKER),
    }
}

/// The outcome of every run of `plan` as its markers record it: what a study executed
/// elsewhere (on Ray, or on other machines whose results were committed) is summarised from.
/// A run without a marker has not been run: unless `partial`, that is an error naming it
/// (the summary would be incomplete); with `partial` the marked runs are returned with the
/// ids of the others.
pub fn recorded_outcomes(
    plan: &Plan,
    dir: &Path,
    partial: bool,
) -> Result<(BTreeMap<String, RunOutcome>, Vec<String>)> {
    let mut outcomes = BTreeMap::new();
    let mut unfinished = Vec::new();
    for run in &plan.runs {
        match recorded_outcome(dir, run)? {
            Some(outcome) => {
                outcomes.insert(run.id.clone(), outcome);
            }
            None => unfinished.push(run.id.clone()),
        }
    }
    if !unfinished.is_empty() && !partial {
        anyhow::bail!(
            "{} of {} runs in {} have neither {DONE_MARKER} nor {FAILED_MARKER} (first: {}); run them before summarising, or add --partial",
            unfinished.len(),
            plan.runs.len(),
            dir.display(),
            unfinished[0]
        );
    }
    Ok((outcomes, unfinished))
}

/// Executes every unfinished run of `runs` (in dependency order) in folder `dir`; returns
/// the outcome of every run (finished before or now). `exe` is the `turncoat` binary.
pub fn run_plan(
    runs: &[PlannedRun],
    dir: &Path,
    jobs: usize,
    exe: &Path,
    progress: bool,
) -> Result<BTreeMap<String, RunOutcome>> {
    check_no_live_runs(dir, runs.iter().map(|run| run.id.as_str()))?;
    let mut outcomes: BTreeMap<String, RunOutcome> = BTreeMap::new();
    for run in runs {
        if let Some(outcome) = read_marker(dir, run, DONE_MARKER)? {
            outcomes.insert(run.id.clone(), outcome);
        }
    }
    let total: u64 = runs.iter().map(|r| r.steps.max(1)).sum();
    let finished_steps = |outcomes: &BTreeMap<String, RunOutcome>| -> u64 {
        runs.iter().filter(|r| outcomes.contains_key(&r.id)).map(|r| r.steps.max(1)).sum()
    };
    let bar = if progress && std::io::stderr().is_terminal() {
        let bar = ProgressBar::new(total);
        bar.set_style(
            ProgressStyle::with_template("{bar:30} {pos}/{len} env steps  {per_sec}  ETA {eta}  {msg}")
                .expect("the template is valid"),
        );
        bar
    } else {
        ProgressBar::hidden()
    };
    let say = |line: String| {
        if progress {
            bar.suspend(|| println!("{line}"));
        }
    };
    let mut running: BTreeMap<String, Running> = BTreeMap::new();
    loop {
        // Start what can start.
        for run in runs {
            if running.len() >= jobs.max(1) {
                break;
            }
            if outcomes.contains_key(&run.id) || running.contains_key(&run.id) {
                continue;
            }
            let deps: Vec<&RunOutcome> = run.deps.iter().filter_map(|d| outcomes.get(d)).collect();
            if let Some(failed) = deps.iter().find(|o| !o.ok) {
                let outcome = RunOutcome {
                    id: run.id.clone(),
                    ok: false,
                    seconds: 0.0,
                    error: format!("not run: {} failed", failed.id),
                    made_by: None,
                };
                std::fs::create_dir_all(dir.join(&run.id))?;
                write_atomic(
                    &dir.join(&run.id).join(FAILED_MARKER),
                    serde_json::to_string_pretty(&outcome)?.as_bytes(),
                )?;
                say(format!("skipped {}: {} failed", run.id, failed.id));
                outcomes.insert(run.id.clone(), outcome);
                continue;
            }
            if deps.len() < run.deps.len() {
                continue;
            }
            let folder = dir.join(&run.id);
            crate::atomic::create_folder(&folder)?;
            // No one works in the folder now: what a killed run was writing is garbage.
            crate::atomic::remove_leftover_temps(&folder)?;
            let _ = std::fs::remove_file(folder.join(FAILED_MARKER));
            let log = folder.join("log.txt");
            let file = std::fs::OpenOptions::new().create(true).append(true).open(&log)?;
            let mut command = Command::new(exe);
            command
                .args(arguments(dir, run))
                .current_dir(dir)
                .stdin(Stdio::null())
                .stdout(file.try_clone()?)
                .stderr(file);
            die_with_parent(&mut command);
            let mut child = command.spawn().with_context(|| format!("cannot start {}", exe.display()))?;
            // Until it ends, the child owns its folder (a resume refuses while it lives).
            if let Some(owner) = Owner::of(child.id()) {
                if let Err(e) = write_lock(&folder.join(RUN_LOCK), owner) {
                    let _ = child.kill();
                    let _ = child.wait();
                    return Err(e);
                }
            }
            say(format!("started {}", run.id));
            running.insert(run.id.clone(), Running { child, started: Instant::now(), log });
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(500));
        let mut ended = Vec::new();
        for (id, r) in running.iter_mut() {
            if let Some(status) = r.child.try_wait()? {
                ended.push((id.clone(), status.success(), r.started.elapsed().as_secs_f64(), r.log.clone()));
            }
        }
        for (id, ok, seconds, log) in ended {
            running.remove(&id);
            let _ = std::fs::remove_file(dir.join(&id).join(RUN_LOCK));
            let outcome = RunOutcome {
                id: id.clone(),
                ok,
                seconds,
                error: if ok { String::new() } else { tail(&log, 5) },
                made_by: Some(Provenance::here()),
            };
            let marker = if ok { DONE_MARKER } else { FAILED_MARKER };
            write_atomic(&dir.join(&id).join(marker), serde_json::to_string_pretty(&outcome)?.as_bytes())?;
            if ok {
                // A finished run's replay buffer (up to hundreds of MB) would only continue it
                // past its budget; a grid of them would fill the disk.
                checkpoint::drop_replay(&dir.join(&id))?;
            }
            say(if ok {
                format!("finished {id} in {seconds:.0} s")
            } else {
                format!("FAILED {id}: {}", outcome.error.lines().last().unwrap_or(""))
            });
            outcomes.insert(id, outcome);
        }
        let mut at = finished_steps(&outcomes);
        let mut rates = Vec::new();
        for (id, r) in &running {
            let (steps, rate) = progress_of(&r.log);
            at += steps.min(runs.iter().find(|p| &p.id == id).map_or(0, |p| p.steps));
            rates.push(format!(
                "{} {:.0}/s",
                id.rsplit('/').take(2).collect::<Vec<_>>().into_iter().rev().collect::<Vec<_>>().join("/"),
                rate
            ));
        }
        let done = outcomes.len();
        bar.set_position(at.min(total));
        bar.set_message(format!("runs {done}/{}  {}", runs.len(), rates.join(", ")));
    }
    bar.finish_and_clear();
    Ok(outcomes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_dates_match_pythons_calendar() {
        // Seconds from Python's datetime(..., tzinfo=timezone.utc).timestamp().
        for (seconds, date) in [
            (0, "1970-01-01"),
            (951_782_400, "2000-02-29"),
            (951_868_800, "2000-03-01"),
            (1_798_070_400 + 86_399, "2026-12-24"),
            (4_107_542_400, "2100-03-01"),
        ] {
            assert_eq!(utc_date(seconds), date, "{seconds}");
        }
    }
}
