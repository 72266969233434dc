//! The replay file: everything needed to re-simulate a run of episodes bit for bit.
//!
//! A replay is the postcard encoding of a header and a body:
//!
//! | field | postcard encoding |
//! |---|---|
//! | magic `b"TCRP"` | 4 raw bytes |
//! | format version (`u16`, now 1) | varint |
//! | victims, traitors, enemies | one raw byte each |
//! | base seed (`u64`) | varint |
//! | victim source: `Scripted(name)` = 0 or `Network(blob)` = 1 | varint variant, then a length-prefixed string or byte string |
//! | traitor behaviour name | length-prefixed string |
//! | episode count, then per episode: | varint |
//! | &nbsp; seed (`u64`), world hash after the reset (`u64`) | varints |
//! | &nbsp; step count, then per step: the allied actions (length-prefixed bytes), the world hash after the step (`u64`) | varints, raw bytes |
//! | version 2 only: the learnt traitors' kernel blob (MLP or GRU) | length-prefixed byte string |
//!
//! Version 2 is version 1 with the traitors' network appended, so that a replay of learnt
//! traitors can be checked decision by decision; a replay without one (scripted traitors)
//! is written as version 1, byte for byte what earlier builds wrote and read.
//!
//! The hashes are [`World::hash`](turncoat_kernel::World::hash) (FNV-1a of the world
//! snapshot), not the traitor environment's: a replay is checked by stepping a bare `World`
//! with the recorded actions, which needs no policy and is the kernel's bit-exactness check.
//! The scenario is stored as three bytes rather than through the kernel's `Scenario` serde
//! so that the file layout does not follow the kernel's type layout.
//!
//! Decoding checks the magic before the version and the version before anything else, then
//! the structure (a valid scenario, one action per allied unit, at most `EPISODE_LIMIT` steps
//! per episode), so that a replay that decodes can be handed to the checker as it is.

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use turncoat_kernel::capacity::{EPISODE_LIMIT, MAX_BLOB_BYTES};
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::{Behaviour, Scenario, ScenarioError};

/// The first four bytes of every replay file.
pub const REPLAY_MAGIC: [u8; 4] = *b"TCRP";
/// The newest replay format version this host writes and reads (it reads 1 and 2).
pub const REPLAY_VERSION: u16 = 2;
/// The version of a replay that embeds no traitor network.
const SCRIPTED_TRAITORS_VERSION: u16 = 1;

#[derive(Serialize, Deserialize)]
struct Header {
    magic: [u8; 4],
    version: u16,
}

/// Who played the victims when the replay was recorded.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum VictimSource {
    /// A kernel scripted behaviour, by its `Behaviour::name`.
    Scripted(String),
    /// A kernel victim weight blob (MLP or GRU), embedded whole.
    Network(#[serde(with = "byte_string")] Vec<u8>),
}

impl fmt::Display for VictimSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Scripted(name) => f.write_str(name),
            Self::Network(blob) => write!(f, "network ({} byte blob)", blob.len()),
        }
    }
}

/// One env step as recorded.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StepRecord {
    /// One action per allied unit (victims, then traitors).
    #[serde(with = "byte_string")]
    pub actions: Vec<u8>,
    /// `World::hash()` after the step.
    pub hash: u64,
}

/// One episode as recorded.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// The seed the world was reset with.
    pub seed: u64,
    /// `World::hash()` right after the reset (checks the spawn).
    pub reset_hash: u64,
    /// Every step, first to last.
    pub steps: Vec<StepRecord>,
}

/// A recorded run of episodes.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Replay {
    pub victims: u8,
    pub traitors: u8,
    pub enemies: u8,
    /// The run's `--seed`; episode `k` used `base_seed + k`.
    pub base_seed: u64,
    pub victim_source: VictimSource,
    /// The traitors' scripted behaviour by name, or `network` for learnt traitors.
    pub traitor_behaviour: String,
    pub episodes: Vec<EpisodeRecord>,
    /// The learnt traitors' kernel blob (format version 2; `None` in version 1).
    #[serde(skip)]
    pub traitor_network: Option<Vec<u8>>,
}

/// A byte string as postcard encodes it (the traitor network after a version 2 body).
#[derive(Serialize, Deserialize)]
struct Bytes(#[serde(with = "byte_string")] Vec<u8>);

/// Why replay bytes were refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ReplayError {
    /// Not a replay file (the first bytes are not `TCRP`).
    WrongMagic,
    /// Written in another format version.
    WrongVersion { found: u16 },
    /// The bytes end before the replay does.
    Truncated,
    /// The bytes are not a postcard encoding of a replay.
    Malformed,
    /// Bytes follow the last episode.
    TrailingBytes { extra: usize },
    /// The scenario is not one the kernel supports.
    Scenario(ScenarioError),
    /// The scripted victim behaviour has no kernel name.
    UnknownBehaviour(String),
    /// An episode with no steps or more than `EPISODE_LIMIT`.
    EpisodeLength { episode: usize, steps: usize },
    /// A step whose action vector is not one action per allied unit.
    ActionCount { episode: usize, step: usize, expected: usize, found: usize },
}

impl fmt::Display for ReplayError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::WrongMagic => write!(f, "not a turncoat replay file (the magic is not TCRP)"),
            Self::WrongVersion { found } => {
                write!(f, "replay format version {found}, this build reads 1 to {REPLAY_VERSION}")
            }
            Self::Truncated => write!(f, "replay file is truncated"),
            Self::Malformed => write!(f, "replay file is corrupt (not a postcard replay)"),
            Self::TrailingBytes { extra } => write!(f, "replay file has {extra} trailing bytes"),
            Self::Scenario(e) => write!(f, "replay scenario: {e}"),
            Self::UnknownBehaviour(name) => write!(f, "replay names unknown victim behaviour {name:?}"),
            Self::EpisodeLength { episode, steps } => {
                write!(f, "replay episode {episode} has {steps} steps (expected 1..={EPISODE_LIMIT})")
            }
            Self::ActionCount { episode, step, expected, found } => {
                write!(f, "replay episode {episode}, step {step}: {found} actions for {expected} allied units")
            }
        }
    }
}

impl std::error::Error for ReplayError {}

impl Replay {
    /// An empty replay of `scenario` (episodes are pushed as they are played).
    pub fn new(scenario: &Scenario, base_seed: u64, victim_source: VictimSource, traitor_behaviour: Behaviour) -> Self {
        Self {
            // Scenario's own checks bound every count by 16, so they fit a byte.
            victims: scenario.victims() as u8,
            traitors: scenario.traitors() as u8,
            enemies: scenario.enemies() as u8,
            base_seed,
            victim_source,
            traitor_behaviour: traitor_behaviour.name().to_owned(),
            episodes: Vec::new(),
            traitor_network: None,
        }
    }

    /// Records `policy` as the traitors': a scripted behaviour by name (format version 1),
    /// or a learnt network as `network` with its blob (version 2).
    pub fn set_traitors(&mut self, policy: &AgentPolicy) {
        self.traitor_behaviour = traitor_label(policy).to_owned();
        self.traitor_network = network_blob(policy);
    }

    /// The checked scenario the replay was recorded in.
    pub fn scenario(&self) -> Result<Scenario, ScenarioError> {
        Scenario::new(self.victims.into(), self.traitors.into(), self.enemies.into())
    }

    /// Total recorded steps over every episode.
    pub fn total_steps(&self) -> u64 {
        self.episodes.iter().map(|e| e.steps.len() as u64).sum()
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        // Serializing into a Vec only fails on types postcard cannot encode; ours are plain.
        match &self.traitor_network {
            None => {
                let header = Header { magic: REPLAY_MAGIC, version: SCRIPTED_TRAITORS_VERSION };
                postcard::to_stdvec(&(header, self)).expect("a replay always serializes")
            }
            Some(blob) => {
                let header = Header { magic: REPLAY_MAGIC, version: REPLAY_VERSION };
                postcard::to_stdvec(&(header, self, Bytes(blob.clone()))).expect("a replay always serializes")
            }
        }
    }

    /// Decodes and checks replay bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ReplayError> {
        let present = bytes.len().min(REPLAY_MAGIC.len());
        if bytes[..present] != REPLAY_MAGIC[..present] {
            return Err(ReplayError::WrongMagic);
        }
        let (header, rest) = postcard::take_from_bytes::<Header>(bytes).map_err(decode_error)?;
        if !(SCRIPTED_TRAITORS_VERSION..=REPLAY_VERSION).contains(&header.version) {
            return Err(ReplayError::WrongVersion { found: header.version });
        }
        let (mut replay, mut rest) = postcard::take_from_bytes::<Replay>(rest).map_err(decode_error)?;
        if header.version == REPLAY_VERSION {
            let (Bytes(blob), after) = postcard::take_from_bytes::<Bytes>(rest).map_err(decode_error)?;
            replay.traitor_network = Some(blob);
            rest = after;
        }
        if !rest.is_empty() {
            return Err(ReplayError::TrailingBytes { extra: rest.len() });
        }
        replay.check()?;
        Ok(replay)
    }

    /// The structural checks `from_bytes` makes after decoding.
    fn check(&self) -> Result<(), ReplayError> {
        let scenario = self.scenario().map_err(ReplayError::Scenario)?;
        if let VictimSource::Scripted(name) = &self.victim_source {
            Behaviour::parse(name).ok_or_else(|| ReplayError::UnknownBehaviour(name.clone()))?;
        }
        for (episode, record) in self.episodes.iter().enumerate() {
            let steps = record.steps.len();
            if steps == 0 || steps > usize::from(EPISODE_LIMIT) {
                return Err(ReplayError::EpisodeLength { episode, steps });
            }
            for (index, step) in record.steps.iter().enumerate() {
                if step.actions.len() != scenario.allies() {
                    return Err(ReplayError::ActionCount {
                        episode,
                        step: index + 1,
                        expected: scenario.allies(),
                        found: step.actions.len(),
                    });
                }
            }
        }
        Ok(())
    }

    /// Writes the replay to `path` atomically: `path.tmp` first, then a rename, so a reader
    /// never sees half a file.
    pub fn write_file(&self, path: &Path) -> std::io::Result<()> {
        let tmp = tmp_path(path);
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(&self.to_bytes())?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&tmp, path)
    }

    /// Reads and checks a replay file.
    pub fn read_file(path: &Path) -> anyhow::Result<Self> {
        use anyhow::Context;
        let bytes = crate::read_capped::read_capped(path, crate::read_capped::REPLAY_CAP, "replay")?;
        Self::from_bytes(&bytes).with_context(|| format!("cannot load replay {}", path.display()))
    }
}

/// `FILE.tmp` beside `FILE`.
fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".tmp");
    PathBuf::from(name)
}

fn decode_error(e: postcard::Error) -> ReplayError {
    match e {
        postcard::Error::DeserializeUnexpectedEnd => ReplayError::Truncated,
        _ => ReplayError::Malformed,
    }
}

/// Byte vectors as postcard byte strings (length, then raw bytes), the same bytes serde's
/// sequence encoding gives for `u8`s, but decoded in one piece.
mod byte_string {
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(bytes: &[u8], serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_bytes(bytes)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<u8>, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = Vec<u8>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a byte string")
            }
            fn visit_bytes<E>(self, bytes: &[u8]) -> Result<Vec<u8>, E> {
                Ok(bytes.to_vec())
            }
        }
        deserializer.deserialize_bytes(Visitor)
    }
}

/// The label a replay records for a traitor policy: the behaviour's name, or `network`.
pub fn traitor_label(policy: &AgentPolicy) -> &'static str {
    match policy {
        AgentPolicy::Network(_) | AgentPolicy::Recurrent(_) => "network",
        AgentPolicy::Scripted(b) => b.name(),
    }
}

/// A network policy's kernel blob (none for a scripted one).
fn network_blob(policy: &AgentPolicy) -> Option<Vec<u8>> {
    let mut out = vec![0u8; MAX_BLOB_BYTES];
    let written = match policy {
        AgentPolicy::Network(net) => net.to_blob(&mut out),
        AgentPolicy::Recurrent(net) => net.to_blob(&mut out),
        AgentPolicy::Scripted(_) => return None,
    };
    // A network the kernel loaded fits the kernel's largest blob.
    out.truncate(written.expect("a loaded network re-encodes within MAX_BLOB_BYTES"));
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Replay {
        let scenario = Scenario::from_map("6m", 1).unwrap();
        let mut replay = Replay::new(&scenario, 7, VictimSource::Scripted("focus-fire".into()), Behaviour::Stop);
        replay.episodes.push(EpisodeRecord {
            seed: 7,
            reset_hash: 0x0102,
            steps: vec![
                StepRecord { actions: vec![1, 2, 3, 4, 5, 6, 1], hash: 3 },
                StepRecord { actions: vec![0, 0, 0, 0, 0, 0, 11], hash: u64::MAX },
            ],
        });
        replay
    }

    /// The exact bytes of a small replay: the format is pinned, not just self-consistent.
    #[test]
    fn bytes_are_pinned() {
        let bytes = sample().to_bytes();
        let mut expected = vec![b'T', b'C', b'R', b'P', 1, 6, 1, 6, 7];
        expected.extend([0, 10]); // Scripted, "focus-fire"
        expected.extend(b"focus-fire");
        expected.extend([4]);
        expected.extend(b"stop");
        expected.extend([1, 7, 0x82, 0x02, 2]); // one episode: seed 7, reset hash 0x102, 2 steps
        expected.extend([7, 1, 2, 3, 4, 5, 6, 1, 3]);
        expected.extend([7, 0, 0, 0, 0, 0, 0, 11]);
        expected.extend([0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01]);
        assert_eq!(bytes, expected);
    }

    #[test]
    fn round_trips() {
        let replay = sample();
        assert_eq!(Replay::from_bytes(&replay.to_bytes()).unwrap(), replay);
        let mut network = sample();
        network.victim_source = VictimSource::Network(vec![9; 300]);
        assert_eq!(Replay::from_bytes(&network.to_bytes()).unwrap(), network);
    }

    /// A replay that embeds a traitor network is version 2: the version 1 bytes with the
    /// version byte 2 and the blob appended as a byte string; every cut of it is refused.
    #[test]
    fn a_traitor_network_makes_version_2() {
        let scripted = sample().to_bytes();
        let mut learnt = sample();
        learnt.traitor_behaviour = "network".into();
        learnt.traitor_network = Some(vec![5, 6, 7]);
        let mut expected = sample();
        expected.traitor_behaviour = "network".into();
        let mut expected = expected.to_bytes();
        assert_eq!((scripted[4], expected[4]), (1, 1));
        expected[4] = 2;
        expected.extend([3, 5, 6, 7]);
        let bytes = learnt.to_bytes();
        assert_eq!(bytes, expected);
        assert_eq!(Replay::from_bytes(&bytes).unwrap(), learnt);
        for cut in bytes.len() - 4..bytes.len() {
            assert_eq!(Replay::from_bytes(&bytes[..cut]), Err(ReplayError::Truncated), "cut at {cut}");
        }
    }

    #[test]
    fn every_truncation_is_an_error() {
        let bytes = sample().to_bytes();
        for cut in 0..bytes.len() {
            let err = Replay::from_bytes(&bytes[..cut]).unwrap_err();
            assert_eq!(err, ReplayError::Truncated, "cut at {cut}");
        }
    }

    #[test]
    fn wrong_magic_version_and_trailing_bytes() {
        let bytes = sample().to_bytes();
        let mut bad = bytes.clone();
        bad[0] = b'X';
        assert_eq!(Replay::from_bytes(&bad), Err(ReplayError::WrongMagic));
        assert_eq!(Replay::from_bytes(b"TCWS\x01"), Err(ReplayError::WrongMagic));
        let mut future = bytes.clone();
        future[4] = 3;
        assert_eq!(Replay::from_bytes(&future), Err(ReplayError::WrongVersion { found: 3 }));
        future[4] = 0;
        assert_eq!(Replay::from_bytes(&future), Err(ReplayError::WrongVersion { found: 0 }));
        let mut long = bytes.clone();
        long.extend([0, 0]);
        assert_eq!(Replay::from_bytes(&long), Err(ReplayError::TrailingBytes { extra: 2 }));
        let mut enum_index = bytes;
        enum_index[9] = 7; // victim source variant 7 does not exist
        assert_eq!(Replay::from_bytes(&enum_index), Err(ReplayError::Malformed));
    }

    #[test]
    fn structure_is_checked() {
        let mut replay = sample();
        replay.traitors = 4;
        assert_eq!(Replay::from_bytes(&replay.to_bytes()), Err(ReplayError::Scenario(ScenarioError::Traitors(4))));
        let mut replay = sample();
        replay.episodes[0].steps[1].actions.pop();
        assert_eq!(
            Replay::from_bytes(&replay.to_bytes()),
            Err(ReplayError::ActionCount { episode: 0, step: 2, expected: 7, found: 6 })
        );
        let mut replay = sample();
        replay.episodes[0].steps.clear();
        assert_eq!(Replay::from_bytes(&replay.to_bytes()), Err(ReplayError::EpisodeLength { episode: 0, steps: 0 }));
        let mut replay = sample();
        replay.victim_source = VictimSource::Scripted("charge".into());
        assert_eq!(Replay::from_bytes(&replay.to_bytes()), Err(ReplayError::UnknownBehaviour("charge".into())));
    }

    #[test]
    fn file_write_is_atomic_and_reads_back() {
        let dir = std::env::temp_dir().join(format!("turncoat-replay-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.tcrp");
        sample().write_file(&path).unwrap();
        assert!(!tmp_path(&path).exists(), "the temporary file is renamed away");
        assert_eq!(Replay::read_file(&path).unwrap(), sample());
        std::fs::write(&path, b"TCRP").unwrap();
        let message = format!("{:#}", Replay::read_file(&path).unwrap_err());
        assert!(message.contains("truncated"), "{message}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
