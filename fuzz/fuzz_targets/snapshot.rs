//! World and traitor-env snapshot restore, then steps: refused with an error (the traitor env
//! unchanged), or a world that steps with finite observations and rewards.
#![no_main]

use libfuzzer_sys::fuzz_target;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::sim::heuristic::random_action;
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::tmdp::traitor_env::TraitorEnv;
use turncoat_kernel::{Behaviour, Scenario, Team, World};

fuzz_target!(|data: &[u8]| {
    let mut rng = KernelRng::new(1, 1);
    if let Ok(mut world) = World::from_snapshot(data) {
        let s = *world.scenario();
        for _ in 0..4 {
            if world.outcome().is_done() {
                break;
            }
            let mut obs = vec![0.0f32; s.allies() * s.obs_size(Team::Allies)];
            world.observations(Team::Allies, &mut obs).unwrap();
            assert!(obs.iter().all(|v| v.is_finite()));
            let actions: Vec<u8> = (0..s.allies()).map(|a| random_action(&world, a, &mut rng)).collect();
            assert!(world.step(&actions).unwrap().victim_reward.is_finite());
        }
    }
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let policy = AgentPolicy::Scripted(Behaviour::FocusFire);
    let mut env = Box::new(
        TraitorEnv::new(scenario, 3, policy, None, TraitorRewardMode::MinusR, ShapingConfig::default()).unwrap(),
    );
    let before = env.hash();
    match env.restore(data) {
        Err(_) => assert_eq!(env.hash(), before),
        Ok(()) => {
            assert_eq!(env.phi(), 0.0);
            if !env.world().outcome().is_done() {
                let actions: Vec<u8> = (0..2).map(|k| random_action(env.world(), 6 + k, &mut rng)).collect();
                if let Ok(step) = env.step(&actions) {
                    assert!(step.traitor_reward.is_finite());
                }
            }
        }
    }
});
