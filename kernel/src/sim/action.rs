//! The SMAC action layout and the availability mask.

use core::fmt;

use crate::capacity::{MAX_ACTIONS, N_NON_ATTACK_ACTIONS};

/// One allied unit's order for a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// The only action of a dead unit.
    NoOp,
    /// Stand still for the step.
    Stop,
    /// Walk in a direction for the step.
    Move(Direction),
    /// Attack enemy `i` (0-based among the enemies).
    Attack(usize),
}

/// A compass direction of a move order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// +y.
    North,
    /// -y.
    South,
    /// +x.
    East,
    /// -x.
    West,
}

impl Direction {
    /// Every direction, in action-index order.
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

/// Eight 0/1 bytes (little-endian lanes) packed into one byte, lane `i` to bit `i`. The
/// multiplier moves lane `i` (bit `8i`) to bit `56 + i`; every other product of a lane and a
/// multiplier bit lands on a bit of its own below 56 or past 63, so no carry reaches the top
/// byte.
#[inline]
const fn gather_lanes(lanes: u64) -> u8 {
    (lanes.wrapping_mul(0x0102_0408_1020_4080) >> 56) as u8
}

/// Eight `bool`s (`window.len() == 8`) as a byte, `window[i]` to bit `i`.
#[inline]
fn gather_bools(window: &[bool]) -> u8 {
    let mut lanes = [0; 8];
    for (lane, &a) in lanes.iter_mut().zip(window) {
        *lane = u8::from(a);
    }
    gather_lanes(u64::from_le_bytes(lanes))
}

/// A byte's set bits: how many, and their positions in ascending order.
#[derive(Clone, Copy)]
struct ByteBits {
    count: u8,
    bits: [u8; 8],
}

/// The set bits of every byte.
const BYTE_SELECT: [ByteBits; 256] = {
    let mut table = [ByteBits { count: 0, bits: [0; 8] }; 256];
    let mut byte = 0;
    while byte < 256 {
        let mut bit = 0;
        while bit < 8 {
            if (byte >> bit) & 1 == 1 {
                let entry = &mut table[byte];
                entry.bits[entry.count as usize] = bit as u8;
                entry.count += 1;
            }
            bit += 1;
        }
        byte += 1;
    }
    table
};

/// Every byte's bits as eight `bool`s, lowest bit first.
const BYTE_BOOLS: [[bool; 8]; 256] = {
    let mut table = [[false; 8]; 256];
    let mut byte = 0;
    while byte < 256 {
        let mut bit = 0;
        while bit < 8 {
            table[byte][bit] = (byte >> bit) & 1 == 1;
            bit += 1;
        }
        byte += 1;
    }
    table
};

impl ActionMask {
    /// The mask that allows nothing.
    pub const EMPTY: Self = Self(0);

    /// The mask of `available[i]` for every index `i` (a `bool` mask as `avail_actions` writes).
    pub fn from_bools(available: &[bool]) -> Self {
        let available = &available[..available.len().min(MAX_ACTIONS)];
        let Some(last) = available.len().checked_sub(8) else {
            let bits = available.iter().enumerate();
            return Self(bits.fold(0, |mask, (i, &a)| mask | (u32::from(a) << i)));
        };
        // Whole windows of eight, then the last eight (overlapping the one before: the same
        // bits, or-ed twice) instead of a loop over the remainder.
        let mut mask = u32::from(gather_bools(&available[last..])) << last;
        let mut start = 0;
        while start < last {
            mask |= u32::from(gather_bools(&available[start..start + 8])) << start;
            start += 8;
        }
        Self(mask)
    }

    /// The mask with action `index` added.
    #[inline]
    pub fn with(self, index: usize) -> Self {
        Self(self.0 | (1 << index))
    }

    /// The mask with action `index` added when `available`: a shift, not a branch, since the
    /// rules' outcomes are as good as random to a branch predictor.
    #[inline]
    pub(crate) fn with_if(self, index: usize, available: bool) -> Self {
        Self(self.0 | (u32::from(available) << index))
    }

    /// Writes `contains(i)` into every `out[i]`, eight slots per table row: whole rows, then
    /// the last eight slots (overlapping the row before with the same values) instead of a
    /// loop over the remainder.
    #[inline]
    pub(crate) fn write_bools(self, out: &mut [bool]) {
        let Some(last) = out.len().checked_sub(8) else {
            for (slot, &bit) in out.iter_mut().zip(&BYTE_BOOLS[self.byte_from(0)]) {
                *slot = bit;
            }
            return;
        };
        let mut start = 0;
        while start < last {
            out[start..start + 8].copy_from_slice(&BYTE_BOOLS[self.byte_from(start)]);
            start += 8;
        }
        out[last..].copy_from_slice(&BYTE_BOOLS[self.byte_from(last)]);
    }

    /// Bits `start..start + 8` as a byte (zeros past the mask).
    #[inline]
    fn byte_from(self, start: usize) -> usize {
        let shifted = u32::try_from(start).ok().and_then(|start| self.0.checked_shr(start));
        (shifted.unwrap_or(0) & 0xff) as usize
    }

    /// Whether the mask allows action `index`.
    pub fn contains(self, index: u8) -> bool {
        u32::from(index) < u32::BITS && (self.0 >> index) & 1 == 1
    }

    /// How many actions the mask holds.
    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    /// Whether the mask allows no action.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The `k`-th action of the mask in ascending index order (0-based), if it has that many.
    pub fn nth(self, k: usize) -> Option<u8> {
        // Table look-ups and comparisons, no loop of `k` turns: a random draw's `k` would
        // mispredict the loop's exit.
        let bytes = self.0.to_le_bytes();
        let mut starts = [0; 4];
        let mut total = 0;
        for (start, &byte) in starts.iter_mut().zip(&bytes) {
            *start = total;
            total += usize::from(BYTE_SELECT[usize::from(byte)].count);
        }
        if k >= total {
            return None;
        }
        let byte = starts[1..].iter().filter(|&&start| start <= k).count();
        let rank = k - starts[byte];
        Some(8 * byte as u8 + BYTE_SELECT[usize::from(bytes[byte])].bits[rank])
    }
}

/// Why a step was refused; the world is left exactly as it was.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepError {
    /// The action slice must hold one action per agent of the team.
    WrongActionCount {
        /// Agents of the team.
        expected: usize,
        /// Actions given.
        found: usize,
    },
    /// Agent `agent` chose `action`, which its availability mask forbids.
    ForbiddenAction {
        /// The agent's index in its team.
        agent: usize,
        /// The action index it chose.
        action: u8,
    },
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
    /// The slice is not the length the call writes or reads.
    WrongLength {
        /// The length needed.
        expected: usize,
        /// The slice length.
        found: usize,
    },
    /// The agent index is not below the team's size.
    NoSuchAgent {
        /// The index given.
        agent: usize,
        /// Agents of the team.
        agents: usize,
    },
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

    /// The packed forms against the plain per-bit definitions, for every mask of 16 actions
    /// and a spread of wider ones.
    #[test]
    fn packed_mask_forms_match_the_per_bit_definitions() {
        let wide = (0..4096u32).map(|i| i.wrapping_mul(0x9e37_79b9) >> (32 - MAX_ACTIONS));
        for bits in (0..1u32 << 16).chain(wide).chain([(1 << MAX_ACTIONS) - 1]) {
            let mask = ActionMask(bits);
            let mut bools = [true; MAX_ACTIONS + 3];
            for n in [0, 1, 7, 8, 9, 14, 16, MAX_ACTIONS, MAX_ACTIONS + 3] {
                mask.write_bools(&mut bools[..n]);
                for (i, &b) in bools[..n].iter().enumerate() {
                    assert_eq!(b, mask.contains(i as u8), "{bits:#x} slot {i} of {n}");
                }
                let expected = (0..n.min(MAX_ACTIONS)).fold(0, |m, i| m | (u32::from(bools[i]) << i));
                assert_eq!(ActionMask::from_bools(&bools[..n]).0, expected, "{bits:#x} of {n}");
            }
            let mut rest = bits;
            for k in 0..=bits.count_ones() as usize {
                let expected = (rest != 0).then(|| rest.trailing_zeros() as u8);
                assert_eq!(mask.nth(k), expected, "{bits:#x} k {k}");
                rest &= rest.wrapping_sub(1);
            }
            assert_eq!(mask.nth(usize::MAX), None);
        }
    }
}
