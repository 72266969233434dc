//! `turncoat train-victims` from the outside: its options, a short run's outputs, the blob
//! that `turncoat play --victim-policy` loads, and `--resume`.

use std::path::PathBuf;
use std::process::{Command, Output};

fn turncoat(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_turncoat")).args(args).output().expect("the binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn help_lists_the_options() {
    let out = turncoat(&["train-victims", "--help"]);
    assert!(out.status.success());
    let help = text(&out.stdout);
    for option in [
        "--map",
        "--algo",
        "--agent",
        "--steps",
        "--seed",
        "--out",
        "--eval-every",
        "--eval-episodes",
        "--resume",
        "--updates-per-episode",
        "--entropy-coef",
        "--entropy-coef-final",
        "--entropy-anneal-steps",
        "--epochs",
        "--raw-advantages",
        "qmix",
        "vdn",
        "mappo",
    ] {
        assert!(help.contains(option), "help lacks {option}:\n{help}");
    }
}

#[test]
fn a_short_run_writes_a_blob_that_play_loads_and_resumes() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli-train");
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    let out = turncoat(&[
        "train-victims",
        "--map",
        "6m",
        "--algo",
        "vdn",
        "--steps",
        "300",
        "--eval-every",
        "150",
        "--eval-episodes",
        "3",
        "--out",
        d,
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("done: vdn 6m"), "{stdout}");
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert!(csv.starts_with("steps,test_win_rate,test_return,test_mean_allied_deaths"), "{csv}");
    assert!(csv.lines().count() >= 3, "{csv}");

    let blob = dir.join("victim.blob");
    let play = turncoat(&[
        "play",
        "--map",
        "6m",
        "--traitors",
        "1",
        "--victim-policy",
        blob.to_str().unwrap(),
        "--episodes",
        "2",
    ]);
    assert!(play.status.success(), "{}", text(&play.stderr));

    // The checkpoint names the CPU it was written on; on this one a resume says nothing of
    // it, on another model it warns that the run may depart from the uninterrupted one.
    let checkpoint_path = dir.join("checkpoint.json");
    let mut checkpoint: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&checkpoint_path).unwrap()).unwrap();
    assert_eq!(checkpoint["state"]["cpu"], turncoat_host::machine::cpu_model());
    let resumed = turncoat(&["train-victims", "--map", "6m", "--algo", "vdn", "--steps", "450", "--resume", d]);
    assert!(resumed.status.success(), "{}", text(&resumed.stderr));
    assert!(!text(&resumed.stderr).contains("another CPU"), "{}", text(&resumed.stderr));
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    checkpoint = serde_json::from_str(&std::fs::read_to_string(&checkpoint_path).unwrap()).unwrap();
    checkpoint["state"]["cpu"] = "a CPU of another make".into();
    std::fs::write(&checkpoint_path, serde_json::to_string(&checkpoint).unwrap()).unwrap();
    let resumed = turncoat(&["train-victims", "--map", "6m", "--algo", "vdn", "--steps", "600", "--resume", d]);
    assert!(resumed.status.success(), "{}", text(&resumed.stderr));
    let warning = text(&resumed.stderr);
    assert!(
        warning.contains("written on CPU model \"a CPU of another make\"") && warning.contains("another CPU"),
        "{warning}"
    );
    let after = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert!(after.lines().count() > csv.lines().count() && after.starts_with(&csv), "{csv}\n---\n{after}");

    let wrong = turncoat(&["train-victims", "--map", "6m", "--algo", "qmix", "--steps", "900", "--resume", d]);
    assert!(!wrong.status.success());
    assert!(text(&wrong.stderr).contains("checkpoint is vdn"), "{}", text(&wrong.stderr));
}

#[test]
fn bad_learner_settings_are_refused_before_anything_is_written() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli-train-bad");
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    for (flag, value, message) in [
        ("--updates-per-episode", "0", "--updates-per-episode must be a number > 0"),
        ("--updates-per-episode", "NaN", "--updates-per-episode must be a number > 0"),
        ("--entropy-coef", "-0.5", "must be a finite number >= 0"),
        ("--entropy-coef", "NaN", "must be a finite number >= 0"),
    ] {
        let setting = format!("{flag}={value}");
        let out =
            turncoat(&["train-victims", "--map", "6m", "--algo", "mappo", "--steps", "100", &setting, "--out", d]);
        assert!(!out.status.success(), "{flag} {value} was accepted");
        let err = text(&out.stderr);
        assert!(err.contains(message) && err.contains(flag), "{flag} {value}: {err}");
        assert!(!dir.exists(), "{flag} {value} left {d} behind");
    }
    // The entropy schedule's final weight must be a finite number >= 0.
    for (settings, message) in [
        (&["--entropy-coef-final=-1"][..], "must be a finite"),
        (&["--entropy-coef-final", "inf", "--entropy-anneal-steps", "1000"][..], "must be a finite"),
        (&["--entropy-anneal-steps=-5"][..], "--entropy-anneal-steps"),
    ] {
        let mut args = vec!["train-victims", "--map", "6m", "--algo", "mappo", "--steps", "100", "--out", d];
        args.extend_from_slice(settings);
        let out = turncoat(&args);
        assert!(!out.status.success(), "{settings:?} was accepted");
        assert!(text(&out.stderr).contains(message), "{settings:?}: {}", text(&out.stderr));
        assert!(!dir.exists(), "{settings:?} left {d} behind");
    }
}

#[test]
fn plot_curve_redraws_a_run_and_refuses_a_malformed_csv() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli-plot");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let d = dir.to_str().unwrap();
    let missing = turncoat(&["plot-curve", d]);
    assert!(!missing.status.success());
    assert!(text(&missing.stderr).contains("cannot read"), "{}", text(&missing.stderr));

    let header = "steps,test_win_rate,test_return,test_mean_allied_deaths,test_mean_steps,test_episodes,wall_seconds";
    std::fs::write(
        dir.join("metrics.csv"),
        format!("{header}\n0,0.0,0.0,0.0,120.0,100,0.0\n50000,0.5,12.0,4.0,30.0,100,9.5\n"),
    )
    .unwrap();
    let ok = turncoat(&["plot-curve", d, "--title", "vdn 6m"]);
    assert!(ok.status.success(), "{}", text(&ok.stderr));
    let svg = std::fs::read_to_string(dir.join("curve.svg")).unwrap();
    assert!(svg.contains("vdn 6m: test win rate") && svg.contains("50k"), "the SVG lacks its caption or step labels");
    let png = std::fs::read(dir.join("curve.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");

    std::fs::write(dir.join("metrics.csv"), format!("{header}\n0,0.0,zero,0.0,120.0,100,0.0\n")).unwrap();
    let bad = turncoat(&["plot-curve", d]);
    assert!(!bad.status.success());
    assert!(text(&bad.stderr).contains("line 2, field 3"), "{}", text(&bad.stderr));
    assert_eq!(std::fs::read(dir.join("curve.png")).unwrap(), png, "a refused csv leaves the old figure");
}
