//! The SMAC action layout and the availability mask.

use core::fmt;

use crate::capacity::{MAX_ACTIONS, N_NON_ATTACK_ACTIONS};

/// One allied unit's order for a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// The only action of a dead unit.
    NoOp,
    Stop,
    Move(Direction),
    /// Attack enemy `i` (0-based among the enemies).
    Attack(usize),
}

/// A compass direction of a move order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    North,
    South,
    East,
    West,
}

impl Direction {
    pub const ALL: [Direction; 4] = [Self::North, Self::South, Self::East, Self::West];

    /// Unit vector of the direction (+y is north).
    pub fn unit(self) -> (i32, i32) {
        match self {
            Self::North => (0, 1),
            Self::South => (0, -1),
            Self::East => (1, 0),
            Self::West => (-1, 0),
        }
    }
}

impl Action {
    /// Decodes an action index of a scenario with `enemies` enemies.
    pub fn decode(index: u8, enemies: usize) -> Option<Action> {
        match usize::from(index) {
            0 => Some(Self::NoOp),
            1 => Some(Self::Stop),
            i @ 2..=5 => Some(Self::Move(Direction::ALL[i - 2])),
            i if i < N_NON_ATTACK_ACTIONS + enemies => Some(Self::Attack(i - N_NON_ATTACK_ACTIONS)),
            _ => None,
        }
    }

    /// The action's index in the SMAC layout.
    pub fn index(self) -> u8 {
        match self {
            Self::NoOp => 0,
            Self::Stop => 1,
            Self::Move(d) => 2 + d as u8,
            Self::Attack(i) => (N_NON_ATTACK_ACTIONS + i) as u8,
        }
    }
}

/// A set of action indices (bit `i` is action `i`): one agent's availability mask, packed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ActionMask(u32);

// Every action index of every scenario fits the mask's bits.
const _: () = assert!(MAX_ACTIONS <= u32::BITS as usize);

impl ActionMask {
    pub const EMPTY: Self = Self(0);

    /// The mask of `available[i]` for every index `i` (a `bool` mask as `avail_actions` writes).
    pub fn from_bools(available: &[bool]) -> Self {
        let bits = available.iter().take(MAX_ACTIONS).enumerate().filter(|(_, &a)| a);
        Self(bits.fold(0, |mask, (i, _)| mask | (1 << i)))
    }

    /// The mask with action `index` added.
    #[inline]
    pub fn with(self, index: usize) -> Self {
        Self(self.0 | (1 << index))
    }

    pub fn contains(self, index: u8) -> bool {
        u32::from(index) < u32::BITS && (self.0 >> index) & 1 == 1
    }

    /// How many actions the mask holds.
    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The `k`-th action of the mask in ascending index order (0-based), if it has that many.
    pub fn nth(self, k: usize) -> Option<u8> {
        let mut bits = self.0;
        for _ in 0..k {
            bits &= bits.wrapping_sub(1);
        }
        (bits != 0).then(|| bits.trailing_zeros() as u8)
    }
}

/// Why a step was refused; the world is left exactly as it was.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepError {
    /// The action slice must hold one action per agent of the team.
    WrongActionCount { expected: usize, found: usize },
    /// Agent `agent` chose `action`, which its availability mask forbids.
    ForbiddenAction { agent: usize, action: u8 },
    /// The episode has ended; reset first.
    EpisodeOver,
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::WrongActionCount { expected, found } => {
                write!(f, "expected {expected} actions, got {found}")
            }
            Self::ForbiddenAction { agent, action } => {
                write!(f, "agent {agent}: action {action} is not available")
            }
            Self::EpisodeOver => write!(f, "the episode is over; reset before stepping"),
        }
    }
}

impl core::error::Error for StepError {}

/// A caller slice of the wrong length, or an agent index past the team.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SliceError {
    WrongLength { expected: usize, found: usize },
    NoSuchAgent { agent: usize, agents: usize },
}

impl fmt::Display for SliceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::WrongLength { expected, found } => {
                write!(f, "buffer holds {found} values, expected {expected}")
            }
            Self::NoSuchAgent { agent, agents } => {
                write!(f, "agent {agent} does not exist (the team has {agents})")
            }
        }
    }
}

impl core::error::Error for SliceError {}

/// Checks a caller slice's length.
pub(crate) fn check_len(found: usize, expected: usize) -> Result<(), SliceError> {
    if found == expected {
        Ok(())
    } else {
        Err(SliceError::WrongLength { expected, found })
    }
}

/// Checks an agent index against its team's size.
pub(crate) fn check_agent(agent: usize, agents: usize) -> Result<(), SliceError> {
    if agent < agents {
        Ok(())
    } else {
        Err(SliceError::NoSuchAgent { agent, agents })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decode_round_trips_the_smac_layout() {
        for i in 0..(6 + 8) as u8 {
            assert_eq!(Action::decode(i, 8).unwrap().index(), i);
        }
        assert_eq!(Action::decode(2, 8), Some(Action::Move(Direction::North)));
        assert_eq!(Action::decode(5, 8), Some(Action::Move(Direction::West)));
        assert_eq!(Action::decode(6, 8), Some(Action::Attack(0)));
        assert_eq!(Action::decode(14, 8), None);
    }

    #[test]
    fn action_mask_counts_and_selects_in_index_order() {
        let mask = ActionMask::from_bools(&[false, true, false, true, true]);
        assert_eq!(mask, ActionMask::EMPTY.with(1).with(3).with(4));
        assert_eq!(mask.len(), 3);
        assert_eq!((mask.nth(0), mask.nth(1), mask.nth(2), mask.nth(3)), (Some(1), Some(3), Some(4), None));
        assert!(mask.contains(3) && !mask.contains(2) && !mask.contains(200));
        assert!(ActionMask::EMPTY.is_empty() && ActionMask::EMPTY.nth(0).is_none());
    }
}
