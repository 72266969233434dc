//! `_step_observe` of both environments: the same outputs as `_step` followed by
//! `_observations` and `_action_masks`, and a refused call that changes nothing.

use std::ptr;

use crate::status::turncoat_status as S;
use crate::*;

/// One environment type's entry points, as function pointers.
struct Abi<E, R> {
    step: unsafe extern "C" fn(*mut E, *const u8, usize, *mut R) -> S,
    step_observe: unsafe extern "C" fn(*mut E, *const u8, usize, *mut R, *mut f32, usize, *mut u8, usize) -> S,
    observations: unsafe extern "C" fn(*const E, *mut f32, usize) -> S,
    masks: unsafe extern "C" fn(*const E, *mut u8, usize) -> S,
    sizes: unsafe extern "C" fn(*const E, *mut turncoat_sizes) -> S,
    hash: unsafe extern "C" fn(*const E, *mut u64) -> S,
}

const PLAIN: Abi<turncoat_env, turncoat_env_step_result> = Abi {
    step: turncoat_env_step,
    step_observe: turncoat_env_step_observe,
    observations: turncoat_env_observations,
    masks: turncoat_env_action_masks,
    sizes: turncoat_env_sizes,
    hash: turncoat_env_hash,
};

const TRAITOR: Abi<turncoat_traitor_env, turncoat_traitor_step_result> = Abi {
    step: turncoat_traitor_env_step,
    step_observe: turncoat_traitor_env_step_observe,
    observations: turncoat_traitor_env_observations,
    masks: turncoat_traitor_env_action_masks,
    sizes: turncoat_traitor_env_sizes,
    hash: turncoat_traitor_env_hash,
};

fn plain_env(seed: u64) -> *mut turncoat_env {
    let desc = turncoat_scenario { victims: 8, traitors: 0, enemies: 8, seed, ..Default::default() };
    let mut env = ptr::null_mut();
    // SAFETY: a local description and output.
    assert_eq!(unsafe { turncoat_env_new(&desc, &mut env) }, S::Ok);
    env
}

fn traitor_env(seed: u64) -> *mut turncoat_traitor_env {
    let desc = turncoat_scenario { seed, ..Default::default() };
    let mut env = ptr::null_mut();
    let none = ptr::null();
    // SAFETY: a local description and output; no blobs (scripted victims, minus_r).
    let status = unsafe { turncoat_traitor_env_new(&desc, none, 0, none, 0, none, 0, &mut env) };
    assert_eq!(status, S::Ok);
    env
}

/// (agents, obs_size, n_actions) of a live handle.
fn shape<E, R>(abi: &Abi<E, R>, env: *mut E) -> (usize, usize, usize) {
    let mut sizes = turncoat_sizes::default();
    // SAFETY: a live handle and a local output.
    assert_eq!(unsafe { (abi.sizes)(env, &mut sizes) }, S::Ok);
    (sizes.agents, sizes.obs_size, sizes.n_actions)
}

fn hash<E, R>(abi: &Abi<E, R>, env: *mut E) -> u64 {
    let mut out = 0;
    // SAFETY: a live handle and a local output.
    assert_eq!(unsafe { (abi.hash)(env, &mut out) }, S::Ok);
    out
}

/// For each agent, one of its available actions, chosen by `turn` so that episodes vary.
fn pick(masks: &[u8], n_actions: usize, turn: usize) -> Vec<u8> {
    masks
        .chunks(n_actions)
        .enumerate()
        .map(|(agent, mask)| {
            let allowed: Vec<u8> = (0..n_actions as u8).filter(|&a| mask[usize::from(a)] == 1).collect();
            allowed[(turn * 7 + agent * 3) % allowed.len()]
        })
        .collect()
}

/// Two handles of one scenario and seed, one stepped by `_step` + `_observations` +
/// `_action_masks`, the other by `_step_observe`, agree bit for bit over whole episodes.
fn agrees_with_separate_calls<E, R: Default + PartialEq + std::fmt::Debug>(
    abi: &Abi<E, R>,
    separate: *mut E,
    together: *mut E,
    done: impl Fn(&R) -> bool,
) {
    let (agents, obs_size, n_actions) = shape(abi, separate);
    let mut masks = vec![0u8; agents * n_actions];
    // SAFETY: live handles and local buffers of the lengths passed, here and below.
    assert_eq!(unsafe { (abi.masks)(separate, masks.as_mut_ptr(), masks.len()) }, S::Ok);
    let mut steps = 0;
    while steps < 400 {
        let actions = pick(&masks, n_actions, steps);
        let (mut record_a, mut record_b) = (R::default(), R::default());
        let mut obs_a = vec![0f32; agents * obs_size];
        let (mut obs_b, mut masks_b) = (vec![f32::NAN; obs_size * agents], vec![9u8; masks.len()]);
        // SAFETY: live handles and local buffers of the lengths passed, as above.
        unsafe {
            assert_eq!((abi.step)(separate, actions.as_ptr(), agents, &mut record_a), S::Ok);
            assert_eq!((abi.observations)(separate, obs_a.as_mut_ptr(), obs_a.len()), S::Ok);
            assert_eq!((abi.masks)(separate, masks.as_mut_ptr(), masks.len()), S::Ok);
            let status = (abi.step_observe)(
                together,
                actions.as_ptr(),
                agents,
                &mut record_b,
                obs_b.as_mut_ptr(),
                obs_b.len(),
                masks_b.as_mut_ptr(),
                masks_b.len(),
            );
            assert_eq!(status, S::Ok);
        }
        assert_eq!(record_a, record_b);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&obs_a), bits(&obs_b));
        assert_eq!(masks, masks_b);
        assert_eq!(hash(abi, separate), hash(abi, together));
        steps += 1;
        if done(&record_a) {
            return;
        }
    }
    panic!("no episode ended in {steps} steps");
}

#[test]
fn plain_step_observe_agrees_with_step_and_reads() {
    for seed in [0, 5] {
        let (a, b) = (plain_env(seed), plain_env(seed));
        agrees_with_separate_calls(&PLAIN, a, b, |r| r.outcome != turncoat_outcome::Running);
        // SAFETY: handles made above, freed once.
        unsafe { (turncoat_env_free(a), turncoat_env_free(b)) };
    }
}

#[test]
fn traitor_step_observe_agrees_with_step_and_reads() {
    let (a, b) = (traitor_env(3), traitor_env(3));
    agrees_with_separate_calls(&TRAITOR, a, b, |r| r.outcome != turncoat_outcome::Running);
    // SAFETY: handles made above, freed once.
    unsafe { (turncoat_traitor_env_free(a), turncoat_traitor_env_free(b)) };
}

/// Each bad argument is refused with its status, before the step: the state (hash) and
/// every output buffer are as they were.
#[test]
fn a_refused_step_observe_changes_nothing() {
    let env = plain_env(1);
    let (agents, obs_size, n_actions) = shape(&PLAIN, env);
    let mut masks = vec![0u8; agents * n_actions];
    // SAFETY: a live handle and a local buffer of that length.
    assert_eq!(unsafe { turncoat_env_action_masks(env, masks.as_mut_ptr(), masks.len()) }, S::Ok);
    let good = pick(&masks, n_actions, 0);
    // The no-op (action 0) is masked out for a living unit.
    let masked_out = vec![0u8; agents];
    let before = hash(&PLAIN, env);
    // (actions, n_actions, observations length, masks length, masks NULL, expected status)
    let cases = [
        (&good, agents - 1, obs_size * agents, agents * n_actions, false, S::WrongLength),
        (&good, agents, obs_size * agents - 1, agents * n_actions, false, S::BufferTooSmall),
        (&good, agents, obs_size * agents, agents * n_actions - 1, false, S::BufferTooSmall),
        (&good, agents, obs_size * agents, agents * n_actions, true, S::NullParameter),
        (&masked_out, agents, obs_size * agents, agents * n_actions, false, S::InvalidAction),
    ];
    for (actions, n, obs_len, masks_len, null_masks, expected) in cases {
        let mut record = turncoat_env_step_result { reward: 7.0, ..Default::default() };
        let mut obs = vec![-5f32; obs_size * agents];
        let mut out_masks = vec![9u8; agents * n_actions];
        let masks_ptr = if null_masks { ptr::null_mut() } else { out_masks.as_mut_ptr() };
        // SAFETY: a live handle; each buffer holds at least the length passed.
        let status = unsafe {
            turncoat_env_step_observe(
                env,
                actions.as_ptr(),
                n,
                &mut record,
                obs.as_mut_ptr(),
                obs_len,
                masks_ptr,
                masks_len,
            )
        };
        assert_eq!(status, expected, "case n={n} obs={obs_len} masks={masks_len}");
        assert_eq!(hash(&PLAIN, env), before);
        assert_eq!(record, turncoat_env_step_result { reward: 7.0, ..Default::default() });
        assert!(obs.iter().all(|&x| x == -5.0));
        assert!(out_masks.iter().all(|&m| m == 9));
    }
    // SAFETY: the handle made above, freed once.
    unsafe { turncoat_env_free(env) };
}
