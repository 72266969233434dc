//! Recurrent traitors (`train-traitors --agent rnn`): the exported GRU blob plays its test
//! episodes as the trained network does, each traitor carrying its own hidden state from
//! zero at the reset. The reference is PyTorch's `GRUCell` written out by hand in f64 from
//! the checkpoint's tensors, independent of both the kernel's and candle's code.

use std::collections::HashMap;

use candle_core::Tensor;
use turncoat_host::fixture::random_victim_blob;
use turncoat_host::play::traitor_policy;
use turncoat_host::stack::on_large_stack;
use turncoat_host::train::agent_net::AgentKind;
use turncoat_host::train::session::Session;
use turncoat_host::train::{contract::Algo, options::TrainOptions};
use turncoat_host::traitors::evaluation::{play_episode, Keep};
use turncoat_host::traitors::setup::TraitorSetup;
use turncoat_host::traitors::training::TraitorTraining;
use turncoat_host::traitors::Method;
use turncoat_kernel::capacity::MAX_ACTIONS;
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::{Scenario, Team};

/// A weight matrix `[rows][cols]` or a bias `[rows]`, as f64.
struct Param {
    rows: usize,
    cols: usize,
    values: Vec<f64>,
}

fn param(tensors: &HashMap<String, Tensor>, key: &str) -> Param {
    let t = tensors.get(key).unwrap_or_else(|| panic!("no tensor {key}"));
    let dims = t.dims().to_vec();
    let values = t.flatten_all().unwrap().to_vec1::<f32>().unwrap().into_iter().map(f64::from).collect();
    Param { rows: dims[0], cols: dims.get(1).copied().unwrap_or(1), values }
}

/// `w x + b`.
fn affine(w: &Param, b: &Param, x: &[f64]) -> Vec<f64> {
    assert_eq!(w.cols, x.len());
    (0..w.rows).map(|r| b.values[r] + (0..w.cols).map(|c| w.values[r * w.cols + c] * x[c]).sum::<f64>()).collect()
}

fn sigmoid(v: f64) -> f64 {
    1.0 / (1.0 + (-v).exp())
}

/// EPyMARL's `RNNAgent`: fc1 -> ReLU -> GRUCell -> fc2.
struct HandGru {
    fc1: (Param, Param),
    ih: (Param, Param),
    hh: (Param, Param),
    fc2: (Param, Param),
}

impl HandGru {
    fn new(tensors: &HashMap<String, Tensor>, prefix: &str) -> Self {
        let p = |name: &str| param(tensors, &format!("{prefix}.{name}"));
        Self {
            fc1: (p("fc1.weight"), p("fc1.bias")),
            ih: (p("rnn.weight_ih"), p("rnn.bias_ih")),
            hh: (p("rnn.weight_hh"), p("rnn.bias_hh")),
            fc2: (p("fc2.weight"), p("fc2.bias")),
        }
    }

    /// The outputs for `x`, updating `h`.
    fn step(&self, x: &[f64], h: &mut [f64]) -> Vec<f64> {
        let h1: Vec<f64> = affine(&self.fc1.0, &self.fc1.1, x).into_iter().map(|v| v.max(0.0)).collect();
        let gi = affine(&self.ih.0, &self.ih.1, &h1);
        let gh = affine(&self.hh.0, &self.hh.1, h);
        let n_h = h.len();
        for j in 0..n_h {
            let r = sigmoid(gi[j] + gh[j]);
            let z = sigmoid(gi[n_h + j] + gh[n_h + j]);
            let n = (gi[2 * n_h + j] + r * gh[2 * n_h + j]).tanh();
            h[j] = (1.0 - z) * n + z * h[j];
        }
        affine(&self.fc2.0, &self.fc2.1, h)
    }
}

/// The first index of the largest available value, and the gap to the runner-up.
fn greedy(values: &[f64], mask: &[bool]) -> (u8, f64) {
    let mut order: Vec<usize> = (0..values.len()).filter(|&a| mask[a]).collect();
    order.sort_by(|&a, &b| values[b].total_cmp(&values[a]).then(a.cmp(&b)));
    let gap = if order.len() > 1 { values[order[0]] - values[order[1]] } else { f64::INFINITY };
    (order[0] as u8, gap)
}

fn recurrent_run(algo: Algo) -> (TraitorSetup, Vec<u8>, HashMap<String, Tensor>) {
    let scenario = Scenario::new(3, 2, 3).unwrap();
    let shaping = ShapingConfig::new(10.0, 0.99).unwrap();
    let setup = TraitorSetup::new(scenario, random_victim_blob(&scenario, 9), None, TraitorRewardMode::MinusR, shaping)
        .unwrap();
    let out = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("traitors-rnn-{}", algo.name()));
    let _ = std::fs::remove_dir_all(&out);
    let mut opts = TrainOptions::new(scenario, algo, 800, 3, out.clone());
    opts.set_agent(AgentKind::Rnn);
    opts.eval_every = 400;
    opts.eval_episodes = 4;
    opts.envs = 4;
    opts.updates_per_episode = 1.0;
    let trainee = TraitorTraining::new(setup.clone(), Method::MINUS_R, 4, 3, None).unwrap();
    let mut session = Session::with_trainee(opts, trainee).unwrap();
    session.run().unwrap();
    let blob = std::fs::read(out.join("traitor.blob")).unwrap();
    let mut tensors = HashMap::new();
    session.algorithm.export(&mut tensors).unwrap();
    (setup, blob, tensors)
}

#[test]
fn a_recurrent_traitor_blob_plays_as_the_trained_network_with_each_traitors_memory() {
    on_large_stack(|| {
        for (algo, prefix) in [(Algo::Qmix, "agent"), (Algo::Mappo, "actor")] {
            let (setup, blob, tensors) = recurrent_run(algo);
            let policy = traitor_policy(&blob, &setup.scenario).unwrap();
            assert!(matches!(*policy, AgentPolicy::Recurrent(_)), "{algo:?}: a GRU blob loads as a recurrent policy");
            assert_eq!(policy.hidden_width(), 64);
            let hand = HandGru::new(&tensors, prefix);
            let s = setup.scenario;
            let (victims, traitors, obs_size, n) =
                (s.victims(), s.traitors(), s.obs_size(Team::Traitors), s.n_actions());
            let (mut compared, mut memory_mattered) = (0, 0);
            for seed in 0..6u64 {
                let keep = Keep { record: true, heatmap_bins: 0 };
                let played = play_episode(&setup, None, &policy, 1_000 + seed, keep).unwrap();
                let record = played.record.unwrap();
                // The same battle stepped by hand: the recorded actions drive it, and at every
                // step each traitor's hand-computed greedy choice must be the recorded one.
                let mut env = setup.env_with(1_000 + seed, None).unwrap();
                let mut hidden = vec![vec![0.0f64; 64]; traitors];
                let mut obs = vec![0.0f32; traitors * obs_size];
                let mut masks = vec![false; traitors * n];
                for step in &record.steps {
                    env.observations(&mut obs).unwrap();
                    env.avail_masks(&mut masks).unwrap();
                    let chosen = &step.actions[victims..];
                    for k in 0..traitors {
                        let mut x: Vec<f64> =
                            obs[k * obs_size..(k + 1) * obs_size].iter().map(|&v| f64::from(v)).collect();
                        x.extend((0..traitors).map(|j| f64::from(u8::from(j == k))));
                        let mask = &masks[k * n..(k + 1) * n];
                        let fresh = hand.step(&x, &mut vec![0.0; 64]);
                        let q = hand.step(&x, &mut hidden[k]);
                        assert!(q.len() == n && q.len() <= MAX_ACTIONS);
                        let (action, gap) = greedy(&q, mask);
                        if gap > 1e-4 {
                            assert_eq!(chosen[k], action, "{algo:?} seed {seed} traitor {k}: kernel vs hand GRU");
                            compared += 1;
                        }
                        if greedy(&fresh, mask).0 != action {
                            memory_mattered += 1;
                        }
                    }
                    env.step(chosen).unwrap();
                    assert_eq!(env.world().hash(), step.hash);
                }
            }
            assert!(compared > 100, "{algo:?}: only {compared} clear choices compared");
            assert!(memory_mattered > 0, "{algo:?}: no choice depended on the hidden state (the test has no power)");
        }
    });
}

#[test]
fn a_recurrent_traitor_blob_of_other_widths_is_refused() {
    let victims_only = Scenario::new(3, 0, 3).unwrap();
    let traitors = Scenario::new(3, 2, 3).unwrap();
    // A victim-shaped GRU blob (victim obs + victim id): not a traitor network.
    let shape = turncoat_host::train::episode::EpisodeShape::victims(&victims_only);
    let net = turncoat_host::train::agent_net::AgentNet::new(
        AgentKind::Rnn,
        shape.agent_input(),
        shape.actions,
        &mut turncoat_kernel::rng::KernelRng::new(1, 1),
    )
    .unwrap();
    let err = traitor_policy(&net.to_blob().unwrap(), &traitors).unwrap_err();
    assert!(format!("{err:#}").contains("traitor obs + traitor id"), "{err:#}");
    let mut bytes = net.to_blob().unwrap();
    bytes.truncate(bytes.len() / 2);
    let err = traitor_policy(&bytes, &traitors).unwrap_err();
    assert!(format!("{err:#}").contains("traitor blob refused"), "{err:#}");
}
