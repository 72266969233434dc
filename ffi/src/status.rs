//! Status codes, the failure type every entry point returns internally, and the
//! thread-local last-error message.

use std::cell::RefCell;
use std::ffi::c_char;
use std::fmt::Display;

use turncoat_kernel::nn::blob::BlobError;
use turncoat_kernel::sim::snapshot::SnapshotError;
use turncoat_kernel::tmdp::policy::PolicyError;
use turncoat_kernel::tmdp::rnd::RndError;
use turncoat_kernel::tmdp::traitor_env::TraitorEnvError;
use turncoat_kernel::{ScenarioError, SliceError, StepError};

/// The result of every call. Numbers are stable: a code is never renumbered or reused.
#[allow(non_camel_case_types)]
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum turncoat_status {
    /// Success.
    Ok = 0,
    /// A required pointer (handle, buffer, output) was NULL.
    NullParameter = 1,
    /// An output buffer is shorter than what the call writes.
    BufferTooSmall = 2,
    /// An input array does not hold exactly the expected number of values.
    WrongLength = 3,
    /// An action is out of range or forbidden by its agent's availability mask.
    InvalidAction = 4,
    /// The episode has ended (won, lost, draw or truncated); reset before stepping.
    EpisodeOver = 5,
    /// A weight blob does not decode (magic, version, shapes, values).
    MalformedBlob = 6,
    /// Snapshot bytes do not decode, or describe another scenario, method, RND module or
    /// victim network, or an impossible state.
    MalformedSnapshot = 7,
    /// The scenario description is invalid (sizes, map name, method, beta, gamma, behaviour).
    InvalidScenario = 8,
    /// The library panicked; the message says where. Free the handle involved.
    Panic = 9,
    /// Another argument is invalid (a misaligned pointer, a handle given twice in a batch).
    InvalidArgument = 10,
    /// A well-formed blob does not fit the scenario (layer widths, victim count) or the
    /// kernel's network capacity.
    BlobMismatch = 11,
    /// The call needs an RND module and the environment has none.
    MissingRnd = 12,
    /// A kernel computation failed (a non-finite network output, say).
    KernelError = 13,
}

impl turncoat_status {
    /// The code's name as the header spells it, NUL-terminated.
    pub(crate) fn name_nul(self) -> &'static str {
        match self {
            Self::Ok => "TURNCOAT_STATUS_OK\0",
            Self::NullParameter => "TURNCOAT_STATUS_NULL_PARAMETER\0",
            Self::BufferTooSmall => "TURNCOAT_STATUS_BUFFER_TOO_SMALL\0",
            Self::WrongLength => "TURNCOAT_STATUS_WRONG_LENGTH\0",
            Self::InvalidAction => "TURNCOAT_STATUS_INVALID_ACTION\0",
            Self::EpisodeOver => "TURNCOAT_STATUS_EPISODE_OVER\0",
            Self::MalformedBlob => "TURNCOAT_STATUS_MALFORMED_BLOB\0",
            Self::MalformedSnapshot => "TURNCOAT_STATUS_MALFORMED_SNAPSHOT\0",
            Self::InvalidScenario => "TURNCOAT_STATUS_INVALID_SCENARIO\0",
            Self::Panic => "TURNCOAT_STATUS_PANIC\0",
            Self::InvalidArgument => "TURNCOAT_STATUS_INVALID_ARGUMENT\0",
            Self::BlobMismatch => "TURNCOAT_STATUS_BLOB_MISMATCH\0",
            Self::MissingRnd => "TURNCOAT_STATUS_MISSING_RND\0",
            Self::KernelError => "TURNCOAT_STATUS_KERNEL_ERROR\0",
        }
    }

    /// Every code, in numeric order (for tests and the name lookup).
    pub(crate) const ALL: [Self; 14] = [
        Self::Ok,
        Self::NullParameter,
        Self::BufferTooSmall,
        Self::WrongLength,
        Self::InvalidAction,
        Self::EpisodeOver,
        Self::MalformedBlob,
        Self::MalformedSnapshot,
        Self::InvalidScenario,
        Self::Panic,
        Self::InvalidArgument,
        Self::BlobMismatch,
        Self::MissingRnd,
        Self::KernelError,
    ];
}

/// Why an entry point failed: the code it returns and the message it leaves behind.
#[derive(Debug)]
pub(crate) struct Failure {
    pub status: turncoat_status,
    pub message: String,
}

impl Failure {
    pub fn new(status: turncoat_status, message: impl Display) -> Self {
        Self { status, message: message.to_string() }
    }
    pub fn null(what: &str) -> Self {
        Self::new(turncoat_status::NullParameter, format_args!("{what} is NULL"))
    }
    pub fn too_small(what: &str, found: usize, needed: usize) -> Self {
        Self::new(turncoat_status::BufferTooSmall, format_args!("{what} holds {found} values, {needed} needed"))
    }
    pub fn wrong_length(what: &str, found: usize, expected: usize) -> Self {
        Self::new(
            turncoat_status::WrongLength,
            format_args!("{what} holds {found} values, expected exactly {expected}"),
        )
    }
    pub fn scenario(message: impl Display) -> Self {
        Self::new(turncoat_status::InvalidScenario, message)
    }
    pub fn argument(message: impl Display) -> Self {
        Self::new(turncoat_status::InvalidArgument, message)
    }
    /// The same failure with `context: ` in front of its message.
    pub fn context(self, context: impl Display) -> Self {
        Self { status: self.status, message: format!("{context}: {}", self.message) }
    }
}

impl From<StepError> for Failure {
    fn from(e: StepError) -> Self {
        let status = match e {
            StepError::WrongActionCount { .. } => turncoat_status::WrongLength,
            StepError::ForbiddenAction { .. } => turncoat_status::InvalidAction,
            StepError::EpisodeOver => turncoat_status::EpisodeOver,
        };
        Self::new(status, e)
    }
}

impl From<SliceError> for Failure {
    fn from(e: SliceError) -> Self {
        let status = match e {
            SliceError::WrongLength { .. } => turncoat_status::BufferTooSmall,
            SliceError::NoSuchAgent { .. } => turncoat_status::InvalidArgument,
        };
        Self::new(status, e)
    }
}

impl From<SnapshotError> for Failure {
    fn from(e: SnapshotError) -> Self {
        let status = match e {
            SnapshotError::BufferTooSmall => turncoat_status::BufferTooSmall,
            _ => turncoat_status::MalformedSnapshot,
        };
        Self::new(status, e)
    }
}

impl From<ScenarioError> for Failure {
    fn from(e: ScenarioError) -> Self {
        Self::scenario(e)
    }
}

impl From<RndError> for Failure {
    fn from(e: RndError) -> Self {
        let status = match e {
            RndError::Blob { error: BlobError::CapacityExceeded { .. } | BlobError::WrongKind { .. }, .. } => {
                turncoat_status::BlobMismatch
            }
            RndError::Blob { .. } => turncoat_status::MalformedBlob,
            RndError::WrongShape { .. } | RndError::VictimCount { .. } => turncoat_status::BlobMismatch,
            _ => turncoat_status::KernelError,
        };
        Self::new(status, e)
    }
}

impl From<PolicyError> for Failure {
    fn from(e: PolicyError) -> Self {
        let status = match e {
            PolicyError::Blob(BlobError::CapacityExceeded { .. } | BlobError::WrongKind { .. }) => {
                turncoat_status::BlobMismatch
            }
            PolicyError::Blob(_) => turncoat_status::MalformedBlob,
            PolicyError::WrongShape { .. } => turncoat_status::BlobMismatch,
            PolicyError::Forward(_) => turncoat_status::KernelError,
        };
        Self::new(status, e)
    }
}

impl From<TraitorEnvError> for Failure {
    fn from(e: TraitorEnvError) -> Self {
        match e {
            TraitorEnvError::NoTraitors => Self::scenario(e),
            TraitorEnvError::MissingRnd => Self::new(turncoat_status::MissingRnd, e),
            TraitorEnvError::RndVictims { .. } => Self::new(turncoat_status::BlobMismatch, e),
            TraitorEnvError::Rnd(inner) => inner.into(),
            TraitorEnvError::Policy(inner) => inner.into(),
            TraitorEnvError::Step(inner) => inner.into(),
            TraitorEnvError::Slice(inner) => inner.into(),
            TraitorEnvError::Restore(_) => Self::new(turncoat_status::MalformedSnapshot, e),
            TraitorEnvError::NonFiniteReward => Self::new(turncoat_status::KernelError, e),
        }
    }
}

thread_local! {
    /// The message of the last failed call on this thread ("" after a successful one).
    static LAST_ERROR: RefCell<String> = const { RefCell::new(String::new()) };
}

pub(crate) fn set_last_error(message: String) {
    LAST_ERROR.with(|slot| *slot.borrow_mut() = message);
}

pub(crate) fn clear_last_error() {
    LAST_ERROR.with(|slot| slot.borrow_mut().clear());
}

/// Copies the last error into `buf` (NUL-terminated, truncated to fit); returns the full
/// message length in bytes without the NUL.
pub(crate) fn copy_last_error(buf: &mut [c_char]) -> usize {
    LAST_ERROR.with(|slot| {
        let message = slot.borrow();
        let bytes = message.as_bytes();
        if let Some(room) = buf.len().checked_sub(1) {
            let copied = bytes.len().min(room);
            for (dst, &src) in buf.iter_mut().zip(&bytes[..copied]) {
                *dst = src as c_char;
            }
            buf[copied] = 0;
        }
        bytes.len()
    })
}
