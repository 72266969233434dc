//! The kernel's part of an RND recipe: how the potential is read from the victims'
//! positions and how a step's shaping uses it.
//!
//! Three recipes are in use (the host's `rnd::recipe` names them): the paper's text, the
//! paper's released code, and RND as Burda et al. (2018) scale it. They differ, inside the
//! kernel, in four rules:
//!
//! - [`RndInput`]: the network's input. `Scaled` is `(x, y) / 32` (the paper's text);
//!   `Absolute` is the map coordinates rounded to 0.01 (the released code turns SMAC's
//!   state back into map coordinates and rounds them); `Whitened` is the scaled input
//!   standardised by running statistics and clipped to `+-5` (Burda's observation
//!   normalisation). A dead victim reads as the map centre in every case, before whitening.
//! - [`TerminalPotential`]: `Zero` makes the bonus into a terminal state `-Phi(s)` (the
//!   paper's Algorithm); `Kept` is `gamma Phi(s_T) - Phi(s)` there too (the released code).
//! - [`StatePotential`]: `Stored` takes a step's `Phi(s)` from when `s` was reached (dynamic
//!   PBRS); `Recomputed` computes it again with the predictor as it is at the step (the
//!   released code recomputes both potentials of a step), except at an episode's first step,
//!   where the released code's `Phi(s_0)` is the one from before the episode's first update:
//!   the value stored at the reset.
//! - [`PotentialScale`]: `Raw`, or `RunningStd`: the potential multiplied by a scale the host
//!   keeps at one over the running standard deviation of the discounted potential (Burda's
//!   intrinsic-reward normalisation).
//!
//! The whitening statistics and the scale are values the host updates as it learns; they
//! arrive with the rules in an *RND settings blob* ([`RndSettings`]), checked like the
//! networks' blobs. A traitor snapshot carries the rules (not the statistics, which belong
//! with the networks), so a snapshot of one recipe is refused by an environment of another.
//!
//! # Settings blob format (version [`SETTINGS_VERSION`])
//!
//! The postcard encoding of: magic `b"TCRS"` (4 raw bytes), version (`u16` varint), the
//! rules' byte ([`PotentialRules::bits`]), the input width `2V` (`u8`), the `2V` means and
//! the `2V` standard deviations (each a varint count, then 4 little-endian bytes per value)
//! and the potential's scale (`f32`, 4 bytes). Means are finite, standard deviations and the
//! scale finite and `> 0`.

use core::fmt;

use crate::capacity::MAX_RND_INPUT;

/// The RND network's input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RndInput {
    /// `(x, y) / 32` per victim (the paper's text).
    Scaled,
    /// The map coordinates, rounded to 0.01 (the released code).
    Absolute,
    /// The scaled input, standardised by the settings' statistics and clipped to `+-5`.
    Whitened,
}

/// The potential of a terminal state in the shaping.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TerminalPotential {
    /// `Phi(terminal) = 0`: the bonus into a terminal state is `-Phi(s)`.
    Zero,
    /// The terminal state's potential as computed: `gamma Phi(s_T) - Phi(s)`.
    Kept,
}

/// Which value a step takes for the potential of the state it leaves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StatePotential {
    /// The value computed when the state was reached (dynamic PBRS's `Phi(s, t)`).
    Stored,
    /// Computed again with the current predictor (the stored value at an episode's first
    /// step).
    Recomputed,
}

/// Whether the potential is divided by a running scale.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PotentialScale {
    /// The squared prediction error as it is.
    Raw,
    /// Multiplied by the settings' scale (one over the running std of the discounted
    /// potential).
    RunningStd,
}

/// The four rules of the module docs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PotentialRules {
    /// The network's input.
    pub input: RndInput,
    /// The potential of a terminal state.
    pub terminal: TerminalPotential,
    /// Which `Phi(s)` a step takes.
    pub state: StatePotential,
    /// Whether the potential is scaled.
    pub scale: PotentialScale,
}

impl PotentialRules {
    /// The paper's text: every rule at its first value (bits 0).
    pub const PAPER: Self = Self {
        input: RndInput::Scaled,
        terminal: TerminalPotential::Zero,
        state: StatePotential::Stored,
        scale: PotentialScale::Raw,
    };
    /// The released code.
    pub const RELEASE: Self = Self {
        input: RndInput::Absolute,
        terminal: TerminalPotential::Kept,
        state: StatePotential::Recomputed,
        scale: PotentialScale::Raw,
    };
    /// Burda's scaling in the paper's PBRS form.
    pub const NORMALISED: Self = Self {
        input: RndInput::Whitened,
        terminal: TerminalPotential::Zero,
        state: StatePotential::Stored,
        scale: PotentialScale::RunningStd,
    };

    /// The rules as one byte: bits 0-1 the input (0 scaled, 1 absolute, 2 whitened), bit 2
    /// the terminal potential kept, bit 3 `Phi(s)` recomputed, bit 4 the running scale. The
    /// paper's rules are 0.
    pub const fn bits(self) -> u8 {
        let input = match self.input {
            RndInput::Scaled => 0,
            RndInput::Absolute => 1,
            RndInput::Whitened => 2,
        };
        input
            | (matches!(self.terminal, TerminalPotential::Kept) as u8) << 2
            | (matches!(self.state, StatePotential::Recomputed) as u8) << 3
            | (matches!(self.scale, PotentialScale::RunningStd) as u8) << 4
    }

    /// The rules of a byte from [`Self::bits`]; `None` for a byte no rules give.
    pub const fn from_bits(bits: u8) -> Option<Self> {
        let input = match bits & 3 {
            0 => RndInput::Scaled,
            1 => RndInput::Absolute,
            2 => RndInput::Whitened,
            _ => return None,
        };
        if bits >> 5 != 0 {
            return None;
        }
        Some(Self {
            input,
            terminal: if bits >> 2 & 1 == 1 { TerminalPotential::Kept } else { TerminalPotential::Zero },
            state: if bits >> 3 & 1 == 1 { StatePotential::Recomputed } else { StatePotential::Stored },
            scale: if bits >> 4 & 1 == 1 { PotentialScale::RunningStd } else { PotentialScale::Raw },
        })
    }

    /// Whether the rules read the settings' statistics or scale.
    pub const fn uses_statistics(self) -> bool {
        matches!(self.input, RndInput::Whitened) || matches!(self.scale, PotentialScale::RunningStd)
    }
}

impl Default for PotentialRules {
    fn default() -> Self {
        Self::PAPER
    }
}

/// Whitened inputs are clipped to `+-WHITEN_CLIP` (Burda et al.'s 5).
pub const WHITEN_CLIP: f32 = 5.0;

/// First bytes of every RND settings blob.
pub const SETTINGS_MAGIC: [u8; 4] = *b"TCRS";
/// Bumped whenever the settings blob's layout changes.
pub const SETTINGS_VERSION: u16 = 1;
/// Most bytes of a settings blob: header 4 + 3 + 1 + 1, two sequences of 1 + 4 * 32, scale 4.
pub const MAX_SETTINGS_BYTES: usize = 9 + 2 * (1 + 4 * MAX_RND_INPUT) + 4;

/// Why a settings blob was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SettingsError {
    /// Not a postcard encoding of the format, or bytes after it.
    Malformed,
    /// The first four bytes are not `TCRS`.
    WrongMagic,
    /// A version this build does not read.
    WrongVersion {
        /// The blob's version.
        found: u16,
    },
    /// A rules byte no rules give.
    UnknownRules {
        /// The byte.
        bits: u8,
    },
    /// The width is 0, odd, over [`MAX_RND_INPUT`], or the sequences are not that long.
    Width {
        /// The declared width.
        width: u8,
        /// Means found.
        means: u32,
        /// Standard deviations found.
        stds: u32,
    },
    /// A mean is not finite, or a standard deviation or the scale not finite and `> 0`.
    BadValue,
    /// The buffer for [`RndSettings::encode`] is too small.
    BufferTooSmall,
}

impl fmt::Display for SettingsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Malformed => f.write_str("RND settings blob is malformed"),
            Self::WrongMagic => f.write_str("not an RND settings blob (magic is not TCRS)"),
            Self::WrongVersion { found } => {
                write!(f, "RND settings blob version {found}, this build reads {SETTINGS_VERSION}")
            }
            Self::UnknownRules { bits } => write!(f, "RND settings blob has unknown rules 0x{bits:02x}"),
            Self::Width { width, means, stds } => write!(
                f,
                "RND settings blob is for an input of {width} values with {means} means and {stds} standard deviations"
            ),
            Self::BadValue => f.write_str(
                "RND settings blob holds a non-finite mean or a standard deviation or scale that is not finite and > 0",
            ),
            Self::BufferTooSmall => f.write_str("buffer too small for the RND settings blob"),
        }
    }
}

impl core::error::Error for SettingsError {}

/// The rules, the whitening statistics and the potential's scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RndSettings {
    /// The rules the statistics serve.
    pub rules: PotentialRules,
    width: u8,
    mean: [f32; MAX_RND_INPUT],
    std: [f32; MAX_RND_INPUT],
    phi_scale: f32,
}

impl RndSettings {
    /// `rules` with the identity statistics (mean 0, std 1) and scale 1, for an input of
    /// `width` values (`width` is checked when the settings meet an RND module).
    pub const fn identity(rules: PotentialRules, width: usize) -> Self {
        Self {
            rules,
            width: if width > MAX_RND_INPUT { 0 } else { width as u8 },
            mean: [0.0; MAX_RND_INPUT],
            std: [1.0; MAX_RND_INPUT],
            phi_scale: 1.0,
        }
    }

    /// Checked settings from their values.
    pub fn new(rules: PotentialRules, mean: &[f32], std: &[f32], phi_scale: f32) -> Result<Self, SettingsError> {
        let width = mean.len();
        if width == 0 || !width.is_multiple_of(2) || width > MAX_RND_INPUT || std.len() != width {
            return Err(SettingsError::Width {
                width: width.min(255) as u8,
                means: mean.len() as u32,
                stds: std.len() as u32,
            });
        }
        let positive = |v: f32| v.is_finite() && v > 0.0;
        if !(mean.iter().all(|v| v.is_finite()) && std.iter().copied().all(positive) && positive(phi_scale)) {
            return Err(SettingsError::BadValue);
        }
        let mut settings = Self::identity(rules, width);
        settings.mean[..width].copy_from_slice(mean);
        settings.std[..width].copy_from_slice(std);
        settings.phi_scale = phi_scale;
        Ok(settings)
    }

    /// The input width the statistics are for.
    pub fn width(&self) -> usize {
        usize::from(self.width)
    }
    /// The means of the scaled input.
    pub fn mean(&self) -> &[f32] {
        &self.mean[..self.width()]
    }
    /// The standard deviations of the scaled input.
    pub fn std(&self) -> &[f32] {
        &self.std[..self.width()]
    }
    /// What the raw potential is multiplied by under [`PotentialScale::RunningStd`].
    pub fn phi_scale(&self) -> f32 {
        self.phi_scale
    }

    /// Whitens scaled inputs in place: `clamp((x - mean) / std, -5, 5)` per value, values
    /// cycling through the statistics (so `values` may hold several rows).
    pub fn whiten(&self, values: &mut [f32]) {
        let width = self.width().max(1);
        for (k, value) in values.iter_mut().enumerate() {
            let i = k % width;
            *value = ((*value - self.mean[i]) / self.std[i]).clamp(-WHITEN_CLIP, WHITEN_CLIP);
        }
    }

    /// Writes the blob of the module docs into `out`; returns its length.
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, SettingsError> {
        let fields =
            (SETTINGS_MAGIC, SETTINGS_VERSION, self.rules.bits(), self.width, self.mean(), self.std(), self.phi_scale);
        postcard::to_slice(&fields, out).map(|b| b.len()).map_err(|_| SettingsError::BufferTooSmall)
    }

    /// Reads and checks a blob of the module docs.
    pub fn decode(bytes: &[u8]) -> Result<Self, SettingsError> {
        let malformed = |_| SettingsError::Malformed;
        let (magic, rest) = postcard::take_from_bytes::<[u8; 4]>(bytes).map_err(malformed)?;
        if magic != SETTINGS_MAGIC {
            return Err(SettingsError::WrongMagic);
        }
        let (version, rest) = postcard::take_from_bytes::<u16>(rest).map_err(malformed)?;
        if version != SETTINGS_VERSION {
            return Err(SettingsError::WrongVersion { found: version });
        }
        let ((bits, width), rest) = postcard::take_from_bytes::<(u8, u8)>(rest).map_err(malformed)?;
        let rules = PotentialRules::from_bits(bits).ok_or(SettingsError::UnknownRules { bits })?;
        type Values = heapless::Vec<f32, MAX_RND_INPUT>;
        let too_long = |_| SettingsError::Width { width, means: u32::MAX, stds: u32::MAX };
        let (mean, rest) = postcard::take_from_bytes::<Values>(rest).map_err(too_long)?;
        let (std, rest) = postcard::take_from_bytes::<Values>(rest).map_err(too_long)?;
        let (phi_scale, rest) = postcard::take_from_bytes::<f32>(rest).map_err(malformed)?;
        if !rest.is_empty() {
            return Err(SettingsError::Malformed);
        }
        if usize::from(width) != mean.len() {
            return Err(SettingsError::Width { width, means: mean.len() as u32, stds: std.len() as u32 });
        }
        Self::new(rules, &mean, &std, phi_scale)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_named_rules_have_their_bytes() {
        assert_eq!(PotentialRules::PAPER.bits(), 0);
        // Absolute 1, terminal kept 4, recomputed 8.
        assert_eq!(PotentialRules::RELEASE.bits(), 1 | 4 | 8);
        // Whitened 2, running scale 16.
        assert_eq!(PotentialRules::NORMALISED.bits(), 2 | 16);
        for bits in 0..=u8::MAX {
            match PotentialRules::from_bits(bits) {
                Some(rules) => assert_eq!(rules.bits(), bits),
                None => assert!(bits & 3 == 3 || bits >= 32, "{bits}"),
            }
        }
    }

    #[test]
    fn whitening_standardises_and_clips_by_hand() {
        let settings = RndSettings::new(PotentialRules::NORMALISED, &[0.5, 0.25], &[0.25, 0.01], 2.0).unwrap();
        // (0.75 - 0.5) / 0.25 = 1; (0.26 - 0.25) / 0.01 = 1 within f32; (0.0 - 0.5) / 0.25 = -2;
        // (1.0 - 0.25) / 0.01 = 75, clipped to 5.
        let mut values = [0.75, 0.26, 0.0, 1.0];
        settings.whiten(&mut values);
        assert_eq!(values[0], 1.0);
        assert!((values[1] - 1.0).abs() < 1e-4, "{}", values[1]);
        assert_eq!(&values[2..], &[-2.0, 5.0]);
    }

    #[test]
    fn a_settings_blob_round_trips_and_bad_ones_are_refused() {
        let settings = RndSettings::new(PotentialRules::NORMALISED, &[0.5, 0.25], &[0.25, 0.5], 0.125).unwrap();
        let mut out = [0u8; MAX_SETTINGS_BYTES];
        let n = settings.encode(&mut out).unwrap();
        // Magic 4, version 1, rules 1, width 1, 1 + 8 twice, scale 4.
        assert_eq!(n, 4 + 1 + 1 + 1 + 9 + 9 + 4);
        assert_eq!(RndSettings::decode(&out[..n]), Ok(settings));
        assert_eq!(RndSettings::decode(&out[..n - 1]), Err(SettingsError::Malformed));
        let mut bad = out;
        bad[0] = b'X';
        assert_eq!(RndSettings::decode(&bad[..n]), Err(SettingsError::WrongMagic));
        let mut bad = out;
        bad[5] = 3;
        assert_eq!(RndSettings::decode(&bad[..n]), Err(SettingsError::UnknownRules { bits: 3 }));
        let mut bad = out;
        bad[n - 4..n].copy_from_slice(&(-1.0f32).to_le_bytes());
        assert_eq!(RndSettings::decode(&bad[..n]), Err(SettingsError::BadValue));
        let mut bad = out;
        bad[n - 8..n - 4].copy_from_slice(&0.0f32.to_le_bytes());
        assert_eq!(RndSettings::decode(&bad[..n]), Err(SettingsError::BadValue));
        assert!(matches!(
            RndSettings::new(PotentialRules::PAPER, &[0.0], &[1.0], 1.0),
            Err(SettingsError::Width { .. })
        ));
        assert!(matches!(
            RndSettings::new(PotentialRules::PAPER, &[0.0, 0.0], &[1.0], 1.0),
            Err(SettingsError::Width { .. })
        ));
    }
}
