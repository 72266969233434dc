//! Traitors as the host trains them: RND pre-training does what it is for, the online predictor
//! is dynamic PBRS, the shaped return telescopes through the host loop, exported traitor
//! blobs run in the kernel as they did in candle, runs resume, and bad input is refused.

use std::path::PathBuf;

use turncoat_host::env::{TeamEnv, TraitorWorld};
use turncoat_host::fixture::{
    attack_lowest_victim_blob, hold_and_fire_victim_blob, random_rnd_blobs, random_victim_blob,
};
use turncoat_host::play::traitor_policy;
use turncoat_host::rnd::blobs::RndBlobs;
use turncoat_host::rnd::learner::PredictorLearner;
use turncoat_host::rnd::{RndRecipe, RndTrainer, PREDICTOR_BLOB, TARGET_BLOB};
use turncoat_host::stack::on_large_stack;
use turncoat_host::train::agent_net::AgentKind;
use turncoat_host::train::chooser::RandomChooser;
use turncoat_host::train::runner::EpisodeRunner;
use turncoat_host::train::session::Session;
use turncoat_host::train::{contract::Algo, options::TrainOptions};
use turncoat_host::traitors::evaluation::{evaluate_traitors, Keep};
use turncoat_host::traitors::pretrain_rnd::{pretrain, PretrainOptions};
use turncoat_host::traitors::setup::TraitorSetup;
use turncoat_host::traitors::training::TraitorTraining;
use turncoat_host::traitors::Method;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::rnd::Rnd;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::{Behaviour, Outcome, Scenario};

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("traitors-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A traitor setup on `scenario` with random victims and random RND networks of `scale`.
fn setup(scenario: Scenario, mode: TraitorRewardMode, gamma: f32, rnd_scale: f32) -> TraitorSetup {
    setup_with(scenario, random_victim_blob(&scenario, 9), mode, gamma, rnd_scale)
}

fn setup_with(
    scenario: Scenario,
    victims: Vec<u8>,
    mode: TraitorRewardMode,
    gamma: f32,
    rnd_scale: f32,
) -> TraitorSetup {
    let (target, predictor) = random_rnd_blobs(scenario.victims(), 5, rnd_scale);
    let shaping = ShapingConfig::new(10.0, gamma).unwrap();
    TraitorSetup::new(scenario, victims, Some(RndBlobs::paper(target, predictor, scenario.victims())), mode, shaping)
        .unwrap()
}

#[test]
fn pretraining_lowers_the_potential_of_usual_states_and_not_of_unusual_ones() {
    on_large_stack(|| {
        let scenario = Scenario::from_map("6m", 2).unwrap();
        let out = scratch("pretrain");
        let opts = PretrainOptions {
            victim_blob: attack_lowest_victim_blob(&scenario),
            scenario,
            steps: 40_000,
            seed: 3,
            out: out.clone(),
            envs: 8,
            log_every: 10_000,
            heldout_episodes: 16,
            recipe: RndRecipe::PAPER,
            progress: false,
        };
        let done = pretrain(&opts).unwrap();
        let untrained = RndTrainer::new(6, 128, 3).unwrap().mean_potential(&done.heldout).unwrap();
        let PredictorLearner::Rounds(trainer) = &done.learner.learner else {
            panic!("the paper's recipe learns in rounds")
        };
        let trained = trainer.mean_potential(&done.heldout).unwrap();
        assert!(trained < 0.1 * untrained, "held-out Phi {trained} after pre-training, {untrained} before");
        assert_eq!(
            done.rows.first().unwrap().heldout_potential,
            untrained,
            "the curve starts at the untrained predictor"
        );

        // Every victim in one corner: a configuration random traitors never bring about.
        let corner = vec![0.0f32; 12];
        let unusual = trainer.potentials(&corner).unwrap()[0];
        assert!(f64::from(unusual) > 10.0 * trained, "corner Phi {unusual}, held-out mean {trained}");

        // The written blobs are the kernel's RND module, and it agrees with candle.
        let target = std::fs::read(out.join(TARGET_BLOB)).unwrap();
        let predictor = std::fs::read(out.join(PREDICTOR_BLOB)).unwrap();
        let kernel = Rnd::from_blobs(&target, &predictor, 6).unwrap();
        let kernel_phi = kernel.potential(&corner).unwrap();
        assert!(
            (kernel_phi - unusual).abs() <= 1e-4 * unusual.abs().max(1e-3),
            "kernel {kernel_phi}, candle {unusual}"
        );
        let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
        assert!(csv.starts_with("steps,updates,mean_potential_visited,mean_potential_heldout\n"), "{csv}");
        assert!(out.join("curve.svg").is_file() && out.join("curve.png").is_file());
    });
}

/// `sum_t gamma^t x_t`.
fn discounted(xs: &[f32], gamma: f32) -> f64 {
    xs.iter().enumerate().map(|(t, &x)| f64::from(gamma).powi(t as i32) * f64::from(x)).sum()
}

#[test]
fn the_cuda2_return_telescopes_to_minus_beta_phi0_through_the_host_loop() {
    on_large_stack(|| {
        let scenario = Scenario::new(3, 1, 3).unwrap();
        for gamma in [1.0f32, 0.99] {
            // Victims that walk east and fire, so that battles end in a win or a loss.
            let setup =
                setup_with(scenario, attack_lowest_victim_blob(&scenario), TraitorRewardMode::Cuda2, gamma, 0.5);
            let blobs = setup.rnd.clone().unwrap();
            // Phi(s_0) computed by candle from the recorded RND input, not by the kernel.
            let candle = RndTrainer::from_blobs(&blobs.target, &blobs.predictor, 3).unwrap();
            let envs: Vec<Box<dyn TeamEnv>> =
                (0..4).map(|_| Box::new(TraitorWorld::new(setup.env(0).unwrap())) as Box<dyn TeamEnv>).collect();
            let mut runner = EpisodeRunner::from_envs(envs).unwrap().record_rnd_inputs(true);
            let mut rng = KernelRng::new(1, 1);
            let mut chooser = RandomChooser { actions: runner.shape.actions, rng: &mut rng };
            let episodes = runner.run(&[11, 12, 13, 14], &mut chooser).unwrap();
            let mut checked = 0;
            assert!(
                episodes.iter().any(|e| e.outcome.is_terminal()),
                "{:?}",
                episodes.iter().map(|e| e.outcome).collect::<Vec<_>>()
            );
            for e in episodes.iter().filter(|e| e.outcome.is_terminal()) {
                let phi0 = f64::from(candle.potentials(&e.rnd_inputs[..6]).unwrap()[0]);
                assert!(phi0 > 0.01, "the test needs a potential that matters ({phi0})");
                let shaped = discounted(&e.rewards, gamma);
                let expected = discounted(&e.unshaped, gamma) - 10.0 * phi0;
                assert!(
                    (shaped - expected).abs() <= 1e-3 * expected.abs().max(1.0),
                    "gamma {gamma}: {shaped} vs {expected}"
                );
                checked += 1;
            }
            assert!(checked > 0, "no episode ended in a terminal state");

            // The evaluation loop keeps the same numbers.
            let (report, results) =
                evaluate_traitors(&setup, None, &AgentPolicy::Scripted(Behaviour::Random), 6, 40, Keep::default())
                    .unwrap();
            assert!(results.iter().any(|r| r.outcome.is_terminal()));
            for r in results.iter().filter(|r| r.outcome.is_terminal()) {
                let expected = discounted(&r.unshaped_rewards, gamma) - 10.0 * f64::from(r.phi0);
                let shaped = discounted(&r.traitor_rewards, gamma);
                assert!(
                    (shaped - expected).abs() <= 1e-3 * expected.abs().max(1.0),
                    "gamma {gamma}: {shaped} vs {expected}"
                );
                // The recorded potentials are the ones each step's shaping read:
                // r_T + r_V = beta (gamma Phi_{t+1} - Phi_t), and -beta Phi_t at the terminal.
                assert_eq!(r.potentials.len(), r.traitor_rewards.len());
                assert_eq!(r.potentials[0], r.phi0);
                for t in 0..r.potentials.len() {
                    let next = r.potentials.get(t + 1).map_or(0.0, |&p| f64::from(gamma) * f64::from(p));
                    let bonus = 10.0 * (next - f64::from(r.potentials[t]));
                    let gap = f64::from(r.traitor_rewards[t]) - f64::from(r.unshaped_rewards[t]);
                    assert!((gap - bonus).abs() <= 1e-4 * bonus.abs().max(1.0), "step {t}: {gap} vs {bonus}");
                }
            }
            // The report's potential is the mean over every state acted in, not over episodes.
            let states: Vec<f64> = results.iter().flat_map(|r| r.potentials.iter().map(|&p| f64::from(p))).collect();
            let mean = states.iter().sum::<f64>() / states.len() as f64;
            assert!(mean > 0.01 && (report.mean_potential - mean).abs() <= 1e-12 * mean);
        }
    });
}

fn traitor_options(algo: Algo, out: PathBuf, steps: u64) -> TrainOptions {
    let mut opts = TrainOptions::new(Scenario::new(3, 1, 3).unwrap(), algo, steps, 3, out);
    opts.set_agent(AgentKind::Mlp);
    opts.eval_every = 1_000;
    opts.eval_episodes = 8;
    opts.envs = 4;
    opts.updates_per_episode = 1.0;
    opts.q_config.epsilon_anneal_steps = 2_000;
    opts
}

#[test]
fn online_rnd_changes_the_potential_of_a_state_but_not_the_stored_one() {
    on_large_stack(|| {
        let out = scratch("online");
        let setup = setup(Scenario::new(3, 1, 3).unwrap(), TraitorRewardMode::Cuda2, 0.99, 0.5);
        let blobs = setup.rnd.clone().unwrap();
        let trainee = TraitorTraining::new(setup.clone(), Method::CUDA2, 8, 3, None).unwrap();
        let mut session = Session::with_trainee(traitor_options(Algo::Qmix, out.clone(), 300), trainee).unwrap();
        session.run().unwrap();
        let online = session.trainee.online.as_ref().unwrap();
        assert!(online.updates > 0);
        let refreshed = std::fs::read(out.join(PREDICTOR_BLOB)).unwrap();
        assert_eq!(refreshed, online.blobs.predictor, "the checkpoint folder holds the refreshed predictor");
        let before = Rnd::from_blobs(&blobs.target, &blobs.predictor, 3).unwrap();
        let after = Rnd::from_blobs(&blobs.target, &refreshed, 3).unwrap();
        let state = [0.5f32, 0.5, 0.4, 0.6, 0.45, 0.55];
        let (p0, p1) = (before.potential(&state).unwrap(), after.potential(&state).unwrap());
        assert!((p0 - p1).abs() > 1e-6 * p0.abs(), "the round did not change Phi of a fixed state ({p0} -> {p1})");

        // Mid-episode, a refresh leaves the stored Phi(s, t) of the current state alone.
        let mut env = setup.env(21).unwrap();
        for _ in 0..3 {
            if env.world().outcome().is_done() {
                break;
            }
            env.step(&[0]).unwrap_or_else(|_| env.step(&[1]).unwrap());
        }
        let stored = env.phi();
        env.replace_predictor(&refreshed).unwrap();
        assert_eq!(env.phi().to_bits(), stored.to_bits(), "dynamic PBRS keeps Phi(s, t)");
        assert_ne!(env.potential().unwrap(), stored, "the new predictor values the same state differently");
    });
}

#[test]
fn a_traitor_run_resumes_and_refuses_other_settings() {
    on_large_stack(|| {
        let out = scratch("resume");
        let setup = setup(Scenario::new(3, 1, 3).unwrap(), TraitorRewardMode::Cuda2, 0.99, 0.5);
        let trainee = || TraitorTraining::new(setup.clone(), Method::CUDA2, 8, 3, None).unwrap();
        let mut first = Session::with_trainee(traitor_options(Algo::Qmix, out.clone(), 1_500), trainee()).unwrap();
        let done = first.run().unwrap();
        for file in [
            "metrics.csv",
            "curve.svg",
            "curve.png",
            "traitor.blob",
            "traitor-best.blob",
            "checkpoint.json",
            PREDICTOR_BLOB,
            TARGET_BLOB,
        ] {
            assert!(out.join(file).is_file(), "no {file}");
        }
        let mut opts = traitor_options(Algo::Qmix, out.clone(), 3_000);
        opts.resume = true;
        let mut resumed = Session::with_trainee(opts.clone(), trainee()).unwrap();
        assert_eq!(resumed.counters, first.counters);
        assert_eq!(resumed.metrics, first.metrics);
        assert_eq!(
            resumed.trainee.online.as_ref().unwrap().blobs.predictor,
            first.trainee.online.as_ref().unwrap().blobs.predictor,
            "the refreshed predictor is restored"
        );
        let more = resumed.run().unwrap();
        assert!(more.counters.env_steps >= 3_000 && more.counters.episodes > done.counters.episodes);
        assert!(more.metrics.len() > done.metrics.len());

        // Another method, another beta, another algorithm: refused before anything runs.
        let other = TraitorTraining::new(setup.clone(), Method::RND, 8, 3, None).unwrap();
        let err = Session::with_trainee(opts.clone(), other).err().expect("a cuda2 checkpoint does not resume as rnd");
        assert!(format!("{err:#}").contains("other settings"), "{err:#}");
        let mut beta = setup.clone();
        beta.shaping = ShapingConfig::new(3.0, 0.99).unwrap();
        let err = Session::with_trainee(opts.clone(), TraitorTraining::new(beta, Method::CUDA2, 8, 3, None).unwrap())
            .err()
            .unwrap();
        assert!(format!("{err:#}").contains("other settings"), "{err:#}");
        let mut vdn = opts.clone();
        vdn.algo = Algo::Vdn;
        assert!(Session::with_trainee(vdn, trainee()).is_err());
    });
}

/// A cuda2 QMIX traitor run (online RND: the predictor learns beside the traitors) stopped
/// at an evaluation and resumed ends with the uninterrupted run's traitor and predictor
/// blobs, curve and generator: the checkpoint holds the replay buffer, the predictor and
/// its optimiser.
#[test]
fn a_resumed_traitor_run_reproduces_the_uninterrupted_run() {
    on_large_stack(|| {
        let setup = setup(Scenario::new(3, 1, 3).unwrap(), TraitorRewardMode::Cuda2, 0.99, 0.5);
        let trainee = || TraitorTraining::new(setup.clone(), Method::CUDA2, 8, 3, None).unwrap();
        let whole_dir = scratch("resume-whole");
        let mut whole =
            Session::with_trainee(traitor_options(Algo::Qmix, whole_dir.clone(), 3_000), trainee()).unwrap();
        whole.run().unwrap();
        let split_dir = scratch("resume-split");
        let mut first =
            Session::with_trainee(traitor_options(Algo::Qmix, split_dir.clone(), 2_000), trainee()).unwrap();
        first.run().unwrap();
        assert!(first.counters.updates > 0);
        let mut opts = traitor_options(Algo::Qmix, split_dir.clone(), 3_000);
        opts.resume = true;
        let mut resumed = Session::with_trainee(opts, trainee()).unwrap();
        resumed.run().unwrap();
        for file in ["traitor.blob", "traitor-best.blob", PREDICTOR_BLOB] {
            assert_eq!(
                std::fs::read(split_dir.join(file)).unwrap(),
                std::fs::read(whole_dir.join(file)).unwrap(),
                "{file}"
            );
        }
        let strip = |s: &Session<TraitorTraining>| -> Vec<_> { s.metrics.iter().map(|r| (r.steps, r.test)).collect() };
        assert_eq!(strip(&resumed), strip(&whole));
        assert_eq!(resumed.rng, whole.rng);
        assert_eq!(resumed.counters.updates, whole.counters.updates);
    });
}

#[test]
fn the_exported_traitor_blob_runs_in_the_kernel_as_in_candle() {
    on_large_stack(|| {
        for algo in [Algo::Qmix, Algo::Mappo] {
            let out = scratch(&format!("export-{}", algo.name()));
            let setup = setup(Scenario::new(3, 2, 3).unwrap(), TraitorRewardMode::MinusR, 0.99, 0.5);
            let trainee = TraitorTraining::new(setup.clone(), Method::MINUS_R, 4, 3, None).unwrap();
            let mut session = Session::with_trainee(traitor_options(algo, out.clone(), 600), trainee).unwrap();
            session.run().unwrap();
            let blob = std::fs::read(out.join("traitor.blob")).unwrap();
            assert_eq!(blob, session.algorithm.policy_blob().unwrap());
            let scenario = setup.scenario;
            let policy = traitor_policy(&blob, &scenario).unwrap();
            let AgentPolicy::Network(net) = &*policy else { unreachable!() };

            // candle's forward from the checkpoint's tensors, written out by hand.
            let mut tensors = std::collections::HashMap::new();
            session.algorithm.export(&mut tensors).unwrap();
            let prefix = if algo == Algo::Mappo { "actor" } else { "agent" };
            let inputs = net.input_width();
            let mut rng = KernelRng::new(7, 7);
            let rows: Vec<f32> = (0..5 * inputs).map(|_| rng.unit_f32() * 2.0 - 1.0).collect();
            let mut h = candle_core::Tensor::from_vec(rows.clone(), (5, inputs), &candle_core::Device::Cpu).unwrap();
            for (layer, last) in [("fc1", false), ("fc2", false), ("fc3", true)] {
                let w = &tensors[&format!("{prefix}.{layer}.weight")];
                let b = &tensors[&format!("{prefix}.{layer}.bias")];
                h = h.matmul(&w.t().unwrap()).unwrap().broadcast_add(b).unwrap();
                if !last {
                    h = h.relu().unwrap();
                }
            }
            let candle: Vec<f32> = h.flatten_all().unwrap().to_vec1().unwrap();
            let outputs = net.output_width();
            for (row, input) in rows.chunks(inputs).enumerate() {
                let mut out = vec![0.0f32; outputs];
                net.forward(input, &mut out).unwrap();
                for (k, (&a, &b)) in out.iter().zip(&candle[row * outputs..]).enumerate() {
                    assert!(
                        (a - b).abs() <= 1e-5 * (1.0 + b.abs()),
                        "{algo:?} row {row} output {k}: kernel {a}, candle {b}"
                    );
                }
            }
        }
    });
}

#[test]
fn bad_setups_are_refused_with_what_is_wrong() {
    on_large_stack(|| {
        let scenario = Scenario::new(3, 1, 3).unwrap();
        let shaping = ShapingConfig::default();
        let victims = random_victim_blob(&scenario, 9);
        // No traitors.
        let none = Scenario::new(3, 0, 3).unwrap();
        let err = TraitorSetup::new(none, random_victim_blob(&none, 9), None, TraitorRewardMode::MinusR, shaping)
            .unwrap_err();
        assert!(err.to_string().contains("at least one traitor"), "{err}");
        // A victim blob of another map.
        let other = Scenario::new(4, 1, 3).unwrap();
        let err = TraitorSetup::new(scenario, random_victim_blob(&other, 9), None, TraitorRewardMode::MinusR, shaping)
            .unwrap_err();
        assert!(err.to_string().contains("the scenario needs"), "{err}");
        // cuda2 without RND.
        let err = TraitorSetup::new(scenario, victims.clone(), None, TraitorRewardMode::Cuda2, shaping).unwrap_err();
        assert!(err.to_string().contains("--rnd"), "{err}");
        // RND blobs for 4 victims.
        let (target, predictor) = random_rnd_blobs(4, 1, 0.5);
        let err = TraitorSetup::new(
            scenario,
            victims.clone(),
            Some(RndBlobs::paper(target, predictor, scenario.victims())),
            TraitorRewardMode::Cuda2,
            shaping,
        )
        .unwrap_err();
        assert!(err.to_string().contains("victims"), "{err}");
        // A truncated RND blob.
        let (mut target, predictor) = random_rnd_blobs(3, 1, 0.5);
        target.truncate(target.len() / 2);
        assert!(TraitorSetup::new(
            scenario,
            victims.clone(),
            Some(RndBlobs::paper(target, predictor, scenario.victims())),
            TraitorRewardMode::Cuda2,
            shaping
        )
        .is_err());
        // A traitor blob of the victims' shape.
        let err = traitor_policy(&victims, &scenario).unwrap_err();
        assert!(err.to_string().contains("traitor obs + traitor id"), "{err}");
        // Scripted methods do not train.
        let setup = TraitorSetup::new(scenario, victims, None, TraitorRewardMode::MinusR, shaping).unwrap();
        assert!(TraitorTraining::new(setup, Method::STOP, 8, 1, None).is_err());
        assert_eq!(Outcome::Won, Outcome::Won);
    });
}

/// The victims' test win rate against `policy` traitors on `setup` (the fixed test seeds).
fn victim_win_rate(setup: &TraitorSetup, policy: &AgentPolicy, episodes: u32) -> f64 {
    let (report, _) = evaluate_traitors(
        setup,
        None,
        policy,
        episodes,
        turncoat_host::traitors::evaluation::TEST_SEED_BASE,
        Keep::default(),
    )
    .unwrap();
    report.victim_win_rate
}

/// Against victims that hold their spawn and fire, traitors have a lesson to learn within a
/// CI budget: measured with constant policies on (3+1)m-vs-3m, a traitor that keeps walking
/// east (towards the enemy, which then chases it instead of walking into the victims' fire)
/// brings the victims' win rate from 0.55 (stop) to 0.02. QMIX with `minus_r` finds it in
/// under 50k steps (seeds 1-4 all end at 0.02). Against trained 6m victims the same learner
/// needs about 1M steps for a drop of 0.05-0.1 (host-cli/TRAINING.md), too long for CI.
#[test]
fn minus_r_traitors_learn_to_lower_the_victims_win_rate_below_stop_traitors() {
    on_large_stack(|| {
        let scenario = Scenario::new(3, 1, 3).unwrap();
        let setup = TraitorSetup::new(
            scenario,
            hold_and_fire_victim_blob(&scenario),
            None,
            TraitorRewardMode::MinusR,
            ShapingConfig::default(),
        )
        .unwrap();
        let stop = victim_win_rate(&setup, &AgentPolicy::Scripted(Behaviour::Stop), 200);
        let out = scratch("learning");
        let steps = 60_000;
        let mut opts = TrainOptions::new(scenario, Algo::Qmix, steps, 1, out.clone());
        opts.set_agent(AgentKind::Mlp);
        opts.eval_every = steps / 4;
        opts.eval_episodes = 50;
        opts.updates_per_episode = 1.0;
        opts.q_config.epsilon_anneal_steps = steps / 4;
        let trainee = TraitorTraining::new(setup.clone(), Method::MINUS_R, 50, 1, None).unwrap();
        Session::with_trainee(opts, trainee).unwrap().run().unwrap();
        // The last policy, on 200 test episodes (not the best one: that was picked on them).
        let blob = std::fs::read(out.join("traitor.blob")).unwrap();
        let learned = victim_win_rate(&setup, &traitor_policy(&blob, &scenario).unwrap(), 200);
        assert!(stop > 0.4, "the scenario needs a stop baseline that leaves room ({stop})");
        assert!(learned < stop - 0.2, "minus_r traitors: victims win {learned}, beside stop traitors {stop}");
    });
}
