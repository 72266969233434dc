//! `turncoat study` end to end on the tiny preset: it runs, a kill mid-way loses nothing
//! that had finished, the resumed study ends with the same rows, bad specs and folders are
//! refused before anything runs, and a failing run is reported while the others go on.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use turncoat_host::study::plan::{Plan, DONE_MARKER};
use turncoat_host::study::spec::StudySpec;
use turncoat_host::study::summary::Summary;

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_turncoat")
}

fn turncoat(args: &[&str]) -> Output {
    Command::new(exe()).args(args).output().expect("the binary runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("study-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn summary(dir: &Path) -> Summary {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn the_tiny_study_runs_and_a_killed_one_resumes_to_the_same_rows() {
    let whole = scratch("whole");
    let out = turncoat(&["study", "--preset", "tiny", "--out", whole.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for file in [
        "plan.json",
        "summary.csv",
        "summary.json",
        "summary.md",
        "report.md",
        "figures/6m-1-qmix-curves.png",
        "figures/6m-1-qmix-curves.svg",
        "figures/6m-1-qmix-stop-episode.tcrp",
        "figures/6m-1-qmix-cuda2-episode.html",
    ] {
        assert!(whole.join(file).is_file(), "no {file}");
    }
    let report = std::fs::read_to_string(whole.join("report.md")).unwrap();
    assert!(report.contains("](figures/6m-1-qmix-stop-episode.html)"), "the report links each player");
    let replay = turncoat(&["replay", whole.join("figures/6m-1-qmix-cuda2-episode.tcrp").to_str().unwrap()]);
    assert!(replay.status.success(), "{}", String::from_utf8_lossy(&replay.stderr));
    let full = summary(&whole);
    assert_eq!(full.groups.len(), 2, "{full:?}");
    assert!(full.failed_runs.is_empty());

    // Kill a second study (its whole process group) once its first run has finished.
    let killed = scratch("killed");
    let mut child = {
        use std::os::unix::process::CommandExt;
        Command::new(exe())
            .args(["study", "--preset", "tiny", "--out", killed.to_str().unwrap(), "--jobs", "1"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .process_group(0)
            .spawn()
            .unwrap()
    };
    let plan = Plan::of(&StudySpec::preset("tiny").unwrap()).unwrap();
    let started = Instant::now();
    while !plan.runs.iter().any(|r| Plan::is_done(&killed, r)) {
        assert!(started.elapsed() < Duration::from_secs(120), "no run finished");
        std::thread::sleep(Duration::from_millis(20));
    }
    let pid = child.id().to_string();
    let killed_ok = Command::new("kill").args(["-KILL", "--", &format!("-{pid}")]).status().unwrap();
    assert!(killed_ok.success());
    let _ = child.wait();
    let finished: Vec<(String, String)> = plan
        .runs
        .iter()
        .filter(|r| Plan::is_done(&killed, r))
        .map(|r| (r.id.clone(), std::fs::read_to_string(killed.join(&r.id).join(DONE_MARKER)).unwrap()))
        .collect();
    assert!(finished.len() < plan.runs.len(), "the study finished before the kill");

    let resumed = turncoat(&["study", "--resume", killed.to_str().unwrap()]);
    assert!(resumed.status.success(), "{}", String::from_utf8_lossy(&resumed.stderr));
    for (id, marker) in &finished {
        assert_eq!(&std::fs::read_to_string(killed.join(id).join(DONE_MARKER)).unwrap(), marker, "{id} was redone");
    }
    let after = summary(&killed);
    // The scripted run is deterministic and so is every learned one (same seeds, one thread
    // of collection per run): the rows agree.
    assert_eq!(after.groups.len(), full.groups.len());
    for (a, b) in after.groups.iter().zip(&full.groups) {
        assert_eq!((a.method, &a.seeds), (b.method, &b.seeds));
        if !a.method.is_learned() {
            assert_eq!(a, b);
        }
    }
}

#[test]
fn bad_specs_and_folders_are_refused_before_anything_runs() {
    let dir = scratch("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("spec.toml");
    std::fs::write(&spec, "[study]\nname = 'x'\nwhat = 1\n").unwrap();
    let out = turncoat(&["study", "--spec", spec.to_str().unwrap(), "--out", dir.join("o").to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown field"), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(!dir.join("o").exists());

    let out = turncoat(&["study", "--resume", dir.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("not a study folder"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let out = turncoat(&["study", "--preset", "nope"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("quick"));
}

#[test]
fn a_failing_run_is_reported_and_the_others_go_on() {
    let dir = scratch("failing");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("garbage.blob"), b"not a blob").unwrap();
    let text = "[study]\nname = 'failing'\neval_every = 1000\neval_episodes = 4\n\
        [[scenario]]\nmap = '6m'\ntraitors = 1\nvictim_algos = ['qmix']\nmethods = ['stop']\nseeds = [1]\n\
        [[scenario]]\nmap = '8m'\ntraitors = 1\nvictim_algos = ['qmix']\nmethods = ['stop']\nseeds = [1]\n\
        [victims]\nqmix-8m = 'garbage.blob'\n";
    let spec = dir.join("spec.toml");
    std::fs::write(&spec, text).unwrap();
    let out = turncoat(&["study", "--spec", spec.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
    assert!(!out.status.success(), "a study with a failed run exits non-zero");
    let s = summary(&dir);
    assert_eq!(s.failed_runs.len(), 1, "{s:?}");
    assert!(s.failed_runs[0].id.contains("8m"));
    assert!(s.groups.iter().any(|g| g.map == "6m"), "the 6m run went on");
    assert!(std::fs::read_to_string(dir.join("summary.md")).unwrap().contains("Failed runs"));

    // The same summary from the markers alone, and nothing runs again: `--resume` would
    // retry the failed run, `--summarise-only` leaves its log as it was.
    let failed_log = dir.join(&s.failed_runs[0].id).join("log.txt");
    let log_before = std::fs::read_to_string(&failed_log).unwrap();
    for file in ["summary.csv", "summary.json", "summary.md", "report.md"] {
        std::fs::remove_file(dir.join(file)).unwrap();
    }
    let out = turncoat(&["study", "--resume", dir.to_str().unwrap(), "--summarise-only"]);
    assert!(!out.status.success(), "the failed run still fails the study");
    assert_eq!(summary(&dir), s);
    assert!(std::fs::read_to_string(dir.join("report.md")).unwrap().contains("Summarised from the markers of runs"));
    assert_eq!(std::fs::read_to_string(&failed_log).unwrap(), log_before);

    // The finished run's marker says what made it: git's own HEAD and this machine's cores.
    let finished = dir.join("traitors/6m-1/qmix/stop-s1");
    let done: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(finished.join(DONE_MARKER)).unwrap()).unwrap();
    let made_by = &done["made_by"];
    let git = |args: &[&str]| {
        let out = Command::new("git").args(args).current_dir(env!("CARGO_MANIFEST_DIR")).output().ok()?;
        out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_owned())
    };
    if let Some(head) = git(&["rev-parse", "--short=12", "HEAD"]) {
        // Built from uncommitted code (build.rs's list of what the binary compiles), the
        // binary says so.
        let code = [
            "src",
            "build.rs",
            "Cargo.toml",
            "../kernel/src",
            "../kernel/Cargo.toml",
            "../Cargo.toml",
            "../Cargo.lock",
        ];
        let edited = git(&[&["status", "--porcelain", "--"][..], &code[..]].concat()).is_some_and(|s| !s.is_empty());
        let expected = if edited { format!("{head}+edits") } else { head };
        assert_eq!(made_by["commit"], expected, "{done}");
    }
    let cores = std::thread::available_parallelism().unwrap().get();
    assert!(made_by["machine"].as_str().unwrap().ends_with(&format!("{cores} cores")), "{done}");
    assert_eq!(made_by["version"], env!("CARGO_PKG_VERSION"));

    // A run without a marker: refused, unless the summary is asked to be partial.
    std::fs::remove_file(finished.join(DONE_MARKER)).unwrap();
    let out = turncoat(&["study", "--resume", dir.to_str().unwrap(), "--summarise-only"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("1 of 2 runs") && err.contains("--partial"), "{err}");
    let out = turncoat(&["study", "--resume", dir.to_str().unwrap(), "--summarise-only", "--partial"]);
    assert!(!out.status.success(), "the failed run still fails the study");
    let partial = summary(&dir);
    assert_eq!(partial.unfinished_runs, vec!["traitors/6m-1/qmix/stop-s1".to_owned()]);
    assert!(partial.groups.iter().all(|g| g.map != "6m"), "{partial:?}");
    assert!(std::fs::read_to_string(dir.join("summary.md")).unwrap().contains("Partial summary: 1 runs"));
    let out = turncoat(&["study", "--resume", dir.to_str().unwrap(), "--partial"]);
    assert!(!out.status.success(), "--partial belongs to --summarise-only");
}

#[test]
fn summarise_only_refuses_a_study_with_unfinished_runs() {
    let dir = scratch("unfinished");
    let out = turncoat(&["study", "--preset", "tiny", "--plan-only", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let plan = Plan::read(&dir).unwrap();
    let out = turncoat(&["study", "--resume", dir.to_str().unwrap(), "--summarise-only"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&format!("{} of {} runs", plan.runs.len(), plan.runs.len())), "{err}");
    assert!(err.contains(&plan.runs[0].id), "{err}");
    assert!(!dir.join("summary.csv").exists());
    assert!(plan.runs.iter().all(|r| !dir.join(&r.id).exists()), "a run was started");

    let elsewhere = scratch("unfinished-elsewhere");
    let out = turncoat(&["study", "--preset", "tiny", "--summarise-only", "--out", elsewhere.to_str().unwrap()]);
    assert!(!out.status.success(), "--summarise-only needs --resume");
    assert!(String::from_utf8_lossy(&out.stderr).contains("--resume DIR"), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(!elsewhere.exists(), "a plan was written");
}

#[test]
fn plan_only_writes_every_run_with_its_command_and_dependencies() {
    let dir = scratch("plan");
    let out = turncoat(&["study", "--preset", "paper", "--plan-only", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let plan = Plan::read(&dir).unwrap();
    // Traitor runs: (6+1)m with 3 algorithms x (3 learned x 5 seeds + 2 scripted... ) etc.
    let traitors = plan.runs.iter().filter(|r| r.cell.is_some()).count();
    // Per scenario x algorithm: 5 seeds per learned method, 1 run per scripted one.
    let expected = 3 * (2 * 5 + 2) + 4 * (2 * 5 + 2) + (3 * 5 + 2);
    assert_eq!(traitors, expected);
    for run in &plan.runs {
        for dep in &run.deps {
            let at = plan.runs.iter().position(|r| &r.id == dep).unwrap();
            assert!(
                at < plan.runs.iter().position(|r| r.id == run.id).unwrap(),
                "{} before its dependency {dep}",
                run.id
            );
        }
    }
    // Every victim the grid needs is shipped or trained first, never both.
    for name in ["vdn-6m", "mappo-6m", "qmix-6m", "qmix-8m"] {
        let trained = plan.runs.iter().any(|r| r.id == format!("victims/{name}"));
        assert_ne!(trained, turncoat_host::shipped::shipped_victim(name).is_some(), "{name}");
    }
}

#[test]
fn executor_ray_writes_the_plan_and_hands_it_to_the_python_module() {
    let dir = scratch("ray-executor");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("study");
    let calls = dir.join("calls.txt");
    // A stand-in interpreter: records its arguments, and fails when asked to.
    let python = dir.join("python");
    std::fs::write(
        &python,
        format!("#!/bin/sh\nfor a in \"$@\"; do echo \"$a\" >> {}; done\nexit ${{FAKE_STATUS:-0}}\n", calls.display()),
    )
    .unwrap();
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&python, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    let run = |status: &str| {
        Command::new(exe())
            .args(["study", "--preset", "tiny", "--out", out.to_str().unwrap(), "--executor", "ray"])
            .args(["--ray-address", "local"])
            .env("TURNCOAT_PYTHON", &python)
            .env("FAKE_STATUS", status)
            .output()
            .unwrap()
    };
    let done = run("0");
    assert!(done.status.success(), "{}", String::from_utf8_lossy(&done.stderr));
    let args: Vec<String> = std::fs::read_to_string(&calls).unwrap().lines().map(str::to_owned).collect();
    let expected = ["-m", "turncoat.ray_study", out.to_str().unwrap(), "--address", "local", "--turncoat", exe()];
    assert_eq!(args, expected);
    let plan = Plan::read(&out).unwrap();
    assert_eq!(plan, Plan::of(&StudySpec::preset("tiny").unwrap()).unwrap());
    assert!(plan.runs.iter().all(|r| !out.join(&r.id).exists()), "a run was started here");

    let failed = run("3");
    assert!(!failed.status.success(), "the executor's failure is the study's");
    assert!(String::from_utf8_lossy(&failed.stderr).contains("Ray executor ended"));
}

#[test]
fn a_grid_over_maps_traitors_and_algorithms_draws_the_papers_cross_cell_figures() {
    let dir = scratch("grid-figures");
    std::fs::create_dir_all(&dir).unwrap();
    // Scripted traitors only: the figures need finished runs, not learned ones.
    let text = "[study]\nname = 'grid'\neval_every = 1000\neval_episodes = 4\n\
        [[scenario]]\nmap = '6m'\ntraitors = 1\nvictim_algos = ['qmix', 'vdn']\nmethods = ['stop', 'random']\nseeds = [1, 2]\nsteps = 1000\n\
        [[scenario]]\nmap = '6m'\ntraitors = 2\nvictim_algos = ['qmix']\nmethods = ['stop', 'random']\nseeds = [1, 2]\nsteps = 1000\n\
        [[scenario]]\nmap = '8m'\ntraitors = 1\nvictim_algos = ['qmix']\nmethods = ['stop', 'random']\nseeds = [1, 2]\nsteps = 1000\n";
    let spec = dir.join("spec.toml");
    std::fs::write(&spec, text).unwrap();
    let out = turncoat(&["study", "--spec", spec.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    // Fig. 3: (6+1)m with qmix and vdn victims; Figs. 4-5: one traitor on 6m and on 8m; the
    // final values against N for qmix (N = 1, 2), not for vdn (N = 1 only); no maps figure
    // for two traitors (6m only).
    for (figure, drawn) in [
        ("figures/6m-1-algorithms", true),
        ("figures/6m-2-algorithms", false),
        ("figures/traitors-1-qmix-maps", true),
        ("figures/traitors-2-qmix-maps", false),
        ("figures/by-traitors-qmix", true),
        ("figures/by-traitors-vdn", false),
    ] {
        for ext in ["png", "svg"] {
            assert_eq!(dir.join(format!("{figure}.{ext}")).exists(), drawn, "{figure}.{ext}");
        }
        assert_eq!(report.contains(&format!("]({figure}.png)")), drawn, "{figure} in report.md");
    }
    // The claims across cells are tested and written: more traitors, and 6m against 8m.
    let md = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    for claim in
        ["- qmix stop: (6+2)m-vs-6m < (6+1)m-vs-6m: ", "- qmix random: drop on (8+1)m-vs-8m > drop on (6+1)m-vs-6m: "]
    {
        assert!(md.contains(claim), "{claim} in {md}");
    }
    // The final values' figure has a panel per map and value, and one legend entry per method.
    let svg = std::fs::read_to_string(dir.join("figures/by-traitors-qmix.svg")).unwrap();
    for title in ["6m, qmix victims: final victim win rate", "8m, qmix victims: final allied deaths"] {
        assert!(svg.contains(title), "{title}");
    }
}
