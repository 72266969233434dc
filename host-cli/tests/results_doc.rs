//! docs/RESULTS.md is what the committed results/ generate, and the generator reports what a
//! results folder holds: a partial study's finished runs, its missing cells and commits, a
//! detector benchmark's table, a hardening with or without its report.

use std::path::{Path, PathBuf};
use std::process::Command;

use turncoat_host::harden::plan::{HardenPlan, HardenSpec};
use turncoat_host::results_doc::{for_file, generate, REGENERATE};
use turncoat_host::study::plan::Plan;
use turncoat_host::study::spec::StudySpec;
use turncoat_host::train::contract::Algo;
use turncoat_host::traitors::Method;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn the_committed_results_doc_is_what_the_committed_results_generate() {
    let out = repo().join("docs/RESULTS.md");
    let generated = for_file(&repo().join("results"), &out).unwrap();
    let committed = std::fs::read_to_string(&out).unwrap_or_default();
    if generated != committed {
        let line = generated.lines().zip(committed.lines()).position(|(a, b)| a != b);
        let at = line.map_or_else(
            || format!("the lengths differ ({} and {} lines)", generated.lines().count(), committed.lines().count()),
            |i| format!("first difference at line {}: {:?}", i + 1, generated.lines().nth(i).unwrap_or("")),
        );
        panic!(
            "docs/RESULTS.md is not what results/ generates ({at}); regenerate it from the repository's root with `{REGENERATE}` and commit it"
        );
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("results-doc-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

fn done(id: &str, commit: Option<&str>) -> String {
    let made_by = commit.map_or(String::new(), |c| {
        format!(r#", "made_by": {{"commit": "{c}", "version": "0.1.0", "machine": "test box, 2 cores", "date": "2026-12-24"}}"#)
    });
    format!(r#"{{"id": "{id}", "ok": true, "seconds": 90.0, "error": ""{made_by}}}"#)
}

const METRICS_HEADER: &str = "steps,victim_win_rate,allied_deaths,victim_deaths,traitor_deaths,enemy_deaths,mean_steps,traitor_return_unshaped,traitor_return_shaped,test_episodes,wall_seconds\n";

/// A results folder: a study of three traitor runs of which two finished (one with its
/// commit, one without, one with a curve), a detector benchmark, and a hardening without a
/// report.
fn results_fixture(name: &str) -> PathBuf {
    let root = scratch(name).join("results");
    let spec = "[study]\nname = 'fixture'\neval_episodes = 10\n[[scenario]]\nmap = '6m'\ntraitors = 2\nvictim_algos = ['qmix']\nmethods = ['minus_r']\nseeds = [1, 2, 3]\nsteps = 1000\n";
    let plan = Plan::of(&StudySpec::parse(spec).unwrap()).unwrap();
    assert_eq!(plan.runs.len(), 3, "{:?}", plan.runs.iter().map(|r| &r.id).collect::<Vec<_>>());
    let study = root.join("study");
    write(&study.join("plan.json"), &serde_json::to_string_pretty(&plan).unwrap());
    // Final evaluations 0.70 and 0.80 (mean 0.750), allied deaths 4.0 and 5.0 (mean 4.500).
    // Seed 2 was resumed: its metrics' wall clock (300 s over both sittings) exceeds its
    // marker's last sitting (90 s).
    for (seed, commit, win, deaths, wall) in
        [(1, Some("0123abcd"), "0.7000", "4.0000", "1.0"), (2, None, "0.8000", "5.0000", "300.0")]
    {
        let id = format!("traitors/6m-2/qmix/minus_r-s{seed}");
        let run = study.join(&id);
        write(&run.join("done.json"), &done(&id, commit));
        let metrics = format!(
            "{METRICS_HEADER}0,0.9000,3.0000,3.0000,0.0000,6.0000,30.0,-19.0,-19.0,10,0.0\n1000,{win},{deaths},4.0000,0.0000,6.0000,30.0,-19.0,-19.0,10,{wall}\n"
        );
        write(&run.join("metrics.csv"), &metrics);
    }
    write(&study.join("traitors/6m-2/qmix/minus_r-s1/curve.png"), "png");

    let bench = root.join("detect/seed-1");
    write(&bench.join("benchmark.md"), "A benchmark.\n\n| held out | AUC end |\n|---|---|\n| stop | 0.900 |\n");
    write(&bench.join("made_by.json"), r#"{"commit": "feedbeef", "version": "0.1.0", "machine": "test box, 2 cores"}"#);

    let harden = HardenSpec {
        victims: "qmix-6m".into(),
        map: "6m".into(),
        traitors: 2,
        algo: Algo::Qmix,
        rounds: 1,
        seeds: vec![1],
        methods: vec![Method::MINUS_R],
        victim_steps: 1000,
        traitor_steps: 1000,
        rnd_steps: 1000,
        eval_every: 500,
        eval_episodes: 10,
        epsilon_start: 0.05,
    };
    HardenPlan::of(&harden).unwrap().write(&root.join("harden/h")).unwrap();
    root
}

#[test]
fn a_partial_study_shows_its_finished_runs_commits_and_missing_cells() {
    let root = results_fixture("partial");
    let doc = generate(&root, "../results").unwrap();
    assert!(doc.starts_with("# turncoat: measured results\n"), "{doc}");
    assert!(doc.contains(REGENERATE), "the regenerate command is named");
    assert!(doc.contains("2 of 3 runs finished (the rest have not been run)."), "{doc}");
    // The summary row of the two finished seeds, as computed by hand above.
    assert!(doc.contains("| (6+2)m-vs-6m | qmix | minus_r | 2 | 0.750 ± "), "{doc}");
    assert!(doc.contains("| 4.500 ± "), "{doc}");
    assert!(
        doc.contains("commit `0123abcd` (version 0.1.0, on test box, 2 cores): 1 run; not recorded (a marker without `made_by`): 1 run."),
        "{doc}"
    );
    assert!(doc.contains("| traitors/6m-2/qmix/minus_r-s1 | finished | `0123abcd`, 2026-12-24 | 1.5 | [curve](../results/study/traitors/6m-2/qmix/minus_r-s1/curve.png) |"), "{doc}");
    assert!(doc.contains("| traitors/6m-2/qmix/minus_r-s2 | finished | not recorded | 5.0 |  |"), "{doc}");
    // 90 s + 300 s = 0.108 hours.
    assert!(doc.contains("Run time summed over these 2 runs: 0.11 hours"), "{doc}");
    assert!(doc.contains("Not run yet (1 run):\n\n- `traitors/6m-2/qmix/`: minus_r-s3\n"), "{doc}");
    assert!(doc.contains("No study figures are committed"), "{doc}");

    assert!(doc.contains("### Detector benchmark: [results/detect/seed-1](../results/detect/seed-1)"), "{doc}");
    assert!(doc.contains("commit `feedbeef`"), "{doc}");
    assert!(doc.contains("| stop | 0.900 |"), "{doc}");

    assert!(doc.contains("### Hardening: [results/harden/h](../results/harden/h)"), "{doc}");
    let hardening_runs = HardenPlan::read(&root.join("harden/h")).unwrap().runs.len();
    assert!(doc.contains(&format!("0 of {hardening_runs} runs finished")), "{doc}");
    assert!(doc.contains("No report.md is committed yet"), "{doc}");

    // No absolute path, and the same bytes again.
    assert!(!doc.contains(root.to_str().unwrap()), "{doc}");
    assert_eq!(doc, generate(&root, "../results").unwrap());
}

#[test]
fn a_hardening_report_is_inlined_under_the_folder_heading() {
    let root = results_fixture("report");
    write(&root.join("harden/h/report.md"), "# Hardening h\n\nThe honest test.\n\n## Seed 1\n\n| a |\n");
    let doc = generate(&root, "../results").unwrap();
    assert!(doc.contains("\n#### Hardening h\n\nThe honest test.\n\n##### Seed 1\n\n| a |\n"), "{doc}");
    assert!(!doc.contains("No report.md"), "{doc}");
}

#[test]
fn an_empty_results_folder_says_so_and_a_missing_one_is_refused() {
    let root = scratch("empty").join("results");
    std::fs::create_dir_all(&root).unwrap();
    let doc = generate(&root, "../results").unwrap();
    for line in ["No study is committed.", "No detector benchmark is committed.", "No hardening is committed."] {
        assert!(doc.contains(line), "{doc}");
    }
    let err = generate(&root.join("absent"), "../results").unwrap_err();
    assert!(format!("{err:#}").contains("does not exist"), "{err:#}");
}

#[test]
fn the_command_writes_the_doc_and_check_refuses_a_stale_one() {
    let root = results_fixture("cli");
    let docs = root.parent().unwrap().join("docs");
    std::fs::create_dir_all(&docs).unwrap();
    let out = docs.join("RESULTS.md");
    let run = |check: bool| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_turncoat"));
        cmd.args(["results-doc", "--results"]).arg(&root).arg("--out").arg(&out);
        if check {
            cmd.arg("--check");
        }
        cmd.output().unwrap()
    };
    let missing = run(true);
    assert!(!missing.status.success());
    let stderr = String::from_utf8_lossy(&missing.stderr);
    assert!(stderr.contains("is not what") && stderr.contains("regenerate it with"), "{stderr}");

    let written = run(false);
    assert!(written.status.success(), "{}", String::from_utf8_lossy(&written.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    // Links from docs/ climb to the results folder beside it.
    assert!(text.contains("](../results/study)"), "{text}");
    assert!(run(true).status.success());

    std::fs::write(&out, text.replace("2 of 3 runs", "3 of 3 runs")).unwrap();
    assert!(!run(true).status.success(), "an edited doc is stale");
}
