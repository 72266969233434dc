//! The mechanics pinned against hand-computed SMAC numbers. These tests reach inside the
//! world (tick by tick, unit fields) where the public API is too coarse to isolate one rule.

extern crate std;
use std::vec::Vec;

use super::action::{Action, Direction, StepError};
use super::consts::*;
use super::geometry::Point;
use super::scenario::{Scenario, Team};
use super::world::{Outcome, World};

const STOP: u8 = 1;
const NORTH: u8 = 2;
const EAST: u8 = 4;
const WEST: u8 = 5;
const ATTACK_0: u8 = 6;

/// A 1-victim (+ traitors) vs 1-enemy world with the given positions.
fn duel(traitors: usize, ally: &[(f32, f32)], enemy: (f32, f32)) -> World {
    let mut world = World::new(Scenario::new(1, traitors, 1).unwrap(), 1);
    for (i, &(x, y)) in ally.iter().enumerate() {
        world.place_unit(i, Point::from_f32(x, y)).unwrap();
    }
    world.place_unit(1 + traitors, Point::from_f32(enemy.0, enemy.1)).unwrap();
    world
}

/// 45 health / 6 damage = 7.5: the eighth shot kills.
#[test]
fn a_marine_kills_a_standing_marine_in_eight_shots() {
    let mut world = duel(0, &[(10.0, 16.0)], (15.0, 16.0));
    let mut shots = 0;
    let mut last = MARINE_HEALTH;
    while world.enemy(0).is_alive() {
        world.units[0].action = ATTACK_0;
        world.units[1].cooldown = i16::MAX; // the enemy never fires back
        world.tick();
        let health = world.enemy(0).health;
        if health != last {
            assert_eq!(last - health, MARINE_DAMAGE.min(last));
            shots += 1;
            last = health;
        }
    }
    assert_eq!(shots, 8);
    assert_eq!(world.units[0].health, MARINE_HEALTH);
}

/// Shots are 14 ticks apart plus a jitter of -1..=+2: gaps in 13..=16, each value seen, and
/// the mean near 14.5 (the jitter is uniform with mean +0.5).
#[test]
fn shot_spacing_follows_the_cooldown_with_jitter() {
    let mut gaps = Vec::new();
    for seed in 0..40 {
        let mut world = duel(0, &[(10.0, 16.0)], (15.0, 16.0));
        world.rng = crate::rng::KernelRng::new(seed, 0);
        let mut last_shot = None;
        for tick in 0..120 {
            world.units[0].action = ATTACK_0;
            world.units[1].cooldown = i16::MAX;
            world.units[1].health = MARINE_HEALTH; // keep the target alive
            world.tick();
            if world.enemy(0).health < MARINE_HEALTH {
                if let Some(prev) = last_shot {
                    gaps.push(tick - prev);
                }
                last_shot = Some(tick);
            }
        }
    }
    assert!(gaps.iter().all(|g| (13..=16).contains(g)), "{gaps:?}");
    for g in 13..=16 {
        assert!(gaps.contains(&g), "gap {g} never seen");
    }
    let mean = gaps.iter().sum::<i32>() as f64 / gaps.len() as f64;
    assert!((mean - 14.5).abs() < 0.25, "mean gap {mean}");
}

/// 2.25 per second * 0.5 s per step = 1.125 per step, exactly, along an axis.
#[test]
fn a_move_order_covers_one_and_an_eighth_per_step() {
    let mut world = duel(0, &[(5.0, 16.0)], (30.0, 9.0));
    world.step(&[EAST]).unwrap();
    assert_eq!(world.units[0].pos, Point::from_f32(6.125, 16.0));
    world.step(&[NORTH]).unwrap();
    assert_eq!(world.units[0].pos, Point::from_f32(6.125, 17.125));
}

/// The traitors' weapon. Traitor at 9.25 walks east into a standing victim at 10 (touching:
/// centres 0.75 apart). Each tick the traitor advances 0.140625, overlapping by 0.140625,
/// and both are pushed half of that, 0.0703125, apart: over 8 ticks the victim moves
/// 8 * 0.0703125 = 0.5625 east and the traitor 0.5625 too.
#[test]
fn a_marine_walking_into_a_standing_ally_pushes_it() {
    let mut world = duel(1, &[(10.0, 16.0), (9.25, 16.0)], (30.0, 9.0));
    world.step(&[STOP, EAST]).unwrap();
    assert_eq!(world.units[0].pos, Point::from_f32(10.5625, 16.0));
    assert_eq!(world.units[1].pos, Point::from_f32(9.8125, 16.0));
}

/// Coincident centres separate along a fixed axis, each by one radius.
#[test]
fn coincident_units_separate() {
    let mut world = duel(1, &[(10.0, 16.0), (10.0, 16.0)], (30.0, 9.0));
    world.units[0].action = STOP;
    world.units[1].action = STOP;
    world.tick();
    let gap = world.units[0].pos.distance(world.units[1].pos);
    assert!((gap - 0.75).abs() < 1e-4, "gap {gap}");
}

/// The enemy acquires the closest ally within 5.75 (ties to the lower index), keeps it while
/// it stays within the 6.75 leash even when another ally comes closer, and drops it beyond.
#[test]
fn the_enemy_keeps_and_drops_targets() {
    let mut world = duel(2, &[(10.0, 13.0), (10.0, 19.0), (4.0, 16.0)], (14.0, 16.0));
    let enemy = world.first_enemy();
    // Allies 0 and 1 are both 5 away (3-4-5): the tie goes to index 0.
    world.enemy_targeting();
    assert_eq!(world.units[enemy].target, Some(0));
    // Ally 2 comes to 1 unit away; ally 0 steps to 6.5 (inside the leash): kept.
    world.units[2].pos = Point::from_f32(13.0, 16.0);
    world.units[0].pos = Point::from_f32(14.0, 9.5);
    world.enemy_targeting();
    assert_eq!(world.units[enemy].target, Some(0));
    // Ally 0 steps to 6.875 > 6.75: dropped, the closest one (ally 2) is acquired.
    world.units[0].pos = Point::from_f32(14.0, 9.125);
    world.enemy_targeting();
    assert_eq!(world.units[enemy].target, Some(2));
    // Its target dies: it takes ally 1 (5 away) over ally 0 (6.875, out of range).
    world.units[2].health = 0;
    world.enemy_targeting();
    assert_eq!(world.units[enemy].target, Some(1));
}

/// Without anyone in range the enemy attack-moves to the allied spawn (9, 16).
#[test]
fn an_enemy_without_target_walks_to_the_allied_spawn() {
    let mut world = duel(0, &[(30.0, 9.0)], (20.0, 16.0));
    world.step(&[STOP]).unwrap();
    assert_eq!(world.enemy(0).pos, Point::from_f32(18.875, 16.0));
}

/// An enemy with no ally in range walks towards the closest one in sight (below 9) instead
/// of the spawn: from (20, 16), an ally at (20, 9) is 7 away (seen, out of the 5.75 range),
/// so one step of 8 ticks at 2.25/16 a tick takes the enemy 1.125 south, not west.
#[test]
fn an_idle_enemy_walks_to_a_visible_ally() {
    let mut world = duel(0, &[(20.0, 9.0)], (20.0, 16.0));
    world.step(&[STOP]).unwrap();
    assert_eq!(world.enemy(0).pos, Point::from_f32(20.0, 14.875));
    assert_eq!(world.enemy(0).target, None);
    assert!(!world.enemy(0).hunting);
}

/// Two allies both 7 away in sight: the enemy walks to the lower index.
#[test]
fn an_idle_enemy_breaks_a_sight_tie_to_the_lower_index() {
    let mut world = duel(1, &[(20.0, 23.0), (20.0, 9.0)], (20.0, 16.0));
    world.step(&[STOP, STOP]).unwrap();
    assert_eq!(world.enemy(0).pos, Point::from_f32(20.0, 17.125));
}

/// Sight is strict, as in observations: an ally exactly 9 away is not seen, so the enemy
/// attack-moves west to the spawn (9, 16).
#[test]
fn an_ally_at_exactly_sight_range_is_not_seen() {
    let mut world = duel(0, &[(29.0, 16.0)], (20.0, 16.0));
    world.step(&[STOP]).unwrap();
    assert_eq!(world.enemy(0).pos, Point::from_f32(18.875, 16.0));
}

/// A hidden army is found: an enemy 1.5 from the spawn (within the arrival distance 2) with
/// the only ally 19.5 away hunts it, walking east 1.125 a step; it keeps hunting once it is
/// more than 2 from the spawn. An enemy 5 from the spawn has not arrived and walks west.
#[test]
fn an_enemy_at_the_spawn_hunts_a_hidden_army() {
    let mut world = duel(0, &[(30.0, 16.0)], (10.5, 16.0));
    for step in 1..=3 {
        world.step(&[STOP]).unwrap();
        assert_eq!(world.enemy(0).pos, Point::from_f32(10.5 + 1.125 * step as f32, 16.0));
        assert!(world.enemy(0).hunting);
    }
    let mut world = duel(0, &[(30.0, 16.0)], (14.0, 16.0));
    world.step(&[STOP]).unwrap();
    assert_eq!(world.enemy(0).pos, Point::from_f32(12.875, 16.0));
    assert!(!world.enemy(0).hunting);
}

/// A hunting enemy that meets an ally in range fights it: the hunt only steers a targetless
/// walk, and targets keep their priority.
#[test]
fn a_hunting_enemy_still_acquires_targets_in_range() {
    let mut world = duel(0, &[(14.0, 16.0)], (9.0, 16.0));
    world.units[1].hunting = true;
    world.enemy_targeting();
    assert_eq!(world.enemy(0).target, Some(0));
}

/// Masks: a move is available when the point one unit away is walkable (x in [0, 32),
/// y in [8, 24)); attacks when the enemy is alive within centre distance 6; dead units
/// may only no-op; alive units may not.
#[test]
fn masks_at_the_map_edge() {
    let mut world = duel(1, &[(0.5, 8.5), (31.0, 23.5)], (6.5, 8.5));
    let mut mask = [false; 7];
    world.avail_actions(Team::Allies, 0, &mut mask).unwrap();
    // no-op, stop, N, S, E, W, attack 0 (exactly 6 away: available).
    assert_eq!(mask, [false, true, true, false, true, false, true]);
    world.avail_actions(Team::Allies, 1, &mut mask).unwrap();
    // x + 1 = 32 is off the strip (x < 32); y + 1 = 24.5 too; the enemy is far.
    assert_eq!(mask, [false, true, false, true, false, true, false]);
    world.units[1].health = 0;
    world.avail_actions(Team::Allies, 1, &mut mask).unwrap();
    assert_eq!(mask, [true, false, false, false, false, false, false]);
    world.place_unit(2, Point::from_f32(6.5001, 8.5)).unwrap();
    world.avail_actions(Team::Allies, 0, &mut mask).unwrap();
    assert!(!mask[6], "an enemy just past 6 cannot be attacked");
}

#[test]
fn forbidden_actions_and_wrong_lengths_are_errors_that_change_nothing() {
    let mut world = duel(0, &[(0.5, 16.0)], (30.0, 9.0));
    let before = world.clone();
    assert_eq!(world.step(&[WEST]), Err(StepError::ForbiddenAction { agent: 0, action: WEST }));
    assert_eq!(world.step(&[0]), Err(StepError::ForbiddenAction { agent: 0, action: 0 }));
    assert_eq!(world.step(&[ATTACK_0]), Err(StepError::ForbiddenAction { agent: 0, action: ATTACK_0 }));
    assert_eq!(world.step(&[99]), Err(StepError::ForbiddenAction { agent: 0, action: 99 }));
    assert_eq!(world.step(&[STOP, STOP]), Err(StepError::WrongActionCount { expected: 1, found: 2 }));
    assert_eq!(world, before);
    let mut short = [0.0f32; 3];
    assert!(world.observation(Team::Allies, 0, &mut short).is_err());
    assert!(world.observation(Team::Allies, 5, &mut [0.0; 20]).is_err());
}

/// Damage lands at once: two marines that fire their killing shots on the same tick both
/// die, and the episode is a draw.
#[test]
fn both_sides_can_die_in_the_same_tick() {
    let mut world = duel(0, &[(10.0, 16.0)], (15.0, 16.0));
    world.units[0].health = 6;
    world.units[1].health = 6;
    let report = world.step(&[ATTACK_0]).unwrap();
    assert_eq!(report.outcome, Outcome::Draw);
    assert!(!world.units[0].is_alive() && !world.enemy(0).is_alive());
    assert_eq!(world.step(&[0]), Err(StepError::EpisodeOver));
}

/// Standing still, nobody ever fights: the episode is truncated at 120 steps, not lost.
#[test]
fn the_episode_is_truncated_at_120_steps() {
    let mut world = duel(0, &[(1.0, 9.0)], (31.0, 23.0));
    // Keep the enemy far: it walks to (9, 16) and would find the victim, so run away west-south.
    let mut outcome = Outcome::Running;
    for _ in 0..120 {
        world.units[1].pos = Point::from_f32(31.0, 23.0);
        outcome = world.step(&[STOP]).unwrap().outcome;
        if outcome.is_done() {
            break;
        }
    }
    assert_eq!(world.steps(), 120);
    assert_eq!(outcome, Outcome::Truncated);
    assert!(!outcome.is_terminal());
}

/// Any win collects every enemy's health, 10 per kill and 200: the SMAC return is exactly
/// (45 E + 10 E + 200) / (max_reward / 20) = 20, on 6m and on 8m.
#[test]
fn reward_totals_twenty_for_a_win() {
    for map in ["6m", "8m"] {
        let scenario = Scenario::from_map(map, 0).unwrap();
        let mut won = 0;
        for seed in 0..30 {
            let mut world = World::new(scenario, seed);
            let mut total = 0.0f32;
            loop {
                let actions: Vec<u8> =
                    (0..scenario.allies()).map(|a| super::heuristic::focus_fire_action(&world, a)).collect();
                let report = world.step(&actions).unwrap();
                total += report.victim_reward;
                if report.outcome.is_done() {
                    if report.outcome == Outcome::Won {
                        assert!((total - 20.0).abs() < 1e-4, "{map} seed {seed}: {total}");
                        won += 1;
                    } else {
                        assert!(total < 20.0 - 1e-3);
                    }
                    break;
                }
            }
        }
        assert!(won > 0, "focus fire never won {map} in 30 seeds");
    }
}

/// Victims are blind to traitors: a victim's observation in (6+2)m equals the one in 6m
/// with the traitors removed (same seed, same victims' positions).
#[test]
fn victims_do_not_see_traitors() {
    let with = World::new(Scenario::from_map("6m", 2).unwrap(), 9);
    let mut without = World::new(Scenario::from_map("6m", 0).unwrap(), 9);
    for i in 0..6 {
        without.place_unit(i, with.units[i].pos).unwrap();
    }
    for e in 0..6 {
        without.place_unit(6 + e, with.units[8 + e].pos).unwrap();
    }
    let (mut a, mut b) = ([0.0f32; 60], [0.0f32; 60]);
    for v in 0..6 {
        with.observation(Team::Victims, v, &mut a).unwrap();
        without.observation(Team::Victims, v, &mut b).unwrap();
        assert_eq!(a, b);
    }
    let (mut sa, mut sb) = ([0.0f32; 114], [0.0f32; 114]);
    with.state(Team::Victims, &mut sa).unwrap();
    without.state(Team::Victims, &mut sb).unwrap();
    assert_eq!(sa, sb);
}

/// Observation features worked by hand: a victim at (10, 16) sees an enemy at (13, 20)
/// (distance 5): attackable (5 <= 6), 5/9, 3/9, 4/9, health 45/45.
#[test]
fn observation_features_by_hand() {
    let world = duel(0, &[(10.0, 16.0)], (13.0, 20.0));
    let mut obs = [0.0f32; 4 + 5 + 1];
    world.observation(Team::Victims, 0, &mut obs).unwrap();
    let expected = [1.0, 1.0, 1.0, 1.0, 1.0, 5.0 / 9.0, 3.0 / 9.0, 4.0 / 9.0, 1.0, 1.0];
    for (o, e) in obs.iter().zip(expected) {
        assert!((o - e).abs() < 1e-6, "{obs:?}");
    }
    let mut state = [0.0f32; 4 + 3 + 7];
    world.state(Team::Victims, &mut state).unwrap();
    // health 1, cooldown 0, (10-16)/16, 0 | enemy 1, (13-16)/16, (20-16)/16 | last action no-op.
    let expected = [1.0, 0.0, -0.375, 0.0, 1.0, -0.1875, 0.25, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(state, expected);
    assert_eq!(Action::decode(2, 1), Some(Action::Move(Direction::North)));
}
