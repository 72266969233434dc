//! The traitor environment end to end: the kernel's own victim forward pass, the RND
//! potential, the three reward methods and the PBRS telescoping property.

use turncoat_host::fixture::{
    gru_blob, mlp_blob, param_count, random_gru_victim_blob, random_mlp_blob, random_params, random_rnd_blobs,
    random_victim_blob, recurrent_victim_shape, rnd_layers, victim_layers,
};
use turncoat_kernel::nn::blob::BlobError;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::sim::heuristic::random_action;
use turncoat_kernel::tmdp::policy::{AgentPolicy, PolicyError};
use turncoat_kernel::tmdp::rnd::Rnd;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::tmdp::traitor_env::{
    RestoreError, TraitorEnv, TraitorEnvError, MAX_RESTORED_PHI, TRAITOR_SNAPSHOT_BYTES,
};
use turncoat_kernel::{Behaviour, Scenario, StepError, Team};
use turncoat_tests::random_traitor_episode;

fn rnd_module(victims: usize, seed: u64) -> Rnd {
    let (target, predictor) = random_rnd_blobs(victims, seed, 0.5);
    Rnd::from_blobs(&target, &predictor, victims).unwrap()
}

/// A traitor env with a random victim network (which tends to wander: episodes truncate).
fn env(map: &str, traitors: usize, mode: TraitorRewardMode, seed: u64) -> TraitorEnv {
    let scenario = Scenario::from_map(map, traitors).unwrap();
    let policy = AgentPolicy::from_blob(&random_victim_blob(&scenario, 1), &scenario, Team::Victims).unwrap();
    env_with(scenario, policy, mode, seed)
}

/// A traitor env whose victims focus fire (they fight, so episodes end in terminal states).
fn fighting_env(map: &str, traitors: usize, seed: u64) -> TraitorEnv {
    let scenario = Scenario::from_map(map, traitors).unwrap();
    env_with(scenario, AgentPolicy::Scripted(Behaviour::FocusFire), TraitorRewardMode::Cuda2, seed)
}

fn env_with(scenario: Scenario, policy: AgentPolicy, mode: TraitorRewardMode, seed: u64) -> TraitorEnv {
    let rnd = Some(rnd_module(scenario.victims(), 2));
    TraitorEnv::new(scenario, seed, policy, rnd, mode, ShapingConfig::default()).unwrap()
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
        let steps = random_traitor_episode(&mut env, seed);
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
        for step in random_traitor_episode(&mut env, 4) {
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
    let policy = AgentPolicy::from_blob(&mlp_blob(&layers, &params), &scenario, Team::Victims).unwrap();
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
    let scripted = AgentPolicy::Scripted(Behaviour::FocusFire);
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
    assert!(AgentPolicy::from_blob(&random_victim_blob(&s8, 1), &s6, Team::Victims).is_err());
    assert!(AgentPolicy::from_blob(&[1, 2, 3], &s6, Team::Victims).is_err());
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

/// A predictor whose weights are finite but whose output overflows (the last bias 1e20,
/// squared past `f32::MAX`) is accepted by the refresh, as any well-formed blob is; the next
/// `cuda2` step then refuses with the RND error (the C ABI's `KERNEL_ERROR`) instead of a NaN
/// reward, and leaves the environment as it was.
#[test]
fn an_overflowing_potential_fails_the_step_and_changes_nothing() {
    let mut env = env("6m", 2, TraitorRewardMode::Cuda2, 8);
    let layers = rnd_layers(6);
    let mut params = random_params(param_count(&layers), 40, 0.5);
    *params.last_mut().unwrap() = 1e20;
    env.replace_predictor(&mlp_blob(&layers, &params)).unwrap();
    let hash = env.hash();
    let phi = env.phi();
    assert!(phi.is_finite());
    let refused = env.step(&[1, 1]);
    assert_eq!(refused.err(), Some(TraitorEnvError::Rnd(turncoat_kernel::tmdp::rnd::RndError::NonFinitePotential)));
    assert_eq!((env.hash(), env.phi()), (hash, phi));
    // A sound predictor again, and the same step goes through.
    let (_, predictor) = random_rnd_blobs(6, 2, 0.5);
    env.replace_predictor(&predictor).unwrap();
    let step = env.step(&[1, 1]).unwrap();
    assert!(step.traitor_reward.is_finite() && step.shaping.is_finite());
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

/// A 6m + 2 traitor env with random recurrent victims (fc1 64 -> GRU 64), RND, `cuda2`.
fn gru_env(seed: u64) -> Box<TraitorEnv> {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let policy = AgentPolicy::from_blob(&random_gru_victim_blob(&scenario, 3, 0.3), &scenario, Team::Victims).unwrap();
    assert_eq!(policy.hidden_width(), 64);
    let rnd = Some(rnd_module(scenario.victims(), 2));
    Box::new(TraitorEnv::new(scenario, seed, policy, rnd, TraitorRewardMode::Cuda2, ShapingConfig::default()).unwrap())
}

fn snapshot_of(env: &TraitorEnv) -> Vec<u8> {
    let mut buf = [0u8; TRAITOR_SNAPSHOT_BYTES];
    let len = env.snapshot(&mut buf).unwrap();
    buf[..len].to_vec()
}

/// Where the stored Phi sits in a snapshot of `victims` victims with hidden width `width`:
/// before the width varint, the count varint and the `victims * width` values.
fn phi_offset(len: usize, victims: usize, width: usize) -> usize {
    let values = victims * width;
    let varint = |v: usize| {
        if v < 128 {
            1
        } else if v < 1 << 14 {
            2
        } else {
            3
        }
    };
    len - 4 * values - varint(values) - varint(width) - 4
}

/// Steps `env` `k` times with random traitors from `rng`; returns each step's victims'
/// actions and the hash after it.
fn record(env: &mut TraitorEnv, k: usize, rng: &mut KernelRng) -> Vec<(Vec<u8>, u64)> {
    let victims = env.scenario().victims();
    let mut steps = Vec::new();
    while steps.len() < k && !env.world().outcome().is_done() {
        let actions: Vec<u8> =
            (0..env.scenario().traitors()).map(|t| random_action(env.world(), victims + t, rng)).collect();
        env.step(&actions).unwrap();
        let victim_actions = env.world().units()[..victims].iter().map(|u| u.action).collect();
        steps.push((victim_actions, env.hash()));
    }
    steps
}

/// The hidden states start at zero, move as the victims act, and are zero again after a
/// reset.
#[test]
fn gru_victims_start_every_episode_from_zero_hidden_states() {
    let mut env = gru_env(5);
    assert!(env.victim_memory().values(6, 64).all(|v| v == 0.0));
    let zero_hash = env.hash();
    record(&mut env, 3, &mut KernelRng::new(5, 1));
    assert!(env.victim_memory().values(6, 64).any(|v| v != 0.0));
    env.reset(5).unwrap();
    assert!(env.victim_memory().values(6, 64).all(|v| v == 0.0));
    assert_eq!(env.hash(), zero_hash);
}

/// Snapshot in mid-episode, step `k` times, restore (into the same env and into one of
/// another seed and history), step again with the same traitor actions: the same victim
/// actions and hashes. The hidden states matter: the same snapshot with them zeroed makes
/// the victims decide differently.
#[test]
fn gru_victims_resume_the_same_decisions_after_a_restore() {
    let k = 12;
    let mut env = gru_env(11);
    record(&mut env, 8, &mut KernelRng::new(11, 1));
    let snapshot = snapshot_of(&env);
    assert!(snapshot.len() > 6 * 64 * 4, "the hidden states are in the snapshot");
    let first = record(&mut env, k, &mut KernelRng::new(11, 2));
    assert_eq!(first.len(), k, "the episode outlasts the test");

    env.restore(&snapshot).unwrap();
    assert_eq!(record(&mut env, k, &mut KernelRng::new(11, 2)), first);
    let mut other = gru_env(999);
    record(&mut other, 5, &mut KernelRng::new(999, 1));
    other.restore(&snapshot).unwrap();
    assert_eq!(record(&mut other, k, &mut KernelRng::new(11, 2)), first);

    // Zero the stored hidden values (still a valid snapshot): the victims' decisions change.
    let mut zeroed = snapshot.clone();
    let values = zeroed.len() - 6 * 64 * 4;
    zeroed[values..].fill(0);
    other.restore(&zeroed).unwrap();
    assert!(other.victim_memory().values(6, 64).all(|v| v == 0.0));
    let forgetful = record(&mut other, k, &mut KernelRng::new(11, 2));
    let actions = |steps: &[(Vec<u8>, u64)]| steps.iter().map(|s| s.0.clone()).collect::<Vec<_>>();
    assert_ne!(actions(&forgetful), actions(&first), "the hidden states drive the victims' decisions");
}

/// A snapshot with a NaN or negative Phi, a NaN hidden value, or the wrong magic or version
/// is refused with its error and leaves the environment bit for bit as it was.
#[test]
fn gru_env_refuses_corrupted_snapshots_and_stays_unchanged() {
    let mut env = gru_env(21);
    record(&mut env, 6, &mut KernelRng::new(21, 1));
    let good = snapshot_of(&env);
    let at = phi_offset(good.len(), 6, 64);
    assert_eq!(good[at..at + 4], env.phi().to_le_bytes(), "Phi found where the format puts it");
    assert!(env.phi() > 0.0);
    record(&mut env, 2, &mut KernelRng::new(21, 2));
    let before = env.hash();
    let with = |at: usize, bytes: &[u8]| {
        let mut bad = good.clone();
        bad[at..at + bytes.len()].copy_from_slice(bytes);
        bad
    };
    let cases = [
        (with(at, &f32::NAN.to_le_bytes()), RestoreError::BadPotential { bits: f32::NAN.to_bits() }),
        (with(at, &(-0.5f32).to_le_bytes()), RestoreError::BadPotential { bits: (-0.5f32).to_bits() }),
        (with(at, &f32::INFINITY.to_le_bytes()), RestoreError::BadPotential { bits: f32::INFINITY.to_bits() }),
        (with(good.len() - 4, &f32::NAN.to_le_bytes()), RestoreError::NonFiniteHidden { index: 6 * 64 - 1 }),
        (with(0, b"TCWS"), RestoreError::WrongMagic),
        (with(4, &[2]), RestoreError::WrongVersion { found: 2 }),
    ];
    for (bytes, error) in cases {
        assert_eq!(env.restore(&bytes), Err(TraitorEnvError::Restore(error)));
        assert_eq!(env.hash(), before, "{error:?} changed the environment");
    }
    // A snapshot of scripted victims has no hidden states for this GRU policy.
    let mlp = env_with(
        Scenario::from_map("6m", 2).unwrap(),
        AgentPolicy::Scripted(Behaviour::Stop),
        TraitorRewardMode::Cuda2,
        1,
    );
    assert_eq!(
        env.restore(&snapshot_of(&mlp)),
        Err(TraitorEnvError::Restore(RestoreError::HiddenWidth { snapshot: 0, env: 64 }))
    );
    assert_eq!(env.hash(), before);
    env.restore(&good).unwrap();
    assert_eq!(snapshot_of(&env), good);
}

/// A GRU blob of the wrong shape is refused by the victim policy with the blob's own error.
#[test]
fn a_gru_blob_of_the_wrong_shape_is_refused() {
    let s6 = Scenario::from_map("6m", 2).unwrap();
    let s8 = Scenario::from_map("8m", 2).unwrap();
    let err = AgentPolicy::from_blob(&random_gru_victim_blob(&s8, 1, 0.3), &s6, Team::Victims).unwrap_err();
    assert!(err.to_string().contains("victim policy maps 88 -> 14, the scenario needs 66 -> 12"), "{err}");
    // A blob whose widths name a hidden of 64 but whose parameters are one short.
    let shape = recurrent_victim_shape(&s6);
    let count = shape.param_count() as usize;
    let mut blob = gru_blob(shape.inputs, shape.hidden, shape.outputs, &vec![0.0; count]);
    blob.truncate(blob.len() - 4);
    assert_eq!(AgentPolicy::from_blob(&blob, &s6, Team::Victims).unwrap_err(), PolicyError::Blob(BlobError::Truncated));
}

/// A predictor whose potential is finite but so large (the last bias 1.5e19, squared to
/// about 2.25e38) that `beta * gamma * Phi'` overflows: the `cuda2` step refuses with
/// `NonFiniteReward` and leaves the env as it was (issue 14, finding 2's
/// `traitor_reward = -inf`).
#[test]
fn a_reward_that_overflows_refuses_the_step() {
    let mut env = gru_env(31);
    let good = snapshot_of(&env);
    let layers = rnd_layers(6);
    let mut params = random_params(param_count(&layers), 40, 0.5);
    *params.last_mut().unwrap() = 1.5e19;
    env.replace_predictor(&mlp_blob(&layers, &params)).unwrap();
    let before = env.hash();
    assert_eq!(env.step(&[1, 1]).err(), Some(TraitorEnvError::NonFiniteReward));
    assert_eq!(env.hash(), before);
    let (_, predictor) = random_rnd_blobs(6, 2, 0.5);
    env.replace_predictor(&predictor).unwrap();
    env.restore(&good).unwrap();
    assert!(env.step(&[1, 1]).unwrap().traitor_reward.is_finite());
}

/// An RND predictor whose output overflows on every state (the last bias 1e20, squared
/// past `f32::MAX`).
fn overflowing_predictor(victims: usize) -> Vec<u8> {
    let layers = rnd_layers(victims);
    let mut params = random_params(param_count(&layers), 40, 0.5);
    *params.last_mut().unwrap() = 1e20;
    mlp_blob(&layers, &params)
}

/// A reset whose new episode's potential overflows refuses with the RND error, as a step
/// does, and changes nothing: world, generator, stored Phi and the victims' hidden states
/// (so the hash) are the old episode's, and the env steps on from there.
#[test]
fn a_refused_reset_changes_nothing() {
    let mut env = gru_env(41);
    record(&mut env, 5, &mut KernelRng::new(41, 1));
    let (_, sound) = random_rnd_blobs(6, 2, 0.5);
    env.replace_predictor(&overflowing_predictor(6)).unwrap();
    let (hash, phi, snapshot) = (env.hash(), env.phi(), snapshot_of(&env));
    assert!(env.victim_memory().values(6, 64).any(|v| v != 0.0), "the hidden states have moved");
    assert_eq!(
        env.reset(7).err(),
        Some(TraitorEnvError::Rnd(turncoat_kernel::tmdp::rnd::RndError::NonFinitePotential))
    );
    assert_eq!((env.hash(), env.phi().to_bits()), (hash, phi.to_bits()));
    assert_eq!(snapshot_of(&env), snapshot);
    // With a sound predictor the same reset goes through and starts from zero hidden states.
    env.replace_predictor(&sound).unwrap();
    env.reset(7).unwrap();
    assert_ne!(env.hash(), hash);
    assert!(env.victim_memory().values(6, 64).all(|v| v == 0.0));
}

/// A restore takes only potentials a run can give: the env's own predictor's `Phi` of the
/// restored world at any size, any value in `[0, MAX_RESTORED_PHI]` (a predictor replaced
/// since), and nothing else; a refusal leaves the env as it was.
#[test]
fn restore_refuses_potentials_no_run_gives() {
    let mut env = gru_env(51);
    record(&mut env, 4, &mut KernelRng::new(51, 1));
    let good = snapshot_of(&env);
    let at = phi_offset(good.len(), 6, 64);
    let with_phi = |phi: f32| {
        let mut bytes = good.clone();
        bytes[at..at + 4].copy_from_slice(&phi.to_le_bytes());
        bytes
    };
    let before = env.hash();
    for phi in [1e30f32, 3e38, MAX_RESTORED_PHI * 1.01, f32::MAX] {
        let refused = env.restore(&with_phi(phi));
        assert_eq!(refused, Err(TraitorEnvError::Restore(RestoreError::BadPotential { bits: phi.to_bits() })), "{phi}");
        assert_eq!(env.hash(), before, "Phi {phi} changed the env");
    }
    for phi in [0.0f32, 0.5, MAX_RESTORED_PHI] {
        env.restore(&with_phi(phi)).unwrap();
        assert_eq!(env.phi().to_bits(), phi.to_bits());
    }
    // A predictor whose potential is above the bound: its env's own snapshots restore.
    let layers = rnd_layers(6);
    let mut params = random_params(param_count(&layers), 40, 0.5);
    *params.last_mut().unwrap() = 1e5;
    env.replace_predictor(&mlp_blob(&layers, &params)).unwrap();
    env.reset(52).unwrap();
    assert!(env.phi() > MAX_RESTORED_PHI, "{}", env.phi());
    let large = snapshot_of(&env);
    let hash = env.hash();
    env.restore(&good).unwrap();
    env.restore(&large).unwrap();
    assert_eq!(env.hash(), hash);
}

/// A GRU state lies in [-1, 1] (`tanh` and convex combinations of it from zero): a restored
/// hidden value outside is refused, one at the edge is taken.
#[test]
fn restore_refuses_hidden_states_no_gru_gives() {
    let mut env = gru_env(61);
    record(&mut env, 4, &mut KernelRng::new(61, 1));
    let good = snapshot_of(&env);
    let before = env.hash();
    let first_value = good.len() - 4 * 6 * 64;
    let with_value = |index: usize, value: f32| {
        let mut bytes = good.clone();
        let at = first_value + 4 * index;
        bytes[at..at + 4].copy_from_slice(&value.to_le_bytes());
        bytes
    };
    for (index, value) in [(0, 1e6f32), (7, -1.0001), (6 * 64 - 1, 1.0 + f32::EPSILON)] {
        let refused = env.restore(&with_value(index, value));
        let error = RestoreError::HiddenOutOfRange { index: index as u32 };
        assert_eq!(refused, Err(TraitorEnvError::Restore(error)), "{value}");
        assert!(error.to_string().contains("outside [-1, 1]"), "{error}");
        assert_eq!(env.hash(), before, "hidden value {value} changed the env");
    }
    for value in [1.0f32, -1.0] {
        env.restore(&with_value(3, value)).unwrap();
        assert_eq!(env.victim_memory().values(6, 64).nth(3), Some(value));
    }
}
