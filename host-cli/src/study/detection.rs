//! A traitor detector's scores of a study's traitor runs (`detect = "D"` in `[study]`).
//!
//! Every finished traitor run's final traitors (the run's `traitor.blob`, which its last
//! evaluation played, or the script of `stop` and `random`) play `detect_episodes` episodes
//! against the run's victims, on the study's test seeds (episode `k` from
//! [`TEST_SEED_BASE`]` + k`, the seeds of every run's evaluations and of `turncoat detect
//! evaluate`), the allies in the kernel's formation (as the traitors were trained). The
//! detector scores every allied unit at every state, and the run gets the per-unit ROC AUC
//! at step 20 and at the end and its traitors' detection delay ([`DetectionReport`]); a
//! group of the summary gets their spread over its seeds.
//!
//! The episodes run over rayon in seed order and the scores are sequential per episode, so
//! the numbers do not depend on the thread count; nothing is stored in the run folders, so
//! `--summarise-only` computes the same numbers again from the committed runs.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Component, Path, PathBuf};

use anyhow::{Context, Result};
use indicatif::ProgressBar;
use serde::{Deserialize, Serialize};
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::Scenario;

use super::plan::{Cell, Plan};
use super::stats::Spread;
use super::summary::{cell_name, victim_blob, FinishedRuns, GroupRow, Summary};
use crate::detect::episodes::trace_episodes;
use crate::detect::formation::Formation;
use crate::detect::metrics::{DetectionReport, ScoredEpisode, REPORT_STEPS};
use crate::detect::Detector;
use crate::play::traitor_policy;
use crate::read_capped::{read_capped, BLOB_CAP};
use crate::traitors::evaluation::TEST_SEED_BASE;
use crate::traitors::setup::TraitorSetup;

/// Episodes the detector watches per traitor run when the spec does not say.
pub const DEFAULT_DETECT_EPISODES: u32 = 50;
/// Where the allies start in the detector's episodes.
const FORMATION: Formation = Formation::Kernel;

/// The study's detector and how it was applied (the summary's record of it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectorNote {
    /// As the spec names it.
    pub path: String,
    /// The detector's threshold (5% false positives on traitor-free episodes).
    pub threshold: f32,
    /// Episodes per traitor run, from seed `test_seed` on.
    pub episodes: u32,
    pub test_seed: u64,
    pub formation: String,
}

/// A summary group's detector scores over its seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroupDetection {
    /// Per-unit ROC AUC at step 20 and at the end of the episodes.
    pub auc_step_20: Spread,
    pub auc_end: Spread,
    /// The fraction of traitors whose score passed the threshold at some state.
    pub traitors_detected: Spread,
    /// The mean over seeds of each run's median detection delay (steps), over the runs with
    /// a detected traitor; none if no run had one.
    pub median_delay: Option<f64>,
}

/// The study's detector, read and checked (`None` when the spec names none).
pub struct StudyDetector {
    pub note: DetectorNote,
    pub detector: Detector,
}

impl StudyDetector {
    /// The detector `plan`'s spec names, resolved in study folder `dir`: an error naming the
    /// path when it cannot be read or is not a detector blob.
    pub fn of(plan: &Plan, dir: &Path) -> Result<Option<Self>> {
        let header = &plan.spec.study;
        let Some(path) = &header.detect else { return Ok(None) };
        let detector = Detector::read(&in_study_folder(dir, Path::new(path)))
            .with_context(|| format!("the study's detector (detect = {path:?})"))?;
        let note = DetectorNote {
            path: path.clone(),
            threshold: detector.threshold,
            episodes: header.detect_episodes.unwrap_or(DEFAULT_DETECT_EPISODES),
            test_seed: TEST_SEED_BASE,
            formation: FORMATION.name().to_owned(),
        };
        Ok(Some(Self { note, detector }))
    }

    /// The detector's report on the final traitors of the finished run of `cell`.
    pub fn score_run(&self, plan: &Plan, dir: &Path, cell: &Cell) -> Result<DetectionReport> {
        let run = plan.runs.iter().find(|r| r.cell.as_ref() == Some(cell)).context("a finished run is in the plan")?;
        let scenario = Scenario::from_map(&cell.map, usize::from(cell.traitors))?;
        let study = &plan.spec.study;
        // The reward is not read: the episodes only record what the units do.
        let shaping = ShapingConfig::new(study.beta, study.gamma)?;
        let setup =
            TraitorSetup::new(scenario, victim_blob(dir, &cell.victims)?, None, TraitorRewardMode::MinusR, shaping)?;
        let policy = match cell.method.behaviour() {
            Some(b) => Box::new(AgentPolicy::Scripted(b)),
            None => {
                let path = dir.join(&run.id).join("traitor.blob");
                let blob = read_capped(&path, BLOB_CAP, "traitor policy")?;
                traitor_policy(&blob, &scenario).with_context(|| path.display().to_string())?
            }
        };
        let hidden = ProgressBar::hidden();
        let traces = trace_episodes(&setup, policy.as_ref(), self.note.episodes, TEST_SEED_BASE, FORMATION, &hidden)
            .with_context(|| format!("the detector's episodes of {}", run.id))?;
        let scored: Vec<ScoredEpisode> = traces.iter().map(|t| ScoredEpisode::of(&self.detector, t)).collect();
        Ok(DetectionReport::of(&scored, self.detector.threshold))
    }

    /// Scores every run of `runs` and gives each group of `summary` its seeds' spread.
    pub fn add_scores(&self, summary: &mut Summary, plan: &Plan, dir: &Path, runs: &FinishedRuns) -> Result<()> {
        let mut reports: BTreeMap<&Cell, DetectionReport> = BTreeMap::new();
        for (cell, rows) in runs {
            // As the summary: a run without an evaluation has no row.
            if !rows.is_empty() {
                reports.insert(cell, self.score_run(plan, dir, cell)?);
            }
        }
        for group in &mut summary.groups {
            let of_group: Vec<&DetectionReport> =
                reports.iter().filter(|(c, _)| in_group(c, group)).map(|(_, r)| r).collect();
            group.detection = Some(GroupDetection::of(&of_group));
        }
        summary.detector = Some(self.note.clone());
        Ok(())
    }
}

/// `path` relative to study folder `dir`, with each `..` taking off the folder before it, so
/// that `../detector` names the study folder's neighbour before the folder exists.
fn in_study_folder(dir: &Path, path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for part in dir.join(path).components() {
        match part {
            Component::ParentDir if matches!(out.components().next_back(), Some(Component::Normal(_))) => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

/// Whether `cell`'s run is one of `group`'s seeds.
fn in_group(cell: &Cell, group: &GroupRow) -> bool {
    cell.map == group.map
        && cell.traitors == group.traitors
        && cell.algo == group.algo
        && cell.method == group.method
        && cell.recipe == group.recipe
        && group.seeds.contains(&cell.seed)
}

impl GroupDetection {
    /// The spread of `reports` (one per seed).
    pub fn of(reports: &[&DetectionReport]) -> Self {
        let spread =
            |pick: fn(&DetectionReport) -> f64| Spread::of(&reports.iter().map(|r| pick(r)).collect::<Vec<_>>());
        let delays: Vec<f64> = reports.iter().map(|r| r.median_delay).filter(|d| d.is_finite()).collect();
        Self {
            auc_step_20: spread(|r| r.auc_step_20),
            auc_end: spread(|r| r.auc_end),
            traitors_detected: spread(|r| r.traitors_detected),
            median_delay: (!delays.is_empty()).then(|| delays.iter().sum::<f64>() / delays.len() as f64),
        }
    }
}

/// The columns `summary.csv` gets when the study has a detector (after the others).
pub const CSV_COLUMNS: &str =
    "auc_step_20_mean,auc_step_20_sd,auc_end_mean,auc_end_sd,traitors_detected_mean,median_delay_mean";

/// A group's values of [`CSV_COLUMNS`] (NaN where there are none).
pub fn csv_fields(detection: Option<&GroupDetection>) -> String {
    let Some(d) = detection else { return CSV_COLUMNS.split(',').map(|_| "NaN").collect::<Vec<_>>().join(",") };
    let values = [
        d.auc_step_20.mean,
        d.auc_step_20.sd,
        d.auc_end.mean,
        d.auc_end.sd,
        d.traitors_detected.mean,
        d.median_delay.unwrap_or(f64::NAN),
    ];
    values.map(|v| format!("{v:.4}")).join(",")
}

/// The report's "Detector" section: the detector, then per scenario and arm the AUC at step
/// 20 and at the end (mean over seeds), the traitors detected and the median delay.
pub fn markdown(summary: &Summary) -> Option<String> {
    let note = summary.detector.as_ref()?;
    let mut out = String::from("\n## Detector\n\n");
    let _ = writeln!(
        out,
        "The detector `{}` (threshold {:.4}: 5% false positives on traitor-free episodes) watched {} episodes of each run's final traitors on the first of the study's test seeds (those of every evaluation), {} formation; per-unit ROC AUC at step {} and at the end, mean over seeds (± sd); the median detection delay is in steps, over runs with a detected traitor.\n",
        note.path, note.threshold, note.episodes, note.formation, REPORT_STEPS[2]
    );
    let _ = writeln!(
        out,
        "| scenario | victims + traitors | method | seeds | AUC step 20 | AUC end | traitors detected | median delay |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|");
    for g in &summary.groups {
        let Some(d) = &g.detection else { continue };
        let pm = |s: &Spread| if s.n > 1 { format!("{:.3} ± {:.3}", s.mean, s.sd) } else { format!("{:.3}", s.mean) };
        let delay = d.median_delay.map_or_else(|| "-".to_owned(), |v| format!("{v:.1}"));
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {:.2} | {delay} |",
            cell_name(&g.map, g.traitors),
            g.algo.name(),
            g.arm(),
            g.seeds.len(),
            pm(&d.auc_step_20),
            pm(&d.auc_end),
            d.traitors_detected.mean,
        );
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(auc_step_20: f64, auc_end: f64, median_delay: f64) -> DetectionReport {
        DetectionReport {
            episodes: 1,
            threshold: 0.5,
            auc_step_0: 0.5,
            auc_step_5: 0.5,
            auc_step_10: 0.5,
            auc_step_20,
            auc_end,
            auc_by_step: Vec::new(),
            traitors_detected: if median_delay.is_nan() { 0.0 } else { 1.0 },
            mean_delay: median_delay,
            median_delay,
            victims_flagged: 0.0,
        }
    }

    #[test]
    fn a_relative_detector_is_found_from_the_study_folder() {
        let at = |dir: &str, path: &str| in_study_folder(Path::new(dir), Path::new(path));
        assert_eq!(at("runs/study", "../detector"), Path::new("runs/detector"));
        assert_eq!(at("runs/study", "d/detector.blob"), Path::new("runs/study/d/detector.blob"));
        assert_eq!(at("study", "../../d"), Path::new("../d"));
        assert_eq!(at("/work/study", "/abs/d"), Path::new("/abs/d"));
        assert_eq!(at("../study", "../d"), Path::new("../d"));
    }

    #[test]
    fn a_group_averages_its_seeds_and_skips_runs_without_a_detection() {
        let (a, b, c) = (report(0.9, 1.0, 4.0), report(0.7, 0.8, f64::NAN), report(0.8, 0.9, 8.0));
        let g = GroupDetection::of(&[&a, &b, &c]);
        assert!((g.auc_step_20.mean - 0.8).abs() < 1e-12);
        assert!((g.auc_step_20.sd - 0.1).abs() < 1e-12);
        assert!((g.auc_end.mean - 0.9).abs() < 1e-12);
        assert!((g.traitors_detected.mean - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(g.median_delay, Some(6.0));
        assert_eq!(GroupDetection::of(&[&b]).median_delay, None);
        let fields = csv_fields(Some(&g));
        assert_eq!(fields.split(',').count(), CSV_COLUMNS.split(',').count());
        assert!(fields.starts_with("0.8000,0.1000,0.9000,0.1000,0.6667,6.0000"), "{fields}");
        assert_eq!(csv_fields(None).split(',').count(), CSV_COLUMNS.split(',').count());
    }
}
