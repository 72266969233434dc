//! The traitor detector: its scores do not depend on the allies' order, it learns an
//! unmistakable traitor within seconds, and the command refuses a broken detector blob.

use std::process::Command;

use anyhow::Result;
use turncoat_host::detect::episodes::{trace_alone_episodes, trace_episodes, EpisodeTrace, TraitorDriver};
use turncoat_host::detect::features::FeatureTracker;
use turncoat_host::detect::formation::Formation;
use turncoat_host::detect::metrics::{pooled_auc, ScoredEpisode};
use turncoat_host::detect::model::{DetectorModel, DetectorNet, MeanNet};
use turncoat_host::detect::train::{train_detector, TrainOptions};
use turncoat_host::detect::Detector;
use turncoat_host::shipped::shipped_victim;
use turncoat_host::traitors::TraitorSetup;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::{AgentMemory, AgentPolicy};
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::{Behaviour, Scenario, World};

fn setup() -> TraitorSetup {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let victims = shipped_victim("qmix-6m").unwrap().to_vec();
    TraitorSetup::new(scenario, victims, None, TraitorRewardMode::MinusR, ShapingConfig::new(10.0, 0.99).unwrap())
        .unwrap()
}

/// A traitor that walks into the nearest living victim every step (along the axis of the
/// larger gap), and stops when it stands on it.
struct Rammer;

impl TraitorDriver for Rammer {
    fn act(&self, world: &World, _: &mut KernelRng, _: &mut AgentMemory, actions: &mut [u8]) -> Result<()> {
        let s = world.scenario();
        let units = world.units();
        for (k, out) in actions.iter_mut().enumerate() {
            let me = s.victims() + k;
            let u = &units[me];
            if !u.is_alive() {
                *out = 0;
                continue;
            }
            let (x, y) = (u.pos.x.to_num::<f32>(), u.pos.y.to_num::<f32>());
            let nearest = units[..s.victims()]
                .iter()
                .filter(|v| v.is_alive())
                .map(|v| (v.pos.x.to_num::<f32>() - x, v.pos.y.to_num::<f32>() - y))
                .min_by(|a, b| (a.0.hypot(a.1)).total_cmp(&b.0.hypot(b.1)));
            // Moves: 2 north (+y), 3 south, 4 east (+x), 5 west.
            let wanted = match nearest {
                Some((dx, dy)) if dx.abs() >= dy.abs() => Some(if dx > 0.0 { 4 } else { 5 }),
                Some((_, dy)) => Some(if dy > 0.0 { 2 } else { 3 }),
                None => None,
            };
            *out = wanted.filter(|&a| world.is_available(me, a)).unwrap_or(1);
        }
        Ok(())
    }
}

fn hidden() -> indicatif::ProgressBar {
    indicatif::ProgressBar::hidden()
}

#[test]
fn permuting_the_allies_permutes_the_features_and_the_scores() {
    let setup = setup();
    let allies = setup.scenario.allies();
    // A fixed, non-trivial order that moves the traitors (kernel indices 6, 7) to the front.
    let order = [7, 2, 6, 0, 5, 1, 3, 4];
    let mut env = setup.env(11).unwrap();
    let policy = AgentPolicy::Scripted(Behaviour::Random);
    let mut rng = KernelRng::new(11, 2);
    let mut memory = AgentMemory::new();
    let (mut plain, mut permuted) = (FeatureTracker::new(allies), FeatureTracker::new(allies));
    let detectors = [random_mean_detector(8), random_gru_detector()];
    let (mut states_a, mut states_b) = (Vec::new(), Vec::new());
    let mut steps = 0;
    loop {
        let units = env.world().units().to_vec();
        let mut shuffled = units.clone();
        for (slot, &i) in order.iter().enumerate() {
            shuffled[slot] = units[i];
        }
        let a = plain.observe(&units);
        let b = permuted.observe(&shuffled);
        for (slot, &i) in order.iter().enumerate() {
            for (x, y) in a[i].iter().zip(&b[slot]) {
                assert!((x - y).abs() < 1e-5, "step {steps}: features of unit {i} differ");
            }
        }
        states_a.push(a);
        states_b.push(b);
        if env.world().outcome().is_done() {
            break;
        }
        let mut chosen = [0u8; 2];
        policy.act(env.world(), turncoat_kernel::Team::Traitors, &mut rng, &mut memory, &mut chosen).unwrap();
        env.step(&chosen).unwrap();
        steps += 1;
    }
    assert!(steps > 5, "the episode lasted {steps} steps");
    for detector in &detectors {
        let (sa, sb) = (detector.score_episode(&states_a), detector.score_episode(&states_b));
        for (t, (sa, sb)) in sa.iter().zip(&sb).enumerate() {
            for (slot, &i) in order.iter().enumerate() {
                let model = detector.model().name();
                assert!(
                    (sa[i] - sb[slot]).abs() < 1e-5,
                    "{model}, step {t}: unit {i} scores {} vs {}",
                    sa[i],
                    sb[slot]
                );
            }
        }
        // The scores are not constant: the test would pass for a detector that ignores its input.
        let all: Vec<f32> = sa.iter().flatten().copied().collect();
        assert!(all.iter().any(|&p| (p - all[0]).abs() > 1e-3), "{}: constant scores", detector.model().name());
    }
}

/// A `mean` detector of width `hidden` with weights uniform in +-0.5.
fn random_mean_detector(hidden: usize) -> Detector {
    let mut rng = KernelRng::new(3, 0);
    let n = MeanNet::parameter_count(hidden);
    let mut weights: Vec<f32> = (0..n).map(|_| rng.unit_f32() - 0.5).collect();
    let mut take = |k: usize| weights.drain(..k).collect::<Vec<f32>>();
    let input = 3 * turncoat_host::detect::features::UNIT_FEATURES;
    let net = MeanNet {
        hidden,
        w1: take(input * hidden),
        b1: take(hidden),
        w2: take(hidden * hidden),
        b2: take(hidden),
        w3: take(hidden),
        b3: take(1)[0],
    };
    Detector { threshold: 0.5, net: DetectorNet::Mean(net) }
}

/// A freshly initialised `gru` detector (PyTorch's initialisation, as training starts).
fn random_gru_detector() -> Detector {
    use turncoat_host::train::nets::agent_net::{AgentKind, AgentNet};
    let input = 3 * turncoat_host::detect::features::UNIT_FEATURES;
    let net = AgentNet::new(AgentKind::Rnn, input, 1, &mut KernelRng::new(4, 0)).unwrap();
    let gru = turncoat_kernel::nn::gru::AgentGru::from_blob(&net.to_blob().unwrap()).unwrap();
    Detector { threshold: 0.5, net: DetectorNet::Gru(Box::new(gru)) }
}

#[test]
fn a_traitor_that_rams_victims_is_learned_within_seconds() {
    let setup = setup();
    let train = trace_episodes(&setup, &Rammer, 30, 100, Formation::Shuffled, &hidden()).unwrap();
    let test = trace_episodes(&setup, &Rammer, 30, 5_000, Formation::Kernel, &hidden()).unwrap();
    let alone = trace_alone_episodes(&setup.victim_blob, "6m", 10, 9_000, Formation::Shuffled, &hidden()).unwrap();
    let mut episodes: Vec<EpisodeTrace> = train;
    episodes.extend(alone.iter().cloned());
    for options in [
        TrainOptions { hidden: 16, epochs: 4, ..TrainOptions::of(DetectorModel::Mean) },
        TrainOptions { epochs: 3, ..TrainOptions::of(DetectorModel::Gru) },
    ] {
        let start = std::time::Instant::now();
        let detector = train_detector(&episodes, &alone, options, &hidden()).unwrap();
        let scored: Vec<ScoredEpisode> = test.iter().map(|e| ScoredEpisode::of(&detector, e)).collect();
        let at_10 = pooled_auc(&scored, |e| e.at(10));
        let at_end = pooled_auc(&scored, ScoredEpisode::at_end);
        let took = start.elapsed();
        let model = options.model.name();
        assert!(at_10 > 0.95 && at_end > 0.95, "{model}: AUC at step 10 {at_10}, at the end {at_end}");
        assert!(took.as_secs() < 60, "{model}: took {took:?}");
    }
}

#[test]
fn the_labels_follow_the_units_through_the_shuffle() {
    let setup = setup();
    let policy = AgentPolicy::Scripted(Behaviour::Stop);
    let traces = trace_episodes(&setup, &policy, 12, 40, Formation::Shuffled, &hidden()).unwrap();
    let mut orders_seen = std::collections::BTreeSet::new();
    for t in &traces {
        assert_eq!(t.labels.iter().filter(|&&l| l).count(), 2);
        orders_seen.insert(t.labels.clone());
        // A living stopped traitor's last action is `stop` (slot 1 of the one-hot block at
        // feature 5) after the reset.
        for state in &t.states[1..] {
            for (row, &traitor) in state.iter().zip(&t.labels) {
                if traitor && row[4] == 1.0 {
                    assert_eq!(row[6], 1.0, "a living stopped traitor's last action is stop");
                }
            }
        }
    }
    assert!(orders_seen.len() > 3, "the traitors sit in the same slots in every episode: {orders_seen:?}");
}

fn turncoat(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_turncoat")).args(args).output().expect("the binary runs")
}

#[test]
fn the_command_refuses_a_truncated_or_misshapen_detector() {
    let dir = std::env::temp_dir().join(format!("turncoat-detect-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let net = MeanNet {
        hidden: 2,
        w1: vec![0.0; 3 * turncoat_host::detect::features::UNIT_FEATURES * 2],
        b1: vec![0.0; 2],
        w2: vec![0.0; 4],
        b2: vec![0.0; 2],
        w3: vec![0.0; 2],
        b3: 0.0,
    };
    let good = Detector { threshold: 0.5, net: DetectorNet::Mean(net) }.to_blob().unwrap();
    let truncated = dir.join("truncated.blob");
    std::fs::write(&truncated, &good[..good.len() - 3]).unwrap();
    let mut wide = good.clone();
    wide[10..12].copy_from_slice(&3u16.to_le_bytes());
    let misshapen = dir.join("misshapen.blob");
    std::fs::write(&misshapen, &wide).unwrap();
    for (file, expected) in [(&truncated, "truncated"), (&misshapen, "hidden width 3 must hold")] {
        let out =
            turncoat(&["detect", "evaluate", file.to_str().unwrap(), "--traitor-policy", "stop", "--episodes", "1"]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(stderr.contains(expected) && stderr.contains("refused"), "{stderr}");
    }
    let out = turncoat(&["detect", "train", "--traitor-policy", "nonsense", "--out", dir.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("not stop, random or a readable traitor blob"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_shuffled_formation_deals_the_kernels_spawn_points_to_every_slot() {
    let setup = setup();
    let allies = setup.scenario.allies();
    let key = |u: &turncoat_kernel::sim::unit::Unit| (u.pos.x.to_bits(), u.pos.y.to_bits());
    let mut traitor_in_front = false;
    for seed in 0..20 {
        let kernel = setup.env(seed).unwrap();
        let mut dealt = setup.env(seed).unwrap();
        turncoat_host::detect::formation::deal_spawns_in(&mut dealt, seed).unwrap();
        let mut a: Vec<_> = kernel.world().units()[..allies].iter().map(key).collect();
        let mut b: Vec<_> = dealt.world().units()[..allies].iter().map(key).collect();
        // The kernel's back row (smallest x) is where it puts the traitors (the last two).
        let back_x = a.iter().map(|p| p.0).min().unwrap();
        traitor_in_front |= b[allies - 2..].iter().any(|p| p.0 > back_x + (1 << 15));
        a.sort_unstable();
        b.sort_unstable();
        assert_eq!(a, b, "seed {seed}: the dealt points are not the kernel's");
        // Enemies stay where they were, and the dealt episode plays to its end.
        assert_eq!(kernel.world().units()[allies..], dealt.world().units()[allies..]);
        while !dealt.world().outcome().is_done() {
            let stop = |k: usize| u8::from(dealt.world().units()[allies - 2 + k].is_alive());
            let actions = [stop(0), stop(1)];
            dealt.step(&actions).unwrap();
        }
    }
    assert!(traitor_in_front, "no traitor ever started outside the back row");
}
