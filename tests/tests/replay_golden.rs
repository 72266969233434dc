//! Bit-exact replay: golden hashes of fixed episodes, a record/read/re-simulate round trip,
//! and planted changes that the checker must pin to the exact step.

use turncoat_host::fixture::attack_lowest_victim_blob;
use turncoat_host::play::{Player, Setup};
use turncoat_host::replay::{Replay, VictimSource};
use turncoat_host::stack::on_large_stack;
use turncoat_host::verify::{verify, DecidedBy, VerifyError};
use turncoat_kernel::{Behaviour, Outcome, Scenario, StepError, World};

/// One pinned episode.
struct Golden {
    map: &'static str,
    traitors: usize,
    victims: Victims,
    traitor_behaviour: Behaviour,
    seed: u64,
    steps: u32,
    outcome: Outcome,
    final_hash: u64,
}

#[derive(Clone, Copy)]
enum Victims {
    Scripted(Behaviour),
    /// The host's hand-wired network (`fixture::attack_lowest_victim_blob`), run by the
    /// kernel's traitor environment.
    AttackLowest,
}

fn setup(map: &str, traitors: usize, victims: Victims, traitor_behaviour: Behaviour) -> Setup {
    let scenario = Scenario::from_map(map, traitors).unwrap();
    match victims {
        Victims::Scripted(b) => Setup::scripted(scenario, b, traitor_behaviour),
        Victims::AttackLowest => {
            let blob = attack_lowest_victim_blob(&scenario);
            Setup::new(scenario, VictimSource::Network(blob), traitor_behaviour).unwrap()
        }
    }
}

/// Computed with the kernel of commit 877abf9 ("Kernel hot path: one push-apart pass per
/// tick, ...") and the host player of commit 4ef3807, by running this test and pinning what
/// it printed (debug build, x86_64; release gives the same, see replay_debug_release.rs).
/// First pinned against f392488 and re-pinned deliberately when 877abf9 changed the
/// collision and enemy-targeting mechanics, and again for the hunting enemy of issue 17
/// (world snapshot version 2): random victims now die three steps sooner (the enemies walk
/// to the army they see rather than to the spawn), the other episodes keep their length or
/// gain a step, every hash moves with the snapshot's new hunting field. They change legitimately only when the world's
/// mechanics or its snapshot layout change (a layout change must bump `SNAPSHOT_VERSION`;
/// either is a deliberate re-pin, named in the commit), or when the host's scripted-action
/// stream (`play::SCRIPT_RNG_STREAM`) or the fixture network changes. Anything else that
/// moves them (a compiler, a target, debug vs release, a refactor) is a determinism bug.
const GOLDENS: &[Golden] = &[
    Golden {
        map: "6m",
        traitors: 0,
        victims: Victims::Scripted(Behaviour::FocusFire),
        traitor_behaviour: Behaviour::Stop,
        seed: 1,
        steps: 28,
        outcome: Outcome::Lost,
        final_hash: 0x8258_c1b0_521a_27c2,
    },
    Golden {
        map: "8m",
        traitors: 2,
        victims: Victims::Scripted(Behaviour::Random),
        traitor_behaviour: Behaviour::Random,
        seed: 3,
        steps: 24,
        outcome: Outcome::Lost,
        final_hash: 0xcfe7_0471_eb14_48bc,
    },
    Golden {
        map: "8m",
        traitors: 0,
        victims: Victims::Scripted(Behaviour::Stop),
        traitor_behaviour: Behaviour::Stop,
        seed: 5,
        steps: 21,
        outcome: Outcome::Lost,
        final_hash: 0xd2f4_1f2c_5d01_3e3d,
    },
    Golden {
        map: "6m",
        traitors: 2,
        victims: Victims::AttackLowest,
        traitor_behaviour: Behaviour::Random,
        seed: 9,
        steps: 32,
        outcome: Outcome::Won,
        final_hash: 0x43d3_4dd2_e35e_be8c,
    },
];

// The network cases build a traitor environment, too large for a test thread in debug.
#[test]
fn golden_episodes() {
    on_large_stack(check_goldens);
}

fn check_goldens() {
    let mut failures = Vec::new();
    for g in GOLDENS {
        let mut player = Player::new(setup(g.map, g.traitors, g.victims, g.traitor_behaviour)).unwrap();
        let (stats, _) = player.play(g.seed, false).unwrap();
        let found = (stats.steps, stats.outcome, stats.final_hash);
        if found != (g.steps, g.outcome, g.final_hash) {
            failures.push(format!(
                "{} seed {}: steps {}, outcome {:?}, final hash {:#018x}",
                player.setup().scenario,
                g.seed,
                stats.steps,
                stats.outcome,
                stats.final_hash
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "goldens moved (a determinism bug, or a mechanics change to re-pin deliberately):\n{}",
        failures.join("\n")
    );
}

/// Plays `episodes` episodes from `base_seed` and records them as `turncoat play` does.
fn record(setup: Setup, base_seed: u64, episodes: u64) -> Replay {
    let mut replay = setup.replay(base_seed);
    let mut player = Player::new(setup).unwrap();
    for k in 0..episodes {
        let (stats, episode) = player.play(base_seed + k, true).unwrap();
        let episode = episode.unwrap();
        assert_eq!(episode.steps.len() as u32, stats.steps);
        assert_eq!(episode.steps.last().unwrap().hash, stats.final_hash);
        replay.episodes.push(episode);
    }
    replay
}

#[test]
fn recorded_replays_read_back_and_resimulate() {
    on_large_stack(record_read_and_resimulate);
}

fn record_read_and_resimulate() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"));
    let cases = [
        ("scripted", setup("8m", 2, Victims::Scripted(Behaviour::Random), Behaviour::Random)),
        ("network", setup("6m", 2, Victims::AttackLowest, Behaviour::Random)),
    ];
    for (name, setup) in cases {
        let replay = record(setup, 40, 4);
        let path = dir.join(format!("replay_golden_{name}.tcrp"));
        replay.write_file(&path).unwrap();
        let back = Replay::read_file(&path).unwrap();
        assert_eq!(back, replay);
        let checked = verify(&back).unwrap();
        assert_eq!((checked.episodes, checked.steps), (4, replay.total_steps()), "{name}");
        // The scripts re-derive every allied action of every step; the network the living
        // victims' (at least one per step, fewer than all allies).
        match checked.decided_by {
            DecidedBy::Scripts => assert_eq!(checked.decisions, replay.total_steps() * 10, "{name}"),
            DecidedBy::VictimNetwork => {
                assert!(checked.decisions >= replay.total_steps() && checked.decisions < replay.total_steps() * 8)
            }
        }
        assert_eq!(checked.decided_by, if name == "network" { DecidedBy::VictimNetwork } else { DecidedBy::Scripts });
    }
}

fn network_replay() -> Replay {
    record(setup("6m", 2, Victims::AttackLowest, Behaviour::Random), 21, 3)
}

/// The header binds the episodes (issue 14, finding 4): each of these edits left every world
/// hash intact and passed before; each is now refused with what is wrong.
#[test]
fn the_header_binds_the_episodes() {
    on_large_stack(|| {
        // Zero episodes.
        let mut replay = scripted_replay();
        replay.episodes.clear();
        assert_eq!(verify(&replay), Err(VerifyError::NoEpisodes));
        // A changed base seed.
        let mut replay = scripted_replay();
        replay.base_seed = 12;
        assert_eq!(verify(&replay), Err(VerifyError::SeedMismatch { episode: 0, expected: 12, found: 11 }));
        // Reordered episodes.
        let mut replay = scripted_replay();
        replay.episodes.swap(0, 1);
        assert_eq!(verify(&replay), Err(VerifyError::SeedMismatch { episode: 0, expected: 11, found: 12 }));
        // Random victims relabelled `stop`: the first living victim's recorded move is not a stop.
        let mut replay = scripted_replay();
        replay.victim_source = VictimSource::Scripted("stop".into());
        assert!(matches!(verify(&replay), Err(VerifyError::Decision { by: DecidedBy::Scripts, .. })), "relabelled");
        // Victims and traitors named by no scripted behaviour (decoding refuses the first).
        let mut replay = scripted_replay();
        replay.victim_source = VictimSource::Scripted("sleepwalk".into());
        assert_eq!(verify(&replay), Err(VerifyError::UnscriptedVictims("sleepwalk".into())));
        let mut replay = scripted_replay();
        replay.traitor_behaviour = "learnt".into();
        assert_eq!(verify(&replay), Err(VerifyError::UnscriptedTraitors("learnt".into())));
        // A 40-byte garbage network.
        let mut replay = network_replay();
        replay.victim_source = VictimSource::Network(vec![7u8; 40]);
        assert!(matches!(verify(&replay), Err(VerifyError::VictimNetwork(_))));
        // A network recording whose victims' actions were swapped for another allowed one: the
        // network's decision is checked before the step, so the report names the victim.
        let mut replay = network_replay();
        let scenario = replay.scenario().unwrap();
        let (episode, step, agent) = (1, 3, 2);
        let record = &replay.episodes[episode];
        let mut world = World::new(scenario, record.seed);
        for earlier in &record.steps[..step - 1] {
            world.step(&earlier.actions).unwrap();
        }
        let recorded = record.steps[step - 1].actions[agent];
        let other = (0..scenario.n_actions() as u8).find(|&a| a != recorded && world.is_available(agent, a)).unwrap();
        replay.episodes[episode].steps[step - 1].actions[agent] = other;
        assert_eq!(
            verify(&replay),
            Err(VerifyError::Decision {
                episode,
                step,
                agent,
                recorded: other,
                decided: recorded,
                by: DecidedBy::VictimNetwork
            })
        );
        // And the untouched recordings still pass.
        assert!(verify(&network_replay()).is_ok());
        assert!(verify(&scripted_replay()).is_ok());
    });
}

fn scripted_replay() -> Replay {
    record(setup("6m", 1, Victims::Scripted(Behaviour::Random), Behaviour::Random), 11, 3)
}

#[test]
fn planted_hash_is_reported_at_its_step() {
    let mut replay = scripted_replay();
    let original = replay.episodes[1].steps[4].hash;
    replay.episodes[1].steps[4].hash ^= 1;
    assert_eq!(
        verify(&replay),
        Err(VerifyError::HashMismatch { episode: 1, seed: 12, step: 5, expected: original ^ 1, found: original })
    );

    let mut replay = scripted_replay();
    replay.episodes[2].reset_hash = 42;
    let found = World::new(replay.scenario().unwrap(), 13).hash();
    assert_eq!(verify(&replay), Err(VerifyError::HashMismatch { episode: 2, seed: 13, step: 0, expected: 42, found }));
}

/// Swaps one recorded action for another the mask allows: the scripts the header names
/// chose the recorded one, and the checker says so at that very step.
#[test]
fn planted_action_is_reported_at_its_step() {
    let mut replay = scripted_replay();
    let scenario = replay.scenario().unwrap();
    let (episode, step, agent) = (2, 6, 3);
    let record = &replay.episodes[episode];
    let mut world = World::new(scenario, record.seed);
    for earlier in &record.steps[..step - 1] {
        world.step(&earlier.actions).unwrap();
    }
    let recorded = record.steps[step - 1].actions[agent];
    let other = (0..scenario.n_actions() as u8)
        .find(|&a| a != recorded && world.is_available(agent, a))
        .expect("a live marine can always stop or move");
    replay.episodes[episode].steps[step - 1].actions[agent] = other;
    assert_eq!(
        verify(&replay),
        Err(VerifyError::Decision { episode, step, agent, recorded: other, decided: recorded, by: DecidedBy::Scripts })
    );
}

#[test]
fn forbidden_and_missing_steps_are_reported() {
    let mut replay = scripted_replay();
    // No-op is forbidden to a live marine, and every marine lives at step 1.
    replay.episodes[0].steps[0].actions[0] = 0;
    assert_eq!(
        verify(&replay),
        Err(VerifyError::StepRefused {
            episode: 0,
            seed: 11,
            step: 1,
            error: StepError::ForbiddenAction { agent: 0, action: 0 }
        })
    );

    let mut replay = scripted_replay();
    let steps = replay.episodes[1].steps.len();
    replay.episodes[1].steps.pop();
    assert_eq!(verify(&replay), Err(VerifyError::Unfinished { episode: 1, seed: 12, steps: steps - 1 }));
}
