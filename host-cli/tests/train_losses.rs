//! Gradient checks of the QMIX/VDN machinery on tiny networks: the double-Q TD target
//! against a plain-Rust recomputation, autograd against finite differences, the QMIX
//! mixer's monotonicity, and Adam with clipping against its closed form.

use candle_core::{Device, Tensor, Var};
use turncoat_host::train::adam::{Adam, AdamConfig};
use turncoat_host::train::agent_net::{AgentKind, AgentNet};
use turncoat_host::train::chooser::{greedy_action, RandomChooser};
use turncoat_host::train::episode::{Episode, EpisodeShape};
use turncoat_host::train::mixer::QMixer;
use turncoat_host::train::q_learner::{QConfig, QLearner, ValueMixer};
use turncoat_host::train::runner::EpisodeRunner;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::{Outcome, Scenario};

/// 3 victims against 2 enemies: small nets, fights that end both ways, and truncations.
fn tiny_scenario() -> Scenario {
    Scenario::new(3, 0, 2).unwrap()
}

/// Random-play episodes of `scenario` from fixed seeds; every other one is cut short and
/// marked truncated (the scripted enemy ends random battles long before the step limit), so
/// the batch holds terminal and truncated endings.
fn random_episodes(scenario: Scenario, count: usize) -> Vec<Episode> {
    let shape = EpisodeShape::victims(&scenario);
    let mut runner = EpisodeRunner::new(scenario, count);
    let mut rng = KernelRng::new(5, 0);
    let seeds: Vec<u64> = (0..count as u64).collect();
    let mut chooser = RandomChooser { actions: scenario.n_actions(), rng: &mut rng };
    let mut episodes = runner.run(&seeds, &mut chooser).unwrap();
    for e in episodes.iter_mut().step_by(2) {
        truncate(e, &shape, e.len / 2);
    }
    assert!(episodes.iter().any(|e| e.outcome == Outcome::Truncated), "no truncated episode");
    assert!(episodes.iter().any(|e| e.outcome.is_terminal()), "no terminal episode");
    episodes
}

/// Keeps the first `steps` steps of `e` and the view after them, as a step limit would.
fn truncate(e: &mut Episode, shape: &EpisodeShape, steps: usize) {
    let n = shape.agents;
    e.len = steps;
    e.obs.truncate((steps + 1) * n * shape.obs);
    e.state.truncate((steps + 1) * shape.state);
    e.avail.truncate((steps + 1) * n * shape.actions);
    e.actions.truncate(steps * n);
    e.rewards.truncate(steps);
    e.outcome = Outcome::Truncated;
}

/// A learner whose target network differs from its online one (so double Q matters).
fn learner(kind: ValueMixer, shape: EpisodeShape, agent: AgentKind) -> QLearner {
    let config = QConfig { standardise_rewards: false, agent, ..QConfig::default() };
    let learner = QLearner::new(kind, shape, config, &mut KernelRng::new(1, 1)).unwrap();
    let other = AgentNet::new(agent, shape.agent_input(), shape.actions, &mut KernelRng::new(2, 1)).unwrap();
    learner.target_agent.params.copy_from(&other.params).unwrap();
    learner
}

/// The VDN loss with double Q recomputed step by step through the kernel's forward pass.
#[test]
fn vdn_double_q_td_loss_matches_a_plain_recomputation() {
    let scenario = tiny_scenario();
    let shape = EpisodeShape::victims(&scenario);
    let episodes = random_episodes(scenario, 12);
    let learner = learner(ValueMixer::Vdn, shape, AgentKind::Mlp);
    let refs: Vec<&Episode> = episodes.iter().collect();
    let loss = learner.loss(&learner.batch(&refs).unwrap()).unwrap().to_scalar::<f32>().unwrap();

    let online = learner.agent.to_kernel_mlp().unwrap();
    let target = learner.target_agent.to_kernel_mlp().unwrap();
    let (n, a) = (shape.agents, shape.actions);
    let q_of = |net: &turncoat_kernel::nn::mlp::AgentMlp, e: &Episode, t: usize, agent: usize| -> Vec<f32> {
        let mut input = e.obs[(t * n + agent) * shape.obs..(t * n + agent + 1) * shape.obs].to_vec();
        input.extend((0..n).map(|k| f32::from(u8::from(k == agent))));
        let mut q = vec![0.0; a];
        net.forward(&input, &mut q).unwrap();
        q
    };
    let (mut sum, mut count) = (0.0f64, 0usize);
    for e in &episodes {
        for t in 0..e.len {
            let mut chosen = 0.0f64;
            let mut next = 0.0f64;
            for agent in 0..n {
                chosen += f64::from(q_of(&online, e, t, agent)[e.actions[t * n + agent] as usize]);
                let mask = &e.avail[((t + 1) * n + agent) * a..((t + 1) * n + agent + 1) * a];
                let best = greedy_action(&q_of(&online, e, t + 1, agent), mask).unwrap() as usize;
                next += f64::from(q_of(&target, e, t + 1, agent)[best]);
            }
            // Only a terminal last step stops the bootstrap; a truncated one does not.
            let terminal = t + 1 == e.len && e.outcome.is_terminal();
            let y = f64::from(e.rewards[t]) + if terminal { 0.0 } else { 0.99 * next };
            sum += (chosen - y).powi(2);
            count += 1;
        }
    }
    let expected = sum / count as f64;
    assert!((f64::from(loss) - expected).abs() <= 1e-4 * expected.max(1.0), "loss {loss}, expected {expected}");
}

/// Autograd's gradient of the QMIX loss agrees with central differences along a random
/// direction in each parameter tensor, for the agent and the mixer. The TD target is a
/// constant of the gradient by design; it depends on the online net only through the
/// double-Q argmax, which is piecewise constant, so the check holds the bootstrap actions
/// fixed (a step could flip a near tie and jump the loss). Directions rather than single
/// entries keep the check far from f32 noise and from single ReLU kinks.
#[test]
fn qmix_loss_gradient_matches_finite_differences() {
    qmix_gradient_check(AgentKind::Mlp, 6);
}

/// The same through the recurrent agent: the gradient flows back through every GRU step of
/// the batch's unroll (fc1, the cell's four tensors, fc2).
#[test]
fn qmix_loss_gradient_through_the_gru_matches_finite_differences() {
    qmix_gradient_check(AgentKind::Rnn, 8);
}

fn qmix_gradient_check(agent: AgentKind, agent_tensors: usize) {
    let scenario = tiny_scenario();
    let shape = EpisodeShape::victims(&scenario);
    let episodes = random_episodes(scenario, 6);
    let learner = learner(ValueMixer::Qmix, shape, agent);
    let refs: Vec<&Episode> = episodes.iter().collect();
    let batch = learner.batch(&refs).unwrap();
    let target_all = learner.target_agent.forward_batch(&batch).unwrap().detach();
    let next_actions =
        learner.next_actions(&batch, &learner.agent.forward_batch(&batch).unwrap(), &target_all).unwrap();
    let loss =
        || learner.td_loss(&batch, &learner.agent.forward_batch(&batch).unwrap(), &target_all, &next_actions).unwrap();
    // With the actions held fixed the loss is the full one at the starting point.
    let full = learner.loss(&batch).unwrap().to_scalar::<f32>().unwrap();
    assert_eq!(loss().to_scalar::<f32>().unwrap(), full);
    let grads = loss().backward().unwrap();
    let mixer_params = learner.mixer.params().unwrap();
    let vars: Vec<(&str, &Var)> = learner.agent.params.named().chain(mixer_params.named()).collect();
    let mut direction_rng = KernelRng::new(8, 8);
    for (name, var) in &vars {
        let values = var.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let grad = grads.get(var.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let raw: Vec<f64> = (0..values.len()).map(|_| f64::from(direction_rng.unit_f32()) * 2.0 - 1.0).collect();
        let norm = raw.iter().map(|d| d * d).sum::<f64>().sqrt();
        let direction: Vec<f64> = raw.iter().map(|d| d / norm).collect();
        let analytic: f64 = grad.iter().zip(&direction).map(|(&g, d)| f64::from(g) * d).sum();
        let eps = 1e-2;
        let loss_at = |step: f64| -> f64 {
            let moved: Vec<f32> =
                values.iter().zip(&direction).map(|(&v, d)| (f64::from(v) + step * d) as f32).collect();
            var.set(&Tensor::from_vec(moved, var.shape(), &Device::Cpu).unwrap()).unwrap();
            f64::from(loss().to_scalar::<f32>().unwrap())
        };
        let numeric = (loss_at(eps) - loss_at(-eps)) / (2.0 * eps);
        loss_at(0.0);
        assert!(
            (numeric - analytic).abs() <= 0.03 * analytic.abs() + 2e-3,
            "{name}: autograd {analytic}, finite differences {numeric}"
        );
    }
    assert_eq!(vars.len(), agent_tensors + 14);
}

/// `dQ_tot / dQ_i >= 0` for random agent values and states, and the mixer is not flat.
#[test]
fn qmix_mixer_is_monotonic_in_every_agent_value() {
    let (agents, state, rows) = (5, 23, 256);
    let mixer = QMixer::new(agents, state, &mut KernelRng::new(3, 3)).unwrap();
    let mut rng = KernelRng::new(4, 4);
    let mut uniform =
        |n: usize, scale: f32| -> Vec<f32> { (0..n).map(|_| (rng.unit_f32() * 2.0 - 1.0) * scale).collect() };
    let qs = Var::from_tensor(&Tensor::from_vec(uniform(rows * agents, 20.0), (rows, agents), &Device::Cpu).unwrap())
        .unwrap();
    let states = Tensor::from_vec(uniform(rows * state, 3.0), (rows, state), &Device::Cpu).unwrap();
    let q_tot = mixer.forward(qs.as_tensor(), &states).unwrap();
    // Rows are independent, so the gradient of the sum holds each row's own derivatives.
    let grads = q_tot.sum_all().unwrap().backward().unwrap();
    let d = grads.get(qs.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert!(
        d.iter().all(|&g| g >= 0.0),
        "a negative dQ_tot/dQ_i: {:?}",
        d.iter().copied().fold(f32::INFINITY, f32::min)
    );
    assert!(d.iter().filter(|&&g| g > 1e-6).count() > d.len() / 2);
}

/// Adam's first step moves each parameter by lr * g / (|g| + eps) after clipping the global
/// gradient norm; the moments follow torch's update.
#[test]
fn adam_first_step_with_clipping_matches_the_closed_form() {
    let var = Var::from_tensor(&Tensor::new(&[1.0f32, -2.0, 0.5], &Device::Cpu).unwrap()).unwrap();
    // loss = sum(c * x) has gradient c, norm 50, which clips to 10.
    let c = Tensor::new(&[30.0f32, -40.0, 0.0], &Device::Cpu).unwrap();
    let loss = (var.as_tensor() * &c).unwrap().sum_all().unwrap();
    let mut adam = Adam::new([("x".to_owned(), &var)], AdamConfig { lr: 0.1, ..AdamConfig::epymarl() });
    let report = adam.step(&loss.backward().unwrap()).unwrap();
    assert!((report.grad_norm - 50.0).abs() < 1e-4);
    let after = var.as_tensor().to_vec1::<f32>().unwrap();
    // m_hat = g and v_hat = g^2 on the first step, so the step is lr * sign(g) (g != 0).
    let expected = [1.0 - 0.1, -2.0 + 0.1, 0.5];
    for (a, e) in after.iter().zip(expected) {
        assert!((a - e).abs() < 1e-5, "{after:?}");
    }
    let moments = adam.flat_moments();
    // m = 0.1 * clipped g = 0.1 * (6, -8, 0); v = 0.001 * (36, 64, 0).
    let want = [0.6, -0.8, 0.0, 0.036, 0.064, 0.0];
    for (m, w) in moments.iter().zip(want) {
        assert!((m - w).abs() < 1e-5, "{moments:?}");
    }
}

/// PPO's clip: the surrogate's gradient vanishes once the ratio leaves `[1 - eps, 1 + eps]`
/// in the advantage's direction, and is `A * rho / rows` inside it.
#[test]
fn ppo_clip_stops_the_gradient_outside_the_trust_region() {
    use turncoat_host::train::mappo::ppo_policy_loss;
    let dev = &Device::Cpu;
    // Rows: ratio 1.5 with A > 0 (clipped), ratio 1.5 with A < 0 (not clipped: min takes the
    // unclipped, more pessimistic term), ratio 0.5 with A < 0 (clipped), ratio 1.1 (inside).
    let ratios = [1.5f32, 1.5, 0.5, 1.1];
    let advantages = [2.0f32, -2.0, -1.0, 3.0];
    let old = Tensor::new(&[0.0f32; 4], dev).unwrap();
    let log_pi = Var::from_tensor(&Tensor::new(&ratios.map(f32::ln), dev).unwrap()).unwrap();
    let adv = Tensor::new(&advantages, dev).unwrap();
    let entropy = Tensor::new(&[0.0f32; 4], dev).unwrap();
    let loss = ppo_policy_loss(log_pi.as_tensor(), &old, &adv, &entropy, 0.2, 0.01).unwrap();
    let expected_objective = (1.2 * 2.0 - 1.5 * 2.0 - 0.8 + 1.1 * 3.0) / 4.0;
    assert!((loss.to_scalar::<f32>().unwrap() + expected_objective).abs() < 1e-5);
    let grad = loss.backward().unwrap().get(log_pi.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
    // d(-rho A / 4)/d log_pi = -rho A / 4 where unclipped.
    let expected = [0.0, 1.5 * 2.0 / 4.0, 0.0, -1.1 * 3.0 / 4.0];
    for (g, e) in grad.iter().zip(expected) {
        assert!((g - e).abs() < 1e-5, "{grad:?}");
    }
}
