//! What one core does with candle's f32 matrix product, at the shapes of a learner update
//! (docs/PERFORMANCE.md, "Floating-point work of one learner update") and at large ones: the
//! rate an update's achieved GFLOP/s is compared with.
//!
//! Each bench is one `a [m x k] . b [k x n]` (2 m k n FLOPs, criterion's "elements"), the
//! operands built once. Run it on one core: `RAYON_NUM_THREADS=1 taskset -c 1 cargo bench -p
//! turncoat-benches --bench gemm` (candle's CPU product may use a thread pool).

use candle_core::{Device, Tensor};
use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};

/// `(name, m, k, n)`: the forward products of a traitor update on (6+2)m-vs-6m at T = 21
/// (1,408 agent rows, 672 transitions), a weight gradient's transposed product, the 8m
/// victims' first layer (32 episodes of 30 steps, 8 agents), and square products.
const SHAPES: [(&str, usize, usize, usize); 9] = [
    ("agent_fc1_6m2", 1408, 72, 64),
    ("agent_fc2_6m2", 1408, 64, 64),
    ("agent_head_6m2", 1408, 64, 12),
    ("hypernet_6m2", 672, 146, 64),
    ("fc1_weight_grad_6m2", 72, 1408, 64),
    ("agent_fc1_8m", 7936, 88, 64),
    ("square_256", 256, 256, 256),
    ("square_512", 512, 512, 512),
    ("square_1024", 1024, 1024, 1024),
];

/// A `rows x cols` tensor of small deterministic values (no zeros, so nothing is skipped).
fn filled(rows: usize, cols: usize, salt: usize) -> Tensor {
    let values: Vec<f32> = (0..rows * cols).map(|i| (((i * 7 + salt) % 13) as f32 - 6.0) * 0.05 + 0.01).collect();
    Tensor::from_vec(values, (rows, cols), &Device::Cpu).expect("the shape holds the values")
}

fn bench_gemm(c: &mut Criterion) {
    let mut group = c.benchmark_group("gemm_f32");
    for (name, m, k, n) in SHAPES {
        let (a, b) = (filled(m, k, 1), filled(k, n, 2));
        group.throughput(Throughput::Elements((2 * m * k * n) as u64));
        group.bench_function(name, |bench| bench.iter(|| black_box(&a).matmul(black_box(&b)).unwrap()));
    }
    group.finish();
}

criterion_group!(benches, bench_gemm);
criterion_main!(benches);
