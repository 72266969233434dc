//! `turncoat replay` checks learnt traitors decision by decision: the evaluation's replay
//! embeds the traitors' network, the checker runs it again on every recorded world, and a
//! tampered traitor action or a tampered traitor blob is caught.

use turncoat_host::fixture::{attack_lowest_victim_blob, gru_blob, random_mlp_blob, random_params};
use turncoat_host::play::traitor_policy;
use turncoat_host::replay::Replay;
use turncoat_host::stack::on_large_stack;
use turncoat_host::traitors::evaluation::{evaluate_traitors, replay_of, Keep};
use turncoat_host::traitors::setup::TraitorSetup;
use turncoat_host::verify::{verify, VerifyError};
use turncoat_kernel::nn::blob::GruShape;
use turncoat_kernel::tmdp::policy::agent_net_input;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::{Scenario, Team, World};

/// A traitor MLP and a traitor GRU for `scenario`, random weights from `seed`.
fn traitor_blobs(scenario: &Scenario, seed: u64) -> [Vec<u8>; 2] {
    let (inputs, n) = (agent_net_input(scenario, Team::Traitors) as u16, scenario.n_actions() as u16);
    let mlp = random_mlp_blob(&[(inputs, 32), (32, n)], seed, 0.5);
    let shape = GruShape { inputs, hidden: 16, outputs: n };
    let gru = gru_blob(inputs, 16, n, &random_params(shape.param_count() as usize, seed, 0.5));
    [mlp, gru]
}

/// The recorded replay of three test episodes of `blob`'s traitors, read back from its bytes.
fn recorded(setup: &TraitorSetup, blob: &[u8]) -> Replay {
    let policy = traitor_policy(blob, &setup.scenario).unwrap();
    let keep = Keep { record: true, heatmap_bins: 0 };
    let (_, results) = evaluate_traitors(setup, None, &policy, 3, 50, keep).unwrap();
    Replay::from_bytes(&replay_of(setup, &policy, 50, &results).to_bytes()).unwrap()
}

/// Every `(episode, step, traitor unit)` at which a traitor was alive before the step,
/// found by stepping the recorded actions on a bare world (steps numbered from 1).
fn living_traitor_decisions(replay: &Replay) -> Vec<(usize, usize, usize)> {
    let scenario = replay.scenario().unwrap();
    let mut found = Vec::new();
    for (episode, record) in replay.episodes.iter().enumerate() {
        let mut world = World::new(scenario, record.seed);
        for (index, step) in record.steps.iter().enumerate() {
            for unit in scenario.victims()..scenario.allies() {
                if world.units()[unit].is_alive() {
                    found.push((episode, index + 1, unit));
                }
            }
            world.step(&step.actions).unwrap();
        }
    }
    found
}

#[test]
fn a_replay_of_learnt_traitors_checks_every_traitor_decision() {
    on_large_stack(|| {
        let scenario = Scenario::new(4, 2, 4).unwrap();
        let shaping = ShapingConfig::new(10.0, 0.99).unwrap();
        let setup =
            TraitorSetup::new(scenario, attack_lowest_victim_blob(&scenario), None, TraitorRewardMode::MinusR, shaping)
                .unwrap();
        for (kind, (blob, other)) in
            ["mlp", "gru"].into_iter().zip(traitor_blobs(&scenario, 3).into_iter().zip(traitor_blobs(&scenario, 4)))
        {
            let replay = recorded(&setup, &blob);
            assert_eq!(replay.traitor_behaviour, "network");
            assert!(replay.traitor_network.is_some(), "{kind}: the network travels with the replay");
            let living = living_traitor_decisions(&replay);
            assert!(living.len() > 20, "{kind}: {} traitor decisions", living.len());
            let checked = verify(&replay).unwrap();
            assert!(checked.traitor_network, "{kind}");
            assert_eq!(checked.traitor_decisions, living.len() as u64, "{kind}: every living traitor's action");

            // One traitor action changed to stop (always available to the living).
            let &(episode, step, unit) = living
                .iter()
                .find(|&&(e, s, u)| replay.episodes[e].steps[s - 1].actions[u] != 1)
                .expect("some traitor does something other than stop");
            let mut tampered = replay.clone();
            let original = tampered.episodes[episode].steps[step - 1].actions[unit];
            tampered.episodes[episode].steps[step - 1].actions[unit] = 1;
            assert_eq!(
                verify(&tampered),
                Err(VerifyError::TraitorDecision { episode, step, agent: unit, recorded: 1, decided: original }),
                "{kind}"
            );

            // Another network of the same shape does not take the recorded actions.
            let mut swapped = replay.clone();
            swapped.traitor_network = Some(other);
            assert!(matches!(verify(&swapped), Err(VerifyError::TraitorDecision { .. })), "{kind}: swapped blob");

            // A blob that does not load, and a blob of another team's shape.
            let mut broken = replay.clone();
            broken.traitor_network = Some(blob[..blob.len() / 2].to_vec());
            assert!(matches!(verify(&broken), Err(VerifyError::TraitorNetwork(_))), "{kind}: truncated blob");
            let mut victim_shaped = replay.clone();
            victim_shaped.traitor_network = Some(attack_lowest_victim_blob(&scenario));
            let err = verify(&victim_shaped).unwrap_err();
            assert!(err.to_string().contains("traitor policy maps"), "{kind}: {err}");

            // Without its network (format version 1) the traitors are bound by the hashes only.
            let mut bare = replay.clone();
            bare.traitor_network = None;
            let checked = verify(&bare).unwrap();
            assert_eq!((checked.traitor_decisions, checked.traitor_network), (0, false), "{kind}");
        }
    });
}
