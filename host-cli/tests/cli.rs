//! The `turncoat` binary from the outside: help, argument errors, victim-policy files,
//! recording and replaying.

use std::path::PathBuf;
use std::process::{Command, Output};

use turncoat_host::fixture::attack_lowest_victim_blob;
use turncoat_host::replay::Replay;
use turncoat_kernel::Scenario;

fn turncoat(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_turncoat")).args(args).output().expect("the binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A fresh path under the target's scratch folder.
fn scratch(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-{name}"))
}

#[test]
fn play_help_lists_the_options() {
    let out = turncoat(&["play", "--help"]);
    assert!(out.status.success());
    let help = text(&out.stdout);
    for option in [
        "--map",
        "--traitors",
        "--victims",
        "--victim-policy",
        "--traitor-policy",
        "--episodes",
        "--seed",
        "--record",
        "--json",
    ] {
        assert!(help.contains(option), "help lacks {option}:\n{help}");
    }
}

#[test]
fn bad_arguments_are_clear_errors() {
    let out = turncoat(&["play", "--map", "9m"]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(err.contains("invalid value '9m'") && err.contains("6m, 8m"), "{err}");

    let out = turncoat(&["play", "--traitors", "4"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("0..=3"), "{}", text(&out.stderr));
}

#[test]
fn malformed_victim_policy_is_a_clear_error() {
    let garbage = scratch("garbage.blob");
    std::fs::write(&garbage, b"not a weight blob at all").unwrap();
    let out = turncoat(&["play", "--victim-policy", garbage.to_str().unwrap(), "--episodes", "1"]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(err.contains("cannot load victim policy") && err.contains("wrong magic"), "{err}");
    assert!(!err.contains("panicked"), "{err}");

    // A valid blob of the wrong shape: a 6m network on 8m.
    let six = scratch("six.blob");
    std::fs::write(&six, attack_lowest_victim_blob(&Scenario::from_map("6m", 0).unwrap())).unwrap();
    let out = turncoat(&["play", "--map", "8m", "--victim-policy", six.to_str().unwrap(), "--episodes", "1"]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(err.contains("the scenario needs 88 -> 14"), "{err}");

    let out = turncoat(&["play", "--victim-policy", "/nonexistent/policy.blob"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("cannot read victim policy"));
}

#[test]
fn network_victims_play_with_traitors_and_replay() {
    let blob = scratch("eight.blob");
    std::fs::write(&blob, attack_lowest_victim_blob(&Scenario::from_map("8m", 2).unwrap())).unwrap();
    let replay = scratch("network.tcrp");
    let out = turncoat(&[
        "play",
        "--victim-policy",
        blob.to_str().unwrap(),
        "--traitors",
        "2",
        "--traitor-policy",
        "random",
        "--episodes",
        "6",
        "--seed",
        "3",
        "--record",
        replay.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["episodes"], 6);
    assert_eq!(summary["scenario"], "(8+2)m-vs-8m");
    assert_eq!(summary["victims"], "network");
    assert_eq!(summary["traitors"], "random");

    let out = turncoat(&["replay", replay.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).starts_with("ok: 6 episodes"), "{}", text(&out.stdout));
}

#[test]
fn table_output_names_the_scenario() {
    let out = turncoat(&["play", "--map", "6m", "--traitors", "1", "--episodes", "3"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let table = text(&out.stdout);
    assert!(table.contains("win rate") && table.contains("env steps/s"), "{table}");
    assert!(table.lines().nth(1).unwrap().starts_with("(6+1)m-vs-6m"), "{table}");
}

#[test]
fn replay_reports_the_diverging_step() {
    let path = scratch("tampered.tcrp");
    let out = turncoat(&[
        "play",
        "--map",
        "6m",
        "--victims",
        "random",
        "--episodes",
        "2",
        "--record",
        path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let mut replay = Replay::read_file(&path).unwrap();
    let expected = replay.episodes[1].steps[2].hash ^ 0xff;
    replay.episodes[1].steps[2].hash = expected;
    replay.write_file(&path).unwrap();

    let out = turncoat(&["replay", path.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(err.contains("episode 1 (seed 8), step 3"), "{err}");
    assert!(err.contains(&format!("expected world hash {expected:#018x}")), "{err}");
}

#[test]
fn malformed_replays_are_clear_errors() {
    let path = scratch("bad.tcrp");
    for (bytes, message) in [
        (&b"TCWS\x01"[..], "not a turncoat replay file"),
        (&b"TCRP\x09"[..], "replay format version 9"),
        (&b"TCRP\x01\x06"[..], "truncated"),
    ] {
        std::fs::write(&path, bytes).unwrap();
        let out = turncoat(&["replay", path.to_str().unwrap()]);
        assert!(!out.status.success());
        assert!(text(&out.stderr).contains(message), "{}", text(&out.stderr));
    }
}

/// `play` with learnt traitors: a traitor network file plays beside the shipped victims, its
/// balance table agrees with `turncoat evaluate`'s independent episode loop on the same
/// seeds, its replay carries the network and verifies, and scripted victims are refused.
#[test]
fn play_runs_learnt_traitors_as_evaluate_does() {
    use turncoat_host::fixture::random_mlp_blob;
    use turncoat_kernel::tmdp::policy::agent_net_input;
    use turncoat_kernel::Team;

    let scenario = Scenario::from_map("6m", 2).unwrap();
    let (inputs, n) = (agent_net_input(&scenario, Team::Traitors) as u16, scenario.n_actions() as u16);
    let blob_path = scratch("learnt-traitors.blob");
    std::fs::write(&blob_path, random_mlp_blob(&[(inputs, 32), (32, n)], 21, 0.5)).unwrap();
    let blob = blob_path.to_str().unwrap();
    let record = scratch("learnt-traitors.tcrp");
    let _ = std::fs::remove_file(&record);
    // evaluate's test episodes start at 2^48.
    let seed = (1u64 << 48).to_string();
    let battle = ["--map", "6m", "--traitors", "2", "--victim-policy", "qmix-6m"];
    let mut play_args = vec!["play", "--traitor-policy", blob, "--episodes", "12", "--seed", &seed, "--json"];
    play_args.extend(battle);
    play_args.extend(["--record", record.to_str().unwrap()]);
    let played = turncoat(&play_args);
    assert!(played.status.success(), "{}", text(&played.stderr));
    let played: serde_json::Value = serde_json::from_slice(&played.stdout).unwrap();
    assert_eq!(played["traitors"], "network");

    let mut eval_args = vec!["evaluate", "--traitor-policy", blob, "--episodes", "12", "--json"];
    eval_args.extend(battle);
    let evaluated = turncoat(&eval_args);
    assert!(evaluated.status.success(), "{}", text(&evaluated.stderr));
    let evaluated: serde_json::Value = serde_json::from_slice(&evaluated.stdout).unwrap();
    assert_eq!(played["win_rate"], evaluated["victim_win_rate"]);
    assert_eq!(played["mean_allied_deaths"], evaluated["mean_allied_deaths"]);

    let replay = Replay::read_file(&record).unwrap();
    assert!(replay.traitor_network.is_some(), "the replay embeds the traitor network");
    let replayed = turncoat(&["replay", record.to_str().unwrap()]);
    assert!(replayed.status.success(), "{}", text(&replayed.stderr));

    let scripted = turncoat(&["play", "--map", "6m", "--traitors", "2", "--traitor-policy", blob]);
    assert!(!scripted.status.success());
    assert!(text(&scripted.stderr).contains("network victims"), "{}", text(&scripted.stderr));
}
