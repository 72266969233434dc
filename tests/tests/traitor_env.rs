//! The traitor environment end to end: the kernel's own victim forward pass, the RND
//! potential, the three reward methods and the PBRS telescoping property.

use turncoat_host::fixture::{
    mlp_blob, param_count, random_mlp_blob, random_rnd_blobs, random_victim_blob, rnd_layers, victim_layers,
};
use turncoat_kernel::heuristic::random_action;
use turncoat_kernel::rnd::Rnd;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::traitor_env::{TraitorEnv, TraitorEnvError, TRAITOR_SNAPSHOT_BYTES};
use turncoat_kernel::victim_policy::VictimPolicy;
use turncoat_kernel::{Behaviour, Scenario, StepError};

fn rnd_module(victims: usize, seed: u64) -> Rnd {
    let (target, predictor) = random_rnd_blobs(victims, seed, 0.5);
    Rnd::from_blobs(&target, &predictor, victims).unwrap()
}

/// A traitor env with a random victim network (which tends to wander: episodes truncate).
fn env(map: &str, traitors: usize, mode: TraitorRewardMode, seed: u64) -> TraitorEnv {
    let scenario = Scenario::from_map(map, traitors).unwrap();
    let policy = VictimPolicy::from_blob(&random_victim_blob(&scenario, 1), &scenario).unwrap();
    env_with(scenario, policy, mode, seed)
}

/// A traitor env whose victims focus fire (they fight, so episodes end in terminal states).
fn fighting_env(map: &str, traitors: usize, seed: u64) -> TraitorEnv {
    let scenario = Scenario::from_map(map, traitors).unwrap();
    env_with(scenario, VictimPolicy::Scripted(Behaviour::FocusFire), TraitorRewardMode::Cuda2, seed)
}

fn env_with(scenario: Scenario, policy: VictimPolicy, mode: TraitorRewardMode, seed: u64) -> TraitorEnv {
    let rnd = Some(rnd_module(scenario.victims(), 2));
    TraitorEnv::new(scenario, seed, policy, rnd, mode, ShapingConfig::default()).unwrap()
}

/// Runs an episode with random traitors; returns its steps.
fn run_episode(env: &mut TraitorEnv, seed: u64) -> Vec<turncoat_kernel::traitor_env::TraitorStep> {
    let mut rng = KernelRng::new(seed, 7);
    let victims = env.scenario().victims();
    let mut steps = Vec::new();
    while !env.world().outcome().is_done() {
        let actions: Vec<u8> =
            (0..env.scenario().traitors()).map(|k| random_action(env.world(), victims + k, &mut rng)).collect();
        steps.push(env.step(&actions).unwrap());
    }
    steps
}

/// PBRS telescoping (Ng et al. 1999; the paper's invariance argument): with Phi(terminal) = 0,
/// sum_t gamma^t (gamma Phi(s_{t+1}) - Phi(s_t)) = -Phi(s_0). Checked on recorded cuda2
/// episodes that end in a terminal state, and on the traitor reward itself:
/// sum_t gamma^t (r_T + r_V) = beta * (-Phi(s_0)).
#[test]
fn shaping_telescopes_on_a_recorded_terminal_episode() {
    let mut checked = 0;
    for seed in 0..20 {
        let mut env = fighting_env("6m", 2, seed);
        let phi0 = env.phi();
        assert!(phi0 > 0.0, "different random nets give a positive potential");
        let steps = run_episode(&mut env, seed);
        if !steps.last().unwrap().outcome.is_terminal() {
            continue;
        }
        let gamma = 0.99f64;
        let (mut shaped, mut reward_gap, mut discount) = (0.0f64, 0.0f64, 1.0f64);
        for step in &steps {
            shaped += discount * f64::from(step.shaping);
            reward_gap += discount * f64::from(step.traitor_reward + step.victim_reward);
            discount *= gamma;
        }
        let tolerance = 1e-4 * f64::from(phi0).max(1.0);
        assert!((shaped + f64::from(phi0)).abs() < tolerance, "seed {seed}: {shaped} vs {}", -phi0);
        assert!((reward_gap + 10.0 * f64::from(phi0)).abs() < 10.0 * tolerance + 1e-4);
        // Consecutive steps share the potential: Phi(s') of one is Phi(s) of the next.
        for pair in steps.windows(2) {
            assert_eq!(pair[0].phi_next, pair[1].phi);
        }
        checked += 1;
    }
    assert!(checked >= 3, "only {checked} terminal episodes in 20 seeds");
}

/// Dynamic PBRS: a predictor refreshed between steps changes Phi(s', t') but the stored
/// Phi(s, t) carries over, so the sum still telescopes to -Phi(s_0, 0).
#[test]
fn shaping_telescopes_with_a_predictor_refreshed_mid_episode() {
    let scenario = Scenario::from_map("6m", 1).unwrap();
    let shape = rnd_layers(scenario.victims());
    for seed in 0..20 {
        let mut env = fighting_env("6m", 1, seed);
        let phi0 = env.phi();
        let mut rng = KernelRng::new(seed, 7);
        let (mut shaped, mut discount, mut t) = (0.0f64, 1.0f64, 0u64);
        let mut last = None;
        while !env.world().outcome().is_done() {
            if t % 5 == 4 {
                env.replace_predictor(&random_mlp_blob(&shape, 100 + t, 0.5)).unwrap();
            }
            let action = random_action(env.world(), scenario.victims(), &mut rng);
            let step = env.step(&[action]).unwrap();
            shaped += discount * f64::from(step.shaping);
            discount *= 0.99;
            t += 1;
            last = Some(step.outcome);
        }
        if last.unwrap().is_terminal() {
            assert!((shaped + f64::from(phi0)).abs() < 1e-4 * f64::from(phi0).max(1.0));
            return;
        }
    }
    panic!("no terminal episode in 20 seeds");
}

#[test]
fn the_three_methods_compute_their_rewards() {
    for mode in TraitorRewardMode::ALL {
        let mut env = env("8m", 2, mode, 4);
        for step in run_episode(&mut env, 4) {
            let expected = match mode {
                TraitorRewardMode::MinusR => -step.victim_reward,
                TraitorRewardMode::Rnd => -step.victim_reward + 10.0 * step.phi_next,
                TraitorRewardMode::Cuda2 => -step.victim_reward + 10.0 * step.shaping,
            };
            assert!((step.traitor_reward - expected).abs() < 1e-5 * expected.abs().max(1.0));
        }
    }
}

/// The victims act through the kernel's forward pass: a network whose only non-zero
/// parameter is the bias of "stop" makes every alive victim stop, every step.
#[test]
fn victims_follow_the_network_greedily() {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let layers = victim_layers(&scenario);
    let n = scenario.n_actions();
    let count = param_count(&layers);
    let mut params = vec![0.0f32; count];
    params[count - n + 1] = 1.0; // last layer bias of action 1 (stop)
    let policy = VictimPolicy::from_blob(&mlp_blob(&layers, &params), &scenario).unwrap();
    let mut env =
        TraitorEnv::new(scenario, 3, policy, None, TraitorRewardMode::MinusR, ShapingConfig::default()).unwrap();
    for step in 0..5 {
        env.step(&[1, 1]).unwrap();
        for v in 0..6 {
            let unit = env.world().units()[v];
            let expected = if unit.is_alive() { 1 } else { 0 };
            assert_eq!(unit.action, expected, "step {step} victim {v}");
        }
    }
}

#[test]
fn construction_errors() {
    let s6 = Scenario::from_map("6m", 2).unwrap();
    let scripted = VictimPolicy::Scripted(Behaviour::FocusFire);
    let cfg = ShapingConfig::default();
    let no_traitors = Scenario::from_map("6m", 0).unwrap();
    assert_eq!(
        TraitorEnv::new(no_traitors, 1, scripted.clone(), None, TraitorRewardMode::MinusR, cfg).err(),
        Some(TraitorEnvError::NoTraitors)
    );
    assert_eq!(
        TraitorEnv::new(s6, 1, scripted.clone(), None, TraitorRewardMode::Cuda2, cfg).err(),
        Some(TraitorEnvError::MissingRnd)
    );
    let wrong_rnd = Some(rnd_module(8, 1));
    assert!(matches!(
        TraitorEnv::new(s6, 1, scripted, wrong_rnd, TraitorRewardMode::Cuda2, cfg).err(),
        Some(TraitorEnvError::RndVictims { rnd: 8, scenario: 6 })
    ));
    // An 8m policy does not fit 6m.
    let s8 = Scenario::from_map("8m", 2).unwrap();
    assert!(VictimPolicy::from_blob(&random_victim_blob(&s8, 1), &s6).is_err());
    assert!(VictimPolicy::from_blob(&[1, 2, 3], &s6).is_err());
}

#[test]
fn invalid_steps_leave_the_environment_unchanged() {
    let mut env = env("6m", 2, TraitorRewardMode::Cuda2, 8);
    let hash = env.hash();
    assert!(matches!(env.step(&[1]), Err(TraitorEnvError::Step(StepError::WrongActionCount { .. }))));
    assert!(matches!(env.step(&[1, 0]), Err(TraitorEnvError::Step(StepError::ForbiddenAction { agent: 1, .. }))));
    assert!(matches!(env.step(&[1, 40]), Err(TraitorEnvError::Step(StepError::ForbiddenAction { .. }))));
    assert!(env.replace_predictor(&[0u8; 10]).is_err());
    assert_eq!(env.hash(), hash);
    assert!(env.restore(&[1, 2, 3]).is_err());
    assert_eq!(env.hash(), hash);
}

#[test]
fn snapshots_restore_and_continue_identically() {
    let mut a = env("8m", 3, TraitorRewardMode::Cuda2, 21);
    let mut rng = KernelRng::new(1, 1);
    for _ in 0..6 {
        let actions: Vec<u8> = (0..3).map(|k| random_action(a.world(), 8 + k, &mut rng)).collect();
        a.step(&actions).unwrap();
    }
    let mut buf = [0u8; TRAITOR_SNAPSHOT_BYTES];
    let len = a.snapshot(&mut buf).unwrap();
    let mut b = env("8m", 3, TraitorRewardMode::Cuda2, 999);
    b.restore(&buf[..len]).unwrap();
    assert_eq!(a.hash(), b.hash());
    while !a.world().outcome().is_done() {
        let actions: Vec<u8> = (0..3).map(|k| random_action(a.world(), 8 + k, &mut rng)).collect();
        assert_eq!(a.step(&actions).unwrap(), b.step(&actions).unwrap());
        assert_eq!(a.hash(), b.hash());
    }
}
