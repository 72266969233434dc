//! One marine: where it is, its health, its weapon and what it was told to do.

use serde::{Deserialize, Serialize};

use super::geometry::Point;

/// A unit's state; the world holds allies first (victims, then traitors), then enemies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Unit {
    /// Where the unit stands.
    pub pos: Point,
    /// Hit points, 0 when dead.
    pub health: i16,
    /// Ticks until the weapon may fire again.
    pub cooldown: i16,
    /// Enemy AI only: index of the allied unit it is shooting at.
    pub target: Option<u8>,
    /// Allies only: the action held for this step (also the state's "last action").
    pub action: u8,
    /// Enemies only: it has reached the allied spawn, and now hunts the closest ally
    /// wherever it is when none is in sight (see `enemy_ai`). Set once, kept to the end.
    pub hunting: bool,
}

impl Unit {
    /// A fresh marine at `pos`.
    pub fn spawn(pos: Point) -> Self {
        Self { pos, health: super::consts::MARINE_HEALTH, cooldown: 0, target: None, action: 0, hunting: false }
    }

    /// Whether the unit has hit points left.
    pub fn is_alive(&self) -> bool {
        self.health > 0
    }
}
