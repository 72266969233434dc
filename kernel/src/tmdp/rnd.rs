//! Random Network Distillation (Burda et al. 2018) as the CuDA2 potential.
//!
//! The paper measures how novel the victims' configuration is by how badly a trained
//! predictor imitates a fixed random target network on it:
//! `Phi(s) = || f_hat(s) - f(s) ||^2` over the 64-wide embedding. Both networks are trained
//! (the predictor) or drawn (the target) on the host and arrive here as weight blobs; the
//! predictor is refreshed from the host as it keeps learning during traitor training, and a
//! refresh that fails leaves the previous predictor in place so an episode never runs with a
//! half-loaded network.
//!
//! The input is two numbers per victim: by default (the paper's text) the position divided by
//! the map size (32); [`super::rnd_rules`] lists the other readings of a recipe (map
//! coordinates, whitened) and the scale the potential may take. A dead victim reads as the map
//! centre (16, 16), as DESIGN section 5 (`docs/DESIGN.md`) asks. The predictor must have the
//! target's layers: it imitates that network.

use core::fmt;

use super::rnd_rules::{PotentialRules, PotentialScale, RndInput, RndSettings, SettingsError};
use crate::capacity::{MAX_RND_INPUT, MAX_VICTIMS, RND_EMBEDDING, RND_MLP_PARAMS};
use crate::nn::blob::{self, BlobError, BlobView};
use crate::nn::mlp::{ForwardScratch, MlpError, RndMlp};
use crate::sim::consts;
use crate::sim::geometry::map_units;
use crate::sim::unit::Unit;

/// Side of the square map; positions are divided by it.
const MAP_SIZE: f32 = consts::whole_units(consts::MAP_SIZE);
/// Where a dead victim is placed in the input, per axis (the map centre).
const DEAD_VICTIM_COORDINATE: f32 = consts::whole_units(consts::MAP_CENTRE);

/// One victim as the RND input reads it: its position in map units, and whether it is
/// alive (a dead victim reads as the map centre, whatever its position).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VictimPosition {
    /// West to east, in map units.
    pub x: f32,
    /// South to north, in map units.
    pub y: f32,
    /// Whether the victim is alive.
    pub alive: bool,
}

impl VictimPosition {
    /// A placeholder for a slot no victim fills.
    pub const ABSENT: Self = Self { x: 0.0, y: 0.0, alive: false };

    /// The victim `unit`, its position converted exactly to map units.
    pub fn of(unit: &Unit) -> Self {
        Self { x: map_units(unit.pos.x), y: map_units(unit.pos.y), alive: unit.is_alive() }
    }
}

/// Which of the two RND networks an error is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RndNet {
    /// The fixed random network `f`.
    Target,
    /// The trained network `f_hat`.
    Predictor,
}

/// Why an RND module could not be built, refreshed or evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RndError {
    /// The victim count is 0 or more than [`MAX_VICTIMS`].
    VictimCount {
        /// The victim count given.
        found: u32,
    },
    /// A network's blob was refused.
    Blob {
        /// Which network.
        net: RndNet,
        /// The blob's error.
        error: BlobError,
    },
    /// A network does not map `2 * victims` inputs to [`RND_EMBEDDING`] outputs.
    WrongShape {
        /// Which network.
        net: RndNet,
        /// The network's input width.
        inputs: u16,
        /// The network's output width.
        outputs: u16,
    },
    /// The input is not `2 * victims` long.
    InputLength {
        /// `2 * victims`.
        expected: u32,
        /// The input length.
        found: u32,
    },
    /// The output buffer of [`rnd_input`] is too short.
    OutputTooSmall {
        /// `2 * victims`.
        needed: u32,
        /// The buffer length.
        found: u32,
    },
    /// A living victim's coordinate is NaN or infinite.
    NonFiniteCoordinate {
        /// The victim's index.
        victim: u8,
    },
    /// A forward pass failed (a non-finite input value).
    Forward(MlpError),
    /// The networks' outputs, or their squared difference summed, are not finite (a blob
    /// whose finite weights overflow, or a diverged predictor): no reward is built on it.
    NonFinitePotential,
    /// The predictor's layers are not the target's.
    PredictorLayers,
    /// Settings of other rules than the module's (another recipe's).
    RulesMismatch {
        /// The module's rules byte.
        module: u8,
        /// The settings' rules byte.
        settings: u8,
    },
    /// Settings for another input width than `2 * victims`.
    SettingsWidth {
        /// `2 * victims`.
        expected: u32,
        /// The settings' width.
        found: u32,
    },
    /// A settings blob was refused.
    Settings(SettingsError),
}

impl fmt::Display for RndError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::VictimCount { found } => {
                write!(f, "RND needs 1..={MAX_VICTIMS} victims, got {found}")
            }
            Self::Blob { net, error } => write!(f, "RND {net:?} blob refused: {error}"),
            Self::WrongShape { net, inputs, outputs } => {
                write!(f, "RND {net:?} maps {inputs} -> {outputs}, expected 2 * victims -> {RND_EMBEDDING}")
            }
            Self::InputLength { expected, found } => {
                write!(f, "RND input has {found} values, expected {expected}")
            }
            Self::OutputTooSmall { needed, found } => {
                write!(f, "RND input buffer holds {found} values, {needed} needed")
            }
            Self::NonFiniteCoordinate { victim } => {
                write!(f, "victim {victim}'s position is not finite")
            }
            Self::Forward(error) => write!(f, "RND forward pass failed: {error}"),
            Self::NonFinitePotential => write!(f, "RND potential is not finite (the networks' outputs overflow)"),
            Self::PredictorLayers => f.write_str("the RND predictor's layers are not the target's"),
            Self::RulesMismatch { module, settings } => write!(
                f,
                "RND settings of rules 0x{settings:02x} given to a module of rules 0x{module:02x} (another recipe's)"
            ),
            Self::SettingsWidth { expected, found } => {
                write!(f, "RND settings are for {found} input values, the module reads {expected}")
            }
            Self::Settings(error) => write!(f, "RND settings blob refused: {error}"),
        }
    }
}

/// A wrapping variant prints the wrapped error in its message and passes its source on, as
/// [`super::policy::PolicyError`] does.
impl core::error::Error for RndError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            Self::Blob { error, .. } => error.source(),
            Self::Forward(error) => error.source(),
            Self::Settings(error) => error.source(),
            _ => None,
        }
    }
}

/// The RND module: target, predictor, the victim count they were built for, and the
/// recipe's rules and statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct Rnd {
    target: RndMlp,
    predictor: RndMlp,
    victims: u8,
    settings: RndSettings,
}

impl Rnd {
    const UNLOADED: Self = Self {
        target: RndMlp::EMPTY,
        predictor: RndMlp::EMPTY,
        victims: 0,
        settings: RndSettings::identity(PotentialRules::PAPER, 0),
    };

    /// An RND module from the target's and the predictor's blobs, for `victims` victims, with
    /// the paper's rules.
    pub fn from_blobs(target: &[u8], predictor: &[u8], victims: usize) -> Result<Self, RndError> {
        let settings = RndSettings::identity(PotentialRules::PAPER, 2 * victims.min(MAX_VICTIMS));
        // Built in place: each network is over 100 KiB, and moving whole networks through
        // intermediate results (or one constructor's result through another) costs that much
        // stack per move.
        let mut built = Ok(Self::UNLOADED);
        if let Ok(rnd) = &mut built {
            rnd.load_with(target, predictor, settings, victims)?;
        }
        built
    }

    /// An RND module from the two blobs and a recipe's settings.
    pub fn with_settings(
        target: &[u8],
        predictor: &[u8],
        settings: RndSettings,
        victims: usize,
    ) -> Result<Self, RndError> {
        let mut built = Ok(Self::UNLOADED);
        if let Ok(rnd) = &mut built {
            rnd.load_with(target, predictor, settings, victims)?;
        }
        built
    }

    fn load_with(
        &mut self,
        target: &[u8],
        predictor: &[u8],
        settings: RndSettings,
        victims: usize,
    ) -> Result<(), RndError> {
        check_settings_width(&settings, check_victims(victims)?)?;
        self.reload(target, predictor, victims)?;
        self.settings = settings;
        Ok(())
    }

    /// The recipe's rules.
    pub fn rules(&self) -> PotentialRules {
        self.settings.rules
    }

    /// The rules, statistics and scale in use.
    pub fn settings(&self) -> &RndSettings {
        &self.settings
    }

    /// Replaces the statistics and the scale (the host keeps them running); settings of other
    /// rules or another width are refused and nothing changes.
    pub fn replace_settings(&mut self, settings: RndSettings) -> Result<(), RndError> {
        if settings.rules != self.settings.rules {
            return Err(RndError::RulesMismatch {
                module: self.settings.rules.bits(),
                settings: settings.rules.bits(),
            });
        }
        check_settings_width(&settings, self.victims)?;
        self.settings = settings;
        Ok(())
    }

    /// [`Self::replace_settings`] from a settings blob.
    pub fn replace_settings_blob(&mut self, blob: &[u8]) -> Result<(), RndError> {
        self.replace_settings(RndSettings::decode(blob).map_err(RndError::Settings)?)
    }

    /// Replaces both networks and the victim count in place; on error nothing changes.
    pub fn reload(&mut self, target: &[u8], predictor: &[u8], victims: usize) -> Result<(), RndError> {
        let victims = check_victims(victims)?;
        // Statistics are per input value: another victim count needs its own.
        let settings = if check_settings_width(&self.settings, victims).is_ok() {
            self.settings
        } else if self.settings.rules.uses_statistics() {
            return check_settings_width(&self.settings, victims);
        } else {
            RndSettings::identity(self.settings.rules, 2 * usize::from(victims))
        };
        let target_view = parse(target, RndNet::Target, victims)?;
        let predictor_view = parse(predictor, RndNet::Predictor, victims)?;
        // Capacity is the one check `parse` leaves to `load`; make it before writing either.
        for (view, net) in [(&target_view, RndNet::Target), (&predictor_view, RndNet::Predictor)] {
            if view.param_count() > RND_MLP_PARAMS {
                let error =
                    BlobError::CapacityExceeded { needed: view.param_count() as u32, capacity: RND_MLP_PARAMS as u32 };
                return Err(RndError::Blob { net, error });
            }
        }
        if target_view.mlp().map(|(_, l)| l) != predictor_view.mlp().map(|(_, l)| l) {
            return Err(RndError::PredictorLayers);
        }
        let blob_error = |net| move |error| RndError::Blob { net, error };
        self.target.load(&target_view).map_err(blob_error(RndNet::Target))?;
        self.predictor.load(&predictor_view).map_err(blob_error(RndNet::Predictor))?;
        self.victims = victims;
        self.settings = settings;
        Ok(())
    }

    /// Replaces the predictor by a new blob; on error the old predictor stays.
    pub fn replace_predictor(&mut self, blob: &[u8]) -> Result<(), RndError> {
        // Every check but capacity runs in `parse`, and `load` checks capacity before it
        // writes, so a refused blob never touches the predictor.
        let view = parse(blob, RndNet::Predictor, self.victims)?;
        if view.param_count() > RND_MLP_PARAMS {
            let error =
                BlobError::CapacityExceeded { needed: view.param_count() as u32, capacity: RND_MLP_PARAMS as u32 };
            return Err(RndError::Blob { net: RndNet::Predictor, error });
        }
        if view.mlp().map(|(_, l)| l).ok() != Some(self.target.layers()) {
            return Err(RndError::PredictorLayers);
        }
        self.predictor.load(&view).map_err(|error| RndError::Blob { net: RndNet::Predictor, error })
    }

    /// Replaces the predictor by a copy of `predictor`, a network of the target's layers (one
    /// environment's predictor after [`Self::replace_predictor`], shared with the others
    /// without parsing the blob again); on error the old predictor stays.
    pub fn set_predictor(&mut self, predictor: &RndMlp) -> Result<(), RndError> {
        if predictor.layers() != self.target.layers() || predictor.activation() != self.target.activation() {
            return Err(RndError::PredictorLayers);
        }
        self.predictor.copy_from(predictor);
        Ok(())
    }

    /// Number of victims the module reads.
    pub fn victims(&self) -> usize {
        usize::from(self.victims)
    }

    /// Length of the input: two values per victim.
    pub fn input_width(&self) -> usize {
        2 * self.victims()
    }

    /// The fixed random network.
    pub fn target(&self) -> &RndMlp {
        &self.target
    }

    /// The trained network.
    pub fn predictor(&self) -> &RndMlp {
        &self.predictor
    }

    /// `Phi = sum_k (f_hat(x)_k - f(x)_k)^2`, summed in output order, for an input from
    /// [`rnd_input`].
    pub fn potential(&self, input: &[f32]) -> Result<f32, RndError> {
        self.potential_with_scratch(&mut ForwardScratch::new(), input)
    }

    /// `potential` with caller-held scratch space for the forward passes.
    pub(crate) fn potential_with_scratch(&self, scratch: &mut ForwardScratch, input: &[f32]) -> Result<f32, RndError> {
        if input.len() != self.input_width() {
            return Err(RndError::InputLength {
                expected: self.input_width() as u32,
                found: u32::try_from(input.len()).unwrap_or(u32::MAX),
            });
        }
        let mut predicted = [0.0f32; RND_EMBEDDING];
        let mut target = [0.0f32; RND_EMBEDDING];
        self.predictor.forward_with_scratch(scratch, input, &mut predicted).map_err(RndError::Forward)?;
        self.target.forward_with_scratch(scratch, input, &mut target).map_err(RndError::Forward)?;
        let mut potential = 0.0f32;
        for (&p, &t) in predicted.iter().zip(&target) {
            let difference = p - t;
            potential += difference * difference;
        }
        // A NaN or infinite output makes the sum NaN or infinite, so one check covers both.
        if potential.is_finite() {
            Ok(potential)
        } else {
            Err(RndError::NonFinitePotential)
        }
    }

    /// The potential of the victims' positions, one entry per victim, under the module's
    /// rules (input reading, whitening, scale).
    pub fn potential_at(&self, victims: &[VictimPosition]) -> Result<f32, RndError> {
        self.potential_at_with_scratch(&mut ForwardScratch::new(), victims)
    }

    /// `potential_at` with caller-held scratch space for the forward passes.
    pub(crate) fn potential_at_with_scratch(
        &self,
        scratch: &mut ForwardScratch,
        victims: &[VictimPosition],
    ) -> Result<f32, RndError> {
        let mut input = [0.0f32; MAX_RND_INPUT];
        let written = self.base_input(victims, &mut input)?;
        if self.settings.rules.input == RndInput::Whitened {
            self.settings.whiten(&mut input[..written]);
        }
        let phi = self.potential_with_scratch(scratch, &input[..written])?;
        if self.settings.rules.scale == PotentialScale::Raw {
            return Ok(phi);
        }
        let scaled = phi * self.settings.phi_scale();
        if scaled.is_finite() {
            Ok(scaled)
        } else {
            Err(RndError::NonFinitePotential)
        }
    }

    /// The input before whitening under the module's rules (scaled, or map coordinates for
    /// [`RndInput::Absolute`]): what the host records to train the predictor on.
    pub fn base_input(&self, victims: &[VictimPosition], out: &mut [f32]) -> Result<usize, RndError> {
        match self.settings.rules.input {
            RndInput::Scaled | RndInput::Whitened => rnd_input(victims, out),
            RndInput::Absolute => absolute_input(victims, out),
        }
    }
}

fn check_settings_width(settings: &RndSettings, victims: u8) -> Result<(), RndError> {
    let expected = 2 * u32::from(victims);
    if settings.width() as u32 != expected {
        return Err(RndError::SettingsWidth { expected, found: settings.width() as u32 });
    }
    Ok(())
}

/// Writes the released code's input for `victims` into `out`: each living victim's map
/// coordinates rounded to 0.01 (half to even), a dead one at the centre; returns how many
/// values were written.
pub fn absolute_input(victims: &[VictimPosition], out: &mut [f32]) -> Result<usize, RndError> {
    let written = rnd_input(victims, out)?;
    for value in &mut out[..written] {
        *value = libm::rintf(*value * MAP_SIZE * 100.0) / 100.0;
    }
    Ok(written)
}

/// Writes the RND input for `victims` into `out` (`x / 32, y / 32` each, a dead victim at
/// the centre); returns how many values were written.
pub fn rnd_input(victims: &[VictimPosition], out: &mut [f32]) -> Result<usize, RndError> {
    let needed = 2 * usize::from(check_victims(victims.len())?);
    if out.len() < needed {
        return Err(RndError::OutputTooSmall {
            needed: needed as u32,
            found: u32::try_from(out.len()).unwrap_or(u32::MAX),
        });
    }
    for (index, (pair, &VictimPosition { x, y, alive })) in out.chunks_exact_mut(2).zip(victims).enumerate() {
        let (x, y) = if alive {
            if !x.is_finite() || !y.is_finite() {
                return Err(RndError::NonFiniteCoordinate { victim: index as u8 });
            }
            (x, y)
        } else {
            (DEAD_VICTIM_COORDINATE, DEAD_VICTIM_COORDINATE)
        };
        pair[0] = x / MAP_SIZE;
        pair[1] = y / MAP_SIZE;
    }
    Ok(needed)
}

fn check_victims(victims: usize) -> Result<u8, RndError> {
    if victims == 0 || victims > MAX_VICTIMS {
        return Err(RndError::VictimCount { found: u32::try_from(victims).unwrap_or(u32::MAX) });
    }
    // MAX_VICTIMS is 16, so the count fits.
    Ok(victims as u8)
}

fn check_shape(layers: &[(u16, u16)], net: RndNet, victims: u8) -> Result<(), RndError> {
    let inputs = layers.first().map_or(0, |&(inputs, _)| inputs);
    let outputs = layers.last().map_or(0, |&(_, outputs)| outputs);
    if usize::from(inputs) != 2 * usize::from(victims) || usize::from(outputs) != RND_EMBEDDING {
        return Err(RndError::WrongShape { net, inputs, outputs });
    }
    Ok(())
}

fn parse(bytes: &[u8], net: RndNet, victims: u8) -> Result<BlobView<'_>, RndError> {
    let view = blob::parse_blob(bytes).map_err(|error| RndError::Blob { net, error })?;
    let (_, layers) = view.mlp().map_err(|error| RndError::Blob { net, error })?;
    check_shape(layers, net, victims)?;
    Ok(view)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::blob::{encode_mlp, Activation};

    /// 2 -> 4 -> 64 parameters: 2 * 4 + 4 + 4 * 64 + 64.
    const SMALL_PARAMS: usize = 12 + 320;
    const SMALL_LAYERS: [(u16, u16); 2] = [(2, 4), (4, 64)];

    /// A one-victim 2 -> 4 -> 64 net whose weights are all zero and whose last biases are
    /// `bias(k)`: it outputs `bias(k)` on every input.
    fn constant_net(bias: impl Fn(usize) -> f32, out: &mut [u8]) -> usize {
        let mut params = [0.0f32; SMALL_PARAMS];
        for (k, slot) in params[SMALL_PARAMS - 64..].iter_mut().enumerate() {
            *slot = bias(k);
        }
        // Hidden biases do not matter (the last weights are zero), so make them nonzero.
        params[8..12].copy_from_slice(&[1.0, -1.0, 2.0, 3.0]);
        encode_mlp(&SMALL_LAYERS, Activation::Relu, &params, out).unwrap()
    }

    fn at(x: f32, y: f32, alive: bool) -> VictimPosition {
        VictimPosition { x, y, alive }
    }

    fn blob(bias: impl Fn(usize) -> f32) -> ([u8; 2048], usize) {
        let mut out = [0u8; 2048];
        let n = constant_net(bias, &mut out);
        (out, n)
    }

    #[test]
    fn equal_networks_have_zero_potential() {
        let (b, n) = blob(|k| k as f32 * 0.5 - 3.0);
        let rnd = Rnd::from_blobs(&b[..n], &b[..n], 1).unwrap();
        assert_eq!(rnd.potential(&[0.3, 0.7]), Ok(0.0));
    }

    #[test]
    fn constant_networks_give_the_squared_bias_difference() {
        // Target outputs 1 everywhere; the predictor outputs 3 on the first 32 outputs and 1
        // on the rest: Phi = 32 * (3 - 1)^2 = 128 for every input.
        let (target, tn) = blob(|_| 1.0);
        let (predictor, pn) = blob(|k| if k < 32 { 3.0 } else { 1.0 });
        let rnd = Rnd::from_blobs(&target[..tn], &predictor[..pn], 1).unwrap();
        assert_eq!(rnd.potential(&[0.0, 0.0]), Ok(128.0));
        assert_eq!(rnd.potential(&[0.9, 0.1]), Ok(128.0));
    }

    #[test]
    fn potential_reads_the_positions() {
        // Target: a single 2 -> 64 layer with w[0][0] = 1, all else 0, so f(x)_0 = x_0.
        // Predictor: all zero. Victim at (8, 24): x = [0.25, 0.75], Phi = 0.25^2 = 0.0625.
        let mut target_params = [0.0f32; 2 * 64 + 64];
        target_params[0] = 1.0;
        let zero = [0.0f32; 2 * 64 + 64];
        let (mut target, mut predictor) = ([0u8; 1024], [0u8; 1024]);
        let tn = encode_mlp(&[(2, 64)], Activation::Relu, &target_params, &mut target).unwrap();
        let pn = encode_mlp(&[(2, 64)], Activation::Relu, &zero, &mut predictor).unwrap();
        let rnd = Rnd::from_blobs(&target[..tn], &predictor[..pn], 1).unwrap();
        assert_eq!(rnd.potential_at(&[at(8.0, 24.0, true)]), Ok(0.0625));
        // Dead, the victim reads as (16, 16): Phi = 0.5^2.
        assert_eq!(rnd.potential_at(&[at(8.0, 24.0, false)]), Ok(0.25));
    }

    #[test]
    fn input_scales_positions_and_centres_the_dead() {
        let mut out = [9.0f32; 6];
        let victims = [at(8.0, 24.0, true), at(3.0, 4.0, false), at(32.0, 0.0, true)];
        assert_eq!(rnd_input(&victims, &mut out), Ok(6));
        assert_eq!(out, [0.25, 0.75, 0.5, 0.5, 1.0, 0.0]);
        // A dead victim's position is ignored even when it is garbage.
        let mut two = [0.0f32; 2];
        assert_eq!(rnd_input(&[at(f32::NAN, f32::INFINITY, false)], &mut two), Ok(2));
        assert_eq!(two, [0.5, 0.5]);
    }

    #[test]
    fn input_errors() {
        let mut out = [0.0f32; 4];
        assert_eq!(
            rnd_input(&[at(1.0, 1.0, true); 3], &mut out),
            Err(RndError::OutputTooSmall { needed: 6, found: 4 })
        );
        assert_eq!(rnd_input(&[], &mut out), Err(RndError::VictimCount { found: 0 }));
        assert_eq!(rnd_input(&[at(1.0, 1.0, true); 17], &mut [0.0; 34]), Err(RndError::VictimCount { found: 17 }));
        assert_eq!(
            rnd_input(&[at(1.0, 1.0, true), at(f32::NAN, 1.0, true)], &mut out),
            Err(RndError::NonFiniteCoordinate { victim: 1 })
        );
    }

    /// Finite weights can still overflow: a predictor bias of 1e20 against a target of 1
    /// squares to 1e40, past `f32::MAX`, so the potential is the typed error, never `inf`.
    #[test]
    fn an_overflowing_potential_is_an_error() {
        let (target, tn) = blob(|_| 1.0);
        let (predictor, pn) = blob(|k| if k == 5 { 1e20 } else { 1.0 });
        let rnd = Rnd::from_blobs(&target[..tn], &predictor[..pn], 1).unwrap();
        assert_eq!(rnd.potential(&[0.5, 0.5]), Err(RndError::NonFinitePotential));
        assert_eq!(rnd.potential_at(&[at(8.0, 16.0, true)]), Err(RndError::NonFinitePotential));
        // 1e19 squares to 1e38, still finite: accepted.
        let (large, ln) = blob(|k| if k == 5 { 1e19 } else { 1.0 });
        let rnd = Rnd::from_blobs(&target[..tn], &large[..ln], 1).unwrap();
        assert!(rnd.potential(&[0.5, 0.5]).unwrap().is_finite());
    }

    #[test]
    fn failed_refresh_keeps_the_old_predictor() {
        let (target, tn) = blob(|_| 1.0);
        let (predictor, pn) = blob(|k| if k < 32 { 3.0 } else { 1.0 });
        let mut rnd = Rnd::from_blobs(&target[..tn], &predictor[..pn], 1).unwrap();
        // Truncated blob.
        assert_eq!(
            rnd.replace_predictor(&target[..tn - 1]),
            Err(RndError::Blob { net: RndNet::Predictor, error: BlobError::Truncated })
        );
        // Well-formed blob of the wrong input width (4 inputs, for two victims).
        let mut wide = [0u8; 2048];
        let params = [0.0f32; 4 * 64 + 64];
        let wn = encode_mlp(&[(4, 64)], Activation::Relu, &params, &mut wide).unwrap();
        assert_eq!(
            rnd.replace_predictor(&wide[..wn]),
            Err(RndError::WrongShape { net: RndNet::Predictor, inputs: 4, outputs: 64 })
        );
        assert_eq!(rnd.potential(&[0.5, 0.5]), Ok(128.0));
        // A good refresh: predictor 2 everywhere, Phi = 64 * (2 - 1)^2 = 64.
        let (better, bn) = blob(|_| 2.0);
        assert_eq!(rnd.replace_predictor(&better[..bn]), Ok(()));
        assert_eq!(rnd.potential(&[0.5, 0.5]), Ok(64.0));
    }

    /// The error of `Rnd::from_blobs`, in its own frame: a `Result<Rnd, _>` is over 200 KiB,
    /// and a debug build gives every temporary its own stack slot.
    fn refusal(target: &[u8], predictor: &[u8], victims: usize) -> RndError {
        match Rnd::from_blobs(target, predictor, victims) {
            Ok(_) => panic!("blobs accepted"),
            Err(error) => error,
        }
    }

    #[test]
    fn wrong_shapes_and_counts_are_refused() {
        let (good, gn) = blob(|_| 0.0);
        let mut narrow = [0u8; 1024];
        let params = [0.0f32; 2 * 32 + 32];
        let nn = encode_mlp(&[(2, 32)], Activation::Relu, &params, &mut narrow).unwrap();
        assert_eq!(
            refusal(&narrow[..nn], &good[..gn], 1),
            RndError::WrongShape { net: RndNet::Target, inputs: 2, outputs: 32 }
        );
        assert_eq!(
            refusal(&good[..gn], &narrow[..nn], 1),
            RndError::WrongShape { net: RndNet::Predictor, inputs: 2, outputs: 32 }
        );
        // The 2-input nets are for one victim, not two.
        assert_eq!(
            refusal(&good[..gn], &good[..gn], 2),
            RndError::WrongShape { net: RndNet::Target, inputs: 2, outputs: 64 }
        );
        assert_eq!(refusal(&good[..gn], &good[..gn], 0), RndError::VictimCount { found: 0 });
        assert_eq!(
            refusal(&good[..gn], &good[..3], 1),
            RndError::Blob { net: RndNet::Predictor, error: BlobError::Truncated }
        );
        let rnd = Rnd::from_blobs(&good[..gn], &good[..gn], 1).unwrap();
        assert_eq!(rnd.victims(), 1);
        assert_eq!(rnd.potential(&[0.5]), Err(RndError::InputLength { expected: 2, found: 1 }));
        assert_eq!(rnd.potential(&[0.5, f32::NAN]), Err(RndError::Forward(MlpError::NonFiniteInput { index: 1 })));
    }

    #[test]
    fn failed_reload_changes_nothing() {
        let (target, tn) = blob(|_| 1.0);
        let (predictor, pn) = blob(|k| if k < 32 { 3.0 } else { 1.0 });
        let mut rnd = Rnd::from_blobs(&target[..tn], &predictor[..pn], 1).unwrap();
        let (other, on) = blob(|_| 5.0);
        assert_eq!(
            rnd.reload(&other[..on], &other[..on - 1], 1),
            Err(RndError::Blob { net: RndNet::Predictor, error: BlobError::Truncated })
        );
        assert_eq!(rnd.potential(&[0.5, 0.5]), Ok(128.0));
        // Target 5, predictor 1: Phi = 64 * 16 = 1024.
        assert_eq!(rnd.reload(&other[..on], &target[..tn], 1), Ok(()));
        assert_eq!(rnd.potential(&[0.5, 0.5]), Ok(1024.0));
    }

    #[test]
    fn paper_sized_networks_fit_the_capacities() {
        extern crate std;
        use crate::capacity::{MAX_BLOB_BYTES, RND_HIDDEN};
        use std::vec;
        // 2V -> 128 -> 128 -> 64 for V = 16: 4224 + 16512 + 8256 = 28,992 parameters. Blob:
        // magic 8, version 1, kind 1, activation 1, layer count 1, shapes (32, 128) 1 + 2,
        // (128, 128) 2 + 2, (128, 64) 2 + 1, parameter count 3 (28,992 >= 2^14): 25 bytes of
        // header, then 4 * 28,992 = 115,968, total 115,993 <= MAX_BLOB_BYTES.
        let v2 = (2 * MAX_VICTIMS) as u16;
        let h = RND_HIDDEN as u16;
        let layers = [(v2, h), (h, h), (h, RND_EMBEDDING as u16)];
        assert_eq!(blob::validate_layers(&layers), Ok(28_992));
        let mut target = vec![0.0f32; 28_992];
        let predictor = vec![0.0f32; 28_992];
        // Last-layer biases of the target are 0.5: Phi = 64 * 0.25 = 16.
        target[28_992 - 64..].iter_mut().for_each(|b| *b = 0.5);
        let mut target_blob = vec![0u8; MAX_BLOB_BYTES];
        let mut predictor_blob = vec![0u8; MAX_BLOB_BYTES];
        let tn = encode_mlp(&layers, Activation::Relu, &target, &mut target_blob).unwrap();
        let pn = encode_mlp(&layers, Activation::Relu, &predictor, &mut predictor_blob).unwrap();
        assert_eq!(tn, 115_993);
        // Built on a thread with a 768 KiB stack: construction must not need several copies of
        // the 230 KiB module, even unoptimised.
        let (target_blob, predictor_blob) = (&target_blob[..tn], &predictor_blob[..pn]);
        let phi = std::thread::scope(|scope| {
            std::thread::Builder::new()
                .stack_size(768 << 10)
                .spawn_scoped(scope, || {
                    // Matched by reference: moving the module out would be another copy.
                    match &Rnd::from_blobs(target_blob, predictor_blob, MAX_VICTIMS) {
                        Ok(rnd) => rnd.potential_at(&[at(4.0, 12.0, true); MAX_VICTIMS]),
                        Err(error) => Err(*error),
                    }
                })
                .unwrap()
                .join()
                .unwrap()
        });
        assert_eq!(phi, Ok(16.0));
    }

    #[test]
    fn network_over_capacity_is_refused_before_anything_changes() {
        extern crate std;
        // 2 -> 200 -> 107 -> 64: 600 + 21,507 + 6,912 = 29,019 parameters, 27 more than the
        // 28,992 an RND network holds, yet its 116,101-byte blob is within MAX_BLOB_BYTES.
        let layers = [(2, 200), (200, 107), (107, 64)];
        let params = std::vec![0.0f32; 29_019];
        let mut big = std::vec![0u8; crate::capacity::MAX_BLOB_BYTES];
        let bn = encode_mlp(&layers, Activation::Relu, &params, &mut big).unwrap();
        let (target, tn) = blob(|_| 1.0);
        let (predictor, pn) = blob(|k| if k < 32 { 3.0 } else { 1.0 });
        let mut rnd = Rnd::from_blobs(&target[..tn], &predictor[..pn], 1).unwrap();
        let error = BlobError::CapacityExceeded { needed: 29_019, capacity: 28_992 };
        assert_eq!(rnd.reload(&target[..tn], &big[..bn], 1), Err(RndError::Blob { net: RndNet::Predictor, error }));
        assert_eq!(rnd.replace_predictor(&big[..bn]), Err(RndError::Blob { net: RndNet::Predictor, error }));
        assert_eq!(rnd.potential(&[0.5, 0.5]), Ok(128.0));
    }
}
