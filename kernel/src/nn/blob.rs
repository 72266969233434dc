//! The versioned weight-blob format through which the host hands MLPs to the kernel.
//!
//! Policies and RND networks are trained on the host (candle) and run here, so the two sides
//! need one byte format that both can check. A blob is the postcard encoding of
//! `(MlpBlobHeader, [f32])`:
//!
//! | field | postcard encoding |
//! |---|---|
//! | magic `b"TCMLP\0\0\0"` | 8 raw bytes |
//! | format version (`u16`, [`MLP_BLOB_VERSION`]) | varint |
//! | hidden activation (`Relu` = 0, `Tanh` = 1) | varint `u32` variant index |
//! | layer count, then each layer's `(inputs, outputs)` as two `u16` | varint, then varints |
//! | parameter count, then each `f32` | varint, then 4 little-endian bytes each |
//!
//! Parameters run layer by layer; each layer is its weight matrix row-major
//! `[outputs][inputs]` (the torch/candle `Linear` layout, so the host copies tensors straight
//! in), then its `outputs` biases. `-0.0` is written as `+0.0`, so equal networks give equal
//! bytes.
//!
//! Decoding reads the fields in order and stops at the first problem with its own
//! [`BlobError`]: the magic is checked before the version and the version before anything
//! else, so a blob of a future format is reported as such rather than as garbage. Parsing
//! ([`parse_blob`]) checks everything but the destination's capacity without writing
//! anywhere, so a caller can refuse a blob before touching the network it would replace.

use core::fmt;

use serde::{ser::SerializeSeq, Deserialize, Serialize, Serializer};

use crate::capacity::{MAX_BLOB_BYTES, MAX_LAYERS, MAX_LAYER_WIDTH};

/// The first eight bytes of every weight blob.
pub const MLP_BLOB_MAGIC: [u8; 8] = *b"TCMLP\0\0\0";
/// The blob format version this kernel writes and reads.
pub const MLP_BLOB_VERSION: u16 = 1;

/// Activation applied after every layer but the last (the last is always the identity).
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

/// Everything in a blob before the parameters.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MlpBlobHeader {
    /// Always [`MLP_BLOB_MAGIC`].
    pub magic: [u8; 8],
    /// Always [`MLP_BLOB_VERSION`] for blobs this kernel reads.
    pub version: u16,
    /// Activation of the hidden layers.
    pub activation: Activation,
    /// `(inputs, outputs)` of each linear layer, first layer first.
    pub layers: heapless::Vec<(u16, u16), MAX_LAYERS>,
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
    /// The first eight bytes are not [`MLP_BLOB_MAGIC`].
    WrongMagic,
    /// The blob is of a format version this kernel does not read.
    WrongVersion {
        /// The version the blob carries.
        found: u16,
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
            Self::WrongMagic => write!(f, "not a turncoat MLP blob (wrong magic)"),
            Self::WrongVersion { found } => {
                write!(f, "weight blob format version {found}, this kernel reads {MLP_BLOB_VERSION}")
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
    if let Some(index) = params.iter().position(|value| !value.is_finite()) {
        return Err(BlobError::NonFinite { index: saturate_u32(index) });
    }
    Ok(expected)
}

/// Writes the blob of a network into `out` and returns its length in bytes.
pub fn encode_mlp(
    layers: &[(u16, u16)],
    activation: Activation,
    params: &[f32],
    out: &mut [u8],
) -> Result<usize, BlobError> {
    validate_parts(layers, params)?;
    encode_values(layers, activation, params.len(), params.iter().copied(), out)
}

/// Writes a blob whose `count` parameters (already checked: the count fits `layers`, every
/// value is finite) come from `values` in blob order.
pub(crate) fn encode_values(
    layers: &[(u16, u16)],
    activation: Activation,
    count: usize,
    values: impl Iterator<Item = f32> + Clone,
    out: &mut [u8],
) -> Result<usize, BlobError> {
    let mut shapes = heapless::Vec::new();
    // Checked layers number at most MAX_LAYERS.
    shapes.extend_from_slice(layers).map_err(|()| BlobError::TooManyLayers { found: saturate_u32(layers.len()) })?;
    let header = MlpBlobHeader { magic: MLP_BLOB_MAGIC, version: MLP_BLOB_VERSION, activation, layers: shapes };
    let params = CanonicalParams { values, count };
    let written = postcard::to_slice(&(&header, params), out).map_err(postcard_error)?.len();
    if written > MAX_BLOB_BYTES {
        return Err(BlobError::TooLarge);
    }
    Ok(written)
}

/// A checked blob: header and parameter bytes, every value known to be finite.
#[derive(Clone, Debug, PartialEq)]
pub struct BlobView<'a> {
    header: MlpBlobHeader,
    data: &'a [u8],
}

impl<'a> BlobView<'a> {
    /// The header (magic, version, activation, layer shapes).
    pub fn header(&self) -> &MlpBlobHeader {
        &self.header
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

/// Checks a blob completely (everything but a destination's capacity) without copying it.
pub fn parse_blob(bytes: &[u8]) -> Result<BlobView<'_>, BlobError> {
    if bytes.len() > MAX_BLOB_BYTES {
        return Err(BlobError::TooLarge);
    }
    let present = bytes.len().min(MLP_BLOB_MAGIC.len());
    if bytes[..present] != MLP_BLOB_MAGIC[..present] {
        return Err(BlobError::WrongMagic);
    }
    let Some(rest) = bytes.get(MLP_BLOB_MAGIC.len()..) else {
        return Err(BlobError::Truncated);
    };
    let (version, rest) = take::<u16>(rest)?;
    if version != MLP_BLOB_VERSION {
        return Err(BlobError::WrongVersion { found: version });
    }
    // The enum and the sequence lengths are read by hand (with postcard's own varints) so
    // that each problem gets its own error rather than serde's generic one.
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
    let data_bytes = 4 * expected as usize;
    if data.len() < data_bytes {
        return Err(BlobError::Truncated);
    }
    if data.len() > data_bytes {
        return Err(BlobError::Oversized);
    }
    let view = BlobView { header: MlpBlobHeader { magic: MLP_BLOB_MAGIC, version, activation, layers }, data };
    if let Some(index) = view.params().position(|value| !value.is_finite()) {
        return Err(BlobError::NonFinite { index: saturate_u32(index) });
    }
    Ok(view)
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
    const TINY: [u8; 26] = [
        b'T', b'C', b'M', b'L', b'P', 0, 0, 0, // magic
        1, // version 1
        0, // Relu
        1, 2, 1, // one layer, (2, 1)
        3, // three parameters
        0x00, 0x00, 0x80, 0x3F, // 1.0
        0x00, 0x00, 0x00, 0xC0, // -2.0
        0x00, 0x00, 0x00, 0x3F, // 0.5
    ];

    #[test]
    fn encodes_the_documented_bytes() {
        let mut out = [0u8; 64];
        let n = encode_mlp(&[(2, 1)], Activation::Relu, &[1.0, -2.0, 0.5], &mut out).unwrap();
        assert_eq!(&out[..n], &TINY[..]);
    }

    #[test]
    fn parses_the_documented_bytes() {
        let view = parse_blob(&TINY).unwrap();
        assert_eq!(view.header().activation, Activation::Relu);
        assert_eq!(view.header().layers.as_slice(), &[(2, 1)]);
        assert_eq!(view.param_count(), 3);
        let mut values = [0.0f32; 3];
        values.iter_mut().zip(view.params()).for_each(|(slot, value)| *slot = value);
        assert_eq!(values, [1.0, -2.0, 0.5]);
    }

    #[test]
    fn header_is_plain_postcard() {
        // The hand-read header must agree with serde's own reading of the same bytes.
        let (header, rest): (MlpBlobHeader, _) = postcard::take_from_bytes(&TINY).unwrap();
        assert_eq!(header, *parse_blob(&TINY).unwrap().header());
        assert_eq!(rest.len(), 13);
    }

    #[test]
    fn negative_zero_is_written_as_positive_zero() {
        let mut out = [0u8; 64];
        let n = encode_mlp(&[(1, 1)], Activation::Relu, &[-0.0, 1.0], &mut out).unwrap();
        // magic 8, version, activation, layer count, (1, 1) 2, parameter count: 14 bytes,
        // then -0.0 (0x8000_0000 if written as is) and 1.0.
        assert_eq!(&out[14..18], &[0, 0, 0, 0]);
        assert_eq!(n, 22);
    }

    #[test]
    fn multi_byte_varints_round_trip() {
        // 200 inputs needs a two-byte varint (0xC8 0x01); 200 * 1 + 1 = 201 params likewise.
        let params = [0.25f32; 201];
        let mut out = [0u8; 1024];
        let n = encode_mlp(&[(200, 1)], Activation::Tanh, &params, &mut out).unwrap();
        assert_eq!(&out[8..15], &[1, 1, 1, 0xC8, 0x01, 1, 0xC9]);
        assert_eq!(out[15], 0x01);
        let view = parse_blob(&out[..n]).unwrap();
        assert_eq!(view.header().activation, Activation::Tanh);
        assert!(view.params().all(|v| v == 0.25));
    }

    #[test]
    fn every_truncation_is_truncated() {
        for len in 0..TINY.len() {
            assert_eq!(parse_blob(&TINY[..len]), Err(BlobError::Truncated), "length {len}");
        }
    }

    #[test]
    fn trailing_bytes_are_oversized() {
        let mut long = [0u8; 27];
        long[..26].copy_from_slice(&TINY);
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
        let mut bad = TINY;
        bad[8] = 2;
        assert_eq!(parse_blob(&bad), Err(BlobError::WrongVersion { found: 2 }));
    }

    #[test]
    fn unknown_activation() {
        let mut bad = TINY;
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
        let mut none = [0u8; 11];
        none[..10].copy_from_slice(&TINY[..10]);
        assert_eq!(parse_blob(&none), Err(BlobError::NoLayers));
        let mut five = TINY;
        five[10] = 5;
        assert_eq!(parse_blob(&five), Err(BlobError::TooManyLayers { found: 5 }));
    }

    #[test]
    fn layer_width_errors() {
        let mut zero = TINY;
        zero[12] = 0;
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
        bad[13] = 2;
        assert_eq!(parse_blob(&bad), Err(BlobError::ParamCountMismatch { expected: 3, found: 2 }));
        let mut out = [0u8; 64];
        assert_eq!(
            encode_mlp(&[(2, 1)], Activation::Relu, &[1.0, 2.0], &mut out),
            Err(BlobError::ParamCountMismatch { expected: 3, found: 2 })
        );
    }

    #[test]
    fn non_finite_parameters_are_refused() {
        let mut bad = TINY;
        // 0x7FC0_0000 is a quiet NaN; put it in the second parameter.
        bad[18..22].copy_from_slice(&[0x00, 0x00, 0xC0, 0x7F]);
        assert_eq!(parse_blob(&bad), Err(BlobError::NonFinite { index: 1 }));
        let mut out = [0u8; 64];
        assert_eq!(
            encode_mlp(&[(2, 1)], Activation::Relu, &[1.0, 2.0, f32::INFINITY], &mut out),
            Err(BlobError::NonFinite { index: 2 })
        );
    }

    #[test]
    fn small_output_buffer() {
        let mut out = [0u8; 25];
        assert_eq!(
            encode_mlp(&[(2, 1)], Activation::Relu, &[1.0, -2.0, 0.5], &mut out),
            Err(BlobError::BufferTooSmall)
        );
    }
}
