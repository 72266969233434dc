//! The recurrent agent's two unrolls against a plain one: the learner's batched unroll
//! (time-major rows, longest episodes first, one GRU step per time step for the whole batch)
//! and the runner's (hidden states carried per environment while environments finish at
//! different steps) must both equal stepping each episode's agents on their own from a zero
//! state.

use candle_core::{Device, Tensor};
use turncoat_host::train::agent_net::{AgentKind, AgentNet};
use turncoat_host::train::chooser::{AgentMemory, RandomChooser};
use turncoat_host::train::episode::{Episode, EpisodeBatch, EpisodeShape};
use turncoat_host::train::runner::{ActionChooser, EpisodeRunner};
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::Scenario;

fn scenario() -> Scenario {
    Scenario::new(3, 0, 2).unwrap()
}

fn rnn(shape: &EpisodeShape, seed: u64) -> AgentNet {
    AgentNet::new(AgentKind::Rnn, shape.agent_input(), shape.actions, &mut KernelRng::new(seed, 1)).unwrap()
}

/// Agent `agent`'s input at step `t` of `e`: observation then agent-id one-hot.
fn input(shape: &EpisodeShape, e: &Episode, t: usize, agent: usize) -> Vec<f32> {
    let n = shape.agents;
    let mut row = e.obs[(t * n + agent) * shape.obs..(t * n + agent + 1) * shape.obs].to_vec();
    row.extend((0..n).map(|k| f32::from(u8::from(k == agent))));
    row
}

/// Every output of episode `e`, `[(T + 1) x agents][actions]`, stepping its agents one time
/// step at a time from a zero state.
fn plain_unroll(net: &AgentNet, shape: &EpisodeShape, e: &Episode) -> Vec<Vec<f32>> {
    let n = shape.agents;
    let mut hidden: Option<Tensor> = None;
    let mut out = Vec::new();
    for t in 0..=e.len {
        let rows: Vec<f32> = (0..n).flat_map(|agent| input(shape, e, t, agent)).collect();
        let x = Tensor::from_vec(rows, (n, shape.agent_input()), &Device::Cpu).unwrap();
        let (q, next) = net.step(&x, hidden.as_ref()).unwrap();
        let q = q.to_vec2::<f32>().unwrap();
        out.extend(q);
        hidden = next;
    }
    out
}

fn random_episodes(count: usize) -> Vec<Episode> {
    let mut runner = EpisodeRunner::new(scenario(), count);
    let mut rng = KernelRng::new(9, 0);
    let seeds: Vec<u64> = (0..count as u64).collect();
    let mut chooser = RandomChooser { actions: scenario().n_actions(), rng: &mut rng };
    runner.run(&seeds, &mut chooser).unwrap()
}

#[test]
fn the_batched_unroll_equals_each_episode_stepped_alone() {
    let shape = EpisodeShape::victims(&scenario());
    let episodes = random_episodes(7);
    let lengths: Vec<usize> = episodes.iter().map(|e| e.len).collect();
    let distinct = {
        let mut l = lengths.clone();
        l.sort_unstable();
        l.dedup();
        l.len()
    };
    assert!(distinct >= 3, "the batch should mix episode lengths, got {lengths:?}");
    let net = rnn(&shape, 3);
    let refs: Vec<&Episode> = episodes.iter().collect();
    let batch = EpisodeBatch::new(&refs, &shape, |r| r).unwrap();
    let all = net.forward_batch(&batch).unwrap().to_vec2::<f32>().unwrap();
    assert_eq!(all.len(), batch.agent_rows);
    // The rows of step t + 1 at the transitions' next_rows, those of step t at now_rows: read
    // every (episode, t, agent) back through them and compare with the plain unroll.
    let now = batch.now_rows.to_vec1::<u32>().unwrap();
    let next = batch.next_rows.to_vec1::<u32>().unwrap();
    let n = shape.agents;
    let mut transition = 0;
    let mut compared = 0;
    for e in &episodes {
        let plain = plain_unroll(&net, &shape, e);
        for t in 0..e.len {
            for agent in 0..n {
                let k = transition * n + agent;
                for (row, step) in [(now[k], t), (next[k], t + 1)] {
                    for (b, p) in all[row as usize].iter().zip(&plain[step * n + agent]) {
                        assert!((b - p).abs() <= 1e-5, "step {step} agent {agent}: batched {b}, plain {p}");
                    }
                    compared += 1;
                }
            }
            transition += 1;
        }
    }
    assert_eq!(transition, batch.transitions);
    assert!(compared > 100);
}

/// Random play that keeps, for every environment, the outputs the agent memory gave it at
/// each of its steps.
struct Recording<'a> {
    net: &'a AgentNet,
    memory: AgentMemory,
    random: RandomChooser<'a>,
    outputs: Vec<Vec<Vec<f32>>>,
}

impl ActionChooser for Recording<'_> {
    fn choose(&mut self, envs: &[usize], inputs: &[f32], avail: &[u8], actions: &mut [u32]) -> anyhow::Result<()> {
        let out = self.memory.step(self.net, envs, inputs)?;
        let width = out.len() / envs.len();
        for (slot, &k) in envs.iter().enumerate() {
            self.outputs[k].push(out[slot * width..(slot + 1) * width].to_vec());
        }
        self.random.choose(envs, inputs, avail, actions)
    }
}

/// The agent memory the runner's choosers use gives each environment the outputs of the
/// plain unroll of the episode it recorded, although the environments finish at different
/// steps (the memory keeps the hidden states of those still running in place).
#[test]
fn the_runner_carries_each_environments_hidden_state() {
    let shape = EpisodeShape::victims(&scenario());
    let net = rnn(&shape, 4);
    let worlds = 6;
    let mut runner = EpisodeRunner::new(scenario(), worlds);
    let mut rng = KernelRng::new(1, 1);
    let seeds: Vec<u64> = (100..106).collect();
    let mut chooser = Recording {
        net: &net,
        memory: AgentMemory::new(&net, shape.agents),
        random: RandomChooser { actions: shape.actions, rng: &mut rng },
        outputs: vec![Vec::new(); worlds],
    };
    let episodes = runner.run(&seeds, &mut chooser).unwrap();
    let lengths: Vec<usize> = episodes.iter().map(|e| e.len).collect();
    assert!(lengths.iter().any(|&l| l != lengths[0]), "environments should finish at different steps: {lengths:?}");
    let n = shape.agents;
    for (k, e) in episodes.iter().enumerate() {
        let plain = plain_unroll(&net, &shape, e);
        assert_eq!(chooser.outputs[k].len(), e.len);
        for (t, out) in chooser.outputs[k].iter().enumerate() {
            let want: Vec<f32> = (0..n).flat_map(|agent| plain[t * n + agent].clone()).collect();
            for (o, w) in out.iter().zip(&want) {
                assert!((o - w).abs() <= 1e-5, "env {k} step {t}: runner {o}, plain {w}");
            }
        }
    }
}

/// The recurrent agent's outputs depend on the past (the hidden state is not ignored): the
/// same observation after different histories gives different values.
#[test]
fn the_hidden_state_carries_history() {
    let shape = EpisodeShape::victims(&scenario());
    let net = rnn(&shape, 5);
    let x = Tensor::ones((1, shape.agent_input()), candle_core::DType::F32, &Device::Cpu).unwrap();
    let (first, h) = net.step(&x, None).unwrap();
    let (second, _) = net.step(&x, h.as_ref()).unwrap();
    let (a, b) = (first.to_vec2::<f32>().unwrap(), second.to_vec2::<f32>().unwrap());
    assert!(a[0].iter().zip(&b[0]).any(|(p, q)| (p - q).abs() > 1e-4), "{a:?} vs {b:?}");
    assert_eq!(net.hidden_width(), 64);
}
