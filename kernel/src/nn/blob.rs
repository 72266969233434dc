//! The versioned weight-blob format through which the host hands networks to the kernel.
//!
//! Policies and RND networks are trained on the host (candle) and run here, so the two sides
//! need one byte format that both can check. A blob carries either kind of network the
//! kernel runs: an MLP ([`super::mlp`]) or EPyMARL's recurrent agent ([`super::gru`]). It is
//! the postcard encoding of `(BlobHeader, [f32])`:
//!
//! | field | postcard encoding |
//! |---|---|
//! | magic `b"TCMLP\0\0\0"` | 8 raw bytes |
//! | format version (`u16`, [`BLOB_VERSION`] = 2; version 1 is still read) | varint |
//! | network kind (`Mlp` = 0, `Gru` = 1); version 2 only | varint `u32` variant index |
//! | MLP: hidden activation (`Relu` = 0, `Tanh` = 1) | varint `u32` variant index |
//! | MLP: layer count, then each layer's `(inputs, outputs)` as two `u16` | varint, then varints |
//! | GRU: `inputs`, `hidden`, `outputs` as three `u16` | varints |
//! | parameter count, then each `f32` | varint, then 4 little-endian bytes each |
//!
//! A version-1 blob has no kind field: it is an MLP, its activation right after the version.
//! The kernel writes version 2 for both kinds; the version-1 blobs already on disk (the
//! shipped victims) load unchanged.
//!
//! MLP parameters run layer by layer; each layer is its weight matrix row-major
//! `[outputs][inputs]` (the torch/candle `Linear` layout, so the host copies tensors straight
//! in), then its `outputs` biases. GRU parameters follow PyTorch's state-dict order for
//! `fc1`, `GRUCell` and `fc2`: `fc1.weight [H][inputs]`, `fc1.bias [H]`,
//! `weight_ih [3H][H]` and `weight_hh [3H][H]` (rows of the r, then z, then n gate),
//! `bias_ih [3H]`, `bias_hh [3H]`, `fc2.weight [outputs][H]`, `fc2.bias [outputs]`, every
//! matrix row-major. `-0.0` is written as `+0.0`, so equal networks give equal bytes.
//!
//! Decoding reads the fields in order and stops at the first problem with its own
//! [`BlobError`]: the magic is checked before the version and the version before anything
//! else, so a blob of a future format is reported as such rather than as garbage. Parsing
//! ([`parse_blob`]) checks everything but the destination's capacity and kind without
//! writing anywhere, so a caller can refuse a blob before touching the network it would
//! replace.

use core::fmt;

use serde::{ser::SerializeSeq, Deserialize, Serialize, Serializer};

use crate::capacity::{MAX_ACTIONS, MAX_AGENT_NET_INPUT, MAX_BLOB_BYTES, MAX_GRU_HIDDEN, MAX_LAYERS, MAX_LAYER_WIDTH};

/// The first eight bytes of every weight blob. They spell MLP because version 1 carried
/// only MLPs; they stay so that version-1 blobs still load.
pub const BLOB_MAGIC: [u8; 8] = *b"TCMLP\0\0\0";
/// The blob format version this kernel writes (it carries the network kind).
pub const BLOB_VERSION: u16 = 2;
/// The first format version, MLPs only and without a kind field, which this kernel still
/// reads.
pub const MLP_ONLY_BLOB_VERSION: u16 = 1;

/// Activation applied after every layer of an MLP but the last (the last is always the
/// identity).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Activation {
    /// `max(x, 0)`; the EPyMARL agent and the paper's RND networks.
    Relu,
    /// `tanh(x)` through `libm::tanhf`.
    Tanh,
}

impl Activation {
    /// The activation for a postcard variant index, if there is one.
    fn from_index(index: u32) -> Option<Self> {
        match index {
            0 => Some(Self::Relu),
            1 => Some(Self::Tanh),
            _ => None,
        }
    }
}

/// Which kind of network a blob holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NetKind {
    /// A multilayer perceptron ([`super::mlp::Mlp`]).
    Mlp,
    /// EPyMARL's recurrent agent, fc1 -> ReLU -> GRU cell -> fc2 ([`super::gru::AgentGru`]).
    Gru,
}

impl fmt::Display for NetKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Mlp => "an MLP",
            Self::Gru => "a GRU",
        })
    }
}

/// The widths of a recurrent agent: `inputs -> fc1 (hidden) -> GRU cell (hidden) -> fc2
/// (outputs)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct GruShape {
    /// Width of the input (observation plus agent id), `1..=MAX_AGENT_NET_INPUT`.
    pub inputs: u16,
    /// Width of fc1's output and of the hidden state, `1..=MAX_GRU_HIDDEN`.
    pub hidden: u16,
    /// Width of the output (one value per action), `1..=MAX_ACTIONS`.
    pub outputs: u16,
}

impl GruShape {
    /// The parameters these widths need, in blob order: fc1 `H * inputs + H`, the cell's
    /// `weight_ih` and `weight_hh` `3H * H` each and `bias_ih` and `bias_hh` `3H` each, fc2
    /// `outputs * H + outputs`.
    pub fn param_count(&self) -> u32 {
        // In u64, since u16 widths can call for more than u32::MAX parameters (saturated);
        // the widths `validate_gru` allows need at most AGENT_GRU_PARAMS = 38,870.
        let (i, h, o) = (u64::from(self.inputs), u64::from(self.hidden), u64::from(self.outputs));
        let count = (h * i + h) + 2 * (3 * h * h + 3 * h) + (o * h + o);
        u32::try_from(count).unwrap_or(u32::MAX)
    }
}

/// What a blob says about its network before the parameters.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum NetShape {
    /// An MLP: the hidden layers' activation and each layer's `(inputs, outputs)`.
    Mlp {
        /// Activation of the hidden layers.
        activation: Activation,
        /// `(inputs, outputs)` of each linear layer, first layer first.
        layers: heapless::Vec<(u16, u16), MAX_LAYERS>,
    },
    /// A recurrent agent.
    Gru(GruShape),
}

impl NetShape {
    /// The kind of network.
    pub fn kind(&self) -> NetKind {
        match self {
            Self::Mlp { .. } => NetKind::Mlp,
            Self::Gru(_) => NetKind::Gru,
        }
    }
}

/// Everything in a blob before the parameters (for version 2, exactly the postcard
/// encoding of this struct).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BlobHeader {
    /// Always [`BLOB_MAGIC`].
    pub magic: [u8; 8],
    /// [`BLOB_VERSION`], or [`MLP_ONLY_BLOB_VERSION`] for a blob written before it.
    pub version: u16,
    /// The network's kind and widths.
    pub shape: NetShape,
}

/// Why a blob (or a set of network parts) was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BlobError {
    /// The bytes end before the blob does.
    Truncated,
    /// Bytes follow the last parameter.
    Oversized,
    /// The blob is longer than [`MAX_BLOB_BYTES`].
    TooLarge,
    /// The first eight bytes are not [`BLOB_MAGIC`].
    WrongMagic,
    /// The blob is of a format version this kernel does not read.
    WrongVersion {
        /// The version the blob carries.
        found: u16,
    },
    /// The kind index names no [`NetKind`].
    UnknownKind {
        /// The kind index the blob carries.
        found: u32,
    },
    /// The blob holds another kind of network than the one asked for.
    WrongKind {
        /// The kind the caller needs.
        expected: NetKind,
        /// The kind the blob holds.
        found: NetKind,
    },
    /// The activation index names no [`Activation`].
    UnknownActivation {
        /// The activation index the blob carries.
        found: u32,
    },
    /// The network has no layers.
    NoLayers,
    /// The network has more than [`MAX_LAYERS`] layers.
    TooManyLayers {
        /// The number of layers.
        found: u32,
    },
    /// A layer is wider than [`MAX_LAYER_WIDTH`] (inputs or outputs).
    LayerTooWide {
        /// The 0-based index of the layer.
        layer: u8,
    },
    /// A layer has zero inputs or zero outputs.
    EmptyLayer {
        /// The 0-based index of the layer.
        layer: u8,
    },
    /// A layer's inputs differ from the previous layer's outputs.
    ShapeMismatch {
        /// The 0-based index of the layer whose inputs disagree.
        layer: u8,
    },
    /// A GRU width is 0 or above its limit (inputs [`MAX_AGENT_NET_INPUT`], hidden
    /// [`MAX_GRU_HIDDEN`], outputs [`MAX_ACTIONS`]).
    GruWidth {
        /// The input width.
        inputs: u16,
        /// The hidden width.
        hidden: u16,
        /// The output width.
        outputs: u16,
    },
    /// The number of GRU parameters disagrees with its widths.
    GruParamCount {
        /// The widths.
        shape: GruShape,
        /// Parameters the widths call for ([`GruShape::param_count`]).
        expected: u32,
        /// Parameters given.
        found: u32,
    },
    /// The network needs more parameters than the destination holds.
    CapacityExceeded {
        /// Parameters the network has.
        needed: u32,
        /// Parameters the destination holds.
        capacity: u32,
    },
    /// The number of parameters disagrees with the layer shapes.
    ParamCountMismatch {
        /// Parameters the layer shapes call for.
        expected: u32,
        /// Parameters given.
        found: u32,
    },
    /// A parameter is NaN or infinite.
    NonFinite {
        /// The index of the parameter, in blob order.
        index: u32,
    },
    /// The bytes are not a postcard encoding of the expected fields.
    Malformed,
    /// The output buffer is too small for the encoded blob.
    BufferTooSmall,
}

impl fmt::Display for BlobError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Truncated => write!(f, "weight blob is truncated"),
            Self::Oversized => write!(f, "weight blob has bytes after its last parameter"),
            Self::TooLarge => write!(f, "weight blob is longer than {MAX_BLOB_BYTES} bytes"),
            Self::WrongMagic => write!(f, "not a turncoat weight blob (wrong magic)"),
            Self::WrongVersion { found } => write!(
                f,
                "weight blob format version {found}, this kernel reads {MLP_ONLY_BLOB_VERSION} (MLP only) \
                 and {BLOB_VERSION}"
            ),
            Self::UnknownKind { found } => write!(f, "unknown network kind index {found} (0 MLP, 1 GRU)"),
            Self::WrongKind { expected, found } => {
                write!(f, "weight blob holds {found} network, {expected} network is needed here")
            }
            Self::UnknownActivation { found } => write!(f, "unknown activation index {found}"),
            Self::NoLayers => write!(f, "network has no layers"),
            Self::TooManyLayers { found } => {
                write!(f, "network has {found} layers, at most {MAX_LAYERS} allowed")
            }
            Self::LayerTooWide { layer } => {
                write!(f, "layer {layer} is wider than {MAX_LAYER_WIDTH}")
            }
            Self::EmptyLayer { layer } => write!(f, "layer {layer} has zero width"),
            Self::ShapeMismatch { layer } => {
                write!(f, "layer {layer}'s inputs differ from the previous layer's outputs")
            }
            Self::GruWidth { inputs, hidden, outputs } => write!(
                f,
                "GRU {inputs} -> {hidden} -> {outputs} is out of range: inputs 1..={MAX_AGENT_NET_INPUT}, \
                 hidden 1..={MAX_GRU_HIDDEN}, outputs 1..={MAX_ACTIONS}"
            ),
            Self::GruParamCount { shape: GruShape { inputs: i, hidden: h, outputs: o }, expected, found } => write!(
                f,
                "GRU {i} -> {h} -> {o} needs {expected} parameters (fc1 {h}x{i} + {h}, weight_ih and \
                 weight_hh 3x{h}x{h} each, bias_ih and bias_hh 3x{h} each, fc2 {o}x{h} + {o}), got {found}"
            ),
            Self::CapacityExceeded { needed, capacity } => {
                write!(f, "network needs {needed} parameters, capacity is {capacity}")
            }
            Self::ParamCountMismatch { expected, found } => {
                write!(f, "layer shapes need {expected} parameters, blob has {found}")
            }
            Self::NonFinite { index } => write!(f, "parameter {index} is not finite"),
            Self::Malformed => write!(f, "weight blob is not valid postcard"),
            Self::BufferTooSmall => write!(f, "output buffer too small for the weight blob"),
        }
    }
}

impl core::error::Error for BlobError {}

/// Checks layer shapes (count, widths, chaining) and returns how many parameters they need.
pub fn validate_layers(layers: &[(u16, u16)]) -> Result<u32, BlobError> {
    if layers.is_empty() {
        return Err(BlobError::NoLayers);
    }
    if layers.len() > MAX_LAYERS {
        return Err(BlobError::TooManyLayers { found: saturate_u32(layers.len()) });
    }
    let mut needed: u32 = 0;
    let mut previous_outputs: Option<u16> = None;
    for (index, &(inputs, outputs)) in layers.iter().enumerate() {
        // `index < MAX_LAYERS`, so it fits a u8.
        let layer = index as u8;
        if inputs == 0 || outputs == 0 {
            return Err(BlobError::EmptyLayer { layer });
        }
        if usize::from(inputs) > MAX_LAYER_WIDTH || usize::from(outputs) > MAX_LAYER_WIDTH {
            return Err(BlobError::LayerTooWide { layer });
        }
        if previous_outputs.is_some_and(|previous| previous != inputs) {
            return Err(BlobError::ShapeMismatch { layer });
        }
        previous_outputs = Some(outputs);
        // At most 4 * (256 * 256 + 256), far below u32::MAX.
        needed += u32::from(outputs) * u32::from(inputs) + u32::from(outputs);
    }
    Ok(needed)
}

/// Checks a whole network (shapes, parameter count, finite values); returns the count.
pub fn validate_parts(layers: &[(u16, u16)], params: &[f32]) -> Result<u32, BlobError> {
    let expected = validate_layers(layers)?;
    if params.len() != expected as usize {
        return Err(BlobError::ParamCountMismatch { expected, found: saturate_u32(params.len()) });
    }
    check_finite(params)?;
    Ok(expected)
}

/// Checks a GRU's widths and returns how many parameters they need.
pub fn validate_gru(shape: GruShape) -> Result<u32, BlobError> {
    let GruShape { inputs, hidden, outputs } = shape;
    let within = |width: u16, max: usize| width != 0 && usize::from(width) <= max;
    if !(within(inputs, MAX_AGENT_NET_INPUT) && within(hidden, MAX_GRU_HIDDEN) && within(outputs, MAX_ACTIONS)) {
        return Err(BlobError::GruWidth { inputs, hidden, outputs });
    }
    Ok(shape.param_count())
}

/// Checks a whole GRU (widths, parameter count, finite values); returns the count.
pub fn validate_gru_parts(shape: GruShape, params: &[f32]) -> Result<u32, BlobError> {
    let expected = validate_gru(shape)?;
    if params.len() != expected as usize {
        return Err(BlobError::GruParamCount { shape, expected, found: saturate_u32(params.len()) });
    }
    check_finite(params)?;
    Ok(expected)
}

fn check_finite(params: &[f32]) -> Result<(), BlobError> {
    match params.iter().position(|value| !value.is_finite()) {
        Some(index) => Err(BlobError::NonFinite { index: saturate_u32(index) }),
        None => Ok(()),
    }
}

/// Writes the blob of an MLP into `out` and returns its length in bytes.
pub fn encode_mlp(
    layers: &[(u16, u16)],
    activation: Activation,
    params: &[f32],
    out: &mut [u8],
) -> Result<usize, BlobError> {
    validate_parts(layers, params)?;
    encode_values(mlp_shape(activation, layers)?, params.len(), params.iter().copied(), out)
}

/// Writes the blob of a recurrent agent (`params` in the order of the module docs) into
/// `out` and returns its length in bytes.
pub fn encode_gru(inputs: u16, hidden: u16, outputs: u16, params: &[f32], out: &mut [u8]) -> Result<usize, BlobError> {
    let shape = GruShape { inputs, hidden, outputs };
    validate_gru_parts(shape, params)?;
    encode_values(NetShape::Gru(shape), params.len(), params.iter().copied(), out)
}

/// The shape field of an MLP blob.
pub(crate) fn mlp_shape(activation: Activation, layers: &[(u16, u16)]) -> Result<NetShape, BlobError> {
    let mut shapes = heapless::Vec::new();
    shapes.extend_from_slice(layers).map_err(|()| BlobError::TooManyLayers { found: saturate_u32(layers.len()) })?;
    Ok(NetShape::Mlp { activation, layers: shapes })
}

/// Writes a version-2 blob whose `count` parameters (already checked: the count fits
/// `shape`, every value is finite) come from `values` in blob order.
pub(crate) fn encode_values(
    shape: NetShape,
    count: usize,
    values: impl Iterator<Item = f32> + Clone,
    out: &mut [u8],
) -> Result<usize, BlobError> {
    let header = BlobHeader { magic: BLOB_MAGIC, version: BLOB_VERSION, shape };
    let params = CanonicalParams { values, count };
    let written = postcard::to_slice(&(&header, params), out).map_err(postcard_error)?.len();
    if written > MAX_BLOB_BYTES {
        return Err(BlobError::TooLarge);
    }
    Ok(written)
}

/// An MLP's hidden activation and its layers' `(inputs, outputs)`, first layer first.
pub type MlpShape<'a> = (Activation, &'a [(u16, u16)]);

/// A checked blob: header and parameter bytes, every value known to be finite.
#[derive(Clone, Debug, PartialEq)]
pub struct BlobView<'a> {
    header: BlobHeader,
    data: &'a [u8],
}

impl<'a> BlobView<'a> {
    /// The header (magic, version, network kind and widths).
    pub fn header(&self) -> &BlobHeader {
        &self.header
    }

    /// The kind of network the blob holds.
    pub fn kind(&self) -> NetKind {
        self.header.shape.kind()
    }

    /// The MLP's activation and layers, or [`BlobError::WrongKind`] for another kind.
    pub fn mlp(&self) -> Result<MlpShape<'_>, BlobError> {
        match &self.header.shape {
            NetShape::Mlp { activation, layers } => Ok((*activation, layers)),
            other => Err(BlobError::WrongKind { expected: NetKind::Mlp, found: other.kind() }),
        }
    }

    /// The GRU's widths, or [`BlobError::WrongKind`] for another kind.
    pub fn gru(&self) -> Result<GruShape, BlobError> {
        match &self.header.shape {
            NetShape::Gru(shape) => Ok(*shape),
            other => Err(BlobError::WrongKind { expected: NetKind::Gru, found: other.kind() }),
        }
    }

    /// How many `f32` parameters the blob holds.
    pub fn param_count(&self) -> usize {
        self.data.len() / 4
    }

    /// The parameters in blob order.
    pub fn params(&self) -> impl Iterator<Item = f32> + 'a {
        self.data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
}

/// Checks a blob completely (everything but a destination's capacity and kind) without
/// copying it.
pub fn parse_blob(bytes: &[u8]) -> Result<BlobView<'_>, BlobError> {
    if bytes.len() > MAX_BLOB_BYTES {
        return Err(BlobError::TooLarge);
    }
    let present = bytes.len().min(BLOB_MAGIC.len());
    if bytes[..present] != BLOB_MAGIC[..present] {
        return Err(BlobError::WrongMagic);
    }
    let Some(rest) = bytes.get(BLOB_MAGIC.len()..) else {
        return Err(BlobError::Truncated);
    };
    let (version, rest) = take::<u16>(rest)?;
    // The enums and the sequence lengths are read by hand (with postcard's own varints) so
    // that each problem gets its own error rather than serde's generic one.
    let (kind, rest) = match version {
        MLP_ONLY_BLOB_VERSION => (NetKind::Mlp, rest),
        BLOB_VERSION => match take::<u32>(rest)? {
            (0, rest) => (NetKind::Mlp, rest),
            (1, rest) => (NetKind::Gru, rest),
            (found, _) => return Err(BlobError::UnknownKind { found }),
        },
        found => return Err(BlobError::WrongVersion { found }),
    };
    let (shape, expected, rest) = match kind {
        NetKind::Mlp => parse_mlp_shape(rest)?,
        NetKind::Gru => {
            let ((inputs, hidden, outputs), rest) = take::<(u16, u16, u16)>(rest)?;
            let shape = GruShape { inputs, hidden, outputs };
            let expected = validate_gru(shape)?;
            let (found, rest) = take::<u32>(rest)?;
            if found != expected {
                return Err(BlobError::GruParamCount { shape, expected, found });
            }
            (NetShape::Gru(shape), expected, rest)
        }
    };
    let data_bytes = 4 * expected as usize;
    if rest.len() < data_bytes {
        return Err(BlobError::Truncated);
    }
    if rest.len() > data_bytes {
        return Err(BlobError::Oversized);
    }
    let view = BlobView { header: BlobHeader { magic: BLOB_MAGIC, version, shape }, data: rest };
    if let Some(index) = view.params().position(|value| !value.is_finite()) {
        return Err(BlobError::NonFinite { index: saturate_u32(index) });
    }
    Ok(view)
}

/// An MLP's activation, layers and parameter count; returns the shape, the checked count
/// and the parameter bytes.
fn parse_mlp_shape(rest: &[u8]) -> Result<(NetShape, u32, &[u8]), BlobError> {
    let (activation_index, rest) = take::<u32>(rest)?;
    let activation =
        Activation::from_index(activation_index).ok_or(BlobError::UnknownActivation { found: activation_index })?;
    let (layer_count, mut rest) = take::<u32>(rest)?;
    if layer_count == 0 {
        return Err(BlobError::NoLayers);
    }
    if layer_count as usize > MAX_LAYERS {
        return Err(BlobError::TooManyLayers { found: layer_count });
    }
    let mut layers = heapless::Vec::new();
    for _ in 0..layer_count {
        let (shape, after) = take::<(u16, u16)>(rest)?;
        rest = after;
        layers.push(shape).map_err(|_| BlobError::TooManyLayers { found: layer_count })?;
    }
    let expected = validate_layers(&layers)?;
    let (found, data) = take::<u32>(rest)?;
    if found != expected {
        return Err(BlobError::ParamCountMismatch { expected, found });
    }
    Ok((NetShape::Mlp { activation, layers }, expected, data))
}

/// `+0.0` for either zero, the value otherwise (so equal networks encode to equal bytes).
pub(crate) fn canonical_zero(value: f32) -> f32 {
    if value == 0.0 {
        0.0
    } else {
        value
    }
}

/// The parameters as a postcard sequence, with `-0.0` written as `+0.0`.
struct CanonicalParams<I> {
    values: I,
    count: usize,
}

impl<I: Iterator<Item = f32> + Clone> Serialize for CanonicalParams<I> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut seq = serializer.serialize_seq(Some(self.count))?;
        for value in self.values.clone() {
            seq.serialize_element(&canonical_zero(value))?;
        }
        seq.end()
    }
}

fn take<'a, T: Deserialize<'a>>(bytes: &'a [u8]) -> Result<(T, &'a [u8]), BlobError> {
    postcard::take_from_bytes(bytes).map_err(postcard_error)
}

fn postcard_error(error: postcard::Error) -> BlobError {
    match error {
        postcard::Error::DeserializeUnexpectedEnd => BlobError::Truncated,
        postcard::Error::SerializeBufferFull => BlobError::BufferTooSmall,
        _ => BlobError::Malformed,
    }
}

fn saturate_u32(value: usize) -> u32 {
    u32::try_from(value).unwrap_or(u32::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2 -> 1 layer, ReLU, weights [1, -2], bias 0.5, written out byte by byte from the
    /// table in the module docs: 1.0 = 0x3F80_0000, -2.0 = 0xC000_0000, 0.5 = 0x3F00_0000.
    /// Version 2 added the kind byte after the version (the bytes of version 1 are
    /// [`TINY_V1`]).
    const TINY: [u8; 27] = [
        b'T', b'C', b'M', b'L', b'P', 0, 0, 0, // magic
        2, // version 2
        0, // kind: MLP
        0, // Relu
        1, 2, 1, // one layer, (2, 1)
        3, // three parameters
        0x00, 0x00, 0x80, 0x3F, // 1.0
        0x00, 0x00, 0x00, 0xC0, // -2.0
        0x00, 0x00, 0x00, 0x3F, // 0.5
    ];

    /// The same network as a version-1 blob (no kind field), as the kernel wrote it before
    /// version 2 and as the shipped victims are.
    const TINY_V1: [u8; 26] = [
        b'T', b'C', b'M', b'L', b'P', 0, 0, 0, // magic
        1, // version 1
        0, // Relu
        1, 2, 1, // one layer, (2, 1)
        3, // three parameters
        0x00, 0x00, 0x80, 0x3F, // 1.0
        0x00, 0x00, 0x00, 0xC0, // -2.0
        0x00, 0x00, 0x00, 0x3F, // 0.5
    ];

    /// A GRU 1 -> 1 -> 1 (1 + 1 + 3 + 3 + 3 + 3 + 1 + 1 = 16 parameters, all 0.5 =
    /// 0x3F00_0000), by the table: magic, version 2, kind 1, widths 1 1 1, count 16.
    fn tiny_gru() -> [u8; 78] {
        let mut bytes = [0u8; 78];
        bytes[..14].copy_from_slice(&[b'T', b'C', b'M', b'L', b'P', 0, 0, 0, 2, 1, 1, 1, 1, 16]);
        for chunk in bytes[14..].chunks_exact_mut(4) {
            chunk.copy_from_slice(&[0x00, 0x00, 0x00, 0x3F]);
        }
        bytes
    }

    #[test]
    fn encodes_the_documented_bytes() {
        let mut out = [0u8; 64];
        let n = encode_mlp(&[(2, 1)], Activation::Relu, &[1.0, -2.0, 0.5], &mut out).unwrap();
        assert_eq!(&out[..n], &TINY[..]);
        let mut out = [0u8; 128];
        let n = encode_gru(1, 1, 1, &[0.5; 16], &mut out).unwrap();
        assert_eq!(&out[..n], &tiny_gru()[..]);
    }

    #[test]
    fn parses_the_documented_bytes() {
        for bytes in [&TINY[..], &TINY_V1[..]] {
            let view = parse_blob(bytes).unwrap();
            assert_eq!(view.kind(), NetKind::Mlp);
            let (activation, layers) = view.mlp().unwrap();
            assert_eq!((activation, layers), (Activation::Relu, &[(2, 1)][..]));
            assert_eq!(view.param_count(), 3);
            let mut values = [0.0f32; 3];
            values.iter_mut().zip(view.params()).for_each(|(slot, value)| *slot = value);
            assert_eq!(values, [1.0, -2.0, 0.5]);
        }
        assert_eq!(parse_blob(&TINY).unwrap().header().version, 2);
        assert_eq!(parse_blob(&TINY_V1).unwrap().header().version, 1);
        let gru = tiny_gru();
        let view = parse_blob(&gru).unwrap();
        assert_eq!(view.gru(), Ok(GruShape { inputs: 1, hidden: 1, outputs: 1 }));
        assert_eq!(view.param_count(), 16);
        assert!(view.params().all(|v| v == 0.5));
    }

    #[test]
    fn a_blob_of_the_other_kind_is_named_as_such() {
        let gru = tiny_gru();
        let gru_view = parse_blob(&gru).unwrap();
        let mlp_view = parse_blob(&TINY).unwrap();
        assert_eq!(gru_view.mlp().unwrap_err(), BlobError::WrongKind { expected: NetKind::Mlp, found: NetKind::Gru });
        assert_eq!(mlp_view.gru().unwrap_err(), BlobError::WrongKind { expected: NetKind::Gru, found: NetKind::Mlp });
        extern crate std;
        use std::string::ToString;
        assert_eq!(
            BlobError::WrongKind { expected: NetKind::Mlp, found: NetKind::Gru }.to_string(),
            "weight blob holds a GRU network, an MLP network is needed here"
        );
    }

    #[test]
    fn header_is_plain_postcard() {
        // The hand-read header must agree with serde's own reading of the same bytes.
        let (header, rest): (BlobHeader, _) = postcard::take_from_bytes(&TINY).unwrap();
        assert_eq!(header, *parse_blob(&TINY).unwrap().header());
        assert_eq!(rest.len(), 13);
        let gru = tiny_gru();
        let (header, rest): (BlobHeader, _) = postcard::take_from_bytes(&gru).unwrap();
        assert_eq!(header, *parse_blob(&gru).unwrap().header());
        assert_eq!(rest.len(), 65);
    }

    #[test]
    fn negative_zero_is_written_as_positive_zero() {
        let mut out = [0u8; 64];
        let n = encode_mlp(&[(1, 1)], Activation::Relu, &[-0.0, 1.0], &mut out).unwrap();
        // magic 8, version, kind, activation, layer count, (1, 1) 2, parameter count:
        // 15 bytes, then -0.0 (0x8000_0000 if written as is) and 1.0.
        assert_eq!(&out[15..19], &[0, 0, 0, 0]);
        assert_eq!(n, 23);
        let mut params = [0.5f32; 16];
        params[3] = -0.0;
        let mut out = [0u8; 128];
        encode_gru(1, 1, 1, &params, &mut out).unwrap();
        assert_eq!(&out[14 + 12..14 + 16], &[0, 0, 0, 0]);
    }

    #[test]
    fn multi_byte_varints_round_trip() {
        // 200 inputs needs a two-byte varint (0xC8 0x01); 200 * 1 + 1 = 201 params likewise.
        let params = [0.25f32; 201];
        let mut out = [0u8; 1024];
        let n = encode_mlp(&[(200, 1)], Activation::Tanh, &params, &mut out).unwrap();
        assert_eq!(&out[8..16], &[2, 0, 1, 1, 0xC8, 0x01, 1, 0xC9]);
        assert_eq!(out[16], 0x01);
        let view = parse_blob(&out[..n]).unwrap();
        assert_eq!(view.mlp().unwrap().0, Activation::Tanh);
        assert!(view.params().all(|v| v == 0.25));
    }

    #[test]
    fn every_truncation_is_truncated() {
        for len in 0..TINY.len() {
            assert_eq!(parse_blob(&TINY[..len]), Err(BlobError::Truncated), "length {len}");
        }
        for len in 0..TINY_V1.len() {
            assert_eq!(parse_blob(&TINY_V1[..len]), Err(BlobError::Truncated), "v1 length {len}");
        }
        let gru = tiny_gru();
        for len in 0..gru.len() {
            assert_eq!(parse_blob(&gru[..len]), Err(BlobError::Truncated), "GRU length {len}");
        }
    }

    #[test]
    fn trailing_bytes_are_oversized() {
        let mut long = [0u8; 28];
        long[..27].copy_from_slice(&TINY);
        assert_eq!(parse_blob(&long), Err(BlobError::Oversized));
    }

    #[test]
    fn more_than_max_blob_bytes_is_too_large() {
        static BIG: [u8; MAX_BLOB_BYTES + 1] = [0; MAX_BLOB_BYTES + 1];
        assert_eq!(parse_blob(&BIG), Err(BlobError::TooLarge));
    }

    #[test]
    fn wrong_magic_even_when_short() {
        let mut bad = TINY;
        bad[0] = b'X';
        assert_eq!(parse_blob(&bad), Err(BlobError::WrongMagic));
        assert_eq!(parse_blob(b"TCX"), Err(BlobError::WrongMagic));
    }

    #[test]
    fn wrong_version() {
        for version in [0, 3] {
            let mut bad = TINY;
            bad[8] = version;
            assert_eq!(parse_blob(&bad), Err(BlobError::WrongVersion { found: u16::from(version) }));
        }
    }

    #[test]
    fn unknown_kind() {
        let mut bad = TINY;
        bad[9] = 2;
        assert_eq!(parse_blob(&bad), Err(BlobError::UnknownKind { found: 2 }));
    }

    #[test]
    fn unknown_activation() {
        let mut bad = TINY;
        bad[10] = 7;
        assert_eq!(parse_blob(&bad), Err(BlobError::UnknownActivation { found: 7 }));
        let mut bad = TINY_V1;
        bad[9] = 7;
        assert_eq!(parse_blob(&bad), Err(BlobError::UnknownActivation { found: 7 }));
    }

    #[test]
    fn bad_varint_is_malformed() {
        // A u16 varint of three bytes with continuation bits set overflows 16 bits.
        let bad = [b'T', b'C', b'M', b'L', b'P', 0, 0, 0, 0xFF, 0xFF, 0xFF, 0x01];
        assert_eq!(parse_blob(&bad), Err(BlobError::Malformed));
    }

    #[test]
    fn layer_count_errors() {
        let mut none = [0u8; 12];
        none[..11].copy_from_slice(&TINY[..11]);
        assert_eq!(parse_blob(&none), Err(BlobError::NoLayers));
        let mut five = TINY;
        five[11] = 5;
        assert_eq!(parse_blob(&five), Err(BlobError::TooManyLayers { found: 5 }));
    }

    #[test]
    fn layer_width_errors() {
        let mut zero = TINY;
        zero[13] = 0;
        assert_eq!(parse_blob(&zero), Err(BlobError::EmptyLayer { layer: 0 }));
        // 257 inputs: varint 0x81 0x02.
        assert_eq!(validate_layers(&[(257, 1)]), Err(BlobError::LayerTooWide { layer: 0 }));
        assert_eq!(validate_layers(&[(4, 256), (256, 2)]), Ok(4 * 256 + 256 + 256 * 2 + 2));
    }

    #[test]
    fn unchained_shapes_are_a_mismatch() {
        assert_eq!(validate_layers(&[(2, 3), (4, 1)]), Err(BlobError::ShapeMismatch { layer: 1 }));
        let mut out = [0u8; 64];
        let params = [0.0f32; 2 * 3 + 3 + 4 + 1];
        assert_eq!(
            encode_mlp(&[(2, 3), (4, 1)], Activation::Relu, &params, &mut out),
            Err(BlobError::ShapeMismatch { layer: 1 })
        );
    }

    #[test]
    fn parameter_count_must_match_the_shapes() {
        let mut bad = TINY;
        bad[14] = 2;
        assert_eq!(parse_blob(&bad), Err(BlobError::ParamCountMismatch { expected: 3, found: 2 }));
        let mut out = [0u8; 64];
        assert_eq!(
            encode_mlp(&[(2, 1)], Activation::Relu, &[1.0, 2.0], &mut out),
            Err(BlobError::ParamCountMismatch { expected: 3, found: 2 })
        );
    }

    #[test]
    fn gru_widths_out_of_range_are_refused() {
        // Hidden 65 > MAX_GRU_HIDDEN, inputs 0, outputs 23 > MAX_ACTIONS, inputs 195.
        for (i, h, o) in [(1, 65, 1), (0, 1, 1), (1, 0, 1), (1, 1, 23), (195, 1, 1)] {
            let expected = BlobError::GruWidth { inputs: i, hidden: h, outputs: o };
            assert_eq!(validate_gru(GruShape { inputs: i, hidden: h, outputs: o }), Err(expected));
            let mut out = [0u8; 64];
            assert_eq!(encode_gru(i, h, o, &[], &mut out), Err(expected));
        }
        // The largest allowed: 194 -> 64 -> 22, every parameter the capacity holds.
        let largest = GruShape { inputs: 194, hidden: 64, outputs: 22 };
        assert_eq!(validate_gru(largest), Ok(crate::capacity::AGENT_GRU_PARAMS as u32));
        // Hidden 65 in the bytes (a two-byte varint is not needed: 65 < 128).
        let mut bad = tiny_gru();
        bad[11] = 65;
        assert_eq!(parse_blob(&bad), Err(BlobError::GruWidth { inputs: 1, hidden: 65, outputs: 1 }));
    }

    #[test]
    fn gru_parameter_count_must_match_the_widths() {
        // 2 -> 2 -> 2: fc1 4 + 2, weight_ih and weight_hh 12 each, biases 6 each, fc2 4 + 2
        // = 48. A weight_hh of H * H = 4 instead of 3H * H = 12 leaves 40.
        let shape = GruShape { inputs: 2, hidden: 2, outputs: 2 };
        assert_eq!(shape.param_count(), 48);
        let mut out = [0u8; 512];
        let error = BlobError::GruParamCount { shape, expected: 48, found: 40 };
        assert_eq!(encode_gru(2, 2, 2, &[0.0; 40], &mut out), Err(error));
        extern crate std;
        use std::string::ToString;
        assert_eq!(
            error.to_string(),
            "GRU 2 -> 2 -> 2 needs 48 parameters (fc1 2x2 + 2, weight_ih and weight_hh 3x2x2 each, \
             bias_ih and bias_hh 3x2 each, fc2 2x2 + 2), got 40"
        );
        let mut bad = tiny_gru();
        bad[13] = 15;
        let shape = GruShape { inputs: 1, hidden: 1, outputs: 1 };
        assert_eq!(parse_blob(&bad), Err(BlobError::GruParamCount { shape, expected: 16, found: 15 }));
    }

    #[test]
    fn non_finite_parameters_are_refused() {
        let mut bad = TINY;
        // 0x7FC0_0000 is a quiet NaN; put it in the second parameter.
        bad[19..23].copy_from_slice(&[0x00, 0x00, 0xC0, 0x7F]);
        assert_eq!(parse_blob(&bad), Err(BlobError::NonFinite { index: 1 }));
        let mut out = [0u8; 64];
        assert_eq!(
            encode_mlp(&[(2, 1)], Activation::Relu, &[1.0, 2.0, f32::INFINITY], &mut out),
            Err(BlobError::NonFinite { index: 2 })
        );
        let mut bad = tiny_gru();
        // Negative infinity (0xFF80_0000) as parameter 5, the first of weight_hh (fc1 0-1,
        // weight_ih 2-4).
        bad[14 + 20..14 + 24].copy_from_slice(&[0x00, 0x00, 0x80, 0xFF]);
        assert_eq!(parse_blob(&bad), Err(BlobError::NonFinite { index: 5 }));
        let mut params = [0.5f32; 16];
        params[9] = f32::NAN;
        let mut out = [0u8; 128];
        assert_eq!(encode_gru(1, 1, 1, &params, &mut out), Err(BlobError::NonFinite { index: 9 }));
    }

    #[test]
    fn small_output_buffer() {
        let mut out = [0u8; 26];
        assert_eq!(
            encode_mlp(&[(2, 1)], Activation::Relu, &[1.0, -2.0, 0.5], &mut out),
            Err(BlobError::BufferTooSmall)
        );
    }
}
