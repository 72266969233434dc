//! The traitor-env step through the C ABI next to the direct Rust call: (8+2)m-vs-8m with an
//! 8m victim MLP and the RND module (cuda2), one environment and a batch of 64.
//!
//! Both sides do the same work per step: read the traitors' masks, pick actions from them
//! with the same cheap rule, step, and reset with the next seed when the episode is done.
//! The difference is the ABI's cost: the panic boundary, the pointer and length checks, and
//! the step record.

use std::ptr;

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use turncoat::*;
use turncoat_host::fixture::{random_rnd_blobs, random_victim_blob};
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::rnd::Rnd;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::tmdp::traitor_env::TraitorEnv;
use turncoat_kernel::{Scenario, Team};

const TRAITORS: usize = 2;
const BATCH: usize = 64;

struct Blobs {
    victim: Vec<u8>,
    target: Vec<u8>,
    predictor: Vec<u8>,
}

fn blobs(scenario: &Scenario) -> Blobs {
    let (target, predictor) = random_rnd_blobs(scenario.victims(), 2, 0.5);
    Blobs { victim: random_victim_blob(scenario, 1), target, predictor }
}

/// The `k`-th available action of each traitor (`k` cycling with `counter`).
fn pick(masks: &[u8], n_actions: usize, counter: &mut usize, out: &mut [u8]) {
    for (row, slot) in masks.chunks_exact(n_actions).zip(out.iter_mut()) {
        let count = row.iter().filter(|&&m| m != 0).count();
        *counter = counter.wrapping_add(7);
        let mut k = *counter % count;
        for (action, &m) in row.iter().enumerate() {
            if m != 0 {
                if k == 0 {
                    *slot = action as u8;
                    break;
                }
                k -= 1;
            }
        }
    }
}

fn kernel_env(scenario: Scenario, b: &Blobs, seed: u64) -> Box<TraitorEnv> {
    let policy = AgentPolicy::from_blob(&b.victim, &scenario, Team::Victims).unwrap();
    let rnd = Rnd::from_blobs(&b.target, &b.predictor, scenario.victims()).unwrap();
    let env = TraitorEnv::new(scenario, seed, policy, Some(rnd), TraitorRewardMode::Cuda2, ShapingConfig::default());
    Box::new(env.unwrap())
}

fn abi_env(b: &Blobs, seed: u64) -> *mut turncoat_traitor_env {
    let desc = turncoat_scenario {
        victims: 8,
        traitors: TRAITORS as u32,
        enemies: 8,
        seed,
        method: turncoat_method::Cuda2 as u32,
        ..Default::default()
    };
    let mut env = ptr::null_mut();
    // SAFETY: local description and blobs, live for the call.
    let status = unsafe {
        turncoat_traitor_env_new(
            &desc,
            b.victim.as_ptr(),
            b.victim.len(),
            b.target.as_ptr(),
            b.target.len(),
            b.predictor.as_ptr(),
            b.predictor.len(),
            &mut env,
        )
    };
    assert_eq!(status, turncoat_status::Ok);
    env
}

/// Direct Rust: masks, pick, step, reset when done.
fn rust_step(env: &mut TraitorEnv, masks: &mut [bool], bytes: &mut [u8], counter: &mut usize, seed: &mut u64) {
    env.avail_masks(masks).unwrap();
    for (byte, &m) in bytes.iter_mut().zip(masks.iter()) {
        *byte = u8::from(m);
    }
    let mut actions = [0u8; TRAITORS];
    pick(bytes, 14, counter, &mut actions);
    let step = env.step(black_box(&actions)).unwrap();
    if step.outcome.is_done() {
        *seed += 1;
        env.reset(*seed).unwrap();
    }
    black_box(step);
}

/// The same through the ABI.
fn abi_step(env: *mut turncoat_traitor_env, masks: &mut [u8], counter: &mut usize, seed: &mut u64) {
    let mut actions = [0u8; TRAITORS];
    let mut result = turncoat_traitor_step_result::default();
    // SAFETY: a live handle and local buffers.
    unsafe {
        assert_eq!(turncoat_traitor_env_action_masks(env, masks.as_mut_ptr(), masks.len()), turncoat_status::Ok);
        pick(masks, 14, counter, &mut actions);
        let status = turncoat_traitor_env_step(env, black_box(actions.as_ptr()), TRAITORS, &mut result);
        assert_eq!(status, turncoat_status::Ok);
        if result.outcome != turncoat_outcome::Running {
            *seed += 1;
            assert_eq!(turncoat_traitor_env_reset(env, *seed), turncoat_status::Ok);
        }
    }
    black_box(result);
}

fn ffi_step(c: &mut Criterion) {
    let scenario = Scenario::from_map("8m", TRAITORS).unwrap();
    let b = blobs(&scenario);
    let mut group = c.benchmark_group("ffi_step");
    let mut counter = 0usize;
    let mut seed = 1000u64;

    let mut env = kernel_env(scenario, &b, 0);
    let mut masks = vec![false; 14 * TRAITORS];
    let mut bytes = vec![0u8; 14 * TRAITORS];
    group.throughput(Throughput::Elements(1));
    group.bench_function("rust/(8+2)m cuda2", |bench| {
        bench.iter(|| rust_step(&mut env, &mut masks, &mut bytes, &mut counter, &mut seed))
    });

    let handle = abi_env(&b, 0);
    group.bench_function("c_abi/(8+2)m cuda2", |bench| {
        bench.iter(|| abi_step(handle, &mut bytes, &mut counter, &mut seed))
    });
    // SAFETY: created above, freed once.
    unsafe { turncoat_traitor_env_free(handle) };

    group.throughput(Throughput::Elements(BATCH as u64));
    let mut envs: Vec<Box<TraitorEnv>> = (0..BATCH as u64).map(|k| kernel_env(scenario, &b, k)).collect();
    group.bench_function("rust_loop64/(8+2)m cuda2", |bench| {
        bench.iter(|| {
            for env in envs.iter_mut() {
                rust_step(env, &mut masks, &mut bytes, &mut counter, &mut seed);
            }
        })
    });
    drop(envs);

    let handles: Vec<*mut turncoat_traitor_env> = (0..BATCH as u64).map(|k| abi_env(&b, k)).collect();
    let mut actions = [0u8; BATCH * TRAITORS];
    let mut results = vec![turncoat_traitor_step_result::default(); BATCH];
    let mut statuses = vec![turncoat_status::Ok; BATCH];
    group.bench_function("c_abi_batch64/(8+2)m cuda2", |bench| {
        bench.iter(|| {
            // SAFETY: live distinct handles and local buffers.
            unsafe {
                for (k, &env) in handles.iter().enumerate() {
                    turncoat_traitor_env_action_masks(env, bytes.as_mut_ptr(), bytes.len());
                    pick(&bytes, 14, &mut counter, &mut actions[k * TRAITORS..][..TRAITORS]);
                }
                let status = turncoat_traitor_env_step_batch(
                    handles.as_ptr(),
                    BATCH,
                    actions.as_ptr(),
                    actions.len(),
                    results.as_mut_ptr(),
                    BATCH,
                    statuses.as_mut_ptr(),
                    BATCH,
                );
                assert_eq!(status, turncoat_status::Ok);
                for (k, result) in results.iter().enumerate() {
                    if result.outcome != turncoat_outcome::Running {
                        seed += 1;
                        turncoat_traitor_env_reset(handles[k], seed);
                    }
                }
            }
            black_box(&results);
        })
    });
    for handle in handles {
        // SAFETY: created above, freed once.
        unsafe { turncoat_traitor_env_free(handle) };
    }
    group.finish();
}

criterion_group!(benches, ffi_step);
criterion_main!(benches);
