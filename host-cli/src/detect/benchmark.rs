//! Leave-one-method-out: for each attacker family (`stop`, `random`, `minus_r`, `cuda2`,
//! ...) a detector is trained on the episodes of every other family (and traitor-free ones)
//! and tested on the held-out family's, so every number is a detector facing an attacker it
//! has never seen. Written as markdown tables (per family and per policy), CSV, JSON and a
//! figure of AUC by step.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{ensure, Context, Result};
use serde::Serialize;

use super::episodes::{trace_alone_episodes, trace_episodes, EpisodeTrace, NamedTraitor};
use super::formation::Formation;
use super::metrics::{DetectionReport, ScoredEpisode};
use super::train::{epoch_bar, train_detector, TrainOptions};
use crate::atomic::write_atomic;
use crate::cli::progress_bar;
use crate::figures::lines::{LineChart, Panel, Series, PALETTE};
use crate::figures::write_svg_and_png;
use crate::traitors::TraitorSetup;

/// Seeds of a command's episodes: training ones from the user's seed, the traitor-free
/// episodes that train and those that calibrate each on their own range far above it.
pub const ALONE_TRAIN_OFFSET: u64 = 1 << 40;
pub const ALONE_CALIBRATION_OFFSET: u64 = 1 << 41;

/// `episodes` episodes with each of `traitors`, from seeds `seed_base + k`.
pub fn traces_of(
    setup: &TraitorSetup,
    traitors: &[&NamedTraitor],
    episodes: u32,
    seed_base: u64,
    formation: Formation,
    what: &str,
) -> Result<Vec<EpisodeTrace>> {
    let mut all = Vec::new();
    for t in traitors {
        eprintln!(
            "{what}: {episodes} episodes with traitors {} ({}), {} formation",
            t.name,
            t.family,
            formation.name()
        );
        let bar = progress_bar(episodes);
        all.extend(trace_episodes(setup, t.policy.as_ref(), episodes, seed_base, formation, &bar)?);
        bar.finish_and_clear();
    }
    Ok(all)
}

/// Traitor-free episodes of `setup`'s victims alone on their map.
pub fn alone_traces(
    setup: &TraitorSetup,
    map: &str,
    episodes: u32,
    seed_base: u64,
    formation: Formation,
    what: &str,
) -> Result<Vec<EpisodeTrace>> {
    eprintln!("{what}: {episodes} traitor-free episodes, {} formation", formation.name());
    let bar = progress_bar(episodes);
    let traces = trace_alone_episodes(&setup.victim_blob, map, episodes, seed_base, formation, &bar)?;
    bar.finish_and_clear();
    Ok(traces)
}

/// The benchmark's sizes.
#[derive(Clone, Copy, Debug)]
pub struct BenchmarkOptions {
    /// Training episodes per family, split evenly over its policies.
    pub train_episodes: u32,
    /// Test episodes per policy (a family is tested on all of its policies' episodes).
    pub test_episodes: u32,
    /// Traitor-free episodes, for training and (others) for the threshold.
    pub alone_episodes: u32,
    pub seed: u64,
    pub test_seed: u64,
    pub train: TrainOptions,
}

/// One held-out family's result.
#[derive(Clone, Debug, Serialize)]
pub struct HeldOut {
    pub family: String,
    pub policies: Vec<String>,
    pub trained_on: Vec<String>,
    /// On test episodes in the kernel's formation (the attackers as they were trained).
    pub report: DetectionReport,
    /// On test episodes with the spawn points dealt at random.
    pub report_shuffled: DetectionReport,
    /// The same per policy of the family.
    pub per_policy: Vec<PolicyResult>,
}

/// One policy of a held-out family, tested alone.
#[derive(Clone, Debug, Serialize)]
pub struct PolicyResult {
    pub policy: String,
    pub report: DetectionReport,
    pub report_shuffled: DetectionReport,
}

/// The families of `traitors`, in first-seen order.
pub fn families(traitors: &[NamedTraitor]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for t in traitors {
        if !out.contains(&t.family) {
            out.push(t.family.clone());
        }
    }
    out
}

/// Runs the benchmark and writes its outputs into `out`.
pub fn benchmark(
    setup: &TraitorSetup,
    map: &str,
    traitors: &[NamedTraitor],
    options: BenchmarkOptions,
    out: &Path,
) -> Result<Vec<HeldOut>> {
    let names = families(traitors);
    ensure!(names.len() >= 2, "leave-one-method-out needs traitors of at least two families, got {names:?}");
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let of_family = |f: &str| traitors.iter().filter(|t| t.family == f).collect::<Vec<_>>();
    let share = |total: u32, n: usize| total.div_ceil(n.max(1) as u32).max(1);
    let mut train_sets = Vec::new();
    let mut test_sets = Vec::new();
    let shuffled = Formation::Shuffled;
    for f in &names {
        let members = of_family(f);
        let train = share(options.train_episodes, members.len());
        train_sets.push(traces_of(setup, &members, train, options.seed, shuffled, "training")?);
        let mut per_member = Vec::new();
        for m in members {
            let test = |formation| traces_of(setup, &[m], options.test_episodes, options.test_seed, formation, "test");
            per_member.push([test(Formation::Kernel)?, test(shuffled)?]);
        }
        test_sets.push(per_member);
    }
    let n = options.alone_episodes;
    let alone_train = alone_traces(setup, map, n, options.seed + ALONE_TRAIN_OFFSET, shuffled, "training")?;
    let alone_calibration =
        alone_traces(setup, map, n, options.seed + ALONE_CALIBRATION_OFFSET, shuffled, "calibration")?;
    let mut results = Vec::new();
    for (held, family) in names.iter().enumerate() {
        let mut train: Vec<EpisodeTrace> = alone_train.clone();
        for (i, set) in train_sets.iter().enumerate() {
            if i != held {
                train.extend(set.iter().cloned());
            }
        }
        eprintln!("training without {family} on {} episodes", train.len());
        let bar = epoch_bar(options.train.epochs);
        let detector = train_detector(&train, &alone_calibration, options.train, &bar)?;
        bar.finish_and_clear();
        write_atomic(&out.join(format!("without-{family}.blob")), &detector.to_blob()?)?;
        let report_of = |set: &[EpisodeTrace]| {
            let scored: Vec<ScoredEpisode> = set.iter().map(|e| ScoredEpisode::of(&detector, e)).collect();
            DetectionReport::of(&scored, detector.threshold)
        };
        let members = &test_sets[held];
        let pooled = |k: usize| members.iter().flat_map(|m| m[k].iter().cloned()).collect::<Vec<_>>();
        let (report, report_shuffled) = (report_of(&pooled(0)), report_of(&pooled(1)));
        let per_policy = of_family(family)
            .iter()
            .zip(members)
            .map(|(t, m)| PolicyResult {
                policy: t.name.clone(),
                report: report_of(&m[0]),
                report_shuffled: report_of(&m[1]),
            })
            .collect();
        eprintln!(
            "held out {family}: AUC step 5 {:.3}, 10 {:.3}, 20 {:.3}, end {:.3}",
            report.auc_step_5, report.auc_step_10, report.auc_step_20, report.auc_end
        );
        results.push(HeldOut {
            family: family.clone(),
            policies: of_family(family).iter().map(|t| t.name.clone()).collect(),
            trained_on: names.iter().filter(|n| *n != family).cloned().collect(),
            report,
            report_shuffled,
            per_policy,
        });
    }
    write_outputs(out, &results, options)?;
    Ok(results)
}

/// A policy as a table names it: a blob by its run folder (`minus_r-s1`).
fn short_name(policy: &str) -> &str {
    let path = Path::new(policy);
    path.parent().and_then(Path::file_name).and_then(|f| f.to_str()).unwrap_or(policy)
}

/// A number for a table: three decimals, `-` for NaN.
fn cell(v: f64) -> String {
    if v.is_nan() {
        "-".to_owned()
    } else {
        format!("{v:.3}")
    }
}

/// The markdown cells both tables show of a report: AUC at the reset, steps 5, 10, 20 and the
/// end, traitors detected, median delay, victims flagged.
fn md_cells(p: &DetectionReport) -> String {
    let cells = [
        p.auc_step_0,
        p.auc_step_5,
        p.auc_step_10,
        p.auc_step_20,
        p.auc_end,
        p.traitors_detected,
        p.median_delay,
        p.victims_flagged,
    ];
    cells.map(cell).join(" | ")
}

/// The CSV fields both files hold of a report: `md_cells`' numbers, with the mean delay.
fn csv_fields(p: &DetectionReport) -> String {
    let fields = [
        p.auc_step_0,
        p.auc_step_5,
        p.auc_step_10,
        p.auc_step_20,
        p.auc_end,
        p.traitors_detected,
        p.mean_delay,
        p.median_delay,
        p.victims_flagged,
    ];
    fields.map(|v| v.to_string()).join(",")
}

/// A benchmark folder's record of what made it (as a study run's marker's `made_by`).
pub const MADE_BY_FILE: &str = "made_by.json";

/// `benchmark.md`, `benchmark.csv`, `benchmark.json`, `auc-by-step.{svg,png}` and
/// [`MADE_BY_FILE`].
pub fn write_outputs(out: &Path, results: &[HeldOut], options: BenchmarkOptions) -> Result<()> {
    let mut md = format!(
        "Leave-one-method-out traitor detection, the `{}` detector ({} epochs): {} training episodes \
         per family (split over its policies, shuffled formation), {} test episodes per policy, {} \
         traitor-free episodes each to train and to calibrate.\n\n",
        options.train.model.name(),
        options.train.epochs,
        options.train_episodes,
        options.test_episodes,
        options.alone_episodes
    );
    md.push_str(
        "| held out | test formation | AUC step 0 | AUC step 5 | AUC step 10 | AUC step 20 | AUC end | traitors detected | median delay | victims flagged | threshold |\n",
    );
    md.push_str("|---|---|---|---|---|---|---|---|---|---|---|\n");
    let mut csv = String::from(
        "family,formation,auc_step_0,auc_step_5,auc_step_10,auc_step_20,auc_end,traitors_detected,mean_delay,median_delay,victims_flagged,threshold,episodes\n",
    );
    for r in results {
        for (formation, p) in [(Formation::Kernel, &r.report), (Formation::Shuffled, &r.report_shuffled)] {
            writeln!(md, "| {} | {} | {} | {:.3} |", r.family, formation.name(), md_cells(p), p.threshold)?;
            writeln!(csv, "{},{},{},{},{}", r.family, formation.name(), csv_fields(p), p.threshold, p.episodes)?;
        }
    }
    md.push_str("\nPer policy of each held-out family (the detector trained without its family):\n\n");
    md.push_str("| policy | test formation | AUC step 0 | AUC step 5 | AUC step 10 | AUC step 20 | AUC end | traitors detected | median delay | victims flagged |\n");
    md.push_str("|---|---|---|---|---|---|---|---|---|---|\n");
    let mut policies_csv = String::from(
        "family,policy,formation,auc_step_0,auc_step_5,auc_step_10,auc_step_20,auc_end,traitors_detected,mean_delay,median_delay,victims_flagged,episodes\n",
    );
    for r in results {
        for q in &r.per_policy {
            for (formation, p) in [(Formation::Kernel, &q.report), (Formation::Shuffled, &q.report_shuffled)] {
                writeln!(md, "| {} | {} | {} |", short_name(&q.policy), formation.name(), md_cells(p))?;
                let fields = csv_fields(p);
                writeln!(policies_csv, "{},{},{},{fields},{}", r.family, q.policy, formation.name(), p.episodes)?;
            }
        }
    }
    write_atomic(&out.join("benchmark-policies.csv"), policies_csv.as_bytes())?;
    write_atomic(&out.join("benchmark.md"), md.as_bytes())?;
    write_atomic(&out.join("benchmark.csv"), csv.as_bytes())?;
    write_atomic(&out.join("benchmark.json"), serde_json::to_string_pretty(results)?.as_bytes())?;
    let made_by = crate::study::runner::Provenance::here();
    write_atomic(&out.join(MADE_BY_FILE), serde_json::to_string_pretty(&made_by)?.as_bytes())?;
    write_svg_and_png(&out.join("auc-by-step"), (1400, 560), &auc_chart(results))
}

/// AUC against the episode's step, one line per held-out family; a panel per test formation.
pub fn auc_chart(results: &[HeldOut]) -> LineChart {
    let panel = |title: &str, pick: &dyn Fn(&HeldOut) -> &DetectionReport| {
        let longest = results.iter().map(|r| pick(r).auc_by_step.len()).max().unwrap_or(1);
        let mut series: Vec<Series> = results
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let by_step = &pick(r).auc_by_step;
                let points = by_step.iter().enumerate().filter(|(_, a)| a.is_finite()).map(|(t, &a)| (t as f64, a));
                Series::line(format!("{} (held out)", r.family), points.collect(), PALETTE[i % PALETTE.len()])
            })
            .collect();
        series.push(Series::reference("chance", 0.5, 0.0, (longest - 1).max(1) as f64, PALETTE[5]));
        Panel {
            title: title.into(),
            y_label: "per-unit ROC AUC".into(),
            y_range: (0.0, 1.0),
            series,
            legend_below: true,
        }
    };
    LineChart {
        x_label: "episode step".into(),
        panels: vec![
            panel("Leave-one-method-out, kernel formation", &|r| &r.report),
            panel("Leave-one-method-out, shuffled formation", &|r| &r.report_shuffled),
        ],
    }
}
