//! A bounded, seeded mutation test over every file format: weight blobs (MLP, GRU, the shipped
//! version-1 victims, RND), world and traitor-env snapshots, and replays. Each mutant (bit
//! flips, byte overwrites with telling values, truncations, insertions, splices) must be
//! refused with an error, or accepted and then work: every output finite, every later call an
//! `Ok` or a typed error, never a panic. A refused restore leaves the environment as it was.
//! The mutation streams are seeded, so a failure names a reproducible mutant.

use turncoat_host::fixture::{attack_lowest_victim_blob, random_gru_victim_blob, random_rnd_blobs, random_victim_blob};
use turncoat_host::play::{Player, Setup};
use turncoat_host::replay::{Replay, VictimSource};
use turncoat_host::stack::on_large_stack;
use turncoat_host::verify::verify;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::sim::heuristic::random_action;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
use turncoat_kernel::tmdp::rnd::{Rnd, VictimPosition};
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::tmdp::traitor_env::{TraitorEnv, TRAITOR_SNAPSHOT_BYTES};
use turncoat_kernel::{Behaviour, Scenario, Team, World};

const MUTANTS: usize = 300;

/// One mutant of `bytes` from `rng`.
fn mutate(bytes: &[u8], rng: &mut KernelRng) -> Vec<u8> {
    let mut out = bytes.to_vec();
    let at = |rng: &mut KernelRng, len: usize| rng.below(len.max(1) as u32) as usize;
    for _ in 0..=rng.below(3) {
        if out.is_empty() {
            out.push(0);
        }
        let i = at(rng, out.len());
        match rng.below(6) {
            0 => out[i] ^= 1 << rng.below(8),
            // Values that decode as large varints, maxima and sign bits.
            1 => out[i] = [0x00, 0x7f, 0x80, 0xff][rng.below(4) as usize],
            2 => out.truncate(i),
            3 => out.insert(i, rng.below(256) as u8),
            // An f32 that is not finite, written over four bytes.
            4 => {
                let bad = [f32::NAN, f32::INFINITY, -f32::INFINITY, 3e38][rng.below(4) as usize];
                for (k, b) in bad.to_le_bytes().iter().enumerate() {
                    if let Some(slot) = out.get_mut(i + k) {
                        *slot = *b;
                    }
                }
            }
            _ => {
                let j = at(rng, out.len());
                out.swap(i, j);
            }
        }
    }
    out
}

/// Worlds of `scenario` mid-battle (random play).
fn battle(scenario: Scenario, seeds: u64) -> Vec<World> {
    let mut rng = KernelRng::new(3, 3);
    (0..seeds)
        .map(|seed| {
            let mut world = World::new(scenario, seed);
            for _ in 0..(seed % 12) {
                if world.outcome().is_done() {
                    break;
                }
                let actions: Vec<u8> = (0..scenario.allies()).map(|a| random_action(&world, a, &mut rng)).collect();
                world.step(&actions).unwrap();
            }
            world
        })
        .collect()
}

/// An accepted victim blob must act: the chosen actions are available ones, or the policy
/// reports a typed error.
fn check_victim_policy(bytes: &[u8], scenario: &Scenario, worlds: &[World]) -> bool {
    let Ok(policy) = AgentPolicy::from_blob(bytes, scenario, Team::Victims) else { return false };
    for world in worlds {
        let mut memory = AgentMemory::new();
        let mut actions = vec![0u8; scenario.victims()];
        for _ in 0..3 {
            if policy.act(world, Team::Victims, &mut KernelRng::new(0, 0), &mut memory, &mut actions).is_ok() {
                for (v, &a) in actions.iter().enumerate() {
                    assert!(world.is_available(v, a), "an accepted blob chose unavailable action {a} for victim {v}");
                }
            }
        }
    }
    true
}

#[test]
fn mutated_victim_blobs_are_refused_or_act() {
    on_large_stack(|| {
        let scenario = Scenario::from_map("6m", 0).unwrap();
        let worlds = battle(scenario, 6);
        let shipped = include_bytes!("../../assets/victims/qmix-6m.blob");
        let sources: [(&str, Vec<u8>); 3] = [
            ("mlp", random_victim_blob(&scenario, 5)),
            ("gru", random_gru_victim_blob(&scenario, 6, 0.3)),
            ("shipped v1", shipped.to_vec()),
        ];
        for (k, (name, blob)) in sources.iter().enumerate() {
            assert!(check_victim_policy(blob, &scenario, &worlds), "{name}: the original loads");
            let mut rng = KernelRng::new(100 + k as u64, 1);
            let accepted =
                (0..MUTANTS).filter(|_| check_victim_policy(&mutate(blob, &mut rng), &scenario, &worlds)).count();
            eprintln!("{name}: {accepted} of {MUTANTS} mutants accepted");
            assert!(accepted < MUTANTS, "{name}: the checks refuse some mutants");
        }
    });
}

#[test]
fn mutated_rnd_blobs_are_refused_or_give_a_finite_potential() {
    on_large_stack(|| {
        let (target, predictor) = random_rnd_blobs(6, 4, 0.5);
        let positions: Vec<Vec<VictimPosition>> = (0..5)
            .map(|k| {
                (0..6)
                    .map(|v| VictimPosition {
                        x: 4.0 + 4.0 * k as f32,
                        y: 9.0 + v as f32 * 2.0,
                        alive: (k + v) % 4 != 0,
                    })
                    .collect()
            })
            .collect();
        let mut rng = KernelRng::new(7, 7);
        let mut accepted = 0;
        for i in 0..MUTANTS {
            let (t, p) = if i % 2 == 0 {
                (mutate(&target, &mut rng), predictor.clone())
            } else {
                (target.clone(), mutate(&predictor, &mut rng))
            };
            let Ok(rnd) = Rnd::from_blobs(&t, &p, 6) else { continue };
            accepted += 1;
            for at in &positions {
                if let Ok(phi) = rnd.potential_at(at) {
                    assert!(phi.is_finite() && phi >= 0.0, "mutant {i}: Phi {phi}");
                }
            }
        }
        eprintln!("rnd: {accepted} of {MUTANTS} mutants accepted");
    });
}

#[test]
fn mutated_world_snapshots_are_refused_or_step() {
    let scenario = Scenario::from_map("8m", 2).unwrap();
    let mut rng = KernelRng::new(11, 0);
    let mut accepted = 0;
    for (w, world) in battle(scenario, 8).iter().enumerate() {
        let mut buf = [0u8; 1024];
        let len = world.snapshot(&mut buf).unwrap();
        for i in 0..MUTANTS / 8 {
            let Ok(mut back) = World::from_snapshot(&mutate(&buf[..len], &mut rng)) else { continue };
            accepted += 1;
            let s = *back.scenario();
            for _ in 0..5 {
                if back.outcome().is_done() {
                    break;
                }
                let mut obs = vec![0.0f32; s.allies() * s.obs_size(Team::Allies)];
                back.observations(Team::Allies, &mut obs).unwrap();
                assert!(obs.iter().all(|v| v.is_finite()), "world {w} mutant {i}: a non-finite observation");
                let actions: Vec<u8> = (0..s.allies()).map(|a| random_action(&back, a, &mut rng)).collect();
                let report = back.step(&actions).unwrap();
                assert!(report.victim_reward.is_finite());
            }
        }
    }
    eprintln!("world snapshots: {accepted} of {} mutants accepted", MUTANTS / 8 * 8);
}

#[test]
fn mutated_traitor_snapshots_are_refused_unchanged_or_step() {
    on_large_stack(|| {
        let scenario = Scenario::from_map("6m", 2).unwrap();
        let (target, predictor) = random_rnd_blobs(6, 8, 0.5);
        let make = |victims: &[u8]| {
            let policy = AgentPolicy::from_blob(victims, &scenario, Team::Victims).unwrap();
            let rnd = Some(Rnd::from_blobs(&target, &predictor, 6).unwrap());
            Box::new(
                TraitorEnv::new(scenario, 4, policy, rnd, TraitorRewardMode::Cuda2, ShapingConfig::default()).unwrap(),
            )
        };
        let mut rng = KernelRng::new(13, 0);
        for (name, victims) in
            [("mlp", random_victim_blob(&scenario, 2)), ("gru", random_gru_victim_blob(&scenario, 3, 0.3))]
        {
            let mut source = make(&victims);
            for _ in 0..4 {
                let actions: Vec<u8> = (0..2).map(|k| random_action(source.world(), 6 + k, &mut rng)).collect();
                source.step(&actions).unwrap();
            }
            let mut buf = vec![0u8; TRAITOR_SNAPSHOT_BYTES];
            let len = source.snapshot(&mut buf).unwrap();
            let mut env = make(&victims);
            let mut accepted = 0;
            for i in 0..MUTANTS / 2 {
                let before = env.hash();
                if env.restore(&mutate(&buf[..len], &mut rng)).is_err() {
                    assert_eq!(env.hash(), before, "{name} mutant {i}: a refused restore changed the env");
                    continue;
                }
                accepted += 1;
                assert!(env.phi().is_finite() && env.phi() >= 0.0, "{name} mutant {i}: Phi {}", env.phi());
                if !env.world().outcome().is_done() {
                    let actions: Vec<u8> = (0..2).map(|k| random_action(env.world(), 6 + k, &mut rng)).collect();
                    if let Ok(step) = env.step(&actions) {
                        assert!(step.traitor_reward.is_finite() && step.shaping.is_finite(), "{name} mutant {i}");
                    }
                }
                env.reset(4).unwrap();
            }
            eprintln!("{name} traitor snapshots: {accepted} of {} mutants accepted", MUTANTS / 2);
        }
    });
}

#[test]
fn mutated_replays_are_refused_or_verified_without_panic() {
    on_large_stack(|| {
        let cases = [
            ("scripted", Setup::scripted(Scenario::from_map("6m", 1).unwrap(), Behaviour::Random, Behaviour::Random)),
            ("network", {
                let scenario = Scenario::from_map("6m", 2).unwrap();
                Setup::new(scenario, VictimSource::Network(attack_lowest_victim_blob(&scenario)), Behaviour::Random)
                    .unwrap()
            }),
        ];
        let mut rng = KernelRng::new(17, 0);
        for (name, setup) in cases {
            let mut replay = setup.replay(5);
            let mut player = Player::new(setup).unwrap();
            for k in 0..2 {
                replay.episodes.push(player.play(5 + k, true).unwrap().1.unwrap());
            }
            let bytes = replay.to_bytes();
            assert!(verify(&Replay::from_bytes(&bytes).unwrap()).is_ok());
            let (mut decoded, mut verified) = (0, 0);
            for _ in 0..MUTANTS / 2 {
                let Ok(mutant) = Replay::from_bytes(&mutate(&bytes, &mut rng)) else { continue };
                decoded += 1;
                verified += usize::from(verify(&mutant).is_ok());
            }
            eprintln!("{name} replays: {decoded} of {} mutants decode, {verified} verify", MUTANTS / 2);
        }
    });
}
