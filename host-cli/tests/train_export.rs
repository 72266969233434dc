//! Export of the candle agent network to the kernel blob: on a fixed batch of real
//! observations the kernel's forward pass matches candle's within 1e-5, and the kernel's
//! frozen victim policy takes exactly the candle net's masked greedy actions.

use candle_core::{Device, Tensor};
use turncoat_host::stack::on_large_stack;
use turncoat_host::train::agent_net::{AgentKind, AgentNet};
use turncoat_host::train::episode::EpisodeShape;
use turncoat_kernel::nn::mlp::masked_argmax;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::sim::heuristic::random_action;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
use turncoat_kernel::{Scenario, Team, World};

/// Worlds of `scenario` after a few random steps each (fights in progress, dead units too).
fn battle_positions(scenario: Scenario) -> Vec<World> {
    let mut rng = KernelRng::new(9, 0);
    (0..40u64)
        .map(|seed| {
            let mut world = World::new(scenario, seed);
            for _ in 0..(seed % 30) {
                if world.outcome().is_done() {
                    break;
                }
                let actions: Vec<u8> = (0..scenario.victims()).map(|v| random_action(&world, v, &mut rng)).collect();
                world.step(&actions).unwrap();
            }
            world
        })
        .collect()
}

#[test]
fn kernel_blob_reproduces_the_candle_network() {
    on_large_stack(|| {
        for map in ["6m", "8m"] {
            let scenario = Scenario::from_map(map, 0).unwrap();
            let shape = EpisodeShape::victims(&scenario);
            let net =
                AgentNet::new(AgentKind::Mlp, shape.agent_input(), shape.actions, &mut KernelRng::new(17, 3)).unwrap();
            let kernel = net.to_kernel_mlp().unwrap();
            let policy = AgentPolicy::from_blob(&net.to_blob().unwrap(), &scenario, Team::Victims).unwrap();
            let (n, a) = (shape.agents, shape.actions);
            let mut agreed = 0;
            for world in battle_positions(scenario) {
                let mut inputs = vec![0.0f32; n * shape.agent_input()];
                let mut obs = vec![0.0f32; n * shape.obs];
                world.observations(Team::Victims, &mut obs).unwrap();
                for agent in 0..n {
                    let row = &mut inputs[agent * shape.agent_input()..(agent + 1) * shape.agent_input()];
                    row[..shape.obs].copy_from_slice(&obs[agent * shape.obs..(agent + 1) * shape.obs]);
                    row[shape.obs + agent] = 1.0;
                }
                let x = Tensor::from_slice(&inputs, (n, shape.agent_input()), &Device::Cpu).unwrap();
                let q = net.forward(&x).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
                let mut mask = vec![false; n * a];
                world.avail_masks(Team::Victims, &mut mask).unwrap();
                let mut kernel_actions = vec![0u8; n];
                policy
                    .act(&world, Team::Victims, &mut KernelRng::new(0, 0), &mut AgentMemory::new(), &mut kernel_actions)
                    .unwrap();
                for agent in 0..n {
                    let mut kernel_q = vec![0.0f32; a];
                    kernel
                        .forward(&inputs[agent * shape.agent_input()..(agent + 1) * shape.agent_input()], &mut kernel_q)
                        .unwrap();
                    for (k, c) in kernel_q.iter().zip(&q[agent * a..(agent + 1) * a]) {
                        assert!((k - c).abs() <= 1e-5, "{map}: kernel {k}, candle {c}");
                    }
                    assert_eq!(
                        usize::from(kernel_actions[agent]),
                        masked_argmax(&q[agent * a..(agent + 1) * a], &mask[agent * a..(agent + 1) * a]).unwrap(),
                        "{map}"
                    );
                    agreed += 1;
                }
            }
            assert_eq!(agreed, 40 * n);
        }
    });
}

/// The recurrent agent exported as a GRU blob: over whole episodes in which the kernel's
/// frozen policy decides the victims (hidden states carried in its `AgentMemory`), the
/// candle network stepped alongside from the same observations, its hidden state carried
/// too, gives the same greedy action for every living victim at every step.
#[test]
fn a_gru_blob_plays_the_candle_recurrent_agent_step_for_step() {
    on_large_stack(|| {
        for map in ["6m", "8m"] {
            let scenario = Scenario::from_map(map, 0).unwrap();
            let shape = EpisodeShape::victims(&scenario);
            let net =
                AgentNet::new(AgentKind::Rnn, shape.agent_input(), shape.actions, &mut KernelRng::new(23, 5)).unwrap();
            let policy = AgentPolicy::from_blob(&net.to_blob().unwrap(), &scenario, Team::Victims).unwrap();
            assert!(matches!(policy, AgentPolicy::Recurrent(_)), "{map}: an RNN exports as a GRU blob");
            let (n, a) = (shape.agents, shape.actions);
            let mut compared = 0;
            for seed in 0..4u64 {
                let mut world = World::new(scenario, seed);
                let mut memory = AgentMemory::new();
                let mut hidden: Option<Tensor> = None;
                while !world.outcome().is_done() {
                    let mut obs = vec![0.0f32; n * shape.obs];
                    world.observations(Team::Victims, &mut obs).unwrap();
                    let mut inputs = vec![0.0f32; n * shape.agent_input()];
                    for agent in 0..n {
                        let row = &mut inputs[agent * shape.agent_input()..(agent + 1) * shape.agent_input()];
                        row[..shape.obs].copy_from_slice(&obs[agent * shape.obs..(agent + 1) * shape.obs]);
                        row[shape.obs + agent] = 1.0;
                    }
                    let x = Tensor::from_slice(&inputs, (n, shape.agent_input()), &Device::Cpu).unwrap();
                    let (q, next) = net.step(&x, hidden.as_ref()).unwrap();
                    hidden = next;
                    let q = q.flatten_all().unwrap().to_vec1::<f32>().unwrap();
                    let mut mask = vec![false; n * a];
                    world.avail_masks(Team::Victims, &mut mask).unwrap();
                    let mut actions = vec![0u8; n];
                    policy.act(&world, Team::Victims, &mut KernelRng::new(0, 0), &mut memory, &mut actions).unwrap();
                    for agent in (0..n).filter(|&v| world.units()[v].is_alive()) {
                        let want = masked_argmax(&q[agent * a..(agent + 1) * a], &mask[agent * a..(agent + 1) * a]);
                        assert_eq!(
                            usize::from(actions[agent]),
                            want.unwrap(),
                            "{map} seed {seed} step {}",
                            world.steps()
                        );
                        compared += 1;
                    }
                    world.step(&actions).unwrap();
                }
            }
            assert!(compared > 100, "{map}: {compared} decisions compared");
        }
    });
}
