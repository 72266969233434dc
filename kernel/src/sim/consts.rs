//! SMAC's marine, map and timing constants, as the kernel uses them.
//!
//! Distances are in SC2 map units; times in ticks of 1/16 game second ("normal" speed).
//! Fixed-point values are stored as raw I16F16 bits (`value * 65536`) so they are exact.

use super::geometry::Fix;

/// Ticks in one env step (SMAC's `step_mul` = 8).
pub const TICKS_PER_STEP: u8 = 8;

/// Marine hit points (SMAC: 45, no shield, no armour).
pub const MARINE_HEALTH: i16 = 45;
/// Damage of one marine shot.
pub const MARINE_DAMAGE: i16 = 6;
/// Weapon cooldown in ticks: 0.8608 s * 16 = 13.77, rounded to 14 (SC2 adds jitter).
pub const MARINE_COOLDOWN_TICKS: i16 = 14;
/// Per-shot cooldown jitter in ticks, inclusive (SC2's random delay of -1..=+2 ticks).
pub const COOLDOWN_JITTER_MIN: i32 = -1;
/// Largest per-shot cooldown jitter in ticks, inclusive.
pub const COOLDOWN_JITTER_MAX: i32 = 2;
/// Normaliser for the cooldown feature of the global state (SMAC divides by its max cooldown).
pub const COOLDOWN_NORMALISER: f32 = 15.0;

/// Marine radius.
pub const MARINE_RADIUS: Fix = Fix::from_bits(24_576); // 0.375
/// Weapon reach between centres: range 5 + two radii.
pub const FIRE_RANGE: Fix = Fix::from_bits(376_832); // 5.75
/// Centre distance within which an attack order is available (SMAC's `shoot_range` 6).
pub const ATTACK_AVAILABLE_RANGE: Fix = Fix::from_bits(393_216); // 6
/// Enemy target leash: a target further than FIRE_RANGE + 1 is dropped.
pub const LEASH_RANGE: Fix = Fix::from_bits(442_368); // 6.75
/// Sight range for observations (SMAC's `sight_range` 9).
pub const SIGHT_RANGE: Fix = Fix::from_bits(589_824); // 9
/// Marine speed per tick: 2.25 / 16.
pub const MARINE_SPEED_PER_TICK: Fix = Fix::from_bits(9_216); // 0.140625
/// Distance to the probe point of the move-availability mask.
pub const MOVE_PROBE: Fix = Fix::from_bits(65_536); // 1

/// Map size (32 x 32); the walkable strip is x in [0, 32), y in [8, 24) (SMAC's 8m terrain).
pub const MAP_SIZE: Fix = Fix::from_bits(32 << 16);
/// Westmost walkable x.
pub const WALK_MIN_X: Fix = Fix::from_bits(0);
/// Eastmost walkable x (the last I16F16 value below 32).
pub const WALK_MAX_X: Fix = Fix::from_bits((32 << 16) - 1);
/// Southmost walkable y.
pub const WALK_MIN_Y: Fix = Fix::from_bits(8 << 16);
/// Northmost walkable y (the last I16F16 value below 24).
pub const WALK_MAX_Y: Fix = Fix::from_bits((24 << 16) - 1);
/// The map centre (where the RND input puts a dead victim, and the origin of state positions).
pub const MAP_CENTRE: Fix = Fix::from_bits(16 << 16);

/// Whole map units of an integral fixed-point constant, as `f32` (usable in `const`).
pub const fn whole_units(value: Fix) -> f32 {
    (value.to_bits() >> 16) as f32
}

/// Allied spawn centre (and the enemies' attack-move goal).
pub const ALLY_SPAWN_X: Fix = Fix::from_bits(9 << 16);
/// An enemy within this centre distance of the allied spawn has arrived and starts hunting:
/// the spawn grid and its jitter lie within 1.5 of the centre, and 2 leaves room for a crowd
/// of enemies pushing each other apart there.
pub const SPAWN_ARRIVAL: Fix = Fix::from_bits(2 << 16);
/// Enemy spawn centre.
pub const ENEMY_SPAWN_X: Fix = Fix::from_bits(23 << 16);
/// The y of both spawn centres.
pub const SPAWN_Y: Fix = Fix::from_bits(16 << 16);
/// Spacing of the spawn grid (rows of three).
pub const SPAWN_SPACING: Fix = Fix::from_bits(52_429); // 0.8 (rounded to the nearest 2^-16)
/// Units per row of the spawn grid.
pub const SPAWN_ROW_LENGTH: usize = 3;
/// Largest spawn jitter per axis, in raw I16F16 bits (0.25).
pub const SPAWN_JITTER_BITS: i32 = 16_384;

/// Push-apart passes per tick (SMAX-style position correction).
pub const COLLISION_PASSES: usize = 1;

/// SMAC reward constants (reward_only_positive, reward_scale_rate 20): the reward per enemy
/// killed.
pub const REWARD_DEATH_VALUE: f32 = 10.0;
/// The reward of a won battle.
pub const REWARD_WIN: f32 = 200.0;
/// The best return is scaled to this.
pub const REWARD_SCALE_RATE: f32 = 20.0;
