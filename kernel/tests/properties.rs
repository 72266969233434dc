//! Properties over random valid actions (proptest drives the seeds and the action choices).

use proptest::prelude::*;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::{sim::heuristic::random_action, Scenario, Team, World};

fn scenarios() -> impl Strategy<Value = Scenario> {
    (prop_oneof![Just("6m"), Just("8m")], 0usize..=3)
        .prop_map(|(map, traitors)| Scenario::from_map(map, traitors).unwrap())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Every episode ends within 120 steps; no unit leaves the walkable strip; health never
    /// rises; every observation and state value is finite.
    #[test]
    fn random_episodes_respect_the_invariants(scenario in scenarios(), seed in any::<u64>(), policy_seed in any::<u64>()) {
        let mut world = World::new(scenario, seed);
        let mut rng = KernelRng::new(policy_seed, 3);
        let mut obs = vec![0.0f32; scenario.obs_size(Team::Allies) * scenario.allies()];
        let mut victim_obs = vec![0.0f32; scenario.obs_size(Team::Victims) * scenario.victims()];
        let mut state = vec![0.0f32; scenario.state_size(Team::Allies)];
        let mut health: Vec<i16> = world.units().iter().map(|u| u.health).collect();
        let mut steps = 0;
        loop {
            let actions: Vec<u8> = (0..scenario.allies()).map(|a| random_action(&world, a, &mut rng)).collect();
            let report = world.step(&actions).unwrap();
            steps += 1;
            for (unit, before) in world.units().iter().zip(health.iter_mut()) {
                prop_assert!(unit.pos.is_walkable(), "{:?}", unit.pos);
                prop_assert!(unit.health <= *before);
                *before = unit.health;
            }
            world.observations(Team::Allies, &mut obs).unwrap();
            world.observations(Team::Victims, &mut victim_obs).unwrap();
            world.state(Team::Allies, &mut state).unwrap();
            prop_assert!(obs.iter().chain(&victim_obs).chain(&state).all(|v| v.is_finite()));
            prop_assert!(obs.iter().all(|v| (-1.0..=1.0).contains(v)));
            if report.outcome.is_done() {
                break;
            }
            prop_assert!(steps < 120);
        }
        prop_assert!(steps <= 120);
    }

    /// Same seed and actions, same bytes: two worlds stepped side by side hash alike at every
    /// step, and a snapshot restores to a world that continues identically.
    #[test]
    fn same_seed_same_bytes(scenario in scenarios(), seed in any::<u64>()) {
        let mut a = World::new(scenario, seed);
        let mut b = World::new(scenario, seed);
        let mut rng = KernelRng::new(seed, 5);
        let mut restored: Option<World> = None;
        while !a.outcome().is_done() {
            let actions: Vec<u8> = (0..scenario.allies()).map(|i| random_action(&a, i, &mut rng)).collect();
            a.step(&actions).unwrap();
            b.step(&actions).unwrap();
            prop_assert_eq!(a.hash(), b.hash());
            if let Some(r) = restored.as_mut() {
                r.step(&actions).unwrap();
                prop_assert_eq!(r.hash(), a.hash());
            } else if a.steps() == 10 {
                let mut buf = [0u8; turncoat_kernel::capacity::MAX_SNAPSHOT_BYTES];
                let len = a.snapshot(&mut buf).unwrap();
                restored = Some(World::from_snapshot(&buf[..len]).unwrap());
            }
        }
    }
}
