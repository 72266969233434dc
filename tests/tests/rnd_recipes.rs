//! The RND recipes' rules inside the traitor environment (`kernel/src/tmdp/rnd_rules.rs`):
//! PBRS telescoping under each, the released code's terminal term, recomputed potentials,
//! the map-coordinate and whitened inputs, snapshots, and refusals across recipes.

use turncoat_host::fixture::random_rnd_blobs;
use turncoat_host::stack::on_large_stack;
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::rnd::{Rnd, RndError, VictimPosition};
use turncoat_kernel::tmdp::rnd_rules::{PotentialRules, RndSettings, StatePotential, TerminalPotential};
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::tmdp::traitor_env::{
    RestoreError, TraitorEnv, TraitorEnvError, TraitorStep, TRAITOR_SNAPSHOT_BYTES,
};
use turncoat_kernel::{Behaviour, Scenario};
use turncoat_tests::random_traitor_episode;

const GAMMA: f32 = 0.99;
const BETA: f32 = 10.0;

/// Statistics that move every input: means 0.4, standard deviations 0.2, scale 3.
fn settings(rules: PotentialRules, victims: usize) -> RndSettings {
    let w = 2 * victims;
    RndSettings::new(rules, &vec![0.4; w], &vec![0.2; w], 3.0).unwrap()
}

fn rnd(rules: PotentialRules, victims: usize) -> Rnd {
    let (target, predictor) = random_rnd_blobs(victims, 2, 0.5);
    Rnd::with_settings(&target, &predictor, settings(rules, victims), victims).unwrap()
}

/// Victims that focus fire, so episodes end in terminal states.
fn env(rules: PotentialRules, seed: u64) -> TraitorEnv {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let policy = AgentPolicy::Scripted(Behaviour::FocusFire);
    TraitorEnv::new(scenario, seed, policy, Some(rnd(rules, 6)), TraitorRewardMode::Cuda2, ShapingConfig::default())
        .unwrap()
}

/// `sum_t gamma^t F_t` in f64.
fn discounted_bonus(steps: &[TraitorStep]) -> f64 {
    steps.iter().rev().fold(0.0, |sum, s| f64::from(s.shaping) + f64::from(GAMMA) * sum)
}

/// With `Phi(terminal) = 0` the discounted bonuses of a terminal episode add to `-Phi(s_0)`
/// (Ng et al.'s telescoping), for the paper's rules and the normalised ones (whitened input,
/// scaled potential) alike.
#[test]
fn pbrs_telescopes_under_the_paper_and_normalised_rules() {
    on_large_stack(|| {
        for rules in [PotentialRules::PAPER, PotentialRules::NORMALISED] {
            let mut terminal = 0;
            for seed in 0..12 {
                let mut env = env(rules, seed);
                let phi0 = env.phi();
                let steps = random_traitor_episode(&mut env, seed);
                if !steps.last().unwrap().outcome.is_terminal() {
                    continue;
                }
                terminal += 1;
                let sum = discounted_bonus(&steps);
                assert!((sum + f64::from(phi0)).abs() <= 1e-4 * f64::from(phi0).max(1.0), "{rules:?} seed {seed}");
            }
            assert!(terminal >= 3, "{rules:?}: only {terminal} terminal episodes");
        }
    })
}

/// The released rules keep the terminal state's potential: the last bonus is
/// `gamma Phi(s_T) - Phi(s_{T-1})` instead of `-Phi(s_{T-1})`, so the discounted bonuses add
/// to `gamma^T Phi(s_T) - Phi(s_0)` and every step but the last rewards the traitors
/// exactly as the paper's rules do. Recomputing `Phi(s)` with an unchanged predictor gives
/// the stored value bit for bit.
#[test]
fn the_released_rules_differ_from_the_papers_by_the_terminal_term_only() {
    on_large_stack(|| {
        let kept = PotentialRules { terminal: TerminalPotential::Kept, ..PotentialRules::PAPER };
        let kept_recomputed = PotentialRules { state: StatePotential::Recomputed, ..kept };
        let mut terminal = 0;
        for seed in 0..12 {
            let paper = random_traitor_episode(&mut env(PotentialRules::PAPER, seed), seed);
            let mut released_env = env(kept_recomputed, seed);
            let phi0 = released_env.phi();
            let released = random_traitor_episode(&mut released_env, seed);
            let stored = random_traitor_episode(&mut env(kept, seed), seed);
            assert_eq!(paper.len(), released.len(), "the traitors' rewards do not move the world");
            for (r, s) in released.iter().zip(&stored) {
                assert_eq!(r.traitor_reward.to_bits(), s.traitor_reward.to_bits(), "seed {seed}: recomputed = stored");
            }
            let last = paper.len() - 1;
            for (t, (p, r)) in paper.iter().zip(&released).enumerate() {
                if t < last || !p.outcome.is_terminal() {
                    assert_eq!(p.traitor_reward.to_bits(), r.traitor_reward.to_bits(), "seed {seed} step {t}");
                }
            }
            if paper[last].outcome.is_terminal() {
                terminal += 1;
                let phi_t = released[last].phi_next;
                let term = BETA * GAMMA * phi_t;
                let difference = released[last].traitor_reward - paper[last].traitor_reward;
                assert!((difference - term).abs() <= 1e-4 * term.abs().max(1.0), "seed {seed}: {difference} vs {term}");
                let sum = discounted_bonus(&released);
                let expected = f64::from(GAMMA).powi(released.len() as i32) * f64::from(phi_t) - f64::from(phi0);
                assert!((sum - expected).abs() <= 1e-4 * expected.abs().max(1.0), "seed {seed}: {sum} vs {expected}");
            }
        }
        assert!(terminal >= 3, "only {terminal} terminal episodes");
    })
}

/// The released rules recompute `Phi(s)` with the predictor of the step: after a refresh the
/// next step's `phi` is the new predictor's value of the state, not the stored one (except at
/// an episode's first step, whose `Phi(s_0)` is the reset's).
#[test]
fn recomputed_potentials_follow_a_refreshed_predictor() {
    on_large_stack(|| {
        let rules = PotentialRules::RELEASE;
        let mut env = env(rules, 3);
        let (_, other) = random_rnd_blobs(6, 9, 0.5);
        let stored0 = env.phi();
        env.replace_predictor(&other).unwrap();
        let first = env.step(&[1, 1]).unwrap();
        assert_eq!(first.phi.to_bits(), stored0.to_bits(), "the first step keeps the reset's Phi(s_0)");
        let before = env.phi();
        let (_, third) = random_rnd_blobs(6, 11, 0.5);
        env.replace_predictor(&third).unwrap();
        let fresh = env.potential().unwrap();
        assert_ne!(fresh.to_bits(), before.to_bits());
        let second = env.step(&[1, 1]).unwrap();
        assert_eq!(second.phi.to_bits(), fresh.to_bits(), "Phi(s) recomputed with the new predictor");
    })
}

/// A predictor copied from another environment (`set_predictor`, what training does after
/// every per-step update) is the blob's to the bit: the same potential and the same
/// snapshot as loading the blob; one whose layers are not the target's is refused and the
/// environment stays as it was.
#[test]
fn a_predictor_copied_from_another_env_is_the_blobs() {
    on_large_stack(|| {
        for rules in [PotentialRules::PAPER, PotentialRules::RELEASE] {
            let (_, blob) = random_rnd_blobs(6, 21, 0.5);
            let mut loaded = env(rules, 5);
            let mut copied = env(rules, 5);
            loaded.step(&[1, 2]).unwrap();
            copied.step(&[1, 2]).unwrap();
            loaded.replace_predictor(&blob).unwrap();
            let mut source = env(rules, 9);
            source.replace_predictor(&blob).unwrap();
            copied.set_predictor(source.rnd().unwrap().predictor()).unwrap();
            assert_eq!(copied.potential().unwrap().to_bits(), loaded.potential().unwrap().to_bits());
            for _ in 0..5 {
                let (a, b) = (loaded.step(&[3, 4]).unwrap(), copied.step(&[3, 4]).unwrap());
                assert_eq!(
                    (a.phi_next.to_bits(), a.traitor_reward.to_bits()),
                    (b.phi_next.to_bits(), b.traitor_reward.to_bits())
                );
            }
            assert_eq!(loaded.rnd(), copied.rnd());
        }
        // The released code's 124-wide predictor beside a 128-wide target.
        let layers = [(12u16, 124u16), (124, 124), (124, 64)];
        let narrow =
            turncoat_kernel::nn::mlp::RndMlp::from_blob(&turncoat_host::fixture::random_mlp_blob(&layers, 4, 0.5))
                .unwrap();
        let mut env = env(PotentialRules::PAPER, 1);
        let before = env.rnd().cloned();
        assert_eq!(env.set_predictor(&narrow), Err(TraitorEnvError::Rnd(RndError::PredictorLayers)));
        assert_eq!(env.rnd().cloned(), before);
    })
}

/// The released input is the map coordinates rounded to 0.01 (x = 12.3456 reads 12.35), a dead
/// victim at the centre; the whitened input is `clamp((x / 32 - mean) / std, -5, 5)`: checked
/// by a network that outputs its first input, whose potential against a zero target is that
/// input squared.
#[test]
fn the_inputs_of_each_rule_by_hand() {
    on_large_stack(|| {
        use turncoat_kernel::nn::blob::{encode_mlp, Activation};
        let layers = [(2u16, 64u16)];
        let mut identity = vec![0.0f32; 2 * 64 + 64];
        identity[0] = 1.0;
        let zero = vec![0.0f32; 2 * 64 + 64];
        let (mut a, mut b) = (vec![0u8; 4096], vec![0u8; 4096]);
        let an = encode_mlp(&layers, Activation::Relu, &identity, &mut a).unwrap();
        let bn = encode_mlp(&layers, Activation::Relu, &zero, &mut b).unwrap();
        let with = |rules: PotentialRules, mean: f32, std: f32, scale: f32| {
            let s = RndSettings::new(rules, &[mean, 0.0], &[std, 1.0], scale).unwrap();
            Rnd::with_settings(&a[..an], &b[..bn], s, 1).unwrap()
        };
        let at = |x: f32| [VictimPosition { x, y: 3.0, alive: true }];
        let released = with(PotentialRules::RELEASE, 0.0, 1.0, 1.0);
        let phi = released.potential_at(&at(12.3456)).unwrap();
        assert!((phi - 12.35f32 * 12.35).abs() < 1e-3, "{phi}");
        let dead = released.potential_at(&[VictimPosition { x: 1.0, y: 1.0, alive: false }]).unwrap();
        assert_eq!(dead, 16.0 * 16.0);
        // Whitened: x = 8 reads 0.25; (0.25 - 0.5) / 0.125 = -2, through the ReLU-free last layer
        // squared 4, times the scale 0.5: 2.
        let normalised = with(PotentialRules::NORMALISED, 0.5, 0.125, 0.5);
        assert_eq!(normalised.potential_at(&at(8.0)).unwrap(), 2.0);
        // x = 32 reads 1: (1 - 0.5) / 0.0625 = 8, clipped to 5: 25 * 0.5.
        let narrow = with(PotentialRules::NORMALISED, 0.5, 0.0625, 0.5);
        assert_eq!(narrow.potential_at(&at(32.0)).unwrap(), 12.5);
    })
}

/// Snapshots restore bit for bit under every recipe's rules (the same next steps), and a
/// snapshot, settings or predictor of another recipe is refused with the environment as it
/// was.
#[test]
fn every_recipe_restores_and_refuses_another_recipes_state() {
    on_large_stack(|| {
        let all = [PotentialRules::PAPER, PotentialRules::RELEASE, PotentialRules::NORMALISED];
        for rules in all {
            let mut env = env(rules, 5);
            env.step(&[1, 1]).unwrap();
            let mut snapshot = vec![0u8; TRAITOR_SNAPSHOT_BYTES];
            let n = env.snapshot(&mut snapshot).unwrap();
            let mut twin = self::env(rules, 77);
            twin.restore(&snapshot[..n]).unwrap();
            assert_eq!(twin.hash(), env.hash());
            let (a, b) = (random_traitor_episode(&mut env.clone(), 8), random_traitor_episode(&mut twin.clone(), 8));
            assert_eq!(
                a.iter().map(|s| s.traitor_reward.to_bits()).collect::<Vec<_>>(),
                b.iter().map(|s| s.traitor_reward.to_bits()).collect::<Vec<_>>()
            );
            for other in all.into_iter().filter(|o| *o != rules) {
                let mut foreign = self::env(other, 9);
                let hash = foreign.hash();
                let error = foreign.restore(&snapshot[..n]).unwrap_err();
                assert_eq!(
                    error,
                    TraitorEnvError::Restore(RestoreError::RulesMismatch { snapshot: rules.bits(), env: other.bits() })
                );
                assert!(error.to_string().contains("another recipe"), "{error}");
                let refused = foreign.replace_rnd_settings(settings(rules, 6)).unwrap_err();
                assert_eq!(
                    refused,
                    TraitorEnvError::Rnd(RndError::RulesMismatch { module: other.bits(), settings: rules.bits() })
                );
                assert_eq!(foreign.hash(), hash);
                assert_eq!(foreign.rules(), other);
            }
        }
        // A predictor of another width (the released code's 124 against 128) is refused.
        let mut env = env(PotentialRules::PAPER, 1);
        let layers = [(12u16, 124u16), (124, 124), (124, 64)];
        let narrow = turncoat_host::fixture::random_mlp_blob(&layers, 4, 0.5);
        assert_eq!(env.replace_predictor(&narrow), Err(TraitorEnvError::Rnd(RndError::PredictorLayers)));
    })
}
