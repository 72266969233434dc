//! Hardening: a blob loads back into the network it came from; victims beside pooled traitors
//! play exactly the traitor environment's episodes; a frozen policy does not move while its
//! mixer or critic learns; fine-tuning beside a fixed traitor learns to beat it; and
//! `turncoat harden` runs its rounds, survives `kill -9` and resumes to its report.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use turncoat_host::env::TraitorPool;
use turncoat_host::env::{TeamEnv, VictimWorld};
use turncoat_host::harden::plan::HardenPlan;
use turncoat_host::harden::report::HardenReport;
use turncoat_host::harden::training::HardeningTraining;
use turncoat_host::shipped::shipped_victim;
use turncoat_host::stack::on_large_stack;
use turncoat_host::study::owner::{live_owner, RUN_LOCK};
use turncoat_host::train::agent_net::{AgentKind, AgentNet};
use turncoat_host::train::contract::Algo;
use turncoat_host::train::options::TrainOptions;
use turncoat_host::train::session::Session;
use turncoat_host::traitors::evaluation::{play_episode, Keep};
use turncoat_host::traitors::setup::TraitorSetup;
use turncoat_kernel::capacity::MAX_ALLIES;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::{Scenario, Team};

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_turncoat")
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("harden-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A learned traitor of the committed RND-recipe study ((6+2)m-vs-6m, QMIX, minus_r).
fn committed_traitor() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../results/rnd-recipes/traitors/6m-2/qmix/minus_r-s1/traitor-best.blob")
}

#[test]
fn a_blob_loads_back_into_the_network_it_came_from() {
    for kind in [AgentKind::Mlp, AgentKind::Rnn] {
        let a = AgentNet::new(kind, 30, 12, &mut KernelRng::new(1, 0)).unwrap();
        let b = AgentNet::new(kind, 30, 12, &mut KernelRng::new(2, 0)).unwrap();
        let blob = a.to_blob().unwrap();
        assert_ne!(b.to_blob().unwrap(), blob, "two seeds draw two networks");
        b.load_blob(&blob).unwrap();
        assert_eq!(b.to_blob().unwrap(), blob, "{kind:?}");
        assert_eq!(b.params.flat_values().unwrap(), a.params.flat_values().unwrap());
    }
    let mlp = AgentNet::new(AgentKind::Mlp, 30, 12, &mut KernelRng::new(1, 0)).unwrap();
    let rnn = AgentNet::new(AgentKind::Rnn, 30, 12, &mut KernelRng::new(1, 0)).unwrap();
    let wider = AgentNet::new(AgentKind::Mlp, 31, 12, &mut KernelRng::new(1, 0)).unwrap();
    assert!(rnn.load_blob(&mlp.to_blob().unwrap()).is_err(), "an MLP blob in a GRU network");
    assert!(wider.load_blob(&mlp.to_blob().unwrap()).is_err(), "another input width");
    assert!(mlp.load_blob(b"not a blob").is_err());
}

/// The hardening world steps victims and traitors in one world; the traitor environment
/// plays the same victims inside the kernel. Fed the victims' greedy actions, the first must
/// pass through every world hash the second records, for a scripted and a learned traitor.
#[test]
fn victims_beside_pooled_traitors_play_the_traitor_environment_s_episodes() {
    on_large_stack(|| {
        let scenario = Scenario::from_map("6m", 2).unwrap();
        let victims = shipped_victim("qmix-6m").unwrap().to_vec();
        let victim_policy = AgentPolicy::from_blob(&victims, &scenario, Team::Victims).unwrap();
        let setup =
            TraitorSetup::new(scenario, victims, None, TraitorRewardMode::MinusR, ShapingConfig::default()).unwrap();
        for member in ["random".to_owned(), committed_traitor().to_string_lossy().into_owned()] {
            let pool = TraitorPool::parse(std::slice::from_ref(&member), &scenario).unwrap();
            let traitors = &pool.members()[0].policy;
            for seed in [3u64, 1 << 48] {
                let expected =
                    play_episode(&setup, None, traitors, seed, Keep { record: true, heatmap_bins: 0 }).unwrap();
                let hashes: Vec<u64> = expected.record.unwrap().steps.iter().map(|s| s.hash).collect();
                let mut world = VictimWorld::beside(scenario, pool.clone());
                world.reset(seed).unwrap();
                let mut memory = AgentMemory::new();
                let mut unused = KernelRng::new(0, 0);
                let mut seen = Vec::new();
                while !world.world().outcome().is_done() {
                    let mut actions = [0u8; MAX_ALLIES];
                    victim_policy
                        .act(world.world(), Team::Victims, &mut unused, &mut memory, &mut actions[..6])
                        .unwrap();
                    let chosen: Vec<u32> = actions[..6].iter().map(|&a| u32::from(a)).collect();
                    world.step(&chosen).unwrap();
                    seen.push(world.world().hash());
                }
                assert_eq!(seen, hashes, "{member}, seed {seed}");
                assert_eq!(world.world().outcome(), expected.outcome);
            }
        }
    });
}

fn tiny_session(algo: Algo, frozen: u64, out: &Path) -> (Vec<u8>, Vec<u8>, u64) {
    let scenario = Scenario::new(2, 1, 1).unwrap();
    let shape = turncoat_host::env::TeamShape::victims(&scenario);
    let start = AgentNet::new(AgentKind::Mlp, shape.agent_input(), shape.actions, &mut KernelRng::new(9, 0))
        .unwrap()
        .to_blob()
        .unwrap();
    let pool = TraitorPool::parse(&["random".into()], &scenario).unwrap();
    let mut opts = TrainOptions::new(scenario, algo, 3_000, 1, out.to_path_buf());
    opts.set_agent(AgentKind::Mlp);
    opts.eval_every = 3_000;
    opts.eval_episodes = 4;
    opts.updates_per_episode = 1.0;
    opts.q_config.frozen_policy_updates = frozen;
    opts.mappo_config.frozen_policy_updates = frozen;
    let trainee = HardeningTraining::new(scenario, pool, 4, start.clone()).unwrap();
    let mut session = Session::with_trainee(opts, trainee).unwrap();
    session.algorithm.warm_start(&start).unwrap();
    let summary = session.run().unwrap();
    (start, std::fs::read(out.join("victim.blob")).unwrap(), summary.counters.updates)
}

/// With every update frozen the exported policy is the loaded one, byte for byte, although
/// the learner updated (its mixer or critic); unfrozen, the same run moves it.
#[test]
fn a_frozen_policy_stays_the_loaded_one_while_the_value_side_learns() {
    on_large_stack(|| {
        for algo in [Algo::Qmix, Algo::Mappo] {
            let (start, frozen, updates) = tiny_session(algo, u64::MAX, &scratch(&format!("frozen-{}", algo.name())));
            assert!(updates > 0, "{algo:?} made no update");
            assert_eq!(frozen, start, "{algo:?}: the frozen policy moved");
            let (_, moved, _) = tiny_session(algo, 0, &scratch(&format!("moving-{}", algo.name())));
            assert_ne!(moved, start, "{algo:?}: an unfrozen run left the policy as loaded");
        }
    });
}

/// On a tiny battle (2 victims and a random traitor against 1 enemy), victims fine-tuned
/// from an untrained network beside the traitor learn to win beside it: the best evaluation's
/// `min(alone, beside)` beats the starting one by a wide margin.
#[test]
fn fine_tuning_beside_a_fixed_traitor_learns_to_beat_it() {
    on_large_stack(|| {
        let scenario = Scenario::new(2, 1, 1).unwrap();
        let shape = turncoat_host::env::TeamShape::victims(&scenario);
        let start = AgentNet::new(AgentKind::Mlp, shape.agent_input(), shape.actions, &mut KernelRng::new(5, 0))
            .unwrap()
            .to_blob()
            .unwrap();
        let pool = TraitorPool::parse(&["random".into()], &scenario).unwrap();
        let out = scratch("learns");
        let mut opts = TrainOptions::new(scenario, Algo::Qmix, 25_000, 1, out.clone());
        opts.set_agent(AgentKind::Mlp);
        opts.eval_every = 5_000;
        opts.eval_episodes = 100;
        opts.updates_per_episode = 1.0;
        // An untrained start explores as a fresh run does (EPyMARL's schedule, shortened).
        opts.q_config.epsilon_anneal_steps = 5_000;
        let trainee = HardeningTraining::new(scenario, pool, 100, start.clone()).unwrap();
        let mut session = Session::with_trainee(opts, trainee).unwrap();
        session.algorithm.warm_start(&start).unwrap();
        let summary = session.run().unwrap();
        let first = &summary.metrics[0];
        let curve: Vec<(u64, f64, f64)> =
            summary.metrics.iter().map(|r| (r.steps, r.alone.win_rate, r.beside_mean())).collect();
        eprintln!("(steps, alone, beside): {curve:?}");
        assert!(
            summary.best_score >= first.score() + 0.4,
            "start {:.2}, best {:.2}",
            first.score(),
            summary.best_score
        );
    });
}

fn harden_args(dir: &str) -> Vec<&str> {
    vec![
        "harden",
        "--victim-policy",
        "qmix-6m",
        "--map",
        "6m",
        "--traitors",
        "1",
        "--rounds",
        "1",
        "--methods",
        "minus_r",
        "--victim-steps",
        "4000",
        "--traitor-steps",
        "3000",
        "--eval-every",
        "1000",
        "--eval-episodes",
        "6",
        "--out",
        dir,
    ]
}

/// `turncoat harden` killed with `-9` (its whole process group) while the victims fine-tune,
/// then resumed: every run finishes once, the report has the honest test, no lock is left,
/// and the same folder refuses another hardening's settings.
#[test]
fn harden_killed_mid_round_resumes_to_its_report() {
    use std::os::unix::process::CommandExt;
    let dir = scratch("killed");
    let dir_text = dir.to_str().unwrap();
    let mut child = Command::new(exe())
        .args(harden_args(dir_text))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap();
    let started = Instant::now();
    let checkpoint = dir.join("s1/round-1/victims/checkpoint.json");
    while !checkpoint.is_file() {
        assert!(started.elapsed() < Duration::from_secs(300), "the victims' run never checkpointed");
        assert!(child.try_wait().unwrap().is_none(), "harden ended before its victims checkpointed");
        std::thread::sleep(Duration::from_millis(20));
    }
    let group = i32::try_from(child.id()).unwrap();
    let killed = Command::new("kill").args(["-KILL", "--", &format!("-{group}")]).status().unwrap();
    assert!(killed.success());
    let _ = child.wait();
    assert!(!dir.join("s1/round-1/victims/done.json").exists(), "killed before the victims finished");
    // The signal reaches the run processes of the group as they are next scheduled: on a
    // loaded machine one may still hold its lock for a moment after the runner is reaped.
    let plan = HardenPlan::read(&dir).unwrap();
    let started = Instant::now();
    while let Some(run) = plan.runs.iter().find(|r| live_owner(&dir.join(&r.id).join(RUN_LOCK)).is_some()) {
        assert!(started.elapsed() < Duration::from_secs(120), "run {} outlived its killed runner", run.id);
        std::thread::sleep(Duration::from_millis(20));
    }

    let out = Command::new(exe()).args(["harden", "--resume", dir_text]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let plan = HardenPlan::read(&dir).unwrap();
    for run in &plan.runs {
        assert!(dir.join(&run.id).join("done.json").is_file(), "{} did not finish", run.id);
        assert!(!dir.join(&run.id).join("lock").exists(), "{} kept its lock", run.id);
    }
    let metrics = std::fs::read_to_string(dir.join("s1/round-1/victims/metrics.csv")).unwrap();
    let steps: Vec<u64> = metrics.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    assert!(steps.windows(2).all(|w| w[0] < w[1]), "one evaluation per step count: {steps:?}");
    let report: HardenReport =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report.honest.len(), 1, "{report:?}");
    let h = &report.honest[0];
    assert_eq!((h.seed, h.method.as_str()), (1, "minus_r"));
    for rate in [h.original, h.hardened, h.hardened_alone] {
        assert!((0.0..=1.0).contains(&rate));
    }
    // 2 victim rounds x (alone, stop, random, minus_r@0, minus_r@1).
    assert_eq!(report.cells.len(), 10);
    assert!(std::fs::read_to_string(dir.join("report.md")).unwrap().contains("| minus_r | 1 |"));

    let mut other = harden_args(dir_text);
    other[10] = "cuda2";
    let out = Command::new(exe()).args(&other).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--resume"), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn bad_hardening_input_is_refused_with_its_reason() {
    let dir = scratch("refusals");
    let dir_text = dir.to_str().unwrap();
    let run = |args: &[&str]| {
        let out = Command::new(exe()).args(args).output().unwrap();
        assert!(!out.status.success(), "{args:?} was accepted");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let mut scripted = harden_args(dir_text);
    scripted[10] = "stop";
    assert!(run(&scripted).contains("learned"));
    let e =
        run(&["harden-victims", "--victim-policy", "qmix-6m", "--beside", "/no/such/traitor.blob", "--out", dir_text]);
    assert!(e.contains("/no/such/traitor.blob"), "{e}");
    let e =
        run(&["harden-victims", "--victim-policy", "qmix-8m", "--map", "6m", "--beside", "stop", "--out", dir_text]);
    assert!(e.contains("qmix-8m"), "{e}");
    assert!(run(&["harden", "--resume", dir_text]).contains("not a hardening folder"));
}
