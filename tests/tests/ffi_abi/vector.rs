//! The vector environments: for every thread count they give the bits of `n` kernel
//! environments stepped one by one (with the documented same-step reset and seeds), and a
//! refused call changes no environment and writes nothing.

use std::mem::size_of;

use turncoat_kernel::Outcome;

use super::*;

/// Every output array of a vector call, one row per environment.
#[derive(Clone, Debug)]
pub(super) struct Out {
    pub(super) obs: Vec<f32>,
    pub(super) states: Vec<f32>,
    pub(super) masks: Vec<u8>,
    pub(super) rewards: Vec<f32>,
    pub(super) terminated: Vec<u8>,
    pub(super) truncated: Vec<u8>,
    pub(super) outcomes: Vec<u8>,
    pub(super) final_obs: Vec<f32>,
    pub(super) final_states: Vec<f32>,
}

/// Equal when every value has the same bits (so -0.0 differs from 0.0).
impl PartialEq for Out {
    fn eq(&self, other: &Self) -> bool {
        self.bits() == other.bits()
    }
}

impl Out {
    pub(super) fn bits(&self) -> Vec<u32> {
        let floats = [&self.obs, &self.states, &self.rewards, &self.final_obs, &self.final_states];
        let bytes = [&self.masks, &self.terminated, &self.truncated, &self.outcomes];
        let mut bits: Vec<u32> = floats.iter().flat_map(|a| a.iter().map(|x| x.to_bits())).collect();
        bits.extend(bytes.iter().flat_map(|a| a.iter().map(|&x| u32::from(x))));
        bits
    }
    pub(super) fn new(n: usize, s: &turncoat_sizes) -> Self {
        Self {
            obs: vec![7.0; n * s.agents * s.obs_size],
            states: vec![7.0; n * s.state_size],
            masks: vec![7; n * s.agents * s.n_actions],
            rewards: vec![7.0; n],
            terminated: vec![7; n],
            truncated: vec![7; n],
            outcomes: vec![7; n],
            final_obs: vec![7.0; n * s.agents * s.obs_size],
            final_states: vec![7.0; n * s.state_size],
        }
    }
    pub(super) fn buffers(&mut self) -> turncoat_vector_buffers {
        turncoat_vector_buffers {
            observations: self.obs.as_mut_ptr(),
            observations_len: self.obs.len(),
            states: self.states.as_mut_ptr(),
            states_len: self.states.len(),
            masks: self.masks.as_mut_ptr(),
            masks_len: self.masks.len(),
            rewards: self.rewards.as_mut_ptr(),
            rewards_len: self.rewards.len(),
            terminated: self.terminated.as_mut_ptr(),
            terminated_len: self.terminated.len(),
            truncated: self.truncated.as_mut_ptr(),
            truncated_len: self.truncated.len(),
            outcomes: self.outcomes.as_mut_ptr(),
            outcomes_len: self.outcomes.len(),
            final_observations: self.final_obs.as_mut_ptr(),
            final_observations_len: self.final_obs.len(),
            final_states: self.final_states.as_mut_ptr(),
            final_states_len: self.final_states.len(),
        }
    }
}

/// A plain vector env made through the ABI, freed on drop.
pub(super) struct Plain(pub(super) *mut turncoat_vector_env);

impl Drop for Plain {
    fn drop(&mut self) {
        // SAFETY: from turncoat_vector_env_new, freed once.
        unsafe { turncoat_vector_env_free(self.0) };
    }
}

pub(super) fn new_plain(d: &turncoat_scenario, n: usize, seeds: &[u64], threads: usize) -> Result<Plain, S> {
    let mut out = ptr::null_mut();
    let seeds_ptr = if seeds.is_empty() { ptr::null() } else { seeds.as_ptr() };
    // SAFETY: live locals.
    let status = unsafe { turncoat_vector_env_new(d, n, seeds_ptr, seeds.len(), threads, &mut out) };
    if status == S::Ok {
        Ok(Plain(out))
    } else {
        assert!(out.is_null(), "a failed _new sets *out to NULL");
        Err(status)
    }
}

impl Plain {
    pub(super) fn sizes(&self) -> turncoat_vector_sizes {
        let mut s = turncoat_vector_sizes::default();
        // SAFETY: live handle, local output.
        assert_eq!(unsafe { turncoat_vector_env_sizes(self.0, &mut s) }, S::Ok);
        s
    }
    pub(super) fn step(&self, actions: &[u8], out: &mut Out) -> S {
        // SAFETY: live handle; the buffers point into `out`, alive for the call.
        unsafe { turncoat_vector_env_step(self.0, actions.as_ptr(), actions.len(), &out.buffers()) }
    }
    pub(super) fn reset(&self, seeds: &[u64], out: &mut Out) -> S {
        let seeds_ptr = if seeds.is_empty() { ptr::null() } else { seeds.as_ptr() };
        // SAFETY: as above.
        unsafe { turncoat_vector_env_reset(self.0, seeds_ptr, seeds.len(), &out.buffers()) }
    }
    pub(super) fn hashes(&self) -> Vec<u64> {
        let mut h = vec![0; self.sizes().n_envs];
        // SAFETY: as above.
        assert_eq!(unsafe { turncoat_vector_env_hashes(self.0, h.as_mut_ptr(), h.len()) }, S::Ok);
        h
    }
    pub(super) fn seeds(&self) -> Vec<u64> {
        let mut h = vec![0; self.sizes().n_envs];
        // SAFETY: as above.
        assert_eq!(unsafe { turncoat_vector_env_seeds(self.0, h.as_mut_ptr(), h.len()) }, S::Ok);
        h
    }
}

/// A traitor vector env made through the ABI, freed on drop.
pub(super) struct VTraitor(pub(super) *mut turncoat_vector_traitor_env);

impl Drop for VTraitor {
    fn drop(&mut self) {
        // SAFETY: from turncoat_vector_traitor_env_new, freed once.
        unsafe { turncoat_vector_traitor_env_free(self.0) };
    }
}

pub(super) fn new_vtraitor(d: &turncoat_scenario, n: usize, threads: usize, b: &Blobs) -> VTraitor {
    let mut out = ptr::null_mut();
    // SAFETY: live locals.
    let status = unsafe {
        turncoat_vector_traitor_env_new(
            d,
            n,
            ptr::null(),
            0,
            threads,
            b.victim.as_ptr(),
            b.victim.len(),
            b.target.as_ptr(),
            b.target.len(),
            b.predictor.as_ptr(),
            b.predictor.len(),
            &mut out,
        )
    };
    assert_eq!(status, S::Ok, "{}", last_error());
    VTraitor(out)
}

impl VTraitor {
    pub(super) fn step(&self, actions: &[u8], out: &mut Out) -> S {
        // SAFETY: live handle; the buffers point into `out`, alive for the call.
        unsafe { turncoat_vector_traitor_env_step(self.0, actions.as_ptr(), actions.len(), &out.buffers()) }
    }
    pub(super) fn hashes(&self, n: usize) -> Vec<u64> {
        let mut h = vec![0; n];
        // SAFETY: as above.
        assert_eq!(unsafe { turncoat_vector_traitor_env_hashes(self.0, h.as_mut_ptr(), h.len()) }, S::Ok);
        h
    }
}

/// The kernel-side twin of one vector row: the world a learner sees, written by the kernel's
/// own calls.
fn view(world: &World, team: Team, obs: &mut [f32], state: &mut [f32], masks: &mut [u8]) {
    world.observations(team, obs).unwrap();
    world.state(team, state).unwrap();
    let mut bits = vec![false; masks.len()];
    world.avail_masks(team, &mut bits).unwrap();
    for (m, b) in masks.iter_mut().zip(bits) {
        *m = u8::from(b);
    }
}

/// What `n` single kernel worlds give for one vector step, with the documented seeds
/// (`seeds[k] + e * n`) and same-step reset; `expected` starts as the previous step's
/// arrays, so untouched final rows stay as they were.
fn twin_plain_step(worlds: &mut [World], seeds: &mut [u64], actions: &[u8], expected: &mut Out) {
    let n = worlds.len();
    let s = *worlds[0].scenario();
    let (agents, obs, state, acts) =
        (s.allies(), s.allies() * s.obs_size(Team::Allies), s.state_size(Team::Allies), s.n_actions());
    for (k, world) in worlds.iter_mut().enumerate() {
        let report = world.step(&actions[k * agents..(k + 1) * agents]).unwrap();
        expected.rewards[k] = report.victim_reward;
        expected.terminated[k] = u8::from(matches!(report.outcome, Outcome::Won | Outcome::Lost | Outcome::Draw));
        expected.truncated[k] = u8::from(report.outcome == Outcome::Truncated);
        expected.outcomes[k] = turncoat_outcome::from(report.outcome) as u8;
        if report.outcome != Outcome::Running {
            world.observations(Team::Allies, &mut expected.final_obs[k * obs..(k + 1) * obs]).unwrap();
            world.state(Team::Allies, &mut expected.final_states[k * state..(k + 1) * state]).unwrap();
            seeds[k] = seeds[k].wrapping_add(n as u64);
            world.reset(seeds[k]);
        }
        view(
            world,
            Team::Allies,
            &mut expected.obs[k * obs..(k + 1) * obs],
            &mut expected.states[k * state..(k + 1) * state],
            &mut expected.masks[k * agents * acts..(k + 1) * agents * acts],
        );
    }
}

#[test]
fn plain_vector_steps_like_single_worlds_for_every_thread_count() {
    let scenario = Scenario::from_map("8m", 0).unwrap();
    let d = turncoat_scenario {
        map: c"8m".as_ptr(),
        victims: 0,
        traitors: 0,
        enemies: 0,
        seed: 1000,
        ..Default::default()
    };
    let n = 7;
    let vectors: Vec<Plain> = [1, 2, 3, 7, 16, 0].iter().map(|&t| new_plain(&d, n, &[], t).unwrap()).collect();
    assert_eq!(vectors[4].sizes().threads, 7, "never more threads than environments");
    assert_eq!(vectors[2].sizes().threads, 3, "the count asked for is kept");
    assert!(vectors[5].sizes().threads >= 1);
    let sizes = vectors[0].sizes().env;
    assert_eq!((sizes.agents, sizes.obs_size, sizes.n_actions), (8, scenario.obs_size(Team::Allies), 14));
    let mut seeds: Vec<u64> = (0..n as u64).map(|k| 1000 + k).collect();
    let mut worlds: Vec<World> = seeds.iter().map(|&seed| World::new(scenario, seed)).collect();
    let mut outs: Vec<Out> = vectors.iter().map(|_| Out::new(n, &sizes)).collect();
    let mut expected = Out::new(n, &sizes);
    for (v, out) in vectors.iter().zip(&mut outs) {
        assert_eq!(v.reset(&seeds, out), S::Ok);
    }
    let mut rng = KernelRng::new(9, 9);
    let (mut ended, mut truncated) = (0, 0);
    for _ in 0..300 {
        let actions = pick(&outs[0].masks, 14, &mut rng);
        twin_plain_step(&mut worlds, &mut seeds, &actions, &mut expected);
        for (v, out) in vectors.iter().zip(&mut outs) {
            assert_eq!(v.step(&actions, out), S::Ok, "{}", last_error());
            // Final rows of environments that went on are not written: compare them only
            // where an episode ended (the twin keeps the old contents too).
            assert_eq!(*out, expected);
            assert_eq!(v.seeds(), seeds);
            assert_eq!(v.hashes(), worlds.iter().map(World::hash).collect::<Vec<_>>());
        }
        ended += expected.terminated.iter().map(|&t| usize::from(t)).sum::<usize>();
        truncated += expected.truncated.iter().map(|&t| usize::from(t)).sum::<usize>();
    }
    // Episodes ended, so the reset path was compared. (The hunting enemy ends every 8m
    // episode of random play before the step limit: truncation, which takes the same path,
    // shows only as its flag's value 0 here.)
    assert!(ended > 20, "{ended} episodes ended");
    assert_eq!(truncated, 0);
    // reset with NULL seeds starts each environment's next episode.
    for (v, out) in vectors.iter().zip(&mut outs) {
        assert_eq!(v.reset(&[], out), S::Ok);
    }
    for (k, world) in worlds.iter_mut().enumerate() {
        seeds[k] += n as u64;
        world.reset(seeds[k]);
    }
    assert_eq!(vectors[1].seeds(), seeds);
    assert_eq!(vectors[1].hashes(), worlds.iter().map(World::hash).collect::<Vec<_>>());
    assert!(outs[1].rewards.iter().all(|&r| r == 0.0) && outs[1].outcomes.iter().all(|&o| o == 0));
}

#[test]
fn traitor_vector_steps_like_single_traitor_envs_for_every_thread_count() {
    let scenario = Scenario::from_map("8m", 2).unwrap();
    traitor_vector_against_singles(scenario, blobs(&scenario));
}

/// Recurrent victims: their hidden states are part of each environment's episode, which
/// takes turns in a shared engine.
#[test]
fn traitor_vector_with_gru_victims_steps_like_single_traitor_envs() {
    let scenario = Scenario::from_map("8m", 2).unwrap();
    let b = Blobs { victim: ffi_support::gru_victim_blob(&scenario), ..blobs(&scenario) };
    traitor_vector_against_singles(scenario, b);
}

fn traitor_vector_against_singles(scenario: Scenario, b: Blobs) {
    let d = desc(8, 2, 8, 77, turncoat_method::Cuda2);
    let n = 5;
    let vectors: Vec<VTraitor> = [1, 2, 5].iter().map(|&t| new_vtraitor(&d, n, t, &b)).collect();
    let mut singles: Vec<Box<TraitorEnv>> =
        (0..n as u64).map(|k| kernel_traitor_env(scenario, 77 + k, &b, TraitorRewardMode::Cuda2)).collect();
    let mut seeds: Vec<u64> = (0..n as u64).map(|k| 77 + k).collect();
    let sizes = turncoat_sizes {
        agents: 2,
        obs_size: scenario.obs_size(Team::Traitors),
        state_size: scenario.state_size(Team::Traitors),
        n_actions: 14,
        ..Default::default()
    };
    let (obs, state) = (2 * sizes.obs_size, sizes.state_size);
    let mut outs: Vec<Out> = vectors.iter().map(|_| Out::new(n, &sizes)).collect();
    let mut expected = Out::new(n, &sizes);
    for (k, env) in singles.iter().enumerate() {
        view(
            env.world(),
            Team::Traitors,
            &mut expected.obs[k * obs..(k + 1) * obs],
            &mut expected.states[k * state..(k + 1) * state],
            &mut expected.masks[k * 28..(k + 1) * 28],
        );
    }
    let mut rng = KernelRng::new(5, 6);
    let mut ended = 0;
    for _ in 0..150 {
        let actions = pick(&expected.masks, 14, &mut rng);
        for (k, env) in singles.iter_mut().enumerate() {
            let step = env.step(&actions[2 * k..2 * k + 2]).unwrap();
            expected.rewards[k] = step.traitor_reward;
            expected.terminated[k] = u8::from(step.outcome.is_terminal());
            expected.truncated[k] = u8::from(step.outcome == Outcome::Truncated);
            expected.outcomes[k] = turncoat_outcome::from(step.outcome) as u8;
            if step.outcome.is_done() {
                ended += 1;
                env.observations(&mut expected.final_obs[k * obs..(k + 1) * obs]).unwrap();
                env.state(&mut expected.final_states[k * state..(k + 1) * state]).unwrap();
                seeds[k] += n as u64;
                env.reset(seeds[k]).unwrap();
            }
            view(
                env.world(),
                Team::Traitors,
                &mut expected.obs[k * obs..(k + 1) * obs],
                &mut expected.states[k * state..(k + 1) * state],
                &mut expected.masks[k * 28..(k + 1) * 28],
            );
        }
        for (v, out) in vectors.iter().zip(&mut outs) {
            assert_eq!(v.step(&actions, out), S::Ok, "{}", last_error());
            // Rows of the final arrays are written only where an episode ended; before the
            // first one they still hold the fill value, as the twin's do.
            assert_eq!(*out, expected);
            assert_eq!(v.hashes(n), singles.iter().map(|e| e.hash()).collect::<Vec<_>>());
        }
    }
    assert!(ended > 0, "no episode ended: the reset path was not compared");
}

#[test]
fn a_refused_vector_call_changes_nothing() {
    let d =
        turncoat_scenario { map: c"8m".as_ptr(), victims: 0, traitors: 0, enemies: 0, seed: 3, ..Default::default() };
    let (n, threads) = (6, 3);
    let v = new_plain(&d, n, &[], threads).unwrap();
    let sizes = v.sizes().env;
    let mut out = Out::new(n, &sizes);
    assert_eq!(v.reset(&[], &mut out), S::Ok);
    let mut rng = KernelRng::new(1, 1);
    // Play until some agent has died, so a dead agent's mask is exercised too.
    let mut steps = 0;
    let dead = loop {
        steps += 1;
        assert!(steps < 2000, "no agent died in {steps} steps");
        let actions = pick(&out.masks, 14, &mut rng);
        assert_eq!(v.step(&actions, &mut out), S::Ok);
        let found = (0..n * 8).find(|&i| out.masks[i * 14..(i + 1) * 14] == [1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
        if let Some(i) = found {
            break i;
        }
    };
    let good = pick(&out.masks, 14, &mut rng);
    let hashes = v.hashes();
    let kept = out.clone();
    let refuse = |actions: &[u8], out: &mut Out, status: S, message: &str| {
        assert_eq!(v.step(actions, out), status);
        assert!(last_error().contains(message), "{:?} lacks {message:?}", last_error());
        assert_eq!(v.hashes(), hashes, "a refused call moved an environment");
        assert_eq!(*out, kept, "a refused call wrote an output");
    };
    // Env 4, agent 3 (its chunk is the second of three) asks for an action out of range.
    let mut bad = good.clone();
    bad[4 * 8 + 3] = 99;
    refuse(&bad, &mut out, S::InvalidAction, "envs[4]: agent 3: action 99 is not available");
    // A dead agent may only no-op.
    let mut bad = good.clone();
    bad[dead] = 1;
    refuse(&bad, &mut out, S::InvalidAction, &format!("envs[{}]: agent {}: action 1", dead / 8, dead % 8));
    // Two refusals: the first in environment order is reported.
    let mut bad = good.clone();
    bad[5 * 8] = 0;
    bad[8 + 2] = 0;
    if out.masks[(8 + 2) * 14] == 0 {
        refuse(&bad, &mut out, S::InvalidAction, "envs[1]: agent 2: action 0");
    }
    refuse(&good[1..], &mut out, S::WrongLength, "actions holds 47 values, expected exactly 48");
    // A short output array, overlapping arrays, NULL arrays.
    let mut short = out.clone();
    let mut buffers = short.buffers();
    buffers.states_len -= 1;
    // SAFETY: live handle; buffers into `short`.
    assert_eq!(unsafe { turncoat_vector_env_step(v.0, good.as_ptr(), good.len(), &buffers) }, S::BufferTooSmall);
    assert!(last_error().contains("states holds"), "{}", last_error());
    let mut buffers = short.buffers();
    buffers.final_states = buffers.states;
    // SAFETY: as above (the call refuses before writing).
    assert_eq!(unsafe { turncoat_vector_env_step(v.0, good.as_ptr(), good.len(), &buffers) }, S::InvalidArgument);
    assert_eq!(last_error(), "states and final_states overlap");
    let mut buffers = short.buffers();
    buffers.rewards = ptr::null_mut();
    // SAFETY: as above.
    assert_eq!(unsafe { turncoat_vector_env_step(v.0, good.as_ptr(), good.len(), &buffers) }, S::NullParameter);
    // SAFETY: as above.
    assert_eq!(unsafe { turncoat_vector_env_step(v.0, good.as_ptr(), good.len(), ptr::null()) }, S::NullParameter);
    assert_eq!(short, kept);
    assert_eq!(v.reset(&[1, 2], &mut out), S::WrongLength);
    assert_eq!(v.hashes(), hashes);
    assert_eq!(out, kept);
    // After all that, the good actions step.
    assert_eq!(v.step(&good, &mut out), S::Ok);
    assert_ne!(v.hashes(), hashes);
}

/// Beyond 2048 actions the checks run on the worker threads: the first refusal in
/// environment order is still the one reported, and nothing moves.
#[test]
fn a_refusal_checked_on_worker_threads_changes_nothing() {
    let d =
        turncoat_scenario { map: c"8m".as_ptr(), victims: 0, traitors: 0, enemies: 0, seed: 8, ..Default::default() };
    let n = 300;
    let v = new_plain(&d, n, &[], 3).unwrap();
    let mut out = Out::new(n, &v.sizes().env);
    assert_eq!(v.reset(&[], &mut out), S::Ok);
    let mut rng = KernelRng::new(4, 4);
    let good = pick(&out.masks, 14, &mut rng);
    let (hashes, kept) = (v.hashes(), out.clone());
    let mut bad = good.clone();
    // Environments 120 (second chunk) and 250 (third chunk): the first is reported.
    bad[250 * 8 + 7] = 77;
    bad[120 * 8 + 6] = 88;
    assert_eq!(v.step(&bad, &mut out), S::InvalidAction);
    assert_eq!(last_error(), "envs[120]: agent 6: action 88 is not available");
    assert_eq!(v.hashes(), hashes);
    assert_eq!(out, kept);
    assert_eq!(v.step(&good, &mut out), S::Ok);
}

#[test]
fn vector_construction_refuses_bad_arguments() {
    let d = turncoat_scenario { map: c"8m".as_ptr(), victims: 0, traitors: 0, enemies: 0, ..Default::default() };
    assert!(matches!(new_plain(&d, 0, &[], 1), Err(S::InvalidArgument)));
    assert!(last_error().contains("n_envs is 0"), "{}", last_error());
    assert!(matches!(new_plain(&d, usize::MAX, &[], 1), Err(S::InvalidArgument)));
    assert!(matches!(new_plain(&d, TURNCOAT_VECTOR_MAX_ENVS + 1, &[], 1), Err(S::InvalidArgument)));
    assert!(matches!(new_plain(&d, 3, &[1, 2], 1), Err(S::WrongLength)));
    assert!(last_error().contains("seeds holds 2 values, expected exactly 3"), "{}", last_error());
    let bad_map = turncoat_scenario { map: c"9x".as_ptr(), ..d };
    assert!(matches!(new_plain(&bad_map, 3, &[], 1), Err(S::InvalidScenario)));
    // Explicit seeds give those episodes.
    let v = new_plain(&d, 3, &[5, 50, 500], 2).unwrap();
    assert_eq!(v.seeds(), [5, 50, 500]);
    let scenario = Scenario::from_map("8m", 0).unwrap();
    assert_eq!(v.hashes(), [5, 50, 500].map(|s| World::new(scenario, s).hash()));
    // NULL handles.
    let mut s = turncoat_vector_sizes::default();
    // SAFETY: NULL handles are refused before use.
    unsafe {
        assert_eq!(turncoat_vector_env_sizes(ptr::null(), &mut s), S::NullParameter);
        assert_eq!(turncoat_vector_traitor_env_sizes(ptr::null(), &mut s), S::NullParameter);
        turncoat_vector_env_free(ptr::null_mut());
        turncoat_vector_traitor_env_free(ptr::null_mut());
    }
}

/// Struct sizes are part of the ABI; `ffi/python/tests/test_vector.py` checks the ctypes
/// mirrors against the same numbers.
#[test]
fn vector_struct_sizes_are_pinned() {
    assert_eq!(size_of::<turncoat_vector_buffers>(), 18 * 8);
    assert_eq!(size_of::<turncoat_vector_sizes>(), 10 * 8);
}
