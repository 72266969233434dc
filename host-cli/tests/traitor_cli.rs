//! `pretrain-rnd`, `train-traitors` and `evaluate` from the outside: bad input stops before
//! any work with an error naming the flag or file and writes nothing; a recorded evaluation
//! replays bit for bit; heat-maps are written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use turncoat_host::fixture::attack_lowest_victim_blob;
use turncoat_kernel::Scenario;

fn turncoat(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_turncoat")).args(args).output().expect("the binary runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("traitor-cli-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn victim_file(dir: &Path, map: &str) -> String {
    let path = dir.join(format!("victim-{map}.blob"));
    std::fs::write(&path, attack_lowest_victim_blob(&Scenario::from_map(map, 0).unwrap())).unwrap();
    path.to_str().unwrap().to_owned()
}

fn fails_with(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected a failure, stdout: {}", String::from_utf8_lossy(&out.stdout));
    assert!(err.contains(needle), "stderr lacks {needle:?}:\n{err}");
}

#[test]
fn bad_traitor_input_is_refused_before_any_work() {
    let dir = scratch("bad");
    let v6 = victim_file(&dir, "6m");
    let v8 = victim_file(&dir, "8m");
    let out_dir = dir.join("run");
    let out = out_dir.to_str().unwrap();
    let base = ["train-traitors", "--map", "6m", "--out", out, "--steps", "1000"];
    let run = |extra: &[&str]| turncoat(&[&base[..], extra].concat());

    fails_with(&run(&["--victim-policy", &v6, "--method", "minus_r", "--traitors", "0"]), "--traitors");
    fails_with(&run(&["--victim-policy", &v8, "--method", "minus_r"]), "victim-8m.blob");
    fails_with(&run(&["--victim-policy", &v6, "--method", "cuda2"]), "--rnd");
    fails_with(&run(&["--victim-policy", &v6, "--method", "rnd", "--rnd", dir.to_str().unwrap()]), "rnd-target.blob");
    let truncated = dir.join("truncated.blob");
    let bytes = std::fs::read(&v6).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 3]).unwrap();
    fails_with(&run(&["--victim-policy", truncated.to_str().unwrap(), "--method", "minus_r"]), "truncated.blob");
    fails_with(&run(&["--victim-policy", &v6, "--method", "minus_r", "--beta=-1"]), "--beta");
    fails_with(
        &run(&["--victim-policy", &v6, "--algo", "mappo", "--method", "minus_r", "--entropy-coef=-0.1"]),
        "finite number >= 0",
    );
    fails_with(
        &run(&["--victim-policy", &v6, "--algo", "mappo", "--method", "minus_r", "--entropy-coef=inf"]),
        "--entropy-coef",
    );
    assert!(!out_dir.exists(), "a refused run wrote {}", out_dir.display());

    // RND blobs of another victim count.
    let rnd8 = dir.join("rnd8");
    let ok = turncoat(&[
        "pretrain-rnd",
        "--victim-policy",
        &v8,
        "--map",
        "8m",
        "--steps",
        "300",
        "--out",
        rnd8.to_str().unwrap(),
    ]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    fails_with(&run(&["--victim-policy", &v6, "--method", "cuda2", "--rnd", rnd8.to_str().unwrap()]), "RND");
    assert!(!out_dir.exists());

    // A corrupted checkpoint is refused on resume.
    let good = dir.join("good");
    let g = good.to_str().unwrap();
    let ok = turncoat(&[
        "train-traitors",
        "--victim-policy",
        &v6,
        "--method",
        "minus_r",
        "--steps",
        "400",
        "--eval-every",
        "200",
        "--eval-episodes",
        "2",
        "--out",
        g,
    ]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    std::fs::write(good.join("checkpoint.json"), b"{ not json").unwrap();
    let resumed =
        turncoat(&["train-traitors", "--victim-policy", &v6, "--method", "minus_r", "--steps", "800", "--resume", g]);
    fails_with(&resumed, "checkpoint");
}

#[test]
fn evaluate_prints_the_metrics_records_a_replay_and_draws_heatmaps() {
    let dir = scratch("evaluate");
    let v6 = victim_file(&dir, "6m");
    let record = dir.join("stop.tcrp");
    let heat = dir.join("heat");
    let out = turncoat(&[
        "evaluate",
        "--victim-policy",
        &v6,
        "--map",
        "6m",
        "--traitors",
        "2",
        "--traitor-policy",
        "stop",
        "--episodes",
        "4",
        "--record",
        record.to_str().unwrap(),
        "--heatmap",
        heat.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    for metric in ["victim win rate", "allied deaths", "traitor deaths", "enemy deaths", "episode length"] {
        assert!(text.contains(metric), "no {metric} in\n{text}");
    }
    for file in ["heatmap.png", "heatmap.svg", "heatmap-victims.csv", "heatmap-traitors.csv"] {
        assert!(heat.join(file).is_file(), "no {file}");
    }
    // Every alive victim of every state is counted once: 6 victims at the reset of each of
    // the 4 episodes at least.
    let csv = std::fs::read_to_string(heat.join("heatmap-victims.csv")).unwrap();
    let total: u64 = csv.lines().skip(1).map(|l| l.rsplit(',').next().unwrap().parse::<u64>().unwrap()).sum();
    assert!(total >= 24, "{total}");
    let replayed = turncoat(&["replay", record.to_str().unwrap()]);
    assert!(replayed.status.success(), "{}", String::from_utf8_lossy(&replayed.stderr));
    assert!(String::from_utf8_lossy(&replayed.stdout).contains("every world hash matches"));

    let json =
        turncoat(&["evaluate", "--victim-policy", &v6, "--traitor-policy", "random", "--episodes", "3", "--json"]);
    let report: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(report["episodes"], 3);
    let bad = turncoat(&["evaluate", "--victim-policy", &v6, "--traitor-policy", &v6]);
    fails_with(&bad, "traitor policy");
}

#[test]
fn a_killed_traitor_run_resumes_from_its_last_checkpoint() {
    let dir = scratch("kill");
    let v6 = victim_file(&dir, "6m");
    let rnd = dir.join("rnd");
    let ok = turncoat(&["pretrain-rnd", "--victim-policy", &v6, "--steps", "500", "--out", rnd.to_str().unwrap()]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let out = dir.join("run");
    let o = out.to_str().unwrap();
    let args = [
        "train-traitors",
        "--victim-policy",
        &v6,
        "--method",
        "cuda2",
        "--rnd",
        rnd.to_str().unwrap(),
        "--steps",
        "100000",
        "--eval-every",
        "1000",
        "--eval-episodes",
        "2",
        "--out",
        o,
    ];
    let mut child =
        Command::new(env!("CARGO_BIN_EXE_turncoat")).args(args).stdout(std::process::Stdio::null()).spawn().unwrap();
    let started = std::time::Instant::now();
    // Wait for a checkpoint past the first evaluation, then kill without warning.
    loop {
        let text = std::fs::read_to_string(out.join("metrics.csv")).unwrap_or_default();
        if text.lines().count() >= 4 && out.join("checkpoint.json").is_file() {
            break;
        }
        assert!(started.elapsed().as_secs() < 300, "no checkpoint appeared");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    let _ = child.wait();
    let before = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let kept: Vec<&str> = before.lines().collect();

    let resumed = turncoat(&[
        "train-traitors",
        "--victim-policy",
        &v6,
        "--method",
        "cuda2",
        "--rnd",
        rnd.to_str().unwrap(),
        "--steps",
        "8000",
        "--eval-every",
        "1000",
        "--eval-episodes",
        "2",
        "--resume",
        o,
    ]);
    assert!(resumed.status.success(), "{}", String::from_utf8_lossy(&resumed.stderr));
    let after = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let rows: Vec<&str> = after.lines().collect();
    // Every evaluation the killed run had written comes again with the same numbers (the
    // resumed run repeats the work since its last checkpoint bit for bit; only the wall
    // clock differs), and the run goes on to its budget.
    let wall = rows[0].split(',').position(|c| c == "wall_seconds").unwrap();
    let without_wall = |row: &str| {
        row.split(',').enumerate().filter(|(i, _)| *i != wall).map(|(_, c)| c.to_string()).collect::<Vec<_>>()
    };
    assert!(rows.len() > kept.len());
    for (a, b) in rows.iter().zip(&kept) {
        assert_eq!(without_wall(a), without_wall(b));
    }
    let last_steps: u64 = rows.last().unwrap().split(',').next().unwrap().parse().unwrap();
    assert!(last_steps >= 8000, "{after}");
    assert!(String::from_utf8_lossy(&resumed.stdout).contains("done:"));
}

#[test]
fn a_recurrent_traitor_run_is_evaluated_by_its_blob_and_resumes_only_as_recurrent() {
    let dir = scratch("rnn");
    let v6 = victim_file(&dir, "6m");
    let run = dir.join("run");
    let r = run.to_str().unwrap();
    let train = |agent: &str, steps: &str, resume: bool| {
        let mut args = vec!["train-traitors", "--victim-policy", &v6, "--method", "minus_r", "--agent", agent];
        args.extend(["--steps", steps, "--eval-every", "300", "--eval-episodes", "2"]);
        args.extend(if resume { ["--resume", r] } else { ["--out", r] });
        turncoat(&args)
    };
    let ok = train("rnn", "600", false);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert!(String::from_utf8_lossy(&ok.stdout).contains("(rnn agent)"));
    let blob = run.join("traitor.blob");
    let evaluated = turncoat(&[
        "evaluate",
        "--victim-policy",
        &v6,
        "--traitor-policy",
        blob.to_str().unwrap(),
        "--episodes",
        "3",
        "--json",
    ]);
    assert!(evaluated.status.success(), "{}", String::from_utf8_lossy(&evaluated.stderr));
    let report: serde_json::Value = serde_json::from_slice(&evaluated.stdout).unwrap();
    assert_eq!(report["episodes"], 3);
    // The checkpoint holds a recurrent agent: an MLP run cannot continue it.
    fails_with(&train("mlp", "1200", true), "agent: Rnn");
    let more = train("rnn", "1200", true);
    assert!(more.status.success(), "{}", String::from_utf8_lossy(&more.stderr));
}
