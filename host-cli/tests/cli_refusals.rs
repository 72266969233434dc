//! Bad arguments at the edges, from the outside: an endless stream as an input file, a step
//! count of 0, an output folder that cannot be made, a resume with another seed, a replay
//! whose traitors were relabelled. Each is a clear message naming what is wrong, a non-zero
//! exit, and nothing written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use turncoat_host::replay::Replay;

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_turncoat")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Runs `turncoat args`; a call that has not ended after two minutes (an endless read, say)
/// is killed and fails the test instead of hanging it.
fn turncoat(args: &[&str]) -> Output {
    let mut child =
        Command::new(exe()).args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("the binary runs");
    let started = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("turncoat {args:?} did not end");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// A fresh, empty folder under the target's scratch folder.
fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("refusals-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Asserts a refusal: non-zero exit, every `needles` in the message, no panic.
fn refused(out: &Output, needles: &[&str]) {
    let err = text(&out.stderr);
    assert!(!out.status.success(), "accepted; stderr: {err}");
    for needle in needles {
        assert!(err.contains(needle), "{err:?} lacks {needle:?}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    names
}

/// `/dev/zero` never ends: read as a blob, a replay or a spec without a cap it exhausted
/// memory. Each is refused at its cap, naming the path.
#[test]
fn an_endless_stream_is_no_input_file() {
    let dir = scratch("endless");
    refused(&turncoat(&["replay", "/dev/zero"]), &["replay /dev/zero is larger than"]);
    refused(&turncoat(&["play", "--victim-policy", "/dev/zero", "--episodes", "1"]), &["victim policy /dev/zero"]);
    let evaluate = [
        "evaluate",
        "--victim-policy",
        "qmix-6m",
        "--map",
        "6m",
        "--traitors",
        "2",
        "--traitor-policy",
        "/dev/zero",
        "--episodes",
        "1",
    ];
    refused(&turncoat(&evaluate), &["traitor policy /dev/zero is larger than"]);
    let out = dir.join("study");
    refused(
        &turncoat(&["study", "--spec", "/dev/zero", "--out", out.to_str().unwrap()]),
        &["study spec /dev/zero is larger than"],
    );
    assert!(!out.exists(), "a refused study wrote its folder");
    // A folder is no file either.
    refused(&turncoat(&["replay", dir.to_str().unwrap()]), &["is a folder"]);
}

#[test]
fn zero_training_steps_are_refused_before_anything_is_written() {
    let dir = scratch("zero-steps");
    let out = dir.join("victims");
    refused(&turncoat(&["train-victims", "--steps", "0", "--out", out.to_str().unwrap()]), &["--steps", "0"]);
    assert!(!out.exists());
}

/// An output folder under a regular file cannot be made (for root too): every command that
/// writes one says which folder, and writes nothing else.
#[test]
fn an_output_folder_that_cannot_be_made_is_named() {
    let dir = scratch("unwritable");
    let file = dir.join("a-file");
    std::fs::write(&file, b"not a folder").unwrap();
    let bad = file.join("out");
    let bad_text = bad.to_str().unwrap();
    let victims = ["train-victims", "--map", "6m", "--agent", "mlp", "--steps", "100", "--eval-every", "100"];
    let cases: Vec<Vec<&str>> = vec![
        [&victims[..], &["--eval-episodes", "1", "--out", bad_text]].concat(),
        vec![
            "pretrain-rnd",
            "--victim-policy",
            "qmix-6m",
            "--map",
            "6m",
            "--traitors",
            "1",
            "--steps",
            "100",
            "--heldout-episodes",
            "1",
            "--out",
            bad_text,
        ],
        vec![
            "train-traitors",
            "--victim-policy",
            "qmix-6m",
            "--map",
            "6m",
            "--traitors",
            "1",
            "--method",
            "stop",
            "--eval-episodes",
            "1",
            "--out",
            bad_text,
        ],
        vec![
            "evaluate",
            "--victim-policy",
            "qmix-6m",
            "--map",
            "6m",
            "--traitors",
            "1",
            "--traitor-policy",
            "stop",
            "--episodes",
            "1",
            "--heatmap",
            bad_text,
        ],
        vec!["study", "--preset", "tiny", "--out", bad_text],
    ];
    for args in cases {
        let out = turncoat(&args);
        refused(&out, &[bad_text]);
        assert_eq!(entries(&dir), ["a-file"], "{args:?} wrote something");
    }
}

/// A checkpoint resumed with another seed would mix two runs' episode seeds: refused,
/// naming both, the checkpoint untouched.
#[test]
fn a_resume_with_another_seed_is_refused() {
    let dir = scratch("seed");
    let run = dir.join("run");
    let run_text = run.to_str().unwrap();
    let train = |seed: &str, steps: &str, resume: bool| {
        let mut args = vec!["train-victims", "--map", "6m", "--agent", "mlp", "--steps", steps, "--seed", seed];
        args.extend(["--eval-every", "100", "--eval-episodes", "1", "--envs", "2"]);
        args.extend(if resume { ["--resume", run_text] } else { ["--out", run_text] });
        turncoat(&args)
    };
    let first = train("1", "200", false);
    assert!(first.status.success(), "{}", text(&first.stderr));
    let checkpoint = std::fs::read(run.join("checkpoint.json")).unwrap();
    let files = entries(&run);
    refused(&train("2", "400", true), &["--seed 1", "--seed 2"]);
    assert_eq!(std::fs::read(run.join("checkpoint.json")).unwrap(), checkpoint);
    assert_eq!(entries(&run), files);
    // The same seed resumes.
    let resumed = train("1", "400", true);
    assert!(resumed.status.success(), "{}", text(&resumed.stderr));
}

/// Beside network victims, scripted traitors are played again from their generator: a
/// recording relabelled `focus-fire` or `stop` no longer replays as ok (it printed the
/// false label), and the true one still does.
#[test]
fn relabelled_traitors_beside_network_victims_are_caught() {
    let dir = scratch("relabelled");
    let path = dir.join("random.tcrp");
    let path_text = path.to_str().unwrap();
    let play = [
        "play",
        "--map",
        "6m",
        "--victim-policy",
        "qmix-6m",
        "--traitors",
        "2",
        "--traitor-policy",
        "random",
        "--episodes",
        "2",
        "--record",
        path_text,
    ];
    let out = turncoat(&play);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let ok = turncoat(&["replay", path_text]);
    assert!(ok.status.success(), "{}", text(&ok.stderr));
    assert!(text(&ok.stdout).contains("named scripted traitors"), "{}", text(&ok.stdout));
    let recorded = Replay::read_file(&path).unwrap();
    for label in ["focus-fire", "stop", "learnt"] {
        let mut relabelled = recorded.clone();
        relabelled.traitor_behaviour = label.to_owned();
        let other = dir.join(format!("{label}.tcrp"));
        relabelled.write_file(&other).unwrap();
        let out = turncoat(&["replay", other.to_str().unwrap()]);
        let expected =
            if label == "learnt" { "which is no scripted behaviour" } else { "the header's scripted behaviours" };
        refused(&out, &[expected]);
        assert!(text(&out.stdout).is_empty(), "{label}: {}", text(&out.stdout));
    }
    // Learnt traitors (`evaluate` labels them `network`) are bound by the hashes alone.
    let mut learnt = recorded.clone();
    learnt.traitor_behaviour = "network".into();
    let network = dir.join("network.tcrp");
    learnt.write_file(&network).unwrap();
    let out = turncoat(&["replay", network.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
}

/// Every command that takes `--map` offers the kernel's maps and refuses another by listing
/// them (SMAC's 3s5z has stalkers and zealots, which the kernel does not simulate).
#[test]
fn an_unknown_map_is_refused_with_the_kernels_maps() {
    for command in ["play", "train-victims", "pretrain-rnd", "train-traitors", "evaluate"] {
        let out = turncoat(&[command, "--map", "3s5z"]);
        let err = text(&out.stderr);
        assert!(!out.status.success(), "{command}");
        assert!(err.contains("3s5z") && err.contains("6m") && err.contains("8m"), "{command}: {err}");
    }
}
