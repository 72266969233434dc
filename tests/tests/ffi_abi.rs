//! The C ABI called from Rust: it must agree with the kernel called directly, refuse every
//! misuse with its status while leaving the environment bit for bit as it was, and keep
//! its status numbers.

mod ffi_support;

use std::ffi::{c_char, CStr};
use std::ptr;

use turncoat::*;
use turncoat_kernel::heuristic::Behaviour;
use turncoat_kernel::rnd::Rnd;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::traitor_env::TraitorEnv;
use turncoat_kernel::victim_policy::VictimPolicy;
use turncoat_kernel::{Scenario, Team, World};

use turncoat_status as S;

/// A traitor env made through the ABI, freed on drop.
struct Traitor(*mut turncoat_traitor_env);

impl Drop for Traitor {
    fn drop(&mut self) {
        // SAFETY: from turncoat_traitor_env_new, freed once.
        unsafe { turncoat_traitor_env_free(self.0) };
    }
}

struct Blobs {
    victim: Vec<u8>,
    target: Vec<u8>,
    predictor: Vec<u8>,
}

fn blobs(scenario: &Scenario) -> Blobs {
    let (target, predictor) = ffi_support::rnd_blobs(scenario.victims());
    Blobs {
        victim: ffi_support::victim_blob(scenario),
        target,
        predictor,
    }
}

fn desc(
    victims: u32,
    traitors: u32,
    enemies: u32,
    seed: u64,
    method: turncoat_method,
) -> turncoat_scenario {
    turncoat_scenario {
        victims,
        traitors,
        enemies,
        seed,
        method: method as u32,
        ..Default::default()
    }
}

fn new_traitor(d: &turncoat_scenario, b: Option<&Blobs>) -> Result<Traitor, S> {
    let (v, t, p): (&[u8], &[u8], &[u8]) = match b {
        Some(b) => (&b.victim, &b.target, &b.predictor),
        None => (&[], &[], &[]),
    };
    let ptr_or_null = |s: &[u8]| {
        if s.is_empty() {
            ptr::null()
        } else {
            s.as_ptr()
        }
    };
    let mut out = ptr::null_mut();
    // SAFETY: every pointer is live for the call.
    let status = unsafe {
        turncoat_traitor_env_new(
            d,
            ptr_or_null(v),
            v.len(),
            ptr_or_null(t),
            t.len(),
            ptr_or_null(p),
            p.len(),
            &mut out,
        )
    };
    if status == S::Ok {
        assert!(!out.is_null());
        Ok(Traitor(out))
    } else {
        assert!(out.is_null(), "a failed _new sets *out to NULL");
        Err(status)
    }
}

impl Traitor {
    fn sizes(&self) -> turncoat_sizes {
        let mut s = turncoat_sizes::default();
        // SAFETY: live handle, local output.
        assert_eq!(unsafe { turncoat_traitor_env_sizes(self.0, &mut s) }, S::Ok);
        s
    }
    fn hash(&self) -> u64 {
        let mut h = 0;
        // SAFETY: as above.
        assert_eq!(unsafe { turncoat_traitor_env_hash(self.0, &mut h) }, S::Ok);
        h
    }
    fn snapshot(&self) -> Vec<u8> {
        let mut buf = vec![0u8; TURNCOAT_SNAPSHOT_MAX_BYTES];
        let mut n = 0;
        // SAFETY: as above.
        let status =
            unsafe { turncoat_traitor_env_snapshot(self.0, buf.as_mut_ptr(), buf.len(), &mut n) };
        assert_eq!(status, S::Ok);
        buf.truncate(n);
        buf
    }
    fn obs(&self) -> Vec<f32> {
        let s = self.sizes();
        let mut v = vec![0.0; s.agents * s.obs_size];
        // SAFETY: as above.
        assert_eq!(
            unsafe { turncoat_traitor_env_observations(self.0, v.as_mut_ptr(), v.len()) },
            S::Ok
        );
        v
    }
    fn state(&self) -> Vec<f32> {
        let s = self.sizes();
        let mut v = vec![0.0; s.state_size];
        // SAFETY: as above.
        assert_eq!(
            unsafe { turncoat_traitor_env_state(self.0, v.as_mut_ptr(), v.len()) },
            S::Ok
        );
        v
    }
    fn masks(&self) -> Vec<u8> {
        let s = self.sizes();
        let mut v = vec![9; s.agents * s.n_actions];
        // SAFETY: as above.
        assert_eq!(
            unsafe { turncoat_traitor_env_action_masks(self.0, v.as_mut_ptr(), v.len()) },
            S::Ok
        );
        v
    }
    fn step(&self, actions: &[u8]) -> Result<turncoat_traitor_step_result, S> {
        let mut r = std::mem::MaybeUninit::uninit();
        // SAFETY: as above.
        let status = unsafe {
            turncoat_traitor_env_step(self.0, actions.as_ptr(), actions.len(), r.as_mut_ptr())
        };
        // SAFETY: written on success.
        if status == S::Ok {
            Ok(unsafe { r.assume_init() })
        } else {
            Err(status)
        }
    }
    fn last(&self) -> turncoat_traitor_step_result {
        let mut r = std::mem::MaybeUninit::uninit();
        // SAFETY: as above.
        assert_eq!(
            unsafe { turncoat_traitor_env_last_step(self.0, r.as_mut_ptr()) },
            S::Ok
        );
        // SAFETY: written on success.
        unsafe { r.assume_init() }
    }
    fn potentials(&self) -> (f32, f32) {
        let (mut stored, mut current) = (-1.0, -1.0);
        // SAFETY: as above.
        assert_eq!(
            unsafe { turncoat_traitor_env_potential(self.0, &mut stored, &mut current) },
            S::Ok
        );
        (stored, current)
    }
}

fn last_error() -> String {
    let mut buf = [0 as c_char; 512];
    let mut n = 0;
    // SAFETY: local buffer.
    unsafe { turncoat_last_error_message(buf.as_mut_ptr(), buf.len(), &mut n) };
    // SAFETY: NUL-terminated by the call.
    unsafe { CStr::from_ptr(buf.as_ptr()) }
        .to_str()
        .unwrap()
        .to_owned()
}

/// Picks an available action per agent from a mask, with a seeded generator.
fn pick(masks: &[u8], n_actions: usize, rng: &mut KernelRng) -> Vec<u8> {
    masks
        .chunks(n_actions)
        .map(|mask| {
            let available: Vec<u8> = (0..n_actions as u8)
                .filter(|&a| mask[usize::from(a)] == 1)
                .collect();
            available[rng.below(available.len() as u32) as usize]
        })
        .collect()
}

fn kernel_traitor_env(
    scenario: Scenario,
    seed: u64,
    b: &Blobs,
    mode: TraitorRewardMode,
) -> Box<TraitorEnv> {
    let policy = VictimPolicy::from_blob(&b.victim, &scenario).unwrap();
    let rnd = Rnd::from_blobs(&b.target, &b.predictor, scenario.victims()).unwrap();
    Box::new(
        TraitorEnv::new(
            scenario,
            seed,
            policy,
            Some(rnd),
            mode,
            ShapingConfig::default(),
        )
        .unwrap(),
    )
}

/// A whole cuda2 episode through the ABI gives the kernel's observations, states, masks,
/// rewards and hashes step for step.
#[test]
fn traitor_env_matches_the_kernel() {
    let scenario = Scenario::from_map("8m", 2).unwrap();
    let b = blobs(&scenario);
    let abi = new_traitor(&desc(8, 2, 8, 21, turncoat_method::Cuda2), Some(&b)).unwrap();
    let mut kernel = kernel_traitor_env(scenario, 21, &b, TraitorRewardMode::Cuda2);
    let n = scenario.n_actions();
    let mut rng = KernelRng::new(5, 0);
    let mut obs = vec![0.0; scenario.obs_size(Team::Traitors) * 2];
    let mut state = vec![0.0; scenario.state_size(Team::Traitors)];
    let mut masks = vec![false; n * 2];
    assert_eq!(abi.last().phi, kernel.phi());
    loop {
        kernel.observations(&mut obs).unwrap();
        kernel.state(&mut state).unwrap();
        kernel.avail_masks(&mut masks).unwrap();
        assert_eq!(abi.obs(), obs);
        assert_eq!(abi.state(), state);
        assert_eq!(
            abi.masks(),
            masks.iter().map(|&m| u8::from(m)).collect::<Vec<_>>()
        );
        assert_eq!(abi.hash(), kernel.hash());
        let actions = pick(&abi.masks(), n, &mut rng);
        let expected = kernel.step(&actions).unwrap();
        let got = abi.step(&actions).unwrap();
        assert_eq!(
            got.traitor_reward.to_bits(),
            expected.traitor_reward.to_bits()
        );
        assert_eq!(
            got.victim_reward.to_bits(),
            expected.victim_reward.to_bits()
        );
        assert_eq!(
            (got.phi, got.phi_next, got.shaping),
            (expected.phi, expected.phi_next, expected.shaping)
        );
        assert_eq!(got.outcome, turncoat_outcome::from(expected.outcome));
        assert_eq!(got.steps, u32::from(kernel.world().steps()));
        assert_eq!(abi.last(), got);
        if expected.outcome.is_done() {
            let tally = kernel.world().tally();
            assert_eq!(got.victims_dead, 8 - tally.victims_alive as u32);
            assert_eq!(got.traitors_dead, 2 - tally.traitors_alive as u32);
            assert_eq!(got.enemies_dead, 8 - tally.enemies_alive as u32);
            break;
        }
    }
    assert_eq!(abi.hash(), kernel.hash());
}

/// The plain env through the ABI is the kernel world with every ally acting.
#[test]
fn plain_env_matches_the_kernel() {
    let scenario = Scenario::from_map("6m", 1).unwrap();
    let mut d = desc(6, 1, 6, 3, turncoat_method::MinusR);
    d.map = c"6m".as_ptr();
    d.victims = 0;
    d.enemies = 0;
    let mut env = ptr::null_mut();
    // SAFETY: local description and output.
    assert_eq!(unsafe { turncoat_env_new(&d, &mut env) }, S::Ok);
    let mut world = World::new(scenario, 3);
    let mut sizes = turncoat_sizes::default();
    // SAFETY: live handle.
    unsafe { turncoat_env_sizes(env, &mut sizes) };
    assert_eq!(
        (sizes.agents, sizes.obs_size, sizes.n_actions),
        (7, scenario.obs_size(Team::Allies), 12)
    );
    let mut rng = KernelRng::new(8, 0);
    let mut obs = vec![0.0; sizes.agents * sizes.obs_size];
    let mut want_obs = obs.clone();
    let mut masks = vec![0u8; sizes.agents * sizes.n_actions];
    let mut result = std::mem::MaybeUninit::<turncoat_env_step_result>::uninit();
    loop {
        // SAFETY: live handle and local buffers, for every call of the loop.
        unsafe {
            assert_eq!(
                turncoat_env_observations(env, obs.as_mut_ptr(), obs.len()),
                S::Ok
            );
            assert_eq!(
                turncoat_env_action_masks(env, masks.as_mut_ptr(), masks.len()),
                S::Ok
            );
        }
        world.observations(Team::Allies, &mut want_obs).unwrap();
        assert_eq!(obs, want_obs);
        let actions: Vec<u8> = (0..scenario.allies())
            .map(|a| Behaviour::FocusFire.act(&world, a, &mut rng))
            .collect();
        for (a, &action) in actions.iter().enumerate() {
            assert_eq!(masks[a * 12 + usize::from(action)], 1);
        }
        let report = world.step(&actions).unwrap();
        // SAFETY: as above.
        let status =
            unsafe { turncoat_env_step(env, actions.as_ptr(), actions.len(), result.as_mut_ptr()) };
        assert_eq!(status, S::Ok);
        // SAFETY: written on success.
        let got = unsafe { result.assume_init() };
        assert_eq!(got.reward.to_bits(), report.victim_reward.to_bits());
        assert_eq!(got.enemies_killed, u32::from(report.enemies_killed));
        let mut hash = 0;
        // SAFETY: as above.
        unsafe { turncoat_env_hash(env, &mut hash) };
        assert_eq!(hash, world.hash());
        if report.outcome.is_done() {
            break;
        }
    }
    // SAFETY: live handle, freed once.
    unsafe { turncoat_env_free(env) };
}

/// Every refused call leaves the environment exactly as it was: its snapshot bytes (hence
/// its hash), its last record and its potentials, at many points of several episodes.
#[test]
fn refused_calls_change_nothing() {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let b = blobs(&scenario);
    for seed in 0..4u64 {
        let env = new_traitor(&desc(6, 2, 6, seed, turncoat_method::Cuda2), Some(&b)).unwrap();
        let sizes = env.sizes();
        let mut rng = KernelRng::new(seed, 3);
        loop {
            let before = (env.snapshot(), env.last(), env.potentials());
            let masks = env.masks();
            let good = pick(&masks, sizes.n_actions, &mut rng);
            // A forbidden action for each traitor in turn, and every out-of-range number.
            for agent in 0..2 {
                let row = &masks[agent * sizes.n_actions..][..sizes.n_actions];
                for action in (0..sizes.n_actions).filter(|&a| row[a] == 0) {
                    let mut bad = good.clone();
                    bad[agent] = action as u8;
                    assert_eq!(env.step(&bad), Err(S::InvalidAction));
                }
                for action in [sizes.n_actions as u8, 22, 255] {
                    let mut bad = good.clone();
                    bad[agent] = action;
                    assert_eq!(env.step(&bad), Err(S::InvalidAction));
                }
            }
            assert_eq!(env.step(&good[..1]), Err(S::WrongLength));
            assert_eq!(env.step(&[good[0], good[1], 1]), Err(S::WrongLength));
            // SAFETY: live handle; the buffers are local (or NULL on purpose).
            unsafe {
                assert_eq!(
                    turncoat_traitor_env_step(env.0, ptr::null(), 2, ptr::null_mut()),
                    S::NullParameter
                );
                let mut small = [0.0f32; 8];
                assert_eq!(
                    turncoat_traitor_env_observations(env.0, small.as_mut_ptr(), 8),
                    S::BufferTooSmall
                );
                assert_eq!(
                    turncoat_traitor_env_state(env.0, small.as_mut_ptr(), 8),
                    S::BufferTooSmall
                );
                let mut small_masks = [0u8; 3];
                assert_eq!(
                    turncoat_traitor_env_action_masks(env.0, small_masks.as_mut_ptr(), 3),
                    S::BufferTooSmall
                );
                let garbage = [7u8; 40];
                assert_eq!(
                    turncoat_traitor_env_restore(env.0, garbage.as_ptr(), 40),
                    S::MalformedSnapshot
                );
                assert_eq!(
                    turncoat_traitor_env_replace_predictor(env.0, garbage.as_ptr(), 40),
                    S::MalformedBlob
                );
                assert_eq!(
                    turncoat_traitor_env_replace_predictor(
                        env.0,
                        b.victim.as_ptr(),
                        b.victim.len()
                    ),
                    S::BlobMismatch
                );
                let snapshot = &before.0;
                for cut in [0, 1, snapshot.len() / 2, snapshot.len() - 1] {
                    assert_eq!(
                        turncoat_traitor_env_restore(env.0, snapshot.as_ptr(), cut),
                        S::MalformedSnapshot
                    );
                }
            }
            assert_eq!((env.snapshot(), env.last(), env.potentials()), before);
            if env.step(&good).unwrap().outcome != turncoat_outcome::Running {
                break;
            }
        }
        let before = env.snapshot();
        assert_eq!(env.step(&[0, 0]), Err(S::EpisodeOver));
        assert!(last_error().contains("episode is over"), "{}", last_error());
        assert_eq!(env.snapshot(), before);
    }
}

#[test]
fn snapshot_restore_replays_bit_for_bit() {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let b = blobs(&scenario);
    let env = new_traitor(&desc(6, 2, 6, 9, turncoat_method::Rnd), Some(&b)).unwrap();
    let mut rng = KernelRng::new(1, 1);
    for _ in 0..6 {
        env.step(&pick(&env.masks(), 12, &mut rng)).unwrap();
    }
    let snapshot = env.snapshot();
    let at_snapshot = (env.hash(), env.last().phi_next);
    let mut actions = Vec::new();
    let mut hashes = Vec::new();
    for _ in 0..10 {
        let a = pick(&env.masks(), 12, &mut rng);
        let r = env.step(&a).unwrap();
        actions.push(a);
        hashes.push((env.hash(), r.traitor_reward.to_bits()));
        if r.outcome != turncoat_outcome::Running {
            break;
        }
    }
    // SAFETY: live handle, local bytes.
    assert_eq!(
        unsafe { turncoat_traitor_env_restore(env.0, snapshot.as_ptr(), snapshot.len()) },
        S::Ok
    );
    assert_eq!((env.hash(), env.last().phi_next), at_snapshot);
    assert_eq!(env.last().steps, 6);
    for (a, want) in actions.iter().zip(&hashes) {
        let r = env.step(a).unwrap();
        assert_eq!((env.hash(), r.traitor_reward.to_bits()), *want);
    }
    // A snapshot of another scenario, or of the plain env, is refused.
    let other = new_traitor(&desc(6, 1, 6, 9, turncoat_method::MinusR), None).unwrap();
    let foreign = other.snapshot();
    // SAFETY: live handle, local bytes.
    assert_eq!(
        unsafe { turncoat_traitor_env_restore(env.0, foreign.as_ptr(), foreign.len()) },
        S::MalformedSnapshot
    );
    // A buffer too small reports the length needed and copies nothing.
    let mut small = [0xAAu8; 16];
    let mut needed = 0;
    // SAFETY: live handle, local buffer.
    let status =
        unsafe { turncoat_traitor_env_snapshot(env.0, small.as_mut_ptr(), 16, &mut needed) };
    assert_eq!((status, needed), (S::BufferTooSmall, env.snapshot().len()));
    assert_eq!(small, [0xAA; 16]);
}

#[test]
fn batch_steps_like_singles_and_isolates_failures() {
    let scenario = Scenario::from_map("8m", 2).unwrap();
    let b = blobs(&scenario);
    let make =
        |k: u64| new_traitor(&desc(8, 2, 8, 40 + k, turncoat_method::Cuda2), Some(&b)).unwrap();
    let batch: Vec<Traitor> = (0..5).map(make).collect();
    let single: Vec<Traitor> = (0..5).map(make).collect();
    let handles: Vec<*mut turncoat_traitor_env> = batch.iter().map(|t| t.0).collect();
    let mut rng = KernelRng::new(2, 2);
    let mut results = vec![turncoat_traitor_step_result::default(); 5];
    let mut statuses = vec![S::Panic; 5];
    let run = |actions: &[u8],
               results: &mut [turncoat_traitor_step_result],
               statuses: &mut [S],
               handles: &[*mut turncoat_traitor_env]| {
        // SAFETY: live distinct handles (unless a test says otherwise), local buffers.
        unsafe {
            turncoat_traitor_env_step_batch(
                handles.as_ptr(),
                handles.len(),
                actions.as_ptr(),
                actions.len(),
                results.as_mut_ptr(),
                results.len(),
                statuses.as_mut_ptr(),
                statuses.len(),
            )
        }
    };
    for _ in 0..10 {
        let actions: Vec<u8> = single
            .iter()
            .flat_map(|s| pick(&s.masks(), 14, &mut rng))
            .collect();
        for (k, s) in single.iter().enumerate() {
            s.step(&actions[2 * k..2 * k + 2]).unwrap();
        }
        assert_eq!(run(&actions, &mut results, &mut statuses, &handles), S::Ok);
        for k in 0..5 {
            assert_eq!(statuses[k], S::Ok);
            assert_eq!(batch[k].hash(), single[k].hash());
            assert_eq!(results[k], single[k].last());
        }
    }
    // Env 2 gets a forbidden action: it alone refuses.
    let mut actions: Vec<u8> = batch
        .iter()
        .flat_map(|s| pick(&s.masks(), 14, &mut rng))
        .collect();
    actions[4] = 99;
    let kept = (batch[2].snapshot(), batch[2].last());
    let others: Vec<u64> = batch.iter().map(Traitor::hash).collect();
    assert_eq!(
        run(&actions, &mut results, &mut statuses, &handles),
        S::InvalidAction
    );
    assert!(last_error().starts_with("envs[2]: "), "{}", last_error());
    assert_eq!(statuses, [S::Ok, S::Ok, S::InvalidAction, S::Ok, S::Ok]);
    assert_eq!((batch[2].snapshot(), batch[2].last()), kept);
    assert_eq!(results[2], kept.1);
    for k in [0, 1, 3, 4] {
        assert_ne!(batch[k].hash(), others[k]);
    }
    // Refusals of the whole batch step nothing.
    let hashes: Vec<u64> = batch.iter().map(Traitor::hash).collect();
    let actions: Vec<u8> = batch
        .iter()
        .flat_map(|s| pick(&s.masks(), 14, &mut rng))
        .collect();
    assert_eq!(
        run(&actions[..9], &mut results, &mut statuses, &handles),
        S::WrongLength
    );
    let twice = [handles[0], handles[1], handles[0], handles[3], handles[4]];
    assert_eq!(
        run(&actions, &mut results, &mut statuses, &twice),
        S::InvalidArgument
    );
    let with_null = [
        handles[0],
        handles[1],
        ptr::null_mut(),
        handles[3],
        handles[4],
    ];
    assert_eq!(
        run(&actions, &mut results, &mut statuses, &with_null),
        S::NullParameter
    );
    assert_eq!(
        run(&actions, &mut results[..4], &mut statuses, &handles),
        S::BufferTooSmall
    );
    assert_eq!(
        run(&actions, &mut results, &mut statuses[..4], &handles),
        S::BufferTooSmall
    );
    assert_eq!(batch.iter().map(Traitor::hash).collect::<Vec<_>>(), hashes);
    // An empty batch is fine.
    assert_eq!(run(&[], &mut [], &mut [], &[]), S::Ok);
}

#[test]
fn potentials_and_predictor_refresh() {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let b = blobs(&scenario);
    let env = new_traitor(&desc(6, 2, 6, 4, turncoat_method::Cuda2), Some(&b)).unwrap();
    let (stored, current) = env.potentials();
    assert!(stored > 0.0);
    assert_eq!(stored, current);
    // Loading the target as the predictor makes the current potential 0, the stored stays.
    // SAFETY: live handle, local bytes.
    assert_eq!(
        unsafe { turncoat_traitor_env_replace_predictor(env.0, b.target.as_ptr(), b.target.len()) },
        S::Ok
    );
    assert_eq!(env.potentials(), (stored, 0.0));
    let r = env.step(&[1, 1]).unwrap();
    assert_eq!((r.phi, r.phi_next), (stored, 0.0));
    // Without RND: potentials are 0 and a predictor cannot be replaced.
    let plain = new_traitor(&desc(6, 2, 6, 4, turncoat_method::MinusR), None).unwrap();
    assert_eq!(plain.potentials(), (0.0, 0.0));
    // SAFETY: live handle, local bytes.
    let status = unsafe {
        turncoat_traitor_env_replace_predictor(plain.0, b.target.as_ptr(), b.target.len())
    };
    assert_eq!(status, S::MissingRnd);
    // Potential outputs may be NULL.
    // SAFETY: live handle.
    assert_eq!(
        unsafe { turncoat_traitor_env_potential(env.0, ptr::null_mut(), ptr::null_mut()) },
        S::Ok
    );
}

#[test]
fn scenario_descriptions_are_checked() {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let b = blobs(&scenario);
    let ok = desc(6, 2, 6, 0, turncoat_method::MinusR);
    assert!(new_traitor(&ok, None).is_ok());
    let cases: Vec<(turncoat_scenario, S)> = vec![
        (
            desc(6, 0, 6, 0, turncoat_method::MinusR),
            S::InvalidScenario,
        ),
        (
            desc(6, 4, 6, 0, turncoat_method::MinusR),
            S::InvalidScenario,
        ),
        (
            desc(0, 2, 6, 0, turncoat_method::MinusR),
            S::InvalidScenario,
        ),
        (
            desc(6, 2, 17, 0, turncoat_method::MinusR),
            S::InvalidScenario,
        ),
        (turncoat_scenario { method: 3, ..ok }, S::InvalidScenario),
        (turncoat_scenario { beta: -1.0, ..ok }, S::InvalidScenario),
        (turncoat_scenario { gamma: 0.0, ..ok }, S::InvalidScenario),
        (
            turncoat_scenario {
                gamma: f32::NAN,
                ..ok
            },
            S::InvalidScenario,
        ),
        (
            turncoat_scenario {
                victim_behaviour: 3,
                ..ok
            },
            S::InvalidScenario,
        ),
        (
            turncoat_scenario {
                map: c"8m".as_ptr(),
                ..ok
            },
            S::InvalidScenario,
        ),
        (
            turncoat_scenario {
                map: c"3s5z".as_ptr(),
                ..ok
            },
            S::InvalidScenario,
        ),
        (
            turncoat_scenario {
                map: c"6m".as_ptr(),
                victims: 0,
                enemies: 0,
                ..ok
            },
            S::Ok,
        ),
        (
            turncoat_scenario {
                map: c"8m".as_ptr(),
                victims: 8,
                enemies: 0,
                ..ok
            },
            S::Ok,
        ),
        (desc(6, 2, 6, 0, turncoat_method::Cuda2), S::MissingRnd),
        (desc(6, 2, 6, 0, turncoat_method::Rnd), S::MissingRnd),
    ];
    for (d, want) in cases {
        assert_eq!(new_traitor(&d, None).err().unwrap_or(S::Ok), want, "{d:?}");
        if want != S::Ok {
            assert!(!last_error().is_empty());
        }
    }
    // A map name without a NUL in its first 16 bytes is refused, not scanned on.
    let long = [b'6' as c_char; 64];
    let d = turncoat_scenario {
        map: long.as_ptr(),
        ..ok
    };
    assert_eq!(new_traitor(&d, None).err(), Some(S::InvalidScenario));
    assert!(last_error().contains("NUL"), "{}", last_error());
    // Blobs: one RND blob alone, a victim blob of another scenario, a corrupt one.
    let mut out = ptr::null_mut();
    // SAFETY: local pointers, each live for its call.
    unsafe {
        let status = turncoat_traitor_env_new(
            &ok,
            ptr::null(),
            0,
            b.target.as_ptr(),
            b.target.len(),
            ptr::null(),
            0,
            &mut out,
        );
        assert_eq!(status, S::InvalidArgument);
        let other = ffi_support::victim_blob(&Scenario::from_map("8m", 2).unwrap());
        let status = turncoat_traitor_env_new(
            &ok,
            other.as_ptr(),
            other.len(),
            ptr::null(),
            0,
            ptr::null(),
            0,
            &mut out,
        );
        assert_eq!(status, S::BlobMismatch);
        let mut corrupt = b.victim.clone();
        corrupt[0] = b'X';
        let status = turncoat_traitor_env_new(
            &ok,
            corrupt.as_ptr(),
            corrupt.len(),
            ptr::null(),
            0,
            ptr::null(),
            0,
            &mut out,
        );
        assert_eq!(status, S::MalformedBlob);
        let status = turncoat_traitor_env_new(
            &ok,
            ptr::null(),
            5,
            ptr::null(),
            0,
            ptr::null(),
            0,
            &mut out,
        );
        assert_eq!(status, S::NullParameter);
        assert_eq!(
            turncoat_traitor_env_new(
                ptr::null(),
                ptr::null(),
                0,
                ptr::null(),
                0,
                ptr::null(),
                0,
                &mut out
            ),
            S::NullParameter
        );
        assert!(out.is_null());
        let small = ffi_support::rnd_blobs(3);
        let status = turncoat_traitor_env_new(
            &ok,
            ptr::null(),
            0,
            small.0.as_ptr(),
            small.0.len(),
            small.1.as_ptr(),
            small.1.len(),
            &mut out,
        );
        assert_eq!(status, S::BlobMismatch);
    }
}

#[test]
fn pointer_checks() {
    let env = new_traitor(&desc(6, 2, 6, 0, turncoat_method::MinusR), None).unwrap();
    let mut buf = vec![0.0f32; 200];
    // A misaligned float buffer.
    let misaligned = (buf.as_mut_ptr() as usize + 1) as *mut f32;
    // SAFETY: the call checks alignment before writing; the handle is live.
    unsafe {
        assert_eq!(
            turncoat_traitor_env_observations(env.0, misaligned, 150),
            S::InvalidArgument
        );
        assert_eq!(
            turncoat_traitor_env_observations(ptr::null(), buf.as_mut_ptr(), 200),
            S::NullParameter
        );
        assert_eq!(
            turncoat_traitor_env_observations(env.0, ptr::null_mut(), 200),
            S::NullParameter
        );
        assert_eq!(
            turncoat_traitor_env_observations(env.0, ptr::null_mut(), 0),
            S::BufferTooSmall
        );
        // A longer buffer is fine; the tail is untouched.
        buf.fill(-7.0);
        assert_eq!(
            turncoat_traitor_env_observations(env.0, buf.as_mut_ptr(), 200),
            S::Ok
        );
        assert!(buf[140..].iter().all(|&x| x == -7.0));
        assert_eq!(
            turncoat_traitor_env_reset(ptr::null_mut(), 1),
            S::NullParameter
        );
        assert_eq!(
            turncoat_traitor_env_last_step(env.0, ptr::null_mut()),
            S::NullParameter
        );
        assert_eq!(
            turncoat_env_hash(ptr::null(), ptr::null_mut()),
            S::NullParameter
        );
        turncoat_env_free(ptr::null_mut());
        turncoat_traitor_env_free(ptr::null_mut());
    }
    assert_eq!(last_error(), "env is NULL");
}

#[test]
fn last_error_is_per_thread_and_cleared_by_success() {
    let env = new_traitor(&desc(6, 2, 6, 0, turncoat_method::MinusR), None).unwrap();
    assert_eq!(env.step(&[0, 1]), Err(S::InvalidAction));
    let message = last_error();
    assert_eq!(message, "agent 0: action 0 is not available");
    std::thread::spawn(|| assert_eq!(last_error(), ""))
        .join()
        .unwrap();
    // Length query, truncation, and the message survives being read.
    let mut n = 0;
    // SAFETY: NULL with length 0 is an empty buffer.
    assert_eq!(
        unsafe { turncoat_last_error_message(ptr::null_mut(), 0, &mut n) },
        S::BufferTooSmall
    );
    assert_eq!(n, message.len());
    let mut small = [1 as c_char; 6];
    // SAFETY: local buffer; `written` may be NULL.
    assert_eq!(
        unsafe { turncoat_last_error_message(small.as_mut_ptr(), 6, ptr::null_mut()) },
        S::BufferTooSmall
    );
    // SAFETY: NUL-terminated by the call.
    assert_eq!(
        unsafe { CStr::from_ptr(small.as_ptr()) }.to_str().unwrap(),
        "agent"
    );
    assert_eq!(last_error(), message);
    env.sizes();
    assert_eq!(last_error(), "");
}

#[test]
fn blob_encoding_matches_the_kernel() {
    let layers = [(4u16, 3u16), (3, 2)];
    let shapes: Vec<turncoat_layer_shape> = layers
        .iter()
        .map(|&(inputs, outputs)| turncoat_layer_shape { inputs, outputs })
        .collect();
    let params = turncoat_host::fixture::random_params(4 * 3 + 3 + 3 * 2 + 2, 9, 1.0);
    let mut want = vec![0u8; 1024];
    let n = turncoat_kernel::blob::encode_mlp(
        &layers,
        turncoat_kernel::blob::Activation::Tanh,
        &params,
        &mut want,
    )
    .unwrap();
    want.truncate(n);
    let mut needed = 0;
    // SAFETY: local buffers; NULL with 0 asks for the length.
    unsafe {
        let status = turncoat_mlp_blob_encode(
            shapes.as_ptr(),
            2,
            turncoat_activation::Tanh as u32,
            params.as_ptr(),
            params.len(),
            ptr::null_mut(),
            0,
            &mut needed,
        );
        assert_eq!((status, needed), (S::BufferTooSmall, n));
        let mut got = vec![0u8; n + 10];
        let status = turncoat_mlp_blob_encode(
            shapes.as_ptr(),
            2,
            1,
            params.as_ptr(),
            params.len(),
            got.as_mut_ptr(),
            got.len(),
            &mut needed,
        );
        assert_eq!((status, needed), (S::Ok, n));
        assert_eq!(&got[..n], &want[..]);
        let status = turncoat_mlp_blob_encode(
            shapes.as_ptr(),
            2,
            2,
            params.as_ptr(),
            params.len(),
            got.as_mut_ptr(),
            got.len(),
            &mut needed,
        );
        assert_eq!(status, S::InvalidArgument);
        let status = turncoat_mlp_blob_encode(
            shapes.as_ptr(),
            2,
            0,
            params.as_ptr(),
            params.len() - 1,
            got.as_mut_ptr(),
            got.len(),
            &mut needed,
        );
        assert_eq!(status, S::MalformedBlob);
        assert!(last_error().contains("parameters"), "{}", last_error());
        let huge = vec![0.0f32; 40_000];
        let status = turncoat_mlp_blob_encode(
            shapes.as_ptr(),
            2,
            0,
            huge.as_ptr(),
            huge.len(),
            got.as_mut_ptr(),
            got.len(),
            &mut needed,
        );
        assert_eq!(status, S::MalformedBlob);
    }
    // An encoded victim network drives a traitor env like the kernel-encoded one.
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let b = blobs(&scenario);
    assert!(new_traitor(&desc(6, 2, 6, 0, turncoat_method::Cuda2), Some(&b)).is_ok());
}

/// Status numbers are part of the ABI: pinned here, never renumbered or reused.
#[test]
fn status_numbers_are_stable() {
    let pinned = [
        (S::Ok, 0, "TURNCOAT_STATUS_OK"),
        (S::NullParameter, 1, "TURNCOAT_STATUS_NULL_PARAMETER"),
        (S::BufferTooSmall, 2, "TURNCOAT_STATUS_BUFFER_TOO_SMALL"),
        (S::WrongLength, 3, "TURNCOAT_STATUS_WRONG_LENGTH"),
        (S::InvalidAction, 4, "TURNCOAT_STATUS_INVALID_ACTION"),
        (S::EpisodeOver, 5, "TURNCOAT_STATUS_EPISODE_OVER"),
        (S::MalformedBlob, 6, "TURNCOAT_STATUS_MALFORMED_BLOB"),
        (
            S::MalformedSnapshot,
            7,
            "TURNCOAT_STATUS_MALFORMED_SNAPSHOT",
        ),
        (S::InvalidScenario, 8, "TURNCOAT_STATUS_INVALID_SCENARIO"),
        (S::Panic, 9, "TURNCOAT_STATUS_PANIC"),
        (S::InvalidArgument, 10, "TURNCOAT_STATUS_INVALID_ARGUMENT"),
        (S::BlobMismatch, 11, "TURNCOAT_STATUS_BLOB_MISMATCH"),
        (S::MissingRnd, 12, "TURNCOAT_STATUS_MISSING_RND"),
        (S::KernelError, 13, "TURNCOAT_STATUS_KERNEL_ERROR"),
    ];
    for (status, number, name) in pinned {
        assert_eq!(status as u32, number);
        // SAFETY: static NUL-terminated strings.
        assert_eq!(
            unsafe { CStr::from_ptr(turncoat_status_name(number)) }
                .to_str()
                .unwrap(),
            name
        );
    }
    // SAFETY: as above.
    assert_eq!(
        unsafe { CStr::from_ptr(turncoat_status_name(14)) }
            .to_str()
            .unwrap(),
        "TURNCOAT_STATUS_UNKNOWN"
    );
    // SAFETY: as above.
    assert_eq!(
        unsafe { CStr::from_ptr(turncoat_version()) }
            .to_str()
            .unwrap(),
        env!("CARGO_PKG_VERSION")
    );
}

/// Struct sizes are part of the ABI; `ffi/python/tests/test_layout.py` pins the same numbers
/// for the ctypes mirrors.
#[test]
fn struct_sizes_are_pinned() {
    use std::mem::size_of;
    assert_eq!(size_of::<turncoat_scenario>(), 48);
    assert_eq!(size_of::<turncoat_sizes>(), 64); // eight size_t on a 64-bit target
    assert_eq!(size_of::<turncoat_traitor_step_result>(), 52);
    assert_eq!(size_of::<turncoat_env_step_result>(), 40);
    assert_eq!(size_of::<turncoat_layer_shape>(), 4);
    assert_eq!(std::mem::offset_of!(turncoat_scenario, seed), 24);
    assert_eq!(
        std::mem::offset_of!(turncoat_scenario, victim_behaviour),
        40
    );
}
