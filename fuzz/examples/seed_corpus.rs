//! Writes real world and traitor-env snapshots (fresh and mid-episode) into the folder named
//! by the first argument: the snapshot target's seed corpus.

use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::sim::heuristic::random_action;
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::tmdp::traitor_env::{TraitorEnv, TRAITOR_SNAPSHOT_BYTES};
use turncoat_kernel::{Behaviour, Scenario, World};

fn main() {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).expect("usage: seed_corpus DIR"));
    std::fs::create_dir_all(&dir).unwrap();
    let mut rng = KernelRng::new(1, 1);
    for (map, traitors) in [("6m", 0), ("8m", 2), ("6m", 2)] {
        let scenario = Scenario::from_map(map, traitors).unwrap();
        let mut world = World::new(scenario, 3);
        for steps in [0, 5] {
            for _ in 0..steps {
                let actions: Vec<u8> = (0..scenario.allies()).map(|a| random_action(&world, a, &mut rng)).collect();
                world.step(&actions).unwrap();
            }
            let mut buf = [0u8; 1024];
            let len = world.snapshot(&mut buf).unwrap();
            std::fs::write(dir.join(format!("world-{map}-{traitors}-{steps}")), &buf[..len]).unwrap();
        }
    }
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let policy = AgentPolicy::Scripted(Behaviour::FocusFire);
    let mut env =
        TraitorEnv::new(scenario, 3, policy, None, TraitorRewardMode::MinusR, ShapingConfig::default()).unwrap();
    for steps in [0, 6] {
        for _ in 0..steps {
            let actions: Vec<u8> = (0..2).map(|k| random_action(env.world(), 6 + k, &mut rng)).collect();
            env.step(&actions).unwrap();
        }
        let mut buf = vec![0u8; TRAITOR_SNAPSHOT_BYTES];
        let len = env.snapshot(&mut buf).unwrap();
        std::fs::write(dir.join(format!("traitor-6m-2-{steps}")), &buf[..len]).unwrap();
    }
}
