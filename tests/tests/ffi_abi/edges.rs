//! Refusals at the edges of the ABI: thread counts no machine has, buffers that are NULL or
//! overlap the call's inputs, what a poisoned vector says, and a traitor env's reset that
//! the kernel refuses. Each refusal changes nothing.

use std::process::Command;

use turncoat_host::fixture::{mlp_blob, param_count, random_params, rnd_layers};

use super::vector::{new_plain, new_vtraitor, Out};
use super::*;

fn plain_8m(seed: u64) -> turncoat_scenario {
    turncoat_scenario { map: c"8m".as_ptr(), victims: 0, traitors: 0, enemies: 0, seed, ..Default::default() }
}

/// The variable that makes this test binary, run again as a child, do the child's part.
const CHILD: &str = "TURNCOAT_EDGES_CHILD";

/// Runs `test` (this file's test of that name) in a child process with [`CHILD`] set: what
/// it does may abort a process (an allocation failure is no panic), so the parent only reads
/// the child's exit.
fn in_child(test: &str) -> std::process::Output {
    let exe = std::env::current_exe().unwrap();
    Command::new(exe).args([test, "--exact", "--nocapture", "--test-threads=1"]).env(CHILD, "1").output().unwrap()
}

/// `threads` = 2^40 asked every call to reserve 2^40 chunk slots: the first reset aborted
/// the process. It is clamped at `_new` to the environments (and the cap), reported by
/// `_sizes`, and the vector resets and steps. Run in a child so that an abort fails this
/// test instead of killing the whole test binary.
#[test]
fn a_huge_thread_count_is_clamped_and_steps() {
    if std::env::var_os(CHILD).is_none() {
        let child = in_child("edges::a_huge_thread_count_is_clamped_and_steps");
        let stderr = String::from_utf8_lossy(&child.stderr);
        assert!(child.status.success(), "the child failed ({}): {stderr}", child.status);
        assert!(String::from_utf8_lossy(&child.stdout).contains("1 passed"), "the child ran no test");
        return;
    }
    for threads in [1usize << 40, usize::MAX, TURNCOAT_VECTOR_MAX_THREADS + 1] {
        let v = new_plain(&plain_8m(5), 3, &[], threads).unwrap();
        assert_eq!(v.sizes().threads, 3, "{threads} threads for 3 environments");
        let mut out = Out::new(3, &v.sizes().env);
        assert_eq!(v.reset(&[], &mut out), S::Ok, "{}", last_error());
        let actions = pick(&out.masks, 14, &mut KernelRng::new(1, 1));
        assert_eq!(v.step(&actions, &mut out), S::Ok, "{}", last_error());
    }
    let v = new_plain(&plain_8m(5), 1000, &[], usize::MAX).unwrap();
    assert_eq!(v.sizes().threads, TURNCOAT_VECTOR_MAX_THREADS);
    let mut out = Out::new(1000, &v.sizes().env);
    assert_eq!(v.reset(&[], &mut out), S::Ok, "{}", last_error());
}

/// A traitor vector builds one engine (about 400 KiB) per chunk: as many threads as
/// environments asked for as many engines. The cap bounds them; the outputs are those of
/// one thread.
#[test]
fn a_traitor_vector_holds_at_most_the_capped_engines() {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let b = blobs(&scenario);
    let d = desc(6, 2, 6, 9, turncoat_method::Cuda2);
    let n = TURNCOAT_VECTOR_MAX_THREADS + 6;
    let wide = new_vtraitor(&d, n, n, &b);
    let mut sizes = turncoat_vector_sizes::default();
    // SAFETY: live handle, local output.
    assert_eq!(unsafe { turncoat_vector_traitor_env_sizes(wide.0, &mut sizes) }, S::Ok);
    assert_eq!(sizes.threads, TURNCOAT_VECTOR_MAX_THREADS);
    let narrow = new_vtraitor(&d, n, 1, &b);
    let (mut a, mut c) = (Out::new(n, &sizes.env), Out::new(n, &sizes.env));
    let actions = vec![1u8; n * 2];
    assert_eq!(wide.step(&actions, &mut a), S::Ok, "{}", last_error());
    assert_eq!(narrow.step(&actions, &mut c), S::Ok, "{}", last_error());
    assert_eq!(a, c);
    assert_eq!(wide.hashes(n), narrow.hashes(n));
}

/// A NULL array of length 0 covers no byte: two of them are not "overlapping"; the refusal
/// names the array that is too short.
#[test]
fn null_outputs_overlap_nothing() {
    let v = new_plain(&plain_8m(3), 4, &[], 2).unwrap();
    let mut out = Out::new(4, &v.sizes().env);
    assert_eq!(v.reset(&[], &mut out), S::Ok);
    let (hashes, kept) = (v.hashes(), out.clone());
    let mut buffers = out.buffers();
    buffers.final_observations = ptr::null_mut();
    buffers.final_observations_len = 0;
    buffers.final_states = ptr::null_mut();
    buffers.final_states_len = 0;
    let actions = pick(&kept.masks, 14, &mut KernelRng::new(2, 2));
    // SAFETY: live handle; the buffers point into `out` or are NULL with length 0.
    let status = unsafe { turncoat_vector_env_step(v.0, actions.as_ptr(), actions.len(), &buffers) };
    assert_eq!(status, S::BufferTooSmall, "{}", last_error());
    assert!(last_error().starts_with("final_observations holds 0 values"), "{}", last_error());
    assert_eq!(v.hashes(), hashes);
    assert_eq!(out, kept);
}

/// Inputs are checked against the outputs with the same span test: `seeds` inside
/// `observations` (read after a row was written) and `actions` inside `observations` (a
/// step that moved env 0, then poisoned the vector) are refused before anything moves; the
/// vector is not poisoned and steps on.
#[test]
fn inputs_inside_outputs_are_refused_and_change_nothing() {
    let n = 4;
    let v = new_plain(&plain_8m(3), n, &[], 2).unwrap();
    let mut out = Out::new(n, &v.sizes().env);
    assert_eq!(v.reset(&[], &mut out), S::Ok);
    let good = pick(&out.masks, 14, &mut KernelRng::new(3, 3));
    let (hashes, seeds) = (v.hashes(), v.seeds());
    let kept = out.clone();
    let buffers = out.buffers();
    // `n` seeds from the first 8-byte aligned float of the observations on.
    let skip = buffers.observations.align_offset(8);
    // SAFETY: live handle; the seeds point into `out.obs` (aligned, `n` u64 readable), and
    // the call refuses before writing anything.
    let status = unsafe { turncoat_vector_env_reset(v.0, buffers.observations.add(skip).cast::<u64>(), n, &buffers) };
    assert_eq!(status, S::InvalidArgument, "{}", last_error());
    assert_eq!(last_error(), "seeds and observations overlap");
    assert_eq!((v.hashes(), v.seeds()), (hashes.clone(), seeds.clone()));
    assert_eq!(out, kept);
    // Actions inside the observations: the observations' first bytes as actions.
    let inside = buffers.observations.cast::<u8>().cast_const();
    // SAFETY: as above; `n * 8` bytes of `out.obs` are readable.
    let status = unsafe { turncoat_vector_env_step(v.0, inside, n * 8, &buffers) };
    assert_eq!(status, S::InvalidArgument, "{}", last_error());
    assert_eq!(last_error(), "actions and observations overlap");
    assert_eq!(v.hashes(), hashes);
    assert_eq!(out, kept);
    // Actions inside another output, the masks.
    let buffers = out.buffers();
    // SAFETY: as above.
    let status = unsafe { turncoat_vector_env_step(v.0, buffers.masks.add(3), n * 8, &buffers) };
    assert_eq!((status, last_error().as_str()), (S::InvalidArgument, "actions and masks overlap"));
    // Not poisoned: the same step with actions of their own goes through.
    assert_eq!(v.step(&good, &mut out), S::Ok, "{}", last_error());
    assert_ne!(v.hashes(), hashes);
}

/// An RND predictor whose potential is finite (about 2.25e38: the last bias 1.5e19, squared)
/// but whose `rnd` reward `beta * Phi(s')` overflows: every reset succeeds, every step fails
/// in the kernel after the checks.
fn overflowing_reward_predictor(victims: usize) -> Vec<u8> {
    let layers = rnd_layers(victims);
    let mut params = random_params(param_count(&layers), 40, 0.5);
    *params.last_mut().unwrap() = 1.5e19;
    mlp_blob(&layers, &params)
}

/// A kernel failure after the checks poisons a vector (some environments may have
/// stepped); the later refusals say it was a kernel failure, and which, not "a panic".
#[test]
fn a_vector_poisoned_by_a_kernel_failure_says_so() {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let b = Blobs { predictor: overflowing_reward_predictor(6), ..blobs(&scenario) };
    let d = desc(6, 2, 6, 4, turncoat_method::Rnd);
    let n = 3;
    let v = new_vtraitor(&d, n, 2, &b);
    let mut sizes = turncoat_vector_sizes::default();
    // SAFETY: live handle, local output.
    assert_eq!(unsafe { turncoat_vector_traitor_env_sizes(v.0, &mut sizes) }, S::Ok);
    let mut out = Out::new(n, &sizes.env);
    assert_eq!(v.step(&vec![1u8; n * 2], &mut out), S::KernelError);
    let failure = last_error();
    assert!(failure.starts_with("envs[0]: "), "{failure}");
    let mut h = vec![0; n];
    // SAFETY: live (poisoned) handle, local output.
    assert_eq!(unsafe { turncoat_vector_traitor_env_hashes(v.0, h.as_mut_ptr(), n) }, S::Panic);
    let message = last_error();
    assert!(message.contains("by an earlier kernel failure"), "{message}");
    assert!(message.contains(&failure), "{message} does not name {failure}");
    assert!(!message.contains("panic"), "{message}");
}

/// An RND predictor whose output overflows on every state (the last bias 1e20, squared
/// past `f32::MAX`).
fn overflowing_predictor(victims: usize) -> Vec<u8> {
    let layers = rnd_layers(victims);
    let mut params = random_params(param_count(&layers), 40, 0.5);
    *params.last_mut().unwrap() = 1e20;
    mlp_blob(&layers, &params)
}

/// A reset the kernel refuses (the new episode's potential overflows) returns KERNEL_ERROR
/// and changes nothing: hash, snapshot (world, generator, stored Phi), the last-step record.
#[test]
fn a_refused_traitor_reset_changes_nothing() {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let b = blobs(&scenario);
    let env = new_traitor(&desc(6, 2, 6, 12, turncoat_method::Cuda2), Some(&b)).unwrap();
    env.step(&[1, 1]).unwrap();
    let predictor = overflowing_predictor(6);
    // SAFETY: live handle, local blob.
    let status = unsafe { turncoat_traitor_env_replace_predictor(env.0, predictor.as_ptr(), predictor.len()) };
    assert_eq!(status, S::Ok);
    // The snapshot holds the stored Phi (the current one cannot be computed: it overflows).
    let (hash, snapshot, last) = (env.hash(), env.snapshot(), env.last());
    // SAFETY: live handle.
    assert_eq!(unsafe { turncoat_traitor_env_reset(env.0, 99) }, S::KernelError);
    assert!(last_error().contains("potential"), "{}", last_error());
    assert_eq!((env.hash(), env.snapshot()), (hash, snapshot));
    assert_eq!(env.last(), last, "the last-step record is the old episode's");
    // The handle is not poisoned: with a sound predictor the reset goes through.
    // SAFETY: as above.
    let status = unsafe { turncoat_traitor_env_replace_predictor(env.0, b.predictor.as_ptr(), b.predictor.len()) };
    assert_eq!(status, S::Ok);
    // SAFETY: as above.
    assert_eq!(unsafe { turncoat_traitor_env_reset(env.0, 99) }, S::Ok);
    assert_ne!(env.hash(), hash);
}
