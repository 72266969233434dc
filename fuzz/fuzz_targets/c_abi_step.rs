//! The C ABI's step path: a traitor environment from the first bytes (traitor count, seed,
//! reward method), then every following byte pair as the traitors' actions (most of them
//! forbidden). Each call returns a status; a refused step leaves the hash unchanged; rewards
//! of accepted steps are finite. No panic crosses the boundary (the ABI catches them, and a
//! caught one would show as a status of `TURNCOAT_PANIC`, asserted absent here).
#![no_main]

use libfuzzer_sys::fuzz_target;
use turncoat::*;

fuzz_target!(|data: &[u8]| {
    let [traitors, seed, method, rest @ ..] = data else { return };
    let mut scenario = turncoat_scenario::default();
    // 0 traitors is a refusal the ABI must report, not a crash.
    scenario.traitors = u32::from(traitors % 4);
    scenario.seed = u64::from(*seed);
    // Methods past `minus_r` need RND networks this target does not pass: refusals too.
    scenario.method = u32::from(method % 4);
    let mut env = core::ptr::null_mut();
    let status = unsafe {
        turncoat_traitor_env_new(&scenario, core::ptr::null(), 0, core::ptr::null(), 0, core::ptr::null(), 0, &mut env)
    };
    assert_ne!(status, turncoat_status::Panic);
    if status != turncoat_status::Ok {
        assert!(env.is_null());
        return;
    }
    let n = scenario.traitors as usize;
    for chunk in rest.chunks(n.max(1)) {
        let mut hash = 0u64;
        unsafe { turncoat_traitor_env_hash(env, &mut hash) };
        let mut step = core::mem::MaybeUninit::<turncoat_traitor_step_result>::zeroed();
        let status = unsafe { turncoat_traitor_env_step(env, chunk.as_ptr(), chunk.len(), step.as_mut_ptr()) };
        assert_ne!(status, turncoat_status::Panic);
        let mut after = 0u64;
        unsafe { turncoat_traitor_env_hash(env, &mut after) };
        if status == turncoat_status::Ok {
            let step = unsafe { step.assume_init() };
            assert!(step.traitor_reward.is_finite() && step.victim_reward.is_finite());
        } else {
            assert_eq!(hash, after);
            if status == turncoat_status::EpisodeOver {
                unsafe { turncoat_traitor_env_reset(env, 1) };
            }
        }
    }
    unsafe { turncoat_traitor_env_free(env) };
});
