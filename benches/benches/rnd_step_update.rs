//! The released RND recipe's per-step predictor update (`host-cli/src/rnd/step_trainer.rs`):
//! one single-state Adam step of the 12 -> 124 -> 124 -> 64 network of (6+2)m-vs-6m, with
//! the gradients accumulated as the released code does, on pre-generated map-coordinate
//! states cycled under `black_box`; the predictor's blob written and loaded into a traitor
//! environment, which the per-step recipe does once after every joint step; and the loaded
//! predictor copied into another environment, which it does for every other environment.
//!
//! `cargo bench -p turncoat-benches --bench rnd_step_update`

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use turncoat_host::rnd::net::RndNet;
use turncoat_host::rnd::recipe::Gradients;
use turncoat_host::rnd::step_trainer::StepTrainer;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::rnd::Rnd;

fn bench(c: &mut Criterion) {
    let target = RndNet::new(6, 124, &mut KernelRng::new(1, 41)).unwrap().to_blob().unwrap();
    let predictor = RndNet::new(6, 124, &mut KernelRng::new(1, 42)).unwrap().to_blob().unwrap();
    let mut trainer = StepTrainer::from_blobs(&target, &predictor, Gradients::Accumulated).unwrap();
    let mut rng = KernelRng::new(3, 1);
    let states: Vec<Vec<f32>> =
        (0..256).map(|_| (0..12).map(|_| (rng.unit_f32() * 3200.0).round() / 100.0).collect()).collect();
    let mut k = 0;
    c.bench_function("rnd_step_update/6m-2", |b| {
        b.iter(|| {
            k = (k + 1) % states.len();
            black_box(trainer.update(black_box(&states[k])).unwrap())
        })
    });
    let mut rnd = Rnd::from_blobs(&target, &predictor, 6).unwrap();
    c.bench_function("rnd_step_update/blob-and-reload", |b| {
        b.iter(|| {
            let blob = trainer.predictor_blob().unwrap();
            rnd.replace_predictor(black_box(&blob)).unwrap();
        })
    });
    let source = Box::new(rnd.clone());
    c.bench_function("rnd_step_update/copy-into-another-env", |b| {
        b.iter(|| rnd.set_predictor(black_box(source.predictor())).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
