//! Rollback, in the style of GGRS's sync test: step an episode with seeded random valid
//! actions and, at every step `t >= K`, restore the snapshot taken `K` steps earlier into a
//! second instance, re-step the `K` recorded actions, and require the hash recorded at each
//! of those steps (and, for the traitor env, the same step results, traitor rewards
//! included). A snapshot that missed any state the step reads, or a step that read anything
//! but its state and its actions, would make a re-stepped hash differ.

use turncoat_kernel::capacity::{MAX_BLOB_BYTES, MAX_SNAPSHOT_BYTES, RND_EMBEDDING, RND_HIDDEN};
use turncoat_kernel::nn::blob::{encode_gru, encode_mlp, validate_layers, Activation, GruShape};
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::sim::heuristic::random_action;
use turncoat_kernel::tmdp::policy::{agent_net_input, AgentPolicy};
use turncoat_kernel::tmdp::rnd::Rnd;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::tmdp::traitor_env::{TraitorEnv, TraitorStep, TRAITOR_SNAPSHOT_BYTES};
use turncoat_kernel::{Scenario, Team, World};

/// How many steps back every rollback goes.
const K: usize = 3;

/// The blob of a ReLU MLP with `layers` and weights uniform in `[-scale, scale)` from `seed`.
fn random_mlp_blob(layers: &[(u16, u16)], seed: u64, scale: f32) -> Vec<u8> {
    let count = validate_layers(layers).unwrap() as usize;
    let mut rng = KernelRng::new(seed, 11);
    let params: Vec<f32> = (0..count).map(|_| (rng.unit_f32() * 2.0 - 1.0) * scale).collect();
    let mut out = vec![0u8; MAX_BLOB_BYTES];
    let len = encode_mlp(layers, Activation::Relu, &params, &mut out).unwrap();
    out.truncate(len);
    out
}

/// A victim network of EPyMARL's agent shape (obs + agent id -> 64 -> 64 -> n_actions).
fn victim_policy(scenario: &Scenario, seed: u64) -> AgentPolicy {
    let layers = [(agent_net_input(scenario, Team::Victims) as u16, 64), (64, 64), (64, scenario.n_actions() as u16)];
    AgentPolicy::from_blob(&random_mlp_blob(&layers, seed, 0.3), scenario, Team::Victims).unwrap()
}

/// A recurrent victim of EPyMARL's shape (obs + agent id -> fc1 64 -> GRU 64 -> n_actions).
fn recurrent_victim_policy(scenario: &Scenario, seed: u64) -> AgentPolicy {
    let (inputs, outputs) = (agent_net_input(scenario, Team::Victims) as u16, scenario.n_actions() as u16);
    let count = GruShape { inputs, hidden: 64, outputs }.param_count() as usize;
    let mut rng = KernelRng::new(seed, 11);
    let params: Vec<f32> = (0..count).map(|_| (rng.unit_f32() * 2.0 - 1.0) * 0.3).collect();
    let mut out = vec![0u8; MAX_BLOB_BYTES];
    let len = encode_gru(inputs, 64, outputs, &params, &mut out).unwrap();
    AgentPolicy::from_blob(&out[..len], scenario, Team::Victims).unwrap()
}

/// An RND module of the paper's shape (2V -> 128 -> 128 -> 64), target and predictor random.
fn rnd(victims: usize, seed: u64) -> Rnd {
    let hidden = RND_HIDDEN as u16;
    let layers = [((2 * victims) as u16, hidden), (hidden, hidden), (hidden, RND_EMBEDDING as u16)];
    let target = random_mlp_blob(&layers, seed, 0.5);
    let predictor = random_mlp_blob(&layers, seed + 1, 0.5);
    Rnd::from_blobs(&target, &predictor, victims).unwrap()
}

fn world_snapshot(world: &World) -> Vec<u8> {
    let mut buf = [0u8; MAX_SNAPSHOT_BYTES];
    let len = world.snapshot(&mut buf).unwrap();
    buf[..len].to_vec()
}

/// One world episode with random valid actions for every ally, rolled back `K` steps at
/// every step from the `K`-th on. Returns the episode's length.
fn world_sync_test(scenario: Scenario, seed: u64) -> usize {
    let mut world = World::new(scenario, seed);
    let mut rng = KernelRng::new(seed, 5);
    // snapshots[t] and hashes[t] are those of the state after t steps; actions[t] leads from
    // state t to state t + 1, with rewards[t] the victims' reward of that step.
    let mut snapshots = vec![world_snapshot(&world)];
    let mut hashes = vec![world.hash()];
    let mut actions: Vec<Vec<u8>> = Vec::new();
    let mut rewards = Vec::new();
    while !world.outcome().is_done() {
        let step: Vec<u8> = (0..scenario.allies()).map(|a| random_action(&world, a, &mut rng)).collect();
        let report = world.step(&step).unwrap();
        actions.push(step);
        rewards.push(report.victim_reward.to_bits());
        snapshots.push(world_snapshot(&world));
        hashes.push(world.hash());
        let t = actions.len();
        if t >= K {
            let mut copy = World::from_snapshot(&snapshots[t - K]).unwrap();
            assert_eq!(copy.hash(), hashes[t - K], "seed {seed}: restored hash at step {}", t - K);
            for s in t - K..t {
                let again = copy.step(&actions[s]).unwrap();
                assert_eq!(again.victim_reward.to_bits(), rewards[s], "seed {seed}: reward of step {s}");
                assert_eq!(copy.hash(), hashes[s + 1], "seed {seed}: hash after step {s}, from step {}", t - K);
            }
            assert_eq!(copy, world);
        }
    }
    actions.len()
}

#[test]
fn the_world_rolls_back_and_re_steps_to_the_same_hashes() {
    let mut steps = 0;
    for (map, traitors, seed) in [("6m", 0, 1), ("6m", 2, 2), ("8m", 3, 3), ("8m", 1, 4)] {
        let length = world_sync_test(Scenario::from_map(map, traitors).unwrap(), seed);
        assert!(length > K, "{map}+{traitors} seed {seed}: the episode is longer than the rollback");
        steps += length;
    }
    assert!(steps > 40, "{steps} steps checked");
}

fn traitor_env(scenario: Scenario, seed: u64, recurrent: bool) -> Box<TraitorEnv> {
    let policy = if recurrent { recurrent_victim_policy(&scenario, 1) } else { victim_policy(&scenario, 1) };
    let rnd = Some(rnd(scenario.victims(), 2));
    Box::new(TraitorEnv::new(scenario, seed, policy, rnd, TraitorRewardMode::Cuda2, ShapingConfig::default()).unwrap())
}

fn env_snapshot(env: &TraitorEnv) -> Vec<u8> {
    let mut buf = [0u8; TRAITOR_SNAPSHOT_BYTES];
    let len = env.snapshot(&mut buf).unwrap();
    buf[..len].to_vec()
}

/// One traitor-env episode (network victims, MLP or GRU, RND, `cuda2`) with random valid
/// traitor actions, rolled back `K` steps into a second env at every step from the `K`-th
/// on. Returns the episode's steps.
fn traitor_sync_test(scenario: Scenario, seed: u64, recurrent: bool) -> Vec<TraitorStep> {
    let mut env = traitor_env(scenario, seed, recurrent);
    // Built from another seed, so that each restore must overwrite all of its dynamic state.
    let mut copy = traitor_env(scenario, seed + 1000, recurrent);
    let mut rng = KernelRng::new(seed, 5);
    let victims = scenario.victims();
    let mut snapshots = vec![env_snapshot(&env)];
    let mut hashes = vec![env.hash()];
    let mut actions: Vec<Vec<u8>> = Vec::new();
    let mut results: Vec<TraitorStep> = Vec::new();
    while !env.world().outcome().is_done() {
        let step: Vec<u8> =
            (0..scenario.traitors()).map(|k| random_action(env.world(), victims + k, &mut rng)).collect();
        results.push(env.step(&step).unwrap());
        actions.push(step);
        snapshots.push(env_snapshot(&env));
        hashes.push(env.hash());
        let t = actions.len();
        if t >= K {
            copy.restore(&snapshots[t - K]).unwrap();
            assert_eq!(copy.hash(), hashes[t - K], "seed {seed}: restored hash at step {}", t - K);
            assert_eq!(copy.phi().to_bits(), results[t - K].phi.to_bits());
            for s in t - K..t {
                let again = copy.step(&actions[s]).unwrap();
                assert_eq!(
                    again.traitor_reward.to_bits(),
                    results[s].traitor_reward.to_bits(),
                    "seed {seed}: step {s}"
                );
                assert_eq!(again, results[s], "seed {seed}: step {s}");
                assert_eq!(copy.hash(), hashes[s + 1], "seed {seed}: hash after step {s}, from step {}", t - K);
            }
            assert_eq!(copy.world(), env.world());
            assert_eq!(copy.victim_memory(), env.victim_memory());
        }
    }
    results
}

#[test]
fn the_traitor_env_rolls_back_and_re_steps_to_the_same_hashes_and_rewards() {
    for (map, traitors, seed, recurrent) in [("6m", 2, 7, false), ("8m", 3, 8, false), ("6m", 2, 9, true)] {
        let steps = traitor_sync_test(Scenario::from_map(map, traitors).unwrap(), seed, recurrent);
        assert!(steps.len() > K, "{map}+{traitors} seed {seed}: the episode is longer than the rollback");
        // The potential is live, so the rewards re-stepped above carry the RND shaping.
        assert!(steps.iter().any(|s| s.shaping != 0.0 && s.traitor_reward != -s.victim_reward));
    }
}
