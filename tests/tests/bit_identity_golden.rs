//! A broad determinism golden: one FNV-1a digest over everything a learner reads, on every
//! step of many episodes, across scenario sizes, traitor counts and custom layouts (crowds
//! with coincident centres, units against the walls), plus traitor-environment episodes
//! with a victim network (an MLP, and EPyMARL's recurrent agent) and the RND potential
//! inside.
//!
//! The replay goldens pin a few episodes' final hashes; this one pins the whole stream
//! (world hashes, step reports, observations, states and masks of every team), so a speed-up
//! that changes any bit anywhere (a push rounded differently, an observation encoded in
//! another order, a forward pass summed differently) fails here even when those episodes
//! happen to agree.

use rand_core::RngCore;
use turncoat_host::fixture::{random_gru_victim_blob, random_rnd_blobs, random_victim_blob};
use turncoat_host::stack::on_large_stack;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::rnd::Rnd;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::tmdp::traitor_env::TraitorEnv;
use turncoat_kernel::{Point, Scenario, Team, World};

/// Computed by this file run against the kernel of commit 874346d, the reference kernel
/// that the optimised world step, observation encoding and forward passes must not depart
/// from by one bit, and pinned from its output; re-pinned for the hunting enemy (issue 17:
/// an enemy without a target walks to an ally in sight, and hunts once at the allied spawn;
/// snapshot version 2 carries the hunting flag): 5,228 world steps and 781 traitor-env steps
/// (episodes end sooner now that no enemy idles), the same digests in debug and release.
/// Like the replay goldens it moves legitimately only with a deliberate change of mechanics,
/// snapshot layout or fixture networks, named in the commit that re-pins it.
///
/// The traitor stream was re-pinned again when the traitor snapshot got its own magic,
/// version, header and the victims' hidden states (the stream mixes in `TraitorEnv::hash`,
/// the hash of those bytes); its episodes did not change. The recurrent stream was pinned
/// from its first run (222 traitor-env steps), with the GRU of `nn/gru.rs` and the hunting
/// enemy.
const WORLD_STREAM_GOLDEN: u64 = 0xae4d_bf76_4edc_18da;
const TRAITOR_STREAM_GOLDEN: u64 = 0xeba1_1e06_692a_d95f;
const TRAITOR_GRU_STREAM_GOLDEN: u64 = 0x026c_d012_5053_4357;

/// FNV-1a, 64 bit, fed incrementally.
struct Digest(u64);

impl Digest {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn f32s(&mut self, values: &[f32]) {
        for v in values {
            self.bytes(&v.to_bits().to_le_bytes());
        }
    }
    fn bools(&mut self, values: &[bool]) {
        for &v in values {
            self.bytes(&[u8::from(v)]);
        }
    }
}

/// Uniform over the available actions of one agent's mask (the test's own sampler, so the
/// kernel's heuristics can change without moving this golden).
fn sample(mask: &[bool], rng: &mut KernelRng) -> u8 {
    let available: Vec<u8> = (0..mask.len()).filter(|&i| mask[i]).map(|i| i as u8).collect();
    available[rng.next_u32() as usize % available.len()]
}

/// Every team's observations, state and masks into the digest; returns the allies' masks.
fn read_everything(world: &World, digest: &mut Digest) -> Vec<bool> {
    let scenario = *world.scenario();
    let mut teams = vec![Team::Victims, Team::Allies];
    if scenario.traitors() > 0 {
        teams.push(Team::Traitors);
    }
    let mut ally_masks = Vec::new();
    for team in teams {
        let agents = scenario.team_size(team);
        let mut obs = vec![0.0f32; scenario.obs_size(team) * agents];
        let mut state = vec![0.0f32; scenario.state_size(team)];
        let mut masks = vec![false; scenario.n_actions() * agents];
        world.observations(team, &mut obs).unwrap();
        world.state(team, &mut state).unwrap();
        world.avail_masks(team, &mut masks).unwrap();
        digest.f32s(&obs);
        digest.f32s(&state);
        digest.bools(&masks);
        if team == Team::Allies {
            ally_masks = masks;
        }
    }
    ally_masks
}

/// How the units stand before the first step.
#[derive(Clone, Copy)]
enum Layout {
    Spawn,
    /// Every allied unit on one point, every enemy on another: coincident centres.
    Crowd,
    /// Allies along the south wall, enemies along the north wall.
    Walls,
}

fn lay_out(world: &mut World, layout: Layout) {
    let allies = world.scenario().allies();
    let units = world.scenario().units();
    for u in 0..units {
        let (x, y) = match layout {
            Layout::Spawn => return,
            Layout::Crowd => {
                if u < allies {
                    (12.0, 16.0)
                } else {
                    (15.0, 16.0)
                }
            }
            Layout::Walls => {
                let k = if u < allies { u } else { u - allies } as f32;
                if u < allies {
                    (8.0 + 0.5 * k, 8.0)
                } else {
                    (8.0 + 0.5 * k, 23.9)
                }
            }
        };
        world.place_unit(u, Point::from_f32(x, y)).unwrap();
    }
}

fn scenarios() -> Vec<Scenario> {
    let mut out = Vec::new();
    for map in ["6m", "8m"] {
        for traitors in 0..=3 {
            out.push(Scenario::from_map(map, traitors).unwrap());
        }
    }
    for (v, t, e) in [(16, 3, 16), (1, 0, 1), (3, 2, 10), (16, 0, 4)] {
        out.push(Scenario::new(v, t, e).unwrap());
    }
    out
}

fn world_stream() -> (u64, u64) {
    let mut digest = Digest::new();
    let mut steps = 0u64;
    for (s, scenario) in scenarios().into_iter().enumerate() {
        for (l, layout) in [Layout::Spawn, Layout::Crowd, Layout::Walls].into_iter().enumerate() {
            let mut rng = KernelRng::new(1000 + s as u64, 3 + l as u64);
            for episode in 0..6u64 {
                let mut world = World::new(scenario, episode * 31 + s as u64);
                lay_out(&mut world, layout);
                digest.u64(world.hash());
                let mut masks = read_everything(&world, &mut digest);
                while !world.outcome().is_done() {
                    let n = scenario.n_actions();
                    let actions: Vec<u8> = masks.chunks(n).map(|m| sample(m, &mut rng)).collect();
                    let report = world.step(&actions).unwrap();
                    digest.u64(world.hash());
                    digest.bytes(format!("{report:?}").as_bytes());
                    masks = read_everything(&world, &mut digest);
                    steps += 1;
                }
            }
        }
    }
    (digest.0, steps)
}

/// Traitor-env episodes with MLP victims, or with recurrent ones (fewer episodes: a GRU
/// pass costs several MLP passes in a debug build).
fn traitor_stream(recurrent: bool) -> (u64, u64) {
    let mut digest = Digest::new();
    let mut steps = 0u64;
    let (cases, episodes): (&[(&str, usize)], u64) =
        if recurrent { (&[("6m", 2), ("8m", 3)], 3) } else { (&[("6m", 2), ("8m", 2), ("8m", 3)], 8) };
    for &(map, traitors) in cases {
        let scenario = Scenario::from_map(map, traitors).unwrap();
        let blob =
            if recurrent { random_gru_victim_blob(&scenario, 11, 0.3) } else { random_victim_blob(&scenario, 11) };
        let policy = AgentPolicy::from_blob(&blob, &scenario, Team::Victims).unwrap();
        let (target, predictor) = random_rnd_blobs(scenario.victims(), 12, 0.5);
        let rnd = Rnd::from_blobs(&target, &predictor, scenario.victims()).unwrap();
        let mut env = Box::new(
            TraitorEnv::new(scenario, 0, policy, Some(rnd), TraitorRewardMode::Cuda2, ShapingConfig::default())
                .unwrap(),
        );
        let mut rng = KernelRng::new(77, traitors as u64);
        let n = scenario.n_actions();
        let mut obs = vec![0.0f32; scenario.obs_size(Team::Traitors) * traitors];
        let mut state = vec![0.0f32; scenario.state_size(Team::Traitors)];
        let mut masks = vec![false; n * traitors];
        for episode in 0..episodes {
            env.reset(episode).unwrap();
            digest.u64(env.hash());
            while !env.world().outcome().is_done() {
                env.avail_masks(&mut masks).unwrap();
                let actions: Vec<u8> = masks.chunks(n).map(|m| sample(m, &mut rng)).collect();
                let step = env.step(&actions).unwrap();
                env.observations(&mut obs).unwrap();
                env.state(&mut state).unwrap();
                digest.u64(env.hash());
                digest.f32s(&[step.traitor_reward, step.victim_reward, step.phi, step.phi_next, step.shaping]);
                digest.bytes(
                    format!(
                        "{:?} {} {} {}",
                        step.outcome, step.victims_killed, step.traitors_killed, step.enemies_killed
                    )
                    .as_bytes(),
                );
                digest.f32s(&obs);
                digest.f32s(&state);
                steps += 1;
            }
        }
    }
    (digest.0, steps)
}

#[test]
fn the_whole_world_stream_is_unchanged() {
    let (digest, steps) = world_stream();
    eprintln!("world stream: {steps} steps, digest {digest:#018x}");
    assert!(steps > 5_000, "the stream should cover many episodes, got {steps} steps");
    assert_eq!(digest, WORLD_STREAM_GOLDEN, "digest {digest:#018x} over {steps} steps");
}

#[test]
fn the_whole_traitor_env_stream_is_unchanged() {
    let (digest, steps) = on_large_stack(|| traitor_stream(false));
    eprintln!("traitor stream: {steps} steps, digest {digest:#018x}");
    assert!(steps > 500, "the stream should cover many episodes, got {steps} steps");
    assert_eq!(digest, TRAITOR_STREAM_GOLDEN, "digest {digest:#018x} over {steps} steps");
}

#[test]
fn the_whole_recurrent_traitor_env_stream_is_unchanged() {
    let (digest, steps) = on_large_stack(|| traitor_stream(true));
    eprintln!("recurrent traitor stream: {steps} steps, digest {digest:#018x}");
    assert!(steps > 200, "the stream should cover several episodes, got {steps} steps");
    assert_eq!(digest, TRAITOR_GRU_STREAM_GOLDEN, "digest {digest:#018x} over {steps} steps");
}
