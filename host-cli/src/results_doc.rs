//! `docs/RESULTS.md`, the project's measured record, generated from the committed results
//! folder (`turncoat results-doc`): no number in it is copied by hand, so none can outlive
//! the data it came from.
//!
//! Every folder under the results root is one of three kinds, told by the file it holds:
//!
//! - a study (`plan.json`): its summary tables as `turncoat study --summarise-only --partial`
//!   writes them, how many of its runs have finished and which have not, its committed
//!   figures, and every finished run with the commit it was made at;
//! - a hardening (`harden.json`): its `report.md` when one is committed, else how far it is;
//! - a detector benchmark (`benchmark.md`): its table and figure.
//!
//! Other folders are searched for these, a few levels deep. The text depends on the results
//! folder and this build alone (a study's "victims alone" column is played again by this
//! build on the study's test seeds, as `--summarise-only` does): no clock, no absolute path,
//! folders in sorted order, so the same results give the same bytes. A run's marker records
//! the commit, version and machine that made it (`made_by`) and, in markers written since it
//! was recorded, the UTC day it finished; markers without `made_by` are counted as such.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Component, Path, PathBuf};

use anyhow::{bail, Context, Result};

use crate::detect::benchmark::MADE_BY_FILE;
use crate::harden::plan::{HardenPlan, HARDEN_PLAN_FILE};
use crate::study::detection::{self, StudyDetector};
use crate::study::plan::{Plan, PlannedRun, PLAN_FILE};
use crate::study::runner::{recorded_outcome, recorded_outcomes, Provenance, RunOutcome};

/// The command that regenerates the committed `docs/RESULTS.md` from `results/`.
pub const REGENERATE: &str = "cargo run --release -p turncoat-host -- results-doc";
/// The results folder the command reads by default.
pub const DEFAULT_RESULTS: &str = "results";
/// The file the command writes by default.
pub const DEFAULT_OUT: &str = "docs/RESULTS.md";
/// How deep below the results root a study, hardening or benchmark folder is looked for.
const SEARCH_DEPTH: usize = 3;

/// What a folder under the results root holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    Study,
    Benchmark,
    Hardening,
}

impl Kind {
    fn of(dir: &Path) -> Option<Self> {
        if dir.join(PLAN_FILE).is_file() {
            Some(Kind::Study)
        } else if dir.join(HARDEN_PLAN_FILE).is_file() {
            Some(Kind::Hardening)
        } else if dir.join("benchmark.md").is_file() {
            Some(Kind::Benchmark)
        } else {
            None
        }
    }
}

/// The markdown of the results doc to be written at `out` (its links relative to the file's
/// folder) from the results folder `results`.
pub fn for_file(results: &Path, out: &Path) -> Result<String> {
    let results_abs =
        results.canonicalize().with_context(|| format!("results folder {} cannot be read", results.display()))?;
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let parent_abs =
        parent.canonicalize().with_context(|| format!("the folder of {} does not exist", out.display()))?;
    generate(&results_abs, &relative_link(&parent_abs, &results_abs))
}

/// The path from folder `from` to `to` (both absolute) as a markdown link: `/`-separated,
/// `..` where it climbs.
pub fn relative_link(from: &Path, to: &Path) -> String {
    let from: Vec<Component> = from.components().collect();
    let to: Vec<Component> = to.components().collect();
    let common = from.iter().zip(&to).take_while(|(a, b)| a == b).count();
    let mut parts: Vec<String> = vec!["..".to_owned(); from.len() - common];
    parts.extend(to[common..].iter().map(|c| c.as_os_str().to_string_lossy().into_owned()));
    if parts.is_empty() {
        ".".to_owned()
    } else {
        parts.join("/")
    }
}

/// The results doc of the results folder `results`, whose folders it links to as `link`.
pub fn generate(results: &Path, link: &str) -> Result<String> {
    if !results.is_dir() {
        bail!("results folder {} does not exist", results.display());
    }
    let root = results.file_name().map_or_else(|| "results".to_owned(), |n| n.to_string_lossy().into_owned());
    let mut found = Vec::new();
    find_folders(results, &mut Vec::new(), &mut found)?;
    found.sort();
    let mut doc = Doc { out: String::new(), link: link.to_owned(), root, dir: results.to_owned() };
    doc.preamble();
    for (kind, title, empty) in [
        (Kind::Study, "Studies", "No study is committed."),
        (Kind::Benchmark, "Traitor detection benchmarks", "No detector benchmark is committed."),
        (Kind::Hardening, "Hardening", "No hardening is committed."),
    ] {
        let _ = writeln!(doc.out, "## {title}\n");
        let folders: Vec<&String> = found.iter().filter(|(k, _)| *k == kind).map(|(_, rel)| rel).collect();
        if folders.is_empty() {
            let _ = writeln!(doc.out, "{empty}\n");
        }
        for rel in folders {
            let dir = results.join(rel);
            match kind {
                Kind::Study => doc.study(&dir, rel),
                Kind::Benchmark => doc.benchmark(&dir, rel),
                Kind::Hardening => doc.hardening(&dir, rel),
            }
            .with_context(|| format!("{}/{rel}", doc.root))?;
        }
    }
    Ok(format!("{}\n", doc.out.trim_end()))
}

/// Every study, hardening and benchmark folder below `dir` (at `rel` under the root), as
/// `/`-joined paths relative to the root.
fn find_folders(dir: &Path, rel: &mut Vec<String>, found: &mut Vec<(Kind, String)>) -> Result<()> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    entries.sort();
    for path in entries {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if name.starts_with('.') {
            continue;
        }
        rel.push(name);
        match Kind::of(&path) {
            Some(kind) => found.push((kind, rel.join("/"))),
            None if rel.len() < SEARCH_DEPTH => find_folders(&path, rel, found)?,
            None => {}
        }
        rel.pop();
    }
    Ok(())
}

struct Doc {
    out: String,
    /// The results root as the doc links to it.
    link: String,
    /// The results root as the doc names it.
    root: String,
    /// The results root.
    dir: PathBuf,
}

impl Doc {
    fn link(&self, rel: &str) -> String {
        format!("{}/{rel}", self.link)
    }

    fn name(&self, rel: &str) -> String {
        format!("{}/{rel}", self.root)
    }

    fn preamble(&mut self) {
        let _ = writeln!(
            self.out,
            "# turncoat: measured results\n\n\
             <!-- Generated by `{REGENERATE}` from {root}/; do not edit. -->\n\n\
             Generated from the committed results in [{root}/]({link}/) by `{REGENERATE}`; do not \
             edit it by hand. After adding or changing anything under {root}/, run that command from \
             the repository's root and commit this file with the results: `host-cli/tests/results_doc.rs` fails while this file \
             is not what {root}/ generates.\n\n\
             Each study's tables are its summary as `turncoat study --resume {root}/<study> \
             --summarise-only --partial` writes it (for a study still running, over the runs \
             finished so far). Each run names the commit, version and machine that made it, as its \
             marker (`done.json`) records them, and the UTC day it finished where the marker records \
             one (markers written before the day was recorded have none). The \"victims alone\" \
             column is played by the generating build on the study's test seeds.\n\n\
             Measured records kept by hand, each table with its command, date and commit: the \
             victims' training in [host-cli/TRAINING.md](../host-cli/TRAINING.md) (the shipped \
             victims' win rates, every training run), the RND pre-training, the traitor runs and \
             studies measured before {root}/ existed in [host-cli/TRAITORS.md](../host-cli/TRAITORS.md), \
             speed in [PERFORMANCE.md](PERFORMANCE.md) and [VECTOR.md](VECTOR.md), the detector's \
             method in [DEFENCE.md](DEFENCE.md), the Ray executor in [RAY.md](RAY.md), the \
             Stable-Baselines3 example in [EXAMPLES.md](EXAMPLES.md).\n",
            root = self.root,
            link = self.link,
        );
    }

    /// A study folder: its summary, figures, runs and what is missing.
    fn study(&mut self, dir: &Path, rel: &str) -> Result<()> {
        let plan = Plan::read(dir)?;
        let (outcomes, unfinished) = recorded_outcomes(&plan, dir, true)?;
        let detector = StudyDetector::of(&plan, dir)?;
        let (runs, summary) = crate::study::summary_of(&plan, dir, &outcomes, unfinished.clone(), detector.as_ref())?;
        let seconds = crate::study::summary::seconds_by_run(&plan, &outcomes, &runs);
        let name = self.name(rel);
        let _ = writeln!(self.out, "### Study `{}`: [{name}]({})\n", plan.name, self.link(rel));
        let marked: Vec<(&PlannedRun, &RunOutcome)> =
            plan.runs.iter().filter_map(|r| outcomes.get(&r.id).map(|o| (r, o))).collect();
        self.progress(marked.len(), plan.runs.len(), &marked);
        let _ = writeln!(
            self.out,
            "Final evaluation of each run ({} fixed test episodes), mean over seeds with a Student-t 95% confidence interval; \"drop\" is the victims' win rate without traitors minus the mean.\n",
            plan.spec.study.eval_episodes
        );
        let _ = writeln!(self.out, "{}", summary.to_markdown().trim_end());
        if let Some(section) = detection::markdown(&summary) {
            // Its `##` heading under the study's `###`.
            let _ = writeln!(self.out, "{}", demote(&section, 2).trim_end());
        }
        self.out.push('\n');
        self.study_figures(dir, rel, unfinished.is_empty())?;
        self.runs_table(rel, &marked, &seconds);
        self.missing(&unfinished);
        Ok(())
    }

    /// "K of N runs finished", and the commits they were made at.
    fn progress(&mut self, marked: usize, total: usize, runs: &[(&PlannedRun, &RunOutcome)]) {
        let failed = runs.iter().filter(|(_, o)| !o.ok).count();
        let finished = marked - failed;
        let failed = if failed > 0 { format!(", {failed} failed") } else { String::new() };
        let state = if marked == total { "the whole plan" } else { "the rest have not been run" };
        let _ = writeln!(self.out, "{finished} of {total} runs finished{failed} ({state}).\n");
        let _ = writeln!(self.out, "{}\n", provenance_line(runs.iter().map(|(_, o)| o.made_by.as_ref())));
    }

    /// The figures committed in the study's `figures/` folder; `complete` when every run of the
    /// plan has a marker, so the figures can be drawn over the whole plan.
    fn study_figures(&mut self, dir: &Path, rel: &str, complete: bool) -> Result<()> {
        let name = self.name(rel);
        let figures = dir.join("figures");
        let mut pngs: Vec<String> = Vec::new();
        if figures.is_dir() {
            for entry in std::fs::read_dir(&figures).with_context(|| format!("cannot list {}", figures.display()))? {
                let file = entry?.file_name().to_string_lossy().into_owned();
                if file.ends_with(".png") {
                    pngs.push(file);
                }
            }
        }
        pngs.sort();
        if pngs.is_empty() {
            let _ = writeln!(
                self.out,
                "No study figures are committed: `turncoat study --resume {name} --summarise-only --partial` draws them into {name}/figures/.\n"
            );
        } else {
            let drawn = if complete {
                format!("drawn by `turncoat study --resume {name} --summarise-only`, over every run of the plan")
            } else {
                format!("drawn by `turncoat study --resume {name} --summarise-only --partial`, over the runs finished when it ran")
            };
            let _ = writeln!(
                self.out,
                "Figures committed in {name}/figures/ ({drawn}; the study's report below shows each with its caption):\n"
            );
            for png in pngs.iter().filter(|p| p.ends_with("-curves.png")) {
                let _ = writeln!(self.out, "![{png}]({})\n", self.link(&format!("{rel}/figures/{png}")));
            }
            let others: Vec<String> = pngs
                .iter()
                .filter(|p| !p.ends_with("-curves.png"))
                .map(|p| format!("[{p}]({})", self.link(&format!("{rel}/figures/{p}"))))
                .collect();
            if !others.is_empty() {
                let _ = writeln!(self.out, "Also: {}.\n", others.join(", "));
            }
        }
        if dir.join("report.md").is_file() {
            let _ = writeln!(
                self.out,
                "The study's own report: [{name}/report.md]({}).\n",
                self.link(&format!("{rel}/report.md"))
            );
        }
        Ok(())
    }

    /// Every run with a marker: its outcome, commit, own wall time and curve, then the runs'
    /// wall time summed. `seconds` holds a run's time over every sitting where known
    /// (`study::summary::seconds_by_run`); the others take their marker's.
    fn runs_table(&mut self, rel: &str, runs: &[(&PlannedRun, &RunOutcome)], seconds: &BTreeMap<String, f64>) {
        if runs.is_empty() {
            return;
        }
        let _ = writeln!(self.out, "| run | outcome | made at commit, day | minutes | curve |\n|---|---|---|---|---|");
        let mut total = 0.0;
        for (run, outcome) in runs {
            let commit = outcome.made_by.as_ref().map_or("not recorded".to_owned(), |p| match &p.date {
                Some(date) => format!("`{}`, {date}", p.commit),
                None => format!("`{}`", p.commit),
            });
            let result = if outcome.ok { "finished" } else { "failed" };
            let curve = format!("{rel}/{}/curve.png", run.id);
            let curve = if self.has(&curve) { format!("[curve]({})", self.link(&curve)) } else { String::new() };
            let run_seconds = seconds.get(&run.id).copied().unwrap_or(outcome.seconds);
            total += run_seconds;
            let _ = writeln!(self.out, "| {} | {result} | {commit} | {:.1} | {curve} |", run.id, run_seconds / 60.0);
        }
        let _ = writeln!(
            self.out,
            "\nRun time summed over these {}: {:.2} hours (a traitor run's from its metrics' wall clock, every \
             sitting of a resumed run included; the others' from their markers).\n",
            self::runs(runs.len()),
            total / 3600.0
        );
    }

    /// Whether the results root holds file `rel`.
    fn has(&self, rel: &str) -> bool {
        self.dir.join(rel).is_file()
    }

    /// The runs without a marker, by folder.
    fn missing(&mut self, unfinished: &[String]) {
        if unfinished.is_empty() {
            return;
        }
        let mut by_folder: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
        for id in unfinished {
            let (folder, run) = id.rsplit_once('/').unwrap_or(("", id));
            by_folder.entry(folder).or_default().push(run);
        }
        let _ = writeln!(self.out, "Not run yet ({}):\n", runs(unfinished.len()));
        for (folder, runs) in by_folder {
            let _ = writeln!(self.out, "- `{folder}/`: {}", runs.join(", "));
        }
        self.out.push('\n');
    }

    /// A detector benchmark folder: its figure and table.
    fn benchmark(&mut self, dir: &Path, rel: &str) -> Result<()> {
        let name = self.name(rel);
        let _ = writeln!(self.out, "### Detector benchmark: [{name}]({})\n", self.link(rel));
        let made_by = dir.join(MADE_BY_FILE);
        if made_by.is_file() {
            let text = std::fs::read_to_string(&made_by)?;
            let p: Provenance = serde_json::from_str(&text).with_context(|| made_by.display().to_string())?;
            let _ = writeln!(self.out, "{}\n", provenance_line(std::iter::once(Some(&p))));
        } else {
            let _ = writeln!(
                self.out,
                "Made by `turncoat detect benchmark`; the folder records no commit (no {MADE_BY_FILE}).\n"
            );
        }
        if dir.join("auc-by-step.png").is_file() {
            let _ = writeln!(
                self.out,
                "![detector AUC against episode step, {name}]({})\n",
                self.link(&format!("{rel}/auc-by-step.png"))
            );
        }
        let table = std::fs::read_to_string(dir.join("benchmark.md")).context("cannot read benchmark.md")?;
        let _ = writeln!(self.out, "{}\n", demote(&table, 3).trim_end());
        let files: Vec<String> = ["benchmark.json", "benchmark.csv", "benchmark-policies.csv"]
            .iter()
            .filter(|f| dir.join(f).is_file())
            .map(|f| format!("[{f}]({})", self.link(&format!("{rel}/{f}"))))
            .collect();
        if !files.is_empty() {
            let _ = writeln!(self.out, "The numbers as data: {}.\n", files.join(", "));
        }
        Ok(())
    }

    /// A hardening folder: its report when committed, how far it is otherwise.
    fn hardening(&mut self, dir: &Path, rel: &str) -> Result<()> {
        let plan = HardenPlan::read(dir)?;
        let name = self.name(rel);
        let _ = writeln!(self.out, "### Hardening: [{name}]({})\n", self.link(rel));
        let mut outcomes = Vec::new();
        let mut unfinished = Vec::new();
        for run in &plan.runs {
            match recorded_outcome(dir, run)? {
                Some(outcome) => outcomes.push((run, outcome)),
                None => unfinished.push(run.id.clone()),
            }
        }
        let marked: Vec<(&PlannedRun, &RunOutcome)> = outcomes.iter().map(|(r, o)| (*r, o)).collect();
        self.progress(marked.len(), plan.runs.len(), &marked);
        let report = dir.join("report.md");
        if report.is_file() {
            let text = std::fs::read_to_string(&report).context("cannot read report.md")?;
            let _ = writeln!(self.out, "Its report, [{name}/report.md]({}):\n", self.link(&format!("{rel}/report.md")));
            // Its `#` title under the folder's `###`.
            let _ = writeln!(self.out, "{}\n", demote(&text, 3).trim_end());
        } else {
            let _ = writeln!(
                self.out,
                "No report.md is committed yet (`turncoat harden --report-only` writes it from the finished runs).\n"
            );
        }
        // A hardening plan's runs have no grid cell (harden/plan.rs): their markers' seconds.
        self.runs_table(rel, &marked, &BTreeMap::new());
        self.missing(&unfinished);
        Ok(())
    }
}

/// The commits (with version and machine) a set of runs was made at, with how many runs each.
fn provenance_line<'a>(made_by: impl Iterator<Item = Option<&'a Provenance>>) -> String {
    let mut counts: BTreeMap<(&str, &str, &str), usize> = BTreeMap::new();
    let mut unrecorded = 0;
    for p in made_by {
        match p {
            Some(p) => *counts.entry((p.commit.as_str(), p.version.as_str(), p.machine.as_str())).or_default() += 1,
            None => unrecorded += 1,
        }
    }
    let mut parts: Vec<String> = counts
        .iter()
        .map(|((commit, version, machine), n)| {
            format!("commit `{commit}` (version {version}, on {machine}): {}", runs(*n))
        })
        .collect();
    if unrecorded > 0 {
        parts.push(format!("not recorded (a marker without `made_by`): {}", runs(unrecorded)));
    }
    if parts.is_empty() {
        return "No run has finished.".to_owned();
    }
    format!("Made at {}.", parts.join("; "))
}

/// `1 run`, `N runs`.
fn runs(n: usize) -> String {
    if n == 1 {
        "1 run".to_owned()
    } else {
        format!("{n} runs")
    }
}

/// `text` with every heading `levels` deeper, to sit under the doc's own headings.
fn demote(text: &str, levels: usize) -> String {
    let mut out = String::with_capacity(text.len() + 16);
    for line in text.lines() {
        if line.starts_with('#') {
            out.push_str(&"#".repeat(levels));
        }
        out.push_str(line);
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_climb_to_the_common_folder() {
        let link = |from: &str, to: &str| relative_link(Path::new(from), Path::new(to));
        assert_eq!(link("/repo/docs", "/repo/results"), "../results");
        assert_eq!(link("/repo", "/repo/results"), "results");
        assert_eq!(link("/repo/a/b", "/repo/results/x"), "../../results/x");
        assert_eq!(link("/repo/results", "/repo/results"), ".");
    }

    #[test]
    fn headings_go_deeper_and_nothing_else_moves() {
        assert_eq!(demote("# Title\ntext # not\n## Sub\n", 2), "### Title\ntext # not\n#### Sub\n");
    }

    #[test]
    fn provenance_counts_runs_per_commit_and_the_unrecorded() {
        let p = |c: &str| Provenance { commit: c.into(), version: "0.1.0".into(), machine: "m".into(), date: None };
        let (a, b) = (p("aaa"), p("bbb"));
        let line = provenance_line([Some(&b), None, Some(&a), Some(&b)].into_iter());
        assert_eq!(
            line,
            "Made at commit `aaa` (version 0.1.0, on m): 1 run; commit `bbb` (version 0.1.0, on m): 2 runs; not recorded (a marker without `made_by`): 1 run."
        );
    }
}
