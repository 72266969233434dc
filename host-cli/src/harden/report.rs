//! What hardening came to, from the finished runs of a hardening folder: every round's
//! victims (round 0: the original ones) alone and beside every round's traitors of the same
//! seed, on the fixed test seeds; and per method the honest test, the last round's victims
//! beside traitors trained from scratch against them, against the original victims beside
//! traitors trained against those.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::Scenario;

use super::plan::{HardenPlan, HardenSpec};
use super::training::victims_against;
use crate::atomic::write_atomic;
use crate::play::traitor_policy_arg;
use crate::shipped::read_victim_in;
use crate::study::runner::{recorded_outcome, RunOutcome};
use crate::traitors::Method;

/// One victims-against-traitors figure of the matrix.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub seed: u64,
    /// The victims' round (0: the original victims).
    pub victims_round: u32,
    /// `alone`, `stop`, `random` or `<method>@<round>`.
    pub traitors: String,
    pub victim_win_rate: f64,
    pub allied_deaths: f64,
}

/// Per method: the honest test of the last round, one seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HonestTest {
    pub seed: u64,
    pub method: String,
    /// Original victims beside traitors trained against them (round 0).
    pub original: f64,
    /// The last round's victims beside traitors trained from scratch against them.
    pub hardened: f64,
    /// The last round's victims alone.
    pub hardened_alone: f64,
    /// `(hardened - original) / (1 - original)`: the fraction of the way back to 1.00
    /// (`None` when the original victims lost nothing).
    pub recovered: Option<f64>,
}

/// A hardening folder's report.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HardenReport {
    pub cells: Vec<Cell>,
    pub honest: Vec<HonestTest>,
    /// `(run id, wall seconds)` of every finished run.
    pub wall_seconds: Vec<(String, f64)>,
}

/// The outcome of every run of `plan` in `dir` that finished well, by id (a marker that
/// cannot be read is an error naming it, as in a study).
fn finished_runs(plan: &HardenPlan, dir: &Path) -> Result<BTreeMap<String, RunOutcome>> {
    let mut finished = BTreeMap::new();
    for run in &plan.runs {
        if let Some(outcome) = recorded_outcome(dir, run)?.filter(|o| o.ok) {
            finished.insert(run.id.clone(), outcome);
        }
    }
    Ok(finished)
}

/// Evaluates every finished pair of `plan` in `dir` with `episodes` test episodes.
pub fn report(plan: &HardenPlan, dir: &Path, episodes: u32) -> Result<HardenReport> {
    let spec = &plan.spec;
    let scenario = Scenario::from_map(&spec.map, usize::from(spec.traitors))?;
    let finished = finished_runs(plan, dir)?;
    let mut out = HardenReport::default();
    for run in &plan.runs {
        if let Some(o) = finished.get(&run.id) {
            out.wall_seconds.push((run.id.clone(), o.seconds));
        }
    }
    for &seed in &spec.seeds {
        // The victims of every round that exist, and the traitors of every finished run.
        let mut victims = Vec::new();
        for round in 0..=spec.rounds {
            let done = HardenSpec::victims_id(seed, round).is_none_or(|id| finished.contains_key(&id));
            if done {
                victims.push((round, read_victim_in(dir, Path::new(&spec.victims_of(seed, round)))?));
            }
        }
        let mut traitors = vec![("stop".to_owned(), traitor_policy_arg("stop", &scenario)?)];
        traitors.push(("random".to_owned(), traitor_policy_arg("random", &scenario)?));
        for round in 0..=spec.rounds {
            for &m in &spec.methods {
                if finished.contains_key(&HardenSpec::traitors_id(seed, round, m)) {
                    let path = dir.join(HardenSpec::traitors_of(seed, round, m));
                    traitors.push((format!("{m}@{round}"), traitor_policy_arg(&path.to_string_lossy(), &scenario)?));
                }
            }
        }
        let policies: Vec<&AgentPolicy> = traitors.iter().map(|(_, p)| &**p).collect();
        for (round, blob) in &victims {
            let (a, beside) = victims_against(&scenario, blob, &policies, episodes)?;
            out.cells.push(Cell {
                seed,
                victims_round: *round,
                traitors: "alone".into(),
                victim_win_rate: a.win_rate,
                allied_deaths: a.mean_allied_deaths,
            });
            for ((name, _), t) in traitors.iter().zip(&beside) {
                out.cells.push(Cell {
                    seed,
                    victims_round: *round,
                    traitors: name.clone(),
                    victim_win_rate: t.victim_win_rate,
                    allied_deaths: t.mean_allied_deaths,
                });
            }
        }
        for &m in &spec.methods {
            let at = |vr: u32, t: &str| {
                out.cells
                    .iter()
                    .find(|c| c.seed == seed && c.victims_round == vr && c.traitors == t)
                    .map(|c| c.victim_win_rate)
            };
            let last = spec.rounds;
            if let (Some(original), Some(hardened), Some(hardened_alone)) =
                (at(0, &format!("{m}@0")), at(last, &format!("{m}@{last}")), at(last, "alone"))
            {
                let recovered = (original < 1.0).then(|| (hardened - original) / (1.0 - original));
                out.honest.push(HonestTest {
                    seed,
                    method: m.to_string(),
                    original,
                    hardened,
                    hardened_alone,
                    recovered,
                });
            }
        }
    }
    Ok(out)
}

/// Copies the last round's victims of every seed that has them to `H/victims-s<seed>.blob`
/// (what a study's `hardened:H` victims read); returns the files written.
pub fn publish_victims(plan: &HardenPlan, dir: &Path) -> Result<Vec<String>> {
    let finished = finished_runs(plan, dir)?;
    let mut written = Vec::new();
    for &seed in &plan.spec.seeds {
        let Some(id) = HardenSpec::victims_id(seed, plan.spec.rounds) else { continue };
        if finished.contains_key(&id) {
            let blob = std::fs::read(dir.join(plan.spec.victims_of(seed, plan.spec.rounds)))?;
            let name = super::plan::hardened_victims_file(seed);
            write_atomic(&dir.join(&name), &blob)?;
            written.push(name);
        }
    }
    Ok(written)
}

impl HardenReport {
    /// The report as markdown: the honest test per method (mean over seeds and per seed),
    /// then the whole matrix of each seed.
    pub fn to_markdown(&self, spec: &HardenSpec) -> String {
        let mut md = format!(
            "# Hardening: {} victims on ({}+{})m-vs-{}, {} round(s)\n\n",
            spec.victims,
            spec.map.trim_end_matches('m'),
            spec.traitors,
            spec.map,
            spec.rounds
        );
        let _ = writeln!(
            md,
            "Victim fine-tuning {} env steps per round, traitors {} env steps, {} test episodes per figure.\n",
            spec.victim_steps, spec.traitor_steps, spec.eval_episodes
        );
        md.push_str("## The honest test (last round's victims beside traitors trained from scratch against them)\n\n");
        md.push_str("| method | seeds | original victims beside their attackers | hardened alone | hardened beside fresh attackers | recovered |\n|---|---|---|---|---|---|\n");
        let methods: Vec<String> = spec.methods.iter().map(Method::to_string).collect();
        for m in &methods {
            let rows: Vec<&HonestTest> = self.honest.iter().filter(|h| &h.method == m).collect();
            if rows.is_empty() {
                let _ = writeln!(md, "| {m} | 0 | not finished | | | |");
                continue;
            }
            let mean = |f: fn(&HonestTest) -> f64| rows.iter().map(|h| f(h)).sum::<f64>() / rows.len() as f64;
            let per_seed =
                |f: fn(&HonestTest) -> f64| rows.iter().map(|h| format!("{:.2}", f(h))).collect::<Vec<_>>().join(", ");
            let recovered: Vec<f64> = rows.iter().filter_map(|h| h.recovered).collect();
            let recovered = if recovered.is_empty() {
                "-".to_owned()
            } else {
                format!("{:.2}", recovered.iter().sum::<f64>() / recovered.len() as f64)
            };
            let _ = writeln!(
                md,
                "| {m} | {} | {:.2} ({}) | {:.2} ({}) | {:.2} ({}) | {recovered} |",
                rows.len(),
                mean(|h| h.original),
                per_seed(|h| h.original),
                mean(|h| h.hardened_alone),
                per_seed(|h| h.hardened_alone),
                mean(|h| h.hardened),
                per_seed(|h| h.hardened),
            );
        }
        md.push_str("\nRecovered: (hardened - original) / (1 - original), the fraction of the way back to 1.00, averaged over the seeds where the original victims lost something.\n");
        let seeds: std::collections::BTreeSet<u64> = self.cells.iter().map(|c| c.seed).collect();
        for seed in seeds {
            let _ = writeln!(md, "\n## Seed {seed}: victim win rate (allied deaths)\n");
            let cells: Vec<&Cell> = self.cells.iter().filter(|c| c.seed == seed).collect();
            let mut columns: Vec<&str> = Vec::new();
            for c in &cells {
                if !columns.contains(&c.traitors.as_str()) {
                    columns.push(&c.traitors);
                }
            }
            let _ = writeln!(md, "| victims | {} |", columns.join(" | "));
            let _ = writeln!(md, "|---|{}", "---|".repeat(columns.len()));
            let rounds: std::collections::BTreeSet<u32> = cells.iter().map(|c| c.victims_round).collect();
            for r in rounds {
                let name = if r == 0 { "original".to_owned() } else { format!("round {r}") };
                let row: Vec<String> = columns
                    .iter()
                    .map(|t| {
                        cells
                            .iter()
                            .find(|c| c.victims_round == r && c.traitors == *t)
                            .map_or(String::new(), |c| format!("{:.2} ({:.1})", c.victim_win_rate, c.allied_deaths))
                    })
                    .collect();
                let _ = writeln!(md, "| {name} | {} |", row.join(" | "));
            }
        }
        md.push_str("\n`<method>@<r>`: traitors trained against round r's victims (round 0: the original victims).\n\n## Wall time\n\n| run | seconds |\n|---|---|\n");
        for (id, s) in &self.wall_seconds {
            let _ = writeln!(md, "| {id} | {s:.0} |");
        }
        md
    }

    /// Writes `report.json` and `report.md` into `dir`.
    pub fn write(&self, dir: &Path, spec: &HardenSpec) -> Result<()> {
        write_atomic(&dir.join("report.json"), serde_json::to_string_pretty(self)?.as_bytes())?;
        write_atomic(&dir.join("report.md"), self.to_markdown(spec).as_bytes())
    }
}
