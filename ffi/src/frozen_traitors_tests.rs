//! Frozen traitors in a traitor environment (`_set_traitor_policy`, `_traitor_actions`):
//! the proposed actions are the frozen policy's, a recurrent network's hidden states follow
//! the steps whatever actions they take and restart at a reset, and bad calls are refused.

use std::ptr;

use turncoat_kernel::capacity::MAX_BLOB_BYTES;
use turncoat_kernel::nn::blob::{encode_gru, GruShape};
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
use turncoat_kernel::Team;

use crate::status::turncoat_status as S;
use crate::*;

fn traitor_env(seed: u64) -> *mut turncoat_traitor_env {
    let desc = turncoat_scenario { seed, ..Default::default() };
    let mut env = ptr::null_mut();
    let none = ptr::null();
    // SAFETY: a local description and output; no blobs (scripted victims, minus_r).
    assert_eq!(unsafe { turncoat_traitor_env_new(&desc, none, 0, none, 0, none, 0, &mut env) }, S::Ok);
    env
}

/// A GRU traitor blob of `inputs -> 16 -> 16 -> outputs` with random weights from `seed`.
fn gru_blob(inputs: usize, outputs: usize, seed: u64) -> Vec<u8> {
    let shape = GruShape { inputs: inputs as u16, hidden: 16, outputs: outputs as u16 };
    let mut rng = KernelRng::new(seed, 3);
    let params: Vec<f32> = (0..shape.param_count()).map(|_| rng.unit_f32() - 0.5).collect();
    let mut out = vec![0u8; MAX_BLOB_BYTES];
    let len = encode_gru(shape.inputs, 16, shape.outputs, &params, &mut out).unwrap();
    out.truncate(len);
    out
}

/// The world of a live handle (the reference ends before the next call on the handle).
fn world_of<'a>(env: *mut turncoat_traitor_env) -> &'a turncoat_kernel::World {
    // SAFETY: a live handle from `traitor_env`, used by this thread only.
    unsafe { (*env).env.world() }
}

fn proposed(env: *mut turncoat_traitor_env, traitors: usize) -> Vec<u8> {
    let mut actions = vec![0u8; traitors];
    // SAFETY: a live handle and a local buffer of `traitors` bytes.
    assert_eq!(unsafe { turncoat_traitor_env_traitor_actions(env, actions.as_mut_ptr(), traitors) }, S::Ok);
    actions
}

#[test]
fn frozen_traitors_propose_their_policys_actions_and_follow_the_steps() {
    let env = traitor_env(3);
    let scenario = *world_of(env).scenario();
    let (traitors, n) = (scenario.traitors(), scenario.n_actions());
    let blob = gru_blob(scenario.obs_size(Team::Traitors) + traitors, n, 1);
    // SAFETY: a live handle and a local blob.
    assert_eq!(unsafe { turncoat_traitor_env_set_traitor_policy(env, blob.as_ptr(), blob.len()) }, S::Ok);
    // The reference: the kernel's policy with its own memory, stepped alongside.
    let reference = Box::new(AgentPolicy::from_blob(&blob, &scenario, Team::Traitors).unwrap());
    let mut memory = AgentMemory::new();
    let mut rng = KernelRng::new(9, 9);
    let mut steps = 0;
    while !world_of(env).outcome().is_done() {
        let world = world_of(env);
        let mut want = vec![0u8; traitors];
        reference.act(world, Team::Traitors, &mut KernelRng::new(0, 0), &mut memory, &mut want).unwrap();
        let actions = proposed(env, traitors);
        assert_eq!(actions, want, "step {steps}");
        assert_eq!(proposed(env, traitors), actions, "asking again changes nothing");
        // Step with other (random) actions: the hidden states follow the observations.
        let other: Vec<u8> = (scenario.victims()..scenario.allies())
            .map(|unit| turncoat_kernel::sim::heuristic::random_action(world, unit, &mut rng))
            .collect();
        // SAFETY: a live handle and a local action buffer.
        assert_eq!(unsafe { turncoat_traitor_env_step(env, other.as_ptr(), traitors, ptr::null_mut()) }, S::Ok);
        steps += 1;
    }
    assert!(steps > 5, "{steps} steps");
    // A reset restarts the hidden states: the first proposal is a fresh environment's.
    // SAFETY: a live handle.
    assert_eq!(unsafe { turncoat_traitor_env_reset(env, 11) }, S::Ok);
    let fresh = traitor_env(11);
    // SAFETY: a live handle and a local blob.
    assert_eq!(unsafe { turncoat_traitor_env_set_traitor_policy(fresh, blob.as_ptr(), blob.len()) }, S::Ok);
    for _ in 0..5 {
        let actions = proposed(env, traitors);
        assert_eq!(actions, proposed(fresh, traitors));
        for e in [env, fresh] {
            // SAFETY: live handles and a local action buffer.
            assert_eq!(unsafe { turncoat_traitor_env_step(e, actions.as_ptr(), traitors, ptr::null_mut()) }, S::Ok);
        }
    }
    // SAFETY: live handles, freed once.
    unsafe {
        turncoat_traitor_env_free(env);
        turncoat_traitor_env_free(fresh);
    }
}

#[test]
fn frozen_traitor_calls_are_checked() {
    let env = traitor_env(1);
    let scenario = *world_of(env).scenario();
    let traitors = scenario.traitors();
    let mut actions = vec![0u8; traitors];
    // SAFETY: a live handle and local buffers throughout.
    unsafe {
        assert_eq!(turncoat_traitor_env_traitor_actions(env, actions.as_mut_ptr(), traitors), S::InvalidArgument);
        // A victim-shaped network (no traitor one-hot, the victims' observation).
        let victim_shaped = gru_blob(scenario.obs_size(Team::Victims) + scenario.victims(), scenario.n_actions(), 2);
        assert_eq!(
            turncoat_traitor_env_set_traitor_policy(env, victim_shaped.as_ptr(), victim_shaped.len()),
            S::BlobMismatch
        );
        let blob = gru_blob(scenario.obs_size(Team::Traitors) + traitors, scenario.n_actions(), 2);
        assert_eq!(turncoat_traitor_env_set_traitor_policy(env, blob.as_ptr(), blob.len()), S::Ok);
        assert_eq!(turncoat_traitor_env_traitor_actions(env, actions.as_mut_ptr(), traitors - 1), S::BufferTooSmall);
        assert_eq!(turncoat_traitor_env_traitor_actions(env, actions.as_mut_ptr(), traitors), S::Ok);
        // NULL with length 0 detaches.
        assert_eq!(turncoat_traitor_env_set_traitor_policy(env, ptr::null(), 0), S::Ok);
        assert_eq!(turncoat_traitor_env_traitor_actions(env, actions.as_mut_ptr(), traitors), S::InvalidArgument);
        turncoat_traitor_env_free(env);
    }
}
