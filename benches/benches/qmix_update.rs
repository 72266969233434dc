//! One QMIX update on `8m` shapes: a batch of 32 episodes (8 agents, 80 + 8 inputs, 14
//! actions, state 168), EPyMARL's agent 64-64 and mixer (embed 32, hypernet 64), double Q.
//!
//! The batch is 32 random-play episodes (their transition count is in the group name). The
//! stages of one update are benched apart as well: packing the batch into tensors, the loss
//! (online and target forward passes, mixers), backward, and the Adam step.

use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion};
use turncoat_host::train::chooser::RandomChooser;
use turncoat_host::train::episode::{Episode, EpisodeShape};
use turncoat_host::train::q_learner::{QConfig, QLearner, ValueMixer};
use turncoat_host::train::runner::EpisodeRunner;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::Scenario;

/// 32 random-play `8m` episodes (the scripted enemy ends most within 20-40 steps, about
/// what a trained policy's wins take too).
fn episodes(scenario: Scenario) -> Vec<Episode> {
    let mut runner = EpisodeRunner::new(scenario, 32);
    let mut rng = KernelRng::new(1, 0);
    let seeds: Vec<u64> = (0..32).collect();
    let mut chooser = RandomChooser { actions: scenario.n_actions(), rng: &mut rng };
    runner.run(&seeds, &mut chooser).unwrap()
}

fn bench_update(c: &mut Criterion) {
    let scenario = Scenario::from_map("8m", 0).unwrap();
    let shape = EpisodeShape::victims(&scenario);
    {
        let batch_episodes = episodes(scenario);
        let refs: Vec<&Episode> = batch_episodes.iter().collect();
        let transitions: usize = refs.iter().map(|e| e.len).sum();
        let mut learner =
            QLearner::new(ValueMixer::Qmix, shape, QConfig::default(), &mut KernelRng::new(1, 1)).unwrap();
        let mut group = c.benchmark_group(format!("qmix_update_8m_32ep_{transitions}steps"));
        group.sample_size(20);
        group.bench_function("whole_update", |b| b.iter(|| learner.train(black_box(&refs), 1).unwrap()));
        group.bench_function("pad_batch", |b| b.iter(|| learner.batch(black_box(&refs)).unwrap()));
        let batch = learner.batch(&refs).unwrap();
        group.bench_function("loss_forward", |b| b.iter(|| learner.loss(black_box(&batch)).unwrap()));
        group.bench_function("backward", |b| {
            b.iter_batched(|| learner.loss(&batch).unwrap(), |loss| loss.backward().unwrap(), BatchSize::SmallInput)
        });
        let grads = learner.loss(&batch).unwrap().backward().unwrap();
        group.bench_function("adam_step", |b| b.iter(|| learner.adam.step(black_box(&grads)).unwrap()));
        group.finish();
    }
}

criterion_group!(benches, bench_update);
criterion_main!(benches);
