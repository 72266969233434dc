//! Encoding MLP weight blobs for callers that are not Rust, so that the kernel's one blob
//! format (`turncoat_kernel::nn::blob`) is written by the kernel's own encoder everywhere.

use turncoat_kernel::capacity::MAX_BLOB_BYTES;
use turncoat_kernel::nn::blob::encode_mlp;

use crate::check::input_slice;
use crate::guard::guard;
use crate::snapshot::copy_variable;
use crate::status::{turncoat_status, Failure};
use crate::types::{turncoat_activation, turncoat_layer_shape};

/// Most header bytes of an MLP blob: magic 8, then varints (version 3, kind 5, activation 5,
/// layer count 5, four layers of 2 x 3, parameter count 5).
const MAX_BLOB_HEADER: usize = 8 + 3 + 5 + 5 + 5 + 4 * 6 + 5;

/// Encodes an MLP as a weight blob: `layers` gives each linear layer's shape, first layer
/// first; `params` holds, layer by layer, the weights row-major `[outputs][inputs]` (the
/// torch `Linear` layout) then the biases; `activation` (a `turncoat_activation`) follows
/// every layer but the last. The blob goes to `out` (`out_len` bytes) and its length to
/// `*written`; when `out_len` is too small nothing is copied, `*written` receives the length
/// needed and the status is BUFFER_TOO_SMALL (pass NULL and 0 to ask for the length).
///
/// # Safety
/// `layers` must hold `n_layers` shapes, `params` `n_params` floats, `out` `out_len`
/// writable bytes (each may be NULL with length 0); `written` must be writable.
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn turncoat_mlp_blob_encode(
    layers: *const turncoat_layer_shape,
    n_layers: usize,
    activation: u32,
    params: *const f32,
    n_params: usize,
    out: *mut u8,
    out_len: usize,
    written: *mut usize,
) -> turncoat_status {
    guard(|| {
        // SAFETY: `layers` holds `n_layers` shapes (the export's contract); `input_slice`
        // checks NULL, alignment and size first.
        let layers = unsafe { input_slice(layers, n_layers, "layers")? };
        // SAFETY: `params` holds `n_params` floats (the export's contract); checked the same way.
        let params = unsafe { input_slice(params, n_params, "params")? };
        let activation = turncoat_activation::kernel(activation)?;
        if params.len() > MAX_BLOB_BYTES / 4 {
            return Err(Failure::new(
                turncoat_status::MalformedBlob,
                format_args!("{} parameters do not fit a {MAX_BLOB_BYTES}-byte blob", params.len()),
            ));
        }
        let shapes: Vec<(u16, u16)> = layers.iter().map(|l| (l.inputs, l.outputs)).collect();
        // Sized for the largest header, so the encoder never runs out of room.
        let mut blob = vec![0u8; 4 * params.len() + MAX_BLOB_HEADER];
        let size = encode_mlp(&shapes, activation, params, &mut blob)
            .map_err(|e| Failure::new(turncoat_status::MalformedBlob, e))?;
        // SAFETY: `out` holds `out_len` writable bytes and `written` is writable (the export's
        // contract); the copy checks both before it writes.
        unsafe { copy_variable(&blob[..size], out, out_len, written, "out") }
    })
}
