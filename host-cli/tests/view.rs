//! `turncoat view` from the outside: one self-contained page from a good replay, a clear
//! error and no file from a bad one, and the size budget of a long (8+3)m-vs-8m episode.
//! The page's behaviour in a real browser is tested in ffi/python/tests/test_view.py.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use turncoat_host::fixture::{attack_lowest_victim_blob, random_rnd_blobs};
use turncoat_host::replay::Replay;
use turncoat_host::rnd::blobs::RndBlobs;
use turncoat_host::stack::on_large_stack;
use turncoat_host::traitors::evaluation::{evaluate_traitors, replay_of, Keep};
use turncoat_host::traitors::setup::TraitorSetup;
use turncoat_host::view::frames::{episode_frames, Rewarding};
use turncoat_host::view::{render_page, PageInfo};
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::rnd::Rnd;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::{Behaviour, Scenario};

fn turncoat(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_turncoat")).args(args).output().expect("the binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A fresh, empty folder under the target's scratch folder.
fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("view-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Records `episodes` episodes of (8+3)m-vs-8m, focus-fire victims beside random traitors.
fn record(dir: &Path, episodes: u32) -> PathBuf {
    let path = dir.join("run.tcrp");
    let episodes = episodes.to_string();
    let out = turncoat(&[
        "play",
        "--map",
        "8m",
        "--traitors",
        "3",
        "--traitor-policy",
        "random",
        "--episodes",
        &episodes,
        "--seed",
        "7",
        "--record",
        path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    path
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    names
}

#[test]
fn a_replay_becomes_one_page_with_no_outside_resource() {
    let dir = scratch("page");
    let replay_path = record(&dir, 2);
    let replay = Replay::read_file(&replay_path).unwrap();
    let out = turncoat(&["view", replay_path.to_str().unwrap(), "--all"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let page = std::fs::read_to_string(dir.join("run.html")).expect("the default output is the replay's .html");
    assert!(page.starts_with("<!DOCTYPE html>"));
    assert!(page.contains("default-src 'none'"), "a policy that allows no request");
    for outside in ["http:", "https:", "src=", "href=", "@import", "url("] {
        assert!(!page.contains(outside), "the page names an outside resource ({outside})");
    }
    // Every episode's step count is in the data, as the replay holds it.
    for (k, episode) in replay.episodes.iter().enumerate() {
        let entry = format!("\"index\":{k},\"seed\":{},\"steps\":{}", episode.seed, episode.steps.len());
        assert!(page.contains(&entry), "{entry} missing");
    }
    assert!(text(&out.stdout).contains("2 episodes"), "{}", text(&out.stdout));
}

#[test]
fn a_corrupt_or_truncated_replay_is_a_clear_error_and_writes_nothing() {
    let dir = scratch("bad");
    let good = std::fs::read(record(&dir, 1)).unwrap();
    let replay = Replay::from_bytes(&good).unwrap();
    let mut diverging = replay.clone();
    diverging.episodes[0].steps[5].hash ^= 1;
    let cases: [(&str, Vec<u8>, &str); 4] = [
        ("truncated", good[..good.len() / 2].to_vec(), "truncated"),
        ("magic", [b"XCRP".as_slice(), &good[4..]].concat(), "not a turncoat replay"),
        ("trailing", [good.as_slice(), &[0, 0]].concat(), "trailing bytes"),
        ("diverging", diverging.to_bytes(), "step 6: expected world hash"),
    ];
    for (name, bytes, expected) in cases {
        let input = dir.join(format!("{name}.tcrp"));
        std::fs::write(&input, bytes).unwrap();
        let before = files_in(&dir);
        let out = turncoat(&["view", input.to_str().unwrap(), "--states", dir.join("s.json").to_str().unwrap()]);
        assert!(!out.status.success(), "{name} was accepted");
        let err = text(&out.stderr);
        assert!(err.contains(expected), "{name}: {err}");
        assert_eq!(files_in(&dir), before, "{name}: something was written");
    }
}

#[test]
fn a_missing_episode_or_an_overwrite_is_refused() {
    let dir = scratch("args");
    let replay_path = record(&dir, 2);
    let before = files_in(&dir);
    let out = turncoat(&["view", replay_path.to_str().unwrap(), "--episode", "2"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("there is no episode 2"), "{}", text(&out.stderr));
    let out = turncoat(&["view", replay_path.to_str().unwrap(), "--out", replay_path.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("would overwrite the replay"), "{}", text(&out.stderr));
    let out = turncoat(&["view", replay_path.to_str().unwrap(), "--method", "cuda2"]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("needs --rnd"), "{}", text(&out.stderr));
    let out = turncoat(&["view", replay_path.to_str().unwrap(), "--episode", "0", "--all"]);
    assert!(!out.status.success(), "--episode and --all exclude each other");
    assert_eq!(files_in(&dir), before);
}

/// The budget: 120 steps of (8+3)m-vs-8m in at most 150 KB. The battles the kernel
/// plays end sooner (no recorded episode here reaches the step limit), so the steps of real
/// episodes, with their real shots and pushes, are laid end to end to 120.
#[test]
fn a_120_step_episode_of_8_plus_3_fits_150_kb() {
    let dir = scratch("budget");
    let replay = Replay::read_file(&record(&dir, 6)).unwrap();
    let scenario = replay.scenario().unwrap();
    let rewarding =
        Rewarding { mode: TraitorRewardMode::MinusR, shaping: ShapingConfig::new(10.0, 0.99).unwrap(), rnd: None };
    let mut long = episode_frames(scenario, 0, &replay.episodes[0], rewarding).unwrap();
    for (k, record) in replay.episodes.iter().enumerate().skip(1) {
        let more = episode_frames(scenario, k, record, rewarding).unwrap();
        long.states.extend(more.states.into_iter().skip(1));
        long.steps.extend(more.steps);
    }
    assert!(long.steps.len() >= 120, "{} steps recorded", long.steps.len());
    long.steps.truncate(120);
    long.states.truncate(121);
    let info = PageInfo {
        title: "budget".into(),
        scenario,
        victim_source: "focus-fire".into(),
        traitor_behaviour: "random".into(),
        method: "minus_r",
        has_potential: false,
    };
    let page = render_page(&info, std::slice::from_ref(&long));
    let shots: usize = long.steps.iter().map(|s| s.shots.len()).sum();
    assert!(shots > 200, "the steps fight ({shots} shots)");
    assert!(page.len() <= 150_000, "{} bytes", page.len());
    std::fs::write(dir.join("budget.html"), &page).unwrap();
}

/// The panel's numbers are the kernel's: the traitor environment, which computes the
/// victims' actions, the potential and the reward itself, gives every step's traitor reward
/// and `Phi(s_0)` bit for bit as the viewer's re-simulation of its recording does.
#[test]
fn the_rewards_and_potentials_are_the_traitor_environments() {
    on_large_stack(|| {
        let scenario = Scenario::from_map("6m", 2).unwrap();
        // A large scale gives potentials far from 0, so the shaping is not lost in the sum.
        let (target, predictor) = random_rnd_blobs(scenario.victims(), 5, 0.5);
        let shaping = ShapingConfig::new(10.0, 0.99).unwrap();
        let rnd = Rnd::from_blobs(&target, &predictor, scenario.victims()).unwrap();
        for mode in [TraitorRewardMode::Cuda2, TraitorRewardMode::Rnd] {
            let blobs = RndBlobs::paper(target.clone(), predictor.clone(), scenario.victims());
            let setup =
                TraitorSetup::new(scenario, attack_lowest_victim_blob(&scenario), Some(blobs), mode, shaping).unwrap();
            let policy = AgentPolicy::Scripted(Behaviour::Random);
            let keep = Keep { record: true, heatmap_bins: 0 };
            let (_, results) = evaluate_traitors(&setup, None, &policy, 3, 40, keep).unwrap();
            let replay = replay_of(&setup, &policy, 40, &results);
            let rewarding = Rewarding { mode, shaping, rnd: Some(&rnd) };
            for (k, result) in results.iter().enumerate() {
                let frames = episode_frames(scenario, k, &replay.episodes[k], rewarding).unwrap();
                let shown: Vec<f32> = frames.steps.iter().map(|s| s.traitor_reward).collect();
                assert_eq!(shown, result.traitor_rewards, "{mode:?}, episode {k}");
                let unshaped: Vec<f32> = frames.steps.iter().map(|s| -s.victim_reward).collect();
                assert_eq!(unshaped, result.unshaped_rewards);
                let first = frames.steps[0].potential.expect("RND was given");
                assert_eq!(first.phi, result.phi0);
                assert!(first.phi > 0.01, "a potential worth showing ({})", first.phi);
            }
        }
    });
}
