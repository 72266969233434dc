//! What a study writes when its runs are done: the table of final victim win rates and
//! allied deaths per scenario x algorithm x method over seeds (`summary.csv`, `.json`,
//! `.md`), whether the paper's ordering holds with the paired per-seed differences, and the
//! figures (curves per scenario, `rnd` vs `cuda2` heat-maps, one drawn test episode per
//! method with its replay and its HTML player).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::Scenario;

use super::claims::{cross_claims, CrossClaim};
use super::detection::{self, DetectorNote, GroupDetection};
use super::plan::{arm_name, Cell, Plan};
use super::runner::RunOutcome;
use super::stats::Spread;
use crate::atomic::write_atomic;
use crate::figures::heatmap::{HeatmapFigure, Histogram, HEATMAP_BINS};
use crate::figures::trajectory::TrajectoryFigure;
use crate::figures::write_svg_and_png;
use crate::play::traitor_policy;
use crate::rnd::blobs::RndBlobs;
use crate::train::contract::Algo;
use crate::traitors::evaluation::{
    evaluate_traitors, no_traitor_win_rate, position_histograms, replay_of, Keep, TEST_SEED_BASE,
};
use crate::traitors::metrics::{curve_chart, from_csv, MethodCurve, TraitorRow};
use crate::traitors::setup::TraitorSetup;
use crate::traitors::Method;
use crate::view::{write_view, Selection};

/// One scenario x algorithm x method over its seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroupRow {
    pub map: String,
    pub traitors: u8,
    pub algo: Algo,
    pub method: Method,
    /// The RND recipe of `rnd` and `cuda2` when not the paper's (empty otherwise).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub recipe: String,
    pub seeds: Vec<u64>,
    /// The last evaluation of each finished run.
    pub victim_win_rate: Spread,
    pub allied_deaths: Spread,
    /// The victims' own greedy win rate without traitors on the same test seeds.
    pub no_traitor_win_rate: f64,
    /// `no_traitor_win_rate - mean victim win rate`.
    pub drop: f64,
    /// Runs of the group that failed.
    pub failed: usize,
    /// The study's detector's scores of the group's runs (a study with `detect`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detection: Option<GroupDetection>,
}

/// What the seeds say of a claim `a < b`: the Student-t 95% confidence interval of the mean
/// paired difference `a - b` lies below zero (holds), above zero (does not hold), or
/// contains it or cannot be drawn from one seed (not resolved).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Holds,
    DoesNotHold,
    NotResolved,
}

impl Verdict {
    /// The verdict on the paired differences `differences`.
    pub fn of(differences: &[f64]) -> Self {
        let spread = Spread::of(differences);
        match spread.ci95 {
            Some(ci) if spread.mean + ci < 0.0 => Self::Holds,
            Some(ci) if spread.mean - ci > 0.0 => Self::DoesNotHold,
            _ => Self::NotResolved,
        }
    }

    /// Every claim's verdict together: holds if all hold, does not hold if any does not.
    pub fn all(verdicts: impl IntoIterator<Item = Self>) -> Self {
        let mut all = Self::Holds;
        for v in verdicts {
            match v {
                Self::DoesNotHold => return Self::DoesNotHold,
                Self::NotResolved => all = Self::NotResolved,
                Self::Holds => {}
            }
        }
        all
    }

    /// As a sentence says it, with the seeds it rests on (`not resolved at 3 seeds`).
    pub fn words(self, seeds: usize) -> String {
        match self {
            Self::Holds => "holds".into(),
            Self::DoesNotHold => "does not hold".into(),
            Self::NotResolved => format!("not resolved at {seeds} seed{}", if seeds == 1 { "" } else { "s" }),
        }
    }
}

/// The paper's ordering `cuda2 < minus_r < random, stop` (victim win rate) in one scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OrderingCheck {
    pub map: String,
    pub traitors: u8,
    pub algo: Algo,
    /// Each claimed `a < b` with the mean per-seed difference `a - b` and the differences.
    pub comparisons: Vec<Comparison>,
    /// Every claim of `comparisons` together (see [`Verdict::all`]).
    pub verdict: Verdict,
    /// The other RND arms against `minus_r`: `rnd` under every recipe, `cuda2` under every
    /// recipe but the paper's (not part of `verdict`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub recipe_comparisons: Vec<Comparison>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    pub lower: Method,
    /// The recipe of `lower` when not the paper's.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub lower_recipe: String,
    pub higher: Method,
    /// `(seed, win(lower) - win(higher))` on the seeds both have (a scripted method's one
    /// evaluation stands for every seed).
    pub paired: Vec<(u64, f64)>,
    pub mean_difference: f64,
    pub verdict: Verdict,
}

impl Comparison {
    /// The fewest seeds any of `comparisons` rests on.
    fn fewest_seeds(comparisons: &[Comparison]) -> usize {
        comparisons.iter().map(|c| c.paired.len()).min().unwrap_or(0)
    }
}

/// The whole summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub name: String,
    pub groups: Vec<GroupRow>,
    pub orderings: Vec<OrderingCheck>,
    /// The claims across cells and between rnd and cuda2 (`claims.rs`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cross_claims: Vec<CrossClaim>,
    pub failed_runs: Vec<RunOutcome>,
    /// Runs of the plan without a marker yet (a partial summary, `--partial`).
    #[serde(default)]
    pub unfinished_runs: Vec<String>,
    /// Wall seconds of every run, each over all its sittings (`run_seconds`).
    pub run_seconds: f64,
    /// The detector that scored the runs (a study with `detect`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detector: Option<DetectorNote>,
}

/// A cell of the grid without its method: map, number of traitors, victim algorithm.
pub(super) type Key = (String, u8, Algo);

/// The finished traitor runs of a study: per cell, its evaluations.
pub type FinishedRuns = Vec<(Cell, Vec<TraitorRow>)>;

/// Loads the finished traitor runs of `plan` in `dir`.
pub fn load_runs(plan: &Plan, dir: &Path, outcomes: &BTreeMap<String, RunOutcome>) -> Result<FinishedRuns> {
    let mut out = Vec::new();
    for run in &plan.runs {
        let Some(cell) = &run.cell else { continue };
        if !outcomes.get(&run.id).is_some_and(|o| o.ok) {
            continue;
        }
        let path = dir.join(&run.id).join("metrics.csv");
        let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
        out.push((cell.clone(), from_csv(&text).with_context(|| path.display().to_string())?));
    }
    Ok(out)
}

/// A run's wall time over every sitting. A traitor run's metrics (`rows`) carry its clock
/// across a resume, where its marker holds the last sitting's seconds alone.
pub fn run_seconds(outcome: &RunOutcome, rows: Option<&[TraitorRow]>) -> f64 {
    match rows.and_then(<[TraitorRow]>::last) {
        Some(last) if outcome.ok => last.wall_seconds.max(outcome.seconds),
        _ => outcome.seconds,
    }
}

/// Each marked run's wall time over every sitting ([`run_seconds`]), by run id.
pub fn seconds_by_run(
    plan: &Plan,
    outcomes: &BTreeMap<String, RunOutcome>,
    runs: &FinishedRuns,
) -> BTreeMap<String, f64> {
    let rows_of: BTreeMap<&Cell, &[TraitorRow]> = runs.iter().map(|(cell, rows)| (cell, rows.as_slice())).collect();
    plan.runs
        .iter()
        .filter_map(|r| {
            let rows = r.cell.as_ref().and_then(|c| rows_of.get(c).copied());
            outcomes.get(&r.id).map(|o| (r.id.clone(), run_seconds(o, rows)))
        })
        .collect()
}

/// The victim blob of a plan's victim argument (a shipped name or a path in `dir`).
pub fn victim_blob(dir: &Path, arg: &str) -> Result<Vec<u8>> {
    crate::shipped::read_victim_in(dir, Path::new(arg))
}

/// The summary of the runs of `plan` that finished.
pub fn summarise(
    plan: &Plan,
    dir: &Path,
    outcomes: &BTreeMap<String, RunOutcome>,
    runs: &FinishedRuns,
) -> Result<Summary> {
    let episodes = plan.spec.study.eval_episodes;
    let mut alone: BTreeMap<(String, String), f64> = BTreeMap::new();
    let mut groups: Groups = BTreeMap::new();
    for (cell, rows) in runs {
        let Some(last) = rows.last() else { continue };
        let arm = (cell.method, cell.recipe.clone());
        groups.entry(((cell.map.clone(), cell.traitors, cell.algo), arm)).or_default().push((cell.seed, *last));
        if let std::collections::btree_map::Entry::Vacant(slot) = alone.entry((cell.map.clone(), cell.victims.clone()))
        {
            let blob = victim_blob(dir, &cell.victims)?;
            slot.insert(no_traitor_win_rate(&blob, &cell.map, episodes)?);
        }
    }
    let mut rows = Vec::new();
    for (((map, traitors, algo), (method, recipe)), seeds) in &groups {
        let victims = plan
            .runs
            .iter()
            .filter_map(|r| r.cell.as_ref())
            .find(|c| &c.map == map && c.algo == *algo)
            .map(|c| c.victims.clone())
            .unwrap_or_default();
        let no_traitor = alone.get(&(map.clone(), victims)).copied().unwrap_or(f64::NAN);
        let win = Spread::of(&seeds.iter().map(|(_, r)| r.test.victim_win_rate).collect::<Vec<_>>());
        let failed = plan
            .runs
            .iter()
            .filter(|r| {
                r.cell.as_ref().is_some_and(|c| {
                    &c.map == map
                        && c.traitors == *traitors
                        && c.algo == *algo
                        && c.method == *method
                        && &c.recipe == recipe
                })
            })
            .filter(|r| outcomes.get(&r.id).is_some_and(|o| !o.ok))
            .count();
        rows.push(GroupRow {
            map: map.clone(),
            traitors: *traitors,
            algo: *algo,
            method: *method,
            recipe: recipe.clone(),
            seeds: seeds.iter().map(|(s, _)| *s).collect(),
            victim_win_rate: win,
            allied_deaths: Spread::of(&seeds.iter().map(|(_, r)| r.test.mean_allied_deaths).collect::<Vec<_>>()),
            no_traitor_win_rate: no_traitor,
            drop: no_traitor - win.mean,
            failed,
            detection: None,
        });
    }
    rows.sort_by_key(|r| {
        (r.map.clone(), r.traitors, r.algo, Method::ALL.iter().position(|m| *m == r.method), r.recipe.clone())
    });
    let orderings = orderings(&groups);
    let alone_of = |map: &str, algo: Algo| {
        rows.iter().find(|g| g.map == map && g.algo == algo).map_or(f64::NAN, |g| g.no_traitor_win_rate)
    };
    let cross_claims = cross_claims(&groups, &alone_of);
    let failed_runs = outcomes.values().filter(|o| !o.ok).cloned().collect();
    // Summed in the plan's order.
    let seconds = seconds_by_run(plan, outcomes, runs);
    let run_seconds = plan.runs.iter().filter_map(|r| seconds.get(&r.id)).sum();
    Ok(Summary {
        name: plan.name.clone(),
        groups: rows,
        orderings,
        cross_claims,
        failed_runs,
        unfinished_runs: Vec::new(),
        run_seconds,
        detector: None,
    })
}

/// Runs grouped by scenario and arm (method, recipe).
pub(super) type Groups = BTreeMap<(Key, (Method, String)), Vec<(u64, TraitorRow)>>;

/// The paper's claims `cuda2 < minus_r`, `minus_r < random`, `minus_r < stop` where both
/// methods of a claim were run (under the paper's recipe), and every other RND arm (`rnd`
/// under each recipe, `cuda2` under each other recipe) against `minus_r`.
fn orderings(groups: &Groups) -> Vec<OrderingCheck> {
    let keys: Vec<Key> =
        groups.keys().map(|(k, _)| k.clone()).collect::<std::collections::BTreeSet<_>>().into_iter().collect();
    let mut out = Vec::new();
    for key in keys {
        let paper = |m: Method| (m, String::new());
        let claims =
            [(Method::CUDA2, Method::MINUS_R), (Method::MINUS_R, Method::RANDOM), (Method::MINUS_R, Method::STOP)]
                .map(|(lower, higher)| (paper(lower), higher));
        let recipe_claims: Vec<((Method, String), Method)> = groups
            .keys()
            .filter(|(k, (m, r))| k == &key && m.needs_rnd() && !(*m == Method::CUDA2 && r.is_empty()))
            .map(|(_, arm)| (arm.clone(), Method::MINUS_R))
            .collect();
        let compare = |claims: &[((Method, String), Method)]| -> Vec<Comparison> {
            claims.iter().filter_map(|(lower, higher)| compare_arms(groups, &key, lower, *higher)).collect()
        };
        let comparisons = compare(&claims);
        let recipe_comparisons = compare(&recipe_claims);
        if comparisons.is_empty() && recipe_comparisons.is_empty() {
            continue;
        }
        let verdict = Verdict::all(comparisons.iter().map(|c| c.verdict));
        out.push(OrderingCheck { map: key.0, traitors: key.1, algo: key.2, comparisons, verdict, recipe_comparisons });
    }
    out
}

/// `lower < higher` on the victim win rate, paired by seed.
fn compare_arms(groups: &Groups, key: &Key, lower: &(Method, String), higher: Method) -> Option<Comparison> {
    let (Some(a), Some(b)) =
        (groups.get(&(key.clone(), lower.clone())), groups.get(&(key.clone(), (higher, String::new()))))
    else {
        return None;
    };
    let value = |runs: &[(u64, TraitorRow)], seed: u64, scripted: bool| -> Option<f64> {
        if scripted {
            runs.first().map(|(_, r)| r.test.victim_win_rate)
        } else {
            runs.iter().find(|(s, _)| *s == seed).map(|(_, r)| r.test.victim_win_rate)
        }
    };
    let paired: Vec<(u64, f64)> = a
        .iter()
        .filter_map(|(seed, r)| value(b, *seed, !higher.is_learned()).map(|v| (*seed, r.test.victim_win_rate - v)))
        .collect();
    let mean_difference = paired.iter().map(|p| p.1).sum::<f64>() / paired.len().max(1) as f64;
    Some(Comparison {
        lower: lower.0,
        lower_recipe: lower.1.clone(),
        higher,
        verdict: Verdict::of(&paired.iter().map(|p| p.1).collect::<Vec<_>>()),
        paired,
        mean_difference,
    })
}

impl GroupRow {
    /// `method`, or `method [recipe]`.
    pub fn arm(&self) -> String {
        arm_name(self.method, &self.recipe)
    }
}

impl Comparison {
    /// The lower side's `method [recipe]`.
    pub fn lower_arm(&self) -> String {
        arm_name(self.lower, &self.lower_recipe)
    }
}

/// A scenario as tables name it: `(6+2)m-vs-6m`.
pub(super) fn cell_name(map: &str, traitors: u8) -> String {
    let v: u32 = map.trim_end_matches('m').parse().unwrap_or(0);
    format!("({v}+{traitors})m-vs-{v}m")
}

fn pm(s: &Spread) -> String {
    match s.ci95 {
        Some(ci) => format!("{:.3} ± {ci:.3} (sd {:.3})", s.mean, s.sd),
        None => format!("{:.3}", s.mean),
    }
}

/// One line per claim `lower < higher` with its paired per-seed differences.
fn write_comparisons(out: &mut String, comparisons: &[Comparison]) {
    for c in comparisons {
        let diffs: Vec<String> = c.paired.iter().map(|(s, d)| format!("seed {s}: {d:+.2}")).collect();
        let _ = writeln!(
            out,
            "- {} < {}: {} (mean paired difference {:+.3}; {})",
            c.lower_arm(),
            c.higher,
            c.verdict.words(c.paired.len()),
            c.mean_difference,
            diffs.join(", ")
        );
    }
}

impl Summary {
    pub fn to_csv(&self) -> String {
        let mut out = String::from(
            "map,traitors,algo,method,seeds,victim_win_rate_mean,victim_win_rate_sd,victim_win_rate_ci95,allied_deaths_mean,allied_deaths_sd,allied_deaths_ci95,no_traitor_win_rate,drop,failed_runs",
        );
        // A study with a detector has its columns last; one without has none of them.
        let detected = self.detector.is_some();
        if detected {
            let _ = write!(out, ",{}", detection::CSV_COLUMNS);
        }
        out.push('\n');
        for g in &self.groups {
            let seeds: Vec<String> = g.seeds.iter().map(u64::to_string).collect();
            let _ = write!(
                out,
                "{},{},{},{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{}",
                g.map,
                g.traitors,
                g.algo.name(),
                g.arm(),
                seeds.join(" "),
                g.victim_win_rate.mean,
                g.victim_win_rate.sd,
                g.victim_win_rate.ci95.unwrap_or(f64::NAN),
                g.allied_deaths.mean,
                g.allied_deaths.sd,
                g.allied_deaths.ci95.unwrap_or(f64::NAN),
                g.no_traitor_win_rate,
                g.drop,
                g.failed
            );
            if detected {
                let _ = write!(out, ",{}", detection::csv_fields(g.detection.as_ref()));
            }
            out.push('\n');
        }
        out
    }

    pub fn to_markdown(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "| scenario | victims + traitors | method | seeds | victim win rate (mean ± 95% CI) | allied deaths | victims alone | drop |");
        let _ = writeln!(out, "|---|---|---|---|---|---|---|---|");
        for g in &self.groups {
            let failed = if g.failed > 0 { format!(" ({} failed)", g.failed) } else { String::new() };
            let _ = writeln!(
                out,
                "| {} | {} | {} | {}{failed} | {} | {} | {:.2} | {:+.3} |",
                cell_name(&g.map, g.traitors),
                g.algo.name(),
                g.arm(),
                g.seeds.len(),
                pm(&g.victim_win_rate),
                pm(&g.allied_deaths),
                g.no_traitor_win_rate,
                g.drop
            );
        }
        for o in &self.orderings {
            if !o.comparisons.is_empty() {
                let _ = writeln!(
                    out,
                    "\n**{} ({}): the paper's ordering cuda2 < minus_r < random, stop: {}.**",
                    cell_name(&o.map, o.traitors),
                    o.algo.name(),
                    o.verdict.words(Comparison::fewest_seeds(&o.comparisons))
                );
            }
            write_comparisons(&mut out, &o.comparisons);
            if !o.recipe_comparisons.is_empty() {
                let _ = writeln!(
                    out,
                    "\n{} ({}), the other RND arms against minus_r:",
                    cell_name(&o.map, o.traitors),
                    o.algo.name()
                );
                write_comparisons(&mut out, &o.recipe_comparisons);
            }
        }
        if !self.cross_claims.is_empty() {
            let _ = writeln!(
                out,
                "\nThe paper's claims across cells and between rnd and cuda2 (paired per-seed differences of the final victim win rate, or of the victims' drop from their own rate; each below zero where the claim holds):"
            );
            for c in &self.cross_claims {
                let diffs: Vec<String> = c.paired.iter().map(|(s, d)| format!("seed {s}: {d:+.2}")).collect();
                let _ = writeln!(
                    out,
                    "- {} {}: {}: {} (mean paired difference {:+.3}; {})",
                    c.algo.name(),
                    c.arm,
                    c.claim,
                    c.verdict.words(c.paired.len()),
                    c.mean_difference,
                    diffs.join(", ")
                );
            }
        }
        if !self.unfinished_runs.is_empty() {
            let _ = writeln!(
                out,
                "\nPartial summary: {} runs of the plan have not finished (first: {}).",
                self.unfinished_runs.len(),
                self.unfinished_runs[0]
            );
        }
        if !self.failed_runs.is_empty() {
            let _ = writeln!(out, "\nFailed runs:");
            for f in &self.failed_runs {
                let _ = writeln!(out, "- {}: {}", f.id, f.error.lines().last().unwrap_or("").trim());
            }
        }
        out
    }

    /// Writes `summary.csv`, `summary.json` and `summary.md` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        write_atomic(&dir.join("summary.csv"), self.to_csv().as_bytes())?;
        write_atomic(&dir.join("summary.json"), serde_json::to_string_pretty(self)?.as_bytes())?;
        write_atomic(&dir.join("summary.md"), self.to_markdown().as_bytes())
    }
}

/// The figures of the study, into `dir/figures`; returns their paths relative to `dir`
/// with a caption each.
pub fn write_figures(
    plan: &Plan,
    dir: &Path,
    outcomes: &BTreeMap<String, RunOutcome>,
    runs: &FinishedRuns,
    summary: &Summary,
) -> Result<Vec<(String, String)>> {
    let figures = dir.join("figures");
    std::fs::create_dir_all(&figures)?;
    let mut made = Vec::new();
    let mut charts: BTreeMap<Key, crate::figures::lines::LineChart> = BTreeMap::new();
    let mut keys: Vec<Key> = runs.iter().map(|(c, _)| (c.map.clone(), c.traitors, c.algo)).collect();
    keys.sort();
    keys.dedup();
    for key in &keys {
        let (map, traitors, algo) = key;
        let name = format!("{map}-{traitors}-{}", algo.name());
        let mut curves = Vec::new();
        let mut arms: Vec<(usize, String, Method)> = runs
            .iter()
            .filter(|(c, _)| &(c.map.clone(), c.traitors, c.algo) == key)
            .map(|(c, _)| (Method::ALL.iter().position(|m| *m == c.method).unwrap_or(0), c.recipe.clone(), c.method))
            .collect();
        arms.sort();
        arms.dedup();
        for (_, recipe, method) in arms {
            let rows: Vec<&[TraitorRow]> = runs
                .iter()
                .filter(|(c, _)| {
                    &(c.map.clone(), c.traitors, c.algo) == key && c.method == method && c.recipe == recipe
                })
                .map(|(_, r)| r.as_slice())
                .collect();
            curves.push(MethodCurve {
                name: format!(
                    "{} ({} seed{})",
                    arm_name(method, &recipe),
                    rows.len(),
                    if rows.len() > 1 { "s" } else { "" }
                ),
                runs: rows,
            });
        }
        // A scripted method's metrics.csv holds its one evaluation at 0 and at the budget: a
        // flat line.
        let alone = summary
            .groups
            .iter()
            .find(|g| &g.map == map && g.traitors == *traitors && g.algo == *algo)
            .map(|g| g.no_traitor_win_rate);
        let scenario = Scenario::from_map(map, usize::from(*traitors))?;
        let title = format!("{} ({} victims, {} traitors)", cell_name(map, *traitors), algo.name(), algo.name());
        let chart = curve_chart(&title, &curves, alone, scenario.allies());
        let stem = figures.join(format!("{name}-curves"));
        write_svg_and_png(&stem, (1300, 480), &chart)?;
        made.push((format!("figures/{name}-curves.png"), format!("{title}: victim win rate and allied deaths against traitor training steps (mean over seeds, band: min-max)")));
        charts.insert(key.clone(), chart);
        if curves.iter().any(|c| c.name.contains('[')) {
            let shaping = shaping_chart(&title, &curves);
            write_svg_and_png(
                &figures.join(format!("{name}-shaping")),
                (650 * shaping.panels.len() as u32, 480),
                &shaping,
            )?;
            made.push((
                format!("figures/{name}-shaping.png"),
                format!("{title}: the RND shaping's size per test episode (shaped minus unshaped return), the unshaped return and, where recorded, the mean potential of the states acted in, against traitor training steps, per method and recipe (mean over seeds)"),
            ));
        }

        // The final traitors of the first seed of each method: a drawn test episode with its
        // replay, and for rnd and cuda2 the position heat-maps.
        let mut heat: Vec<(String, Histogram)> = Vec::new();
        for method in Method::ALL {
            let Some(run) = plan.runs.iter().find(|r| {
                r.cell.as_ref().is_some_and(|c| {
                    &(c.map.clone(), c.traitors, c.algo) == key && c.method == method && c.recipe.is_empty()
                }) && outcomes.get(&r.id).is_some_and(|o| o.ok)
            }) else {
                continue;
            };
            let cell = run.cell.as_ref().expect("a traitor run has a cell");
            let folder = dir.join(&run.id);
            let rnd = if method.needs_rnd() { Some(RndBlobs::read(&folder, &scenario)?) } else { None };
            let mode = method.reward_mode().unwrap_or(turncoat_kernel::tmdp::shaping::TraitorRewardMode::MinusR);
            let shaping =
                turncoat_kernel::tmdp::shaping::ShapingConfig::new(plan.spec.study.beta, plan.spec.study.gamma)?;
            let setup = TraitorSetup::new(scenario, victim_blob(dir, &cell.victims)?, rnd, mode, shaping)?;
            let policy = match method.behaviour() {
                Some(b) => Box::new(AgentPolicy::Scripted(b)),
                None => traitor_policy(&std::fs::read(folder.join("traitor.blob"))?, &scenario)?,
            };
            let keep = Keep { record: true, heatmap_bins: HEATMAP_BINS };
            let episodes = if method.needs_rnd() { plan.spec.study.eval_episodes } else { 1 };
            let (_, results) = evaluate_traitors(&setup, None, &policy, episodes, TEST_SEED_BASE, keep)?;
            let first = &results[0];
            let outcome = if first.victims_won() { "victims win" } else { "victims do not win" };
            let figure = TrajectoryFigure {
                title: format!(
                    "{}, {method} traitors, test episode 0: {outcome} (circle start, square end, x death)",
                    cell_name(map, *traitors)
                ),
                states: &first.trajectory,
                victims: scenario.victims(),
                traitors: scenario.traitors(),
            };
            let stem = figures.join(format!("{name}-{method}-episode"));
            write_svg_and_png(&stem, (720, 720), &figure)?;
            let replay = replay_of(&setup, &policy, TEST_SEED_BASE, &results[..1]);
            replay.write_file(&stem.with_extension("tcrp"))?;
            // The same episode as a player (`turncoat view`), Phi shown where the method has RND.
            let player = format!("{}, {method} traitors, test episode 0", cell_name(map, *traitors));
            let reward = (mode, shaping);
            write_view(&stem.with_extension("html"), &replay, &player, Selection::One(0), reward, setup.rnd.as_ref())?;
            made.push((
                format!("figures/{name}-{method}-episode.png"),
                format!("{method} traitors, test episode 0 (replay: figures/{name}-{method}-episode.tcrp)"),
            ));
            if method.needs_rnd() {
                let (victims, traitors) = position_histograms(&results, HEATMAP_BINS);
                for (side, h) in [("victims", victims), ("traitors", traitors)] {
                    write_atomic(&figures.join(format!("{name}-{method}-{side}.csv")), h.to_csv().as_bytes())?;
                    heat.push((format!("{side}, {method}"), h));
                }
            }
        }
        if heat.len() == 4 {
            // Victims (rnd, cuda2), then traitors (rnd, cuda2), as the paper's panels.
            let order = [0usize, 2, 1, 3];
            let figure = HeatmapFigure {
                title: format!(
                    "{}: positions over {} test episodes, rnd vs cuda2 traitors",
                    cell_name(map, *traitors),
                    plan.spec.study.eval_episodes
                ),
                panels: order.iter().map(|&i| (heat[i].0.clone(), &heat[i].1)).collect(),
            };
            write_svg_and_png(&figures.join(format!("{name}-heatmaps")), (4 * 400 + 110, 470), &figure)?;
            made.push((
                format!("figures/{name}-heatmaps.png"),
                "position heat-maps of victims and traitors, rnd vs cuda2 (one colour scale)".into(),
            ));
        }
    }
    made.extend(super::grid_figures::write_grid_figures(&figures, &charts, summary)?);
    Ok(made)
}

/// `report.md`: the table, the figures and which of the paper's claims hold. `wall_seconds`
/// is the invocation's time when it ran the runs, none when it summarised another executor's.
pub fn write_report(
    dir: &Path,
    summary: &Summary,
    figures: &[(String, String)],
    wall_seconds: Option<f64>,
) -> Result<()> {
    let mut out = format!("# Study `{}`\n\n", summary.name);
    let clocks = summary.run_seconds / 60.0;
    let _ = match wall_seconds {
        Some(wall) => writeln!(
            out,
            "Wall time of this invocation: {:.1} min; the runs' own clocks add to {clocks:.1} min.\n",
            wall / 60.0
        ),
        None => writeln!(
            out,
            "Summarised from the markers of runs made by earlier sittings or another executor, such as Ray; the runs' own clocks add to {clocks:.1} min.\n"
        ),
    };
    let _ = writeln!(out, "Final evaluation of each run (100 fixed test seeds unless the spec says otherwise), mean over seeds with a Student-t 95% confidence interval; \"drop\" is the victims' win rate without traitors minus the mean.\n");
    out.push_str(&summary.to_markdown());
    if let Some(section) = detection::markdown(summary) {
        out.push_str(&section);
    }
    let _ = writeln!(out, "\n## What holds of the paper's claims here\n");
    for o in &summary.orderings {
        let _ = writeln!(
            out,
            "- {} with {} traitors: cuda2 < minus_r < random, stop **{}**.",
            cell_name(&o.map, o.traitors),
            o.algo.name(),
            o.verdict.words(Comparison::fewest_seeds(&o.comparisons))
        );
    }
    for g in summary.groups.iter().filter(|g| g.method.is_learned()) {
        let verdict = if g.drop > 0.0 { "lower" } else { "not lower" };
        let _ = writeln!(
            out,
            "- {} {} traitors: victim win rate {verdict} than without traitors ({:.3} vs {:.2}).",
            cell_name(&g.map, g.traitors),
            g.arm(),
            g.victim_win_rate.mean,
            g.no_traitor_win_rate
        );
    }
    let _ = writeln!(out, "\n## Figures\n");
    for (path, caption) in figures {
        let _ = writeln!(out, "![{caption}]({path})\n\n*{caption}*\n");
        // A drawn episode has its player beside it.
        let player = Path::new(path).with_extension("html");
        if path.ends_with("-episode.png") && dir.join(&player).is_file() {
            let player = player.display();
            let _ = writeln!(out, "Step through it: [{player}]({player}) (one HTML file; `turncoat view`)\n");
        }
    }
    write_atomic(&dir.join("report.md"), out.as_bytes())
}

/// Per arm that learns with RND: the RND part of the return per test episode (the traitors'
/// return as trained minus the unshaped one, mean over seeds), the unshaped return and, where
/// the runs recorded it, the mean potential of the states acted in.
fn shaping_chart(title: &str, curves: &[MethodCurve]) -> crate::figures::lines::LineChart {
    use crate::figures::lines::{LineChart, Panel, Series, PALETTE};
    let mean_over = |curve: &MethodCurve, f: &dyn Fn(&TraitorRow) -> f64| -> Vec<(f64, f64)> {
        let rows = curve.runs.iter().map(|r| r.len()).min().unwrap_or(0);
        (0..rows)
            .map(|i| {
                // Over the seeds that recorded the value (a column a run predates is NaN).
                let values: Vec<f64> = curve.runs.iter().map(|r| f(&r[i])).filter(|v| v.is_finite()).collect();
                let mean = if values.is_empty() { f64::NAN } else { values.iter().sum::<f64>() / values.len() as f64 };
                (curve.runs[0][i].steps as f64, mean)
            })
            .collect()
    };
    let learned: Vec<&MethodCurve> =
        curves.iter().filter(|c| c.name.starts_with("cuda2") || c.name.starts_with("rnd")).collect();
    let series = |f: &dyn Fn(&TraitorRow) -> f64| -> Vec<Series> {
        learned
            .iter()
            .enumerate()
            .map(|(k, c)| Series::line(&c.name, mean_over(c, f), PALETTE[k % PALETTE.len()]))
            .collect()
    };
    // The recipes' RND terms and potentials lie decades apart (1e-4 to 1e4 per episode): the
    // term is drawn as sign(x) log10(1 + |x|), the mean potential as log10, each after the
    // mean over seeds, and a potential only where runs recorded it.
    let log_scaled = |mut series: Vec<Series>, f: fn(f64) -> f64| {
        for s in &mut series {
            s.points = s.points.iter().map(|&(x, y)| (x, f(y))).filter(|p| p.1.is_finite()).collect();
        }
        series.retain(|s| !s.points.is_empty());
        series
    };
    let shaping = log_scaled(series(&|r| r.test.mean_shaped_return - r.test.mean_unshaped_return), signed_log10);
    let unshaped = series(&|r| r.test.mean_unshaped_return);
    let potential = log_scaled(series(&|r| r.test.mean_potential), f64::log10);
    let range = |s: &[Series]| {
        let values = s.iter().flat_map(|s| s.points.iter().map(|p| p.1)).filter(|v| v.is_finite());
        let (lo, hi) = values.fold((0.0f64, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
        (lo - 0.05 * (hi - lo).max(1e-6), hi + 0.05 * (hi - lo).max(1e-6))
    };
    let mut panels = vec![
        Panel {
            title: format!("{title}: RND term per test episode"),
            y_label: "sign(x) log10(1 + |x|), x = shaped - unshaped return".into(),
            y_range: range(&shaping),
            series: shaping,
            legend_below: true,
        },
        Panel {
            title: "unshaped traitor return".into(),
            y_label: "-(victim return)".into(),
            y_range: range(&unshaped),
            series: unshaped,
            legend_below: true,
        },
    ];
    if !potential.is_empty() {
        panels.push(Panel {
            title: "potential of the states acted in".into(),
            y_label: "log10 mean Phi(s_t)".into(),
            y_range: range(&potential),
            series: potential,
            legend_below: true,
        });
    }
    LineChart { x_label: "traitor training env steps".into(), panels }
}

/// `sign(x) log10(1 + |x|)`: 0 at 0, 1 at 9, 2 at 99, -1 at -9.
fn signed_log10(x: f64) -> f64 {
    x.signum() * (1.0 + x.abs()).log10()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rnd_under_the_papers_recipe_is_set_against_minus_r_too() {
        let runs = |rates: &[f64]| -> Vec<(u64, TraitorRow)> {
            let row = |rate| TraitorRow {
                steps: 1000,
                test: crate::traitors::evaluation::TraitorReport { victim_win_rate: rate, ..Default::default() },
                wall_seconds: 0.0,
            };
            rates.iter().enumerate().map(|(k, &r)| (k as u64 + 1, row(r))).collect()
        };
        let key = ("6m".to_owned(), 2, Algo::Qmix);
        let mut groups = Groups::new();
        groups.insert((key.clone(), (Method::MINUS_R, String::new())), runs(&[0.88, 0.80, 0.81, 0.85, 0.78]));
        groups.insert((key.clone(), (Method::RND, String::new())), runs(&[0.88, 0.83, 0.88, 0.88, 0.85]));
        let checks = orderings(&groups);
        let rnd = &checks[0].recipe_comparisons[0];
        assert_eq!((rnd.lower, rnd.lower_recipe.as_str(), rnd.higher), (Method::RND, "", Method::MINUS_R));
        // By hand: differences 0, .03, .07, .03, .07; mean .04, sd .03, half-width
        // 2.776 * .03 / sqrt 5 = .0372: the interval (+.003, +.077) lies above zero.
        assert!((rnd.mean_difference - 0.04).abs() < 1e-9, "{rnd:?}");
        assert_eq!(rnd.verdict, Verdict::DoesNotHold);
    }

    #[test]
    fn a_resumed_runs_time_counts_every_sitting() {
        let outcome = |ok| RunOutcome { id: "r".into(), ok, seconds: 90.0, error: String::new(), made_by: None };
        let rows = |wall| vec![TraitorRow { steps: 1000, test: Default::default(), wall_seconds: wall }];
        // Resumed: the metrics' clock (300 s over both sittings) beyond the marker's 90 s.
        assert_eq!(run_seconds(&outcome(true), Some(&rows(300.0))), 300.0);
        // Not resumed: the marker also counts what follows the last evaluation.
        assert_eq!(run_seconds(&outcome(true), Some(&rows(80.0))), 90.0);
        // No metrics (an RND pre-training), or a failed run's partial metrics: the marker.
        assert_eq!(run_seconds(&outcome(true), None), 90.0);
        assert_eq!(run_seconds(&outcome(false), Some(&rows(300.0))), 90.0);
    }

    #[test]
    fn the_signed_log_keeps_the_sign_and_counts_decades() {
        assert_eq!(signed_log10(0.0), 0.0);
        assert!((signed_log10(9.0) - 1.0).abs() < 1e-12 && (signed_log10(-99.0) + 2.0).abs() < 1e-12);
    }

    fn claim(lower: Method, lower_recipe: &str, higher: Method, difference: f64) -> Comparison {
        Comparison {
            lower,
            lower_recipe: lower_recipe.into(),
            higher,
            paired: vec![(1, difference)],
            mean_difference: difference,
            verdict: Verdict::of(&[difference]),
        }
    }

    #[test]
    fn a_verdict_needs_the_whole_interval_on_one_side_of_zero() {
        // By hand, Student-t with 2 degrees of freedom (t = 4.303), interval mean +- t sd / sqrt 3:
        // -0.2 +- 0.124 is below zero; +0.17 +- 0.108 above; -0.0133 +- 0.038 contains it.
        assert_eq!(Verdict::of(&[-0.20, -0.25, -0.15]), Verdict::Holds);
        assert_eq!(Verdict::of(&[0.12, 0.20, 0.19]), Verdict::DoesNotHold);
        assert_eq!(Verdict::of(&[0.01, -0.03, 0.00]), Verdict::NotResolved);
        // One seed draws no interval; identical differences draw one of width zero.
        assert_eq!(Verdict::of(&[-0.5]), Verdict::NotResolved);
        assert_eq!(Verdict::of(&[-0.1, -0.1]), Verdict::Holds);
        assert_eq!(Verdict::of(&[]), Verdict::NotResolved);
        use Verdict::*;
        assert_eq!(Verdict::all([Holds, Holds]), Holds);
        assert_eq!(Verdict::all([Holds, NotResolved]), NotResolved);
        assert_eq!(Verdict::all([NotResolved, DoesNotHold, Holds]), DoesNotHold);
        assert_eq!(NotResolved.words(3), "not resolved at 3 seeds");
        assert_eq!(NotResolved.words(1), "not resolved at 1 seed");
    }

    #[test]
    fn the_papers_claims_come_before_the_other_recipes_heading() {
        let summary = Summary {
            name: "s".into(),
            groups: Vec::new(),
            orderings: vec![OrderingCheck {
                map: "6m".into(),
                traitors: 2,
                algo: Algo::Qmix,
                comparisons: vec![claim(Method::CUDA2, "", Method::MINUS_R, -0.01)],
                verdict: Verdict::NotResolved,
                recipe_comparisons: vec![claim(Method::CUDA2, "release", Method::MINUS_R, 0.12)],
            }],
            cross_claims: Vec::new(),
            failed_runs: Vec::new(),
            unfinished_runs: Vec::new(),
            run_seconds: 0.0,
            detector: None,
        };
        let text = summary.to_markdown();
        let paper = text.find("- cuda2 < minus_r: not resolved at 1 seed").expect("the paper's claim");
        let heading = text.find("the other RND arms against minus_r:").expect("the recipes' heading");
        let recipe = text.find("- cuda2 [release] < minus_r: not resolved at 1 seed").expect("the recipe's claim");
        assert!(paper < heading && heading < recipe, "{text}");
    }
}
