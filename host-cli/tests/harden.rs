//! Hardening: a blob loads back into the network it came from; victims beside pooled traitors
//! play exactly the traitor environment's episodes; a frozen policy does not move while its
//! mixer or critic learns; fine-tuning beside a fixed traitor learns to beat it; and
//! `turncoat harden` runs its rounds, survives `kill -9` and resumes to its report.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use turncoat_host::env::{HardeningWorld, TeamEnv};
use turncoat_host::harden::plan::HardenPlan;
use turncoat_host::harden::pool::TraitorPool;
use turncoat_host::harden::report::HardenReport;
use turncoat_host::harden::training::HardeningTraining;
use turncoat_host::shipped::shipped_victim;
use turncoat_host::stack::on_large_stack;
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
                let mut world = HardeningWorld::new(scenario, pool.clone());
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
