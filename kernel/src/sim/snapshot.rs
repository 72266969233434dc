//! Snapshots: the whole world as postcard bytes behind a magic and a version, the FNV-1a
//! hash of those bytes (the replay check), and a checked restore.

use core::fmt;

use serde::{Deserialize, Serialize};

use super::consts::{COOLDOWN_JITTER_MAX, MARINE_COOLDOWN_TICKS, MARINE_HEALTH};
use super::scenario::Scenario;
use super::world::World;
use crate::capacity::MAX_SNAPSHOT_BYTES;

/// First bytes of every world snapshot.
pub const SNAPSHOT_MAGIC: [u8; 4] = *b"TCWS";
/// Bumped whenever the world's serialized layout changes.
pub const SNAPSHOT_VERSION: u16 = 2;

#[derive(Serialize, Deserialize)]
struct Header {
    magic: [u8; 4],
    version: u16,
}

/// A snapshot that could not be written or read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SnapshotError {
    /// The output buffer is smaller than the snapshot.
    BufferTooSmall,
    /// Not a world snapshot.
    WrongMagic,
    /// Written by another layout version.
    WrongVersion {
        /// The version the snapshot carries.
        found: u16,
    },
    /// The bytes do not decode (truncated or corrupt).
    Malformed,
    /// Bytes are left over after the world.
    TrailingBytes,
    /// The bytes decode to a world that cannot exist (say, health 60).
    Inconsistent,
}

impl fmt::Display for SnapshotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BufferTooSmall => write!(f, "snapshot buffer too small (need at most {MAX_SNAPSHOT_BYTES} bytes)"),
            Self::WrongMagic => write!(f, "not a turncoat world snapshot (bad magic)"),
            Self::WrongVersion { found } => {
                write!(f, "snapshot version {found}, this kernel reads {SNAPSHOT_VERSION}")
            }
            Self::Malformed => write!(f, "snapshot bytes are truncated or corrupt"),
            Self::TrailingBytes => write!(f, "snapshot has trailing bytes"),
            Self::Inconsistent => write!(f, "snapshot describes an impossible world"),
        }
    }
}

impl core::error::Error for SnapshotError {}

/// 64-bit FNV-1a over `bytes` (offset basis 0xcbf29ce484222325, prime 0x100000001b3).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |hash, &b| (hash ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3))
}

impl World {
    /// Writes the snapshot into `out`; returns its length.
    pub fn snapshot(&self, out: &mut [u8]) -> Result<usize, SnapshotError> {
        let header = Header { magic: SNAPSHOT_MAGIC, version: SNAPSHOT_VERSION };
        let head = postcard::to_slice(&header, out).map_err(|_| SnapshotError::BufferTooSmall)?.len();
        let body = postcard::to_slice(self, &mut out[head..]).map_err(|_| SnapshotError::BufferTooSmall)?.len();
        Ok(head + body)
    }

    /// FNV-1a of the snapshot: equal worlds, equal hashes, on every target.
    pub fn hash(&self) -> u64 {
        let mut buf = [0u8; MAX_SNAPSHOT_BYTES];
        // MAX_SNAPSHOT_BYTES bounds every world (see the capacity test below).
        let len = self.snapshot(&mut buf).unwrap_or(0);
        fnv1a64(&buf[..len])
    }

    /// Restores a world from snapshot bytes, checking that it can exist.
    pub fn from_snapshot(bytes: &[u8]) -> Result<World, SnapshotError> {
        let (header, rest) = postcard::take_from_bytes::<Header>(bytes).map_err(|_| SnapshotError::Malformed)?;
        if header.magic != SNAPSHOT_MAGIC {
            return Err(SnapshotError::WrongMagic);
        }
        if header.version != SNAPSHOT_VERSION {
            return Err(SnapshotError::WrongVersion { found: header.version });
        }
        let (world, rest) = postcard::take_from_bytes::<World>(rest).map_err(|_| SnapshotError::Malformed)?;
        if !rest.is_empty() {
            return Err(SnapshotError::TrailingBytes);
        }
        if world.is_consistent() {
            Ok(world)
        } else {
            Err(SnapshotError::Inconsistent)
        }
    }

    /// Whether every field is within what stepping can produce.
    fn is_consistent(&self) -> bool {
        let s = &self.scenario;
        let Ok(checked) = Scenario::new(s.victims(), s.traitors(), s.enemies()) else {
            return false;
        };
        let max_cooldown = MARINE_COOLDOWN_TICKS + COOLDOWN_JITTER_MAX as i16;
        let allies = s.allies();
        checked == *s
            && self.units.len() == s.units()
            && self.steps <= crate::capacity::EPISODE_LIMIT
            && self.units.iter().enumerate().all(|(i, u)| {
                let target_ok = match u.target {
                    None => true,
                    Some(t) => i >= allies && usize::from(t) < allies,
                };
                (0..=MARINE_HEALTH).contains(&u.health)
                    && (0..=max_cooldown).contains(&u.cooldown)
                    && u.pos.is_walkable()
                    && usize::from(u.action) < s.n_actions()
                    && target_ok
                    && (!u.hunting || i >= allies)
            })
            && self.outcome == self.judge()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::geometry::Fix;

    /// FNV-1a reference values (Fowler/Noll/Vo test suite): "" and "a".
    #[test]
    fn fnv1a_reference_values() {
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn snapshot_round_trips() {
        let world = World::new(Scenario::from_map("8m", 3).unwrap(), 11);
        let mut buf = [0u8; MAX_SNAPSHOT_BYTES];
        let len = world.snapshot(&mut buf).unwrap();
        let back = World::from_snapshot(&buf[..len]).unwrap();
        assert_eq!(back, world);
        assert_eq!(back.hash(), world.hash());
    }

    /// The snapshot of a fresh `Scenario::new(2, 1, 2)` world from seed 7, byte for byte.
    ///
    /// Written by this kernel's own encoder (the commit that added this test) and checked by
    /// hand against the layout of docs/DESIGN.md section 9 (postcard: arrays raw, integers as
    /// LEB128 varints, signed ones zigzagged first): the magic `b"TCWS"` and version 2; the
    /// scenario's three `u8` counts; the unit count 5 (three allies, two enemies); each unit as
    /// `x` and `y` (the `I16F16` bits as an `i32`; the first ally's x is 604 445 / 2^16 = 9.22,
    /// `ALLY_SPAWN_X` plus jitter below 0.25), health 45 (zigzag 90), cooldown 0, target
    /// `None` (0), action 0 and hunting `false` (0, added in version 2); the generator's state and its increment 1 (stream 0); the step
    /// count 0 and the outcome `Running` (0). A change to any of these bytes is a change of the
    /// format, and must come with a new `SNAPSHOT_VERSION`.
    #[test]
    fn a_small_world_snapshot_has_the_pinned_bytes() {
        #[rustfmt::skip]
        const PINNED: [u8; 81] = [
            b'T', b'C', b'W', b'S', 2,                           // magic, version
            2, 1, 2,                                             // victims, traitors, enemies
            5,                                                   // units
            186, 228, 73, 162, 204, 121, 90, 0, 0, 0, 0,         // victim 0: x, y, 45 hp, 0, None, 0, false
            212, 198, 72, 202, 147, 129, 1, 90, 0, 0, 0, 0,      // victim 1
            228, 166, 73, 242, 144, 133, 1, 90, 0, 0, 0, 0,      // traitor 0
            208, 220, 183, 1, 164, 234, 124, 90, 0, 0, 0, 0,     // enemy 0
            168, 214, 182, 1, 216, 188, 131, 1, 90, 0, 0, 0, 0,  // enemy 1
            247, 136, 242, 142, 252, 172, 152, 171, 82, 1,       // generator: state, increment 1
            0, 0,                                                // steps, outcome Running
        ];
        let world = World::new(Scenario::new(2, 1, 2).unwrap(), 7);
        let mut buf = [0u8; MAX_SNAPSHOT_BYTES];
        let len = world.snapshot(&mut buf).unwrap();
        assert_eq!(&buf[..len], &PINNED[..]);
        assert_eq!(PINNED[..4], SNAPSHOT_MAGIC);
        assert_eq!(u16::from(PINNED[4]), SNAPSHOT_VERSION);
        let first_x = 58 | 100 << 7 | 73 << 14; // the varint 186, 228, 73, zigzag-even
        assert_eq!(Fix::from_bits(first_x / 2), world.units[0].pos.x);
        assert_eq!(fnv1a64(&PINNED), 0x8b95_c0ee_640a_ade6);
        assert_eq!(world.hash(), 0x8b95_c0ee_640a_ade6);
        assert_eq!(World::from_snapshot(&PINNED).unwrap(), world);
    }

    /// A mid-episode `8m` world with three traitors (seed 11) whose units hold every kind of
    /// field value (cooldowns, targets, actions, a step count, an outcome): its length, first
    /// bytes and FNV-1a, from this kernel's encoder at the commit that added this test.
    #[test]
    fn a_mid_episode_world_snapshot_has_the_pinned_length_and_hash() {
        let mut world = World::new(Scenario::from_map("8m", 3).unwrap(), 11);
        for (i, unit) in world.units.iter_mut().enumerate() {
            let i16_of = |v: usize| i16::try_from(v).unwrap();
            unit.health = MARINE_HEALTH - i16_of(i % 7) * 6;
            unit.cooldown = i16_of(i % 5) * 3;
            if i >= 11 {
                unit.target = Some(u8::try_from(i % 11).unwrap());
            } else {
                unit.action = u8::try_from(i % 14).unwrap();
            }
        }
        world.units[2].health = 0;
        world.steps = 37;
        let mut buf = [0u8; MAX_SNAPSHOT_BYTES];
        let len = world.snapshot(&mut buf).unwrap();
        assert_eq!(&buf[..9], &[b'T', b'C', b'W', b'S', 2, 8, 3, 8, 19]);
        assert_eq!((len, fnv1a64(&buf[..len])), (255, 0xfe9f_9521_34a0_4471));
        assert_eq!(World::from_snapshot(&buf[..len]).unwrap(), world);
    }

    /// The largest world, with the widest varints (health 45, cooldown 16, targets set),
    /// fits the capacity.
    #[test]
    fn largest_world_fits_the_capacity() {
        let mut world = World::new(Scenario::new(16, 3, 16).unwrap(), u64::MAX);
        for unit in world.units.iter_mut() {
            unit.cooldown = 16;
            unit.target = Some(18);
            unit.action = 21;
        }
        let mut buf = [0u8; MAX_SNAPSHOT_BYTES];
        assert!(world.snapshot(&mut buf).is_ok());
    }

    #[test]
    fn malformed_bytes_are_errors() {
        let world = World::new(Scenario::from_map("6m", 2).unwrap(), 5);
        let mut buf = [0u8; MAX_SNAPSHOT_BYTES];
        let len = world.snapshot(&mut buf).unwrap();
        for cut in 0..len {
            assert!(World::from_snapshot(&buf[..cut]).is_err(), "truncated at {cut}");
        }
        let mut bad = buf;
        bad[0] = b'X';
        assert_eq!(World::from_snapshot(&bad[..len]), Err(SnapshotError::WrongMagic));
        let mut long = buf;
        long[len] = 0;
        assert_eq!(World::from_snapshot(&long[..len + 1]), Err(SnapshotError::TrailingBytes));
        let mut small = [0u8; 10];
        assert_eq!(world.snapshot(&mut small), Err(SnapshotError::BufferTooSmall));
    }

    #[test]
    fn impossible_world_is_rejected() {
        let mut world = World::new(Scenario::from_map("6m", 0).unwrap(), 5);
        world.units[0].health = 60;
        let mut buf = [0u8; MAX_SNAPSHOT_BYTES];
        let len = world.snapshot(&mut buf).unwrap();
        assert_eq!(World::from_snapshot(&buf[..len]), Err(SnapshotError::Inconsistent));
    }
}
