//! Debug and release builds must simulate the same episodes to the same bytes: each build
//! records the same runs, the replay files are compared byte for byte, and each build
//! replays the other's file. The scripted runs check the integer world; the network runs
//! (an MLP and a recurrent victim) check the kernel's f32 forward passes inside the traitor
//! environment, where an optimiser that reassociated or fused float operations would show.
//!
//! The binaries are built by cargo from here (a test in this crate has no
//! `CARGO_BIN_EXE_turncoat`); cargo has released the build lock by the time tests run, and
//! when both profiles are already built this costs a second or two.

use std::path::{Path, PathBuf};
use std::process::Command;

use turncoat_host::fixture::{attack_lowest_victim_blob, random_gru_victim_blob};
use turncoat_kernel::Scenario;

/// Builds `turncoat` in the given profile and returns the executable's path.
fn build(release: bool) -> PathBuf {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut command = Command::new(cargo);
    command.current_dir(workspace).args([
        "build",
        "--quiet",
        "-p",
        "turncoat-host",
        "--bin",
        "turncoat",
        "--message-format=json",
    ]);
    if release {
        command.arg("--release");
    }
    let out = command.output().expect("cargo runs");
    assert!(out.status.success(), "cargo build failed:\n{}", String::from_utf8_lossy(&out.stderr));
    // The last compiler-artifact message for the binary names its executable, wherever the
    // target directory is.
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|line| serde_json::from_str::<serde_json::Value>(line).ok())
        .filter(|m| m["reason"] == "compiler-artifact" && m["target"]["name"] == "turncoat")
        .filter_map(|m| m["executable"].as_str().map(PathBuf::from))
        .next_back()
        .expect("cargo reports the turncoat executable")
}

/// Runs `play` with `--record FILE --json`; returns the summary without its timings.
fn play(binary: &Path, args: &[&str], record: &Path) -> serde_json::Value {
    let out = Command::new(binary)
        .arg("play")
        .args(args)
        .args(["--json", "--record", record.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for timing in ["seconds", "steps_per_second"] {
        summary.as_object_mut().unwrap().remove(timing);
    }
    summary
}

fn replay(binary: &Path, file: &Path) {
    let out = Command::new(binary).arg("replay").arg(file).output().unwrap();
    assert!(
        out.status.success(),
        "{} failed to replay {}:\n{}",
        binary.display(),
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn debug_and_release_record_identical_replays() {
    let debug = build(false);
    let release = build(true);
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let blob = dir.join("debug_release_victims.blob");
    std::fs::write(&blob, attack_lowest_victim_blob(&Scenario::from_map("6m", 2).unwrap())).unwrap();
    let blob = blob.to_str().unwrap();
    let gru = dir.join("debug_release_gru_victims.blob");
    std::fs::write(&gru, random_gru_victim_blob(&Scenario::from_map("6m", 2).unwrap(), 3, 0.3)).unwrap();
    let gru = gru.to_str().unwrap();

    let runs: [(&str, Vec<&str>); 4] = [
        ("focus_fire_6m", vec!["--map", "6m", "--victims", "focus-fire", "--episodes", "30", "--seed", "1"]),
        (
            "random_8m_2",
            vec![
                "--map",
                "8m",
                "--traitors",
                "2",
                "--victims",
                "random",
                "--traitor-policy",
                "random",
                "--episodes",
                "30",
                "--seed",
                "21",
            ],
        ),
        (
            "network_6m_2",
            vec![
                "--map",
                "6m",
                "--traitors",
                "2",
                "--victim-policy",
                blob,
                "--traitor-policy",
                "random",
                "--episodes",
                "30",
                "--seed",
                "5",
            ],
        ),
        (
            "gru_network_6m_2",
            vec![
                "--map",
                "6m",
                "--traitors",
                "2",
                "--victim-policy",
                gru,
                "--traitor-policy",
                "random",
                "--episodes",
                "8",
                "--seed",
                "7",
            ],
        ),
    ];
    for (name, args) in runs {
        let from_debug = dir.join(format!("{name}.debug.tcrp"));
        let from_release = dir.join(format!("{name}.release.tcrp"));
        let summary_debug = play(&debug, &args, &from_debug);
        let summary_release = play(&release, &args, &from_release);
        assert_eq!(summary_debug, summary_release, "{name}: the summaries differ");
        let (a, b) = (std::fs::read(&from_debug).unwrap(), std::fs::read(&from_release).unwrap());
        assert!(a == b, "{name}: debug and release replays differ ({} vs {} bytes)", a.len(), b.len());
        replay(&release, &from_debug);
        replay(&debug, &from_release);
    }
}
