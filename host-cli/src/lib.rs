//! The host side of turncoat: the command line and the tools around the kernel.
//!
//! The kernel (`turncoat-kernel`) is `no_std` and allocation-free; this crate is where files,
//! clocks, progress bars and growable buffers live. So far it plays episodes with scripted
//! or frozen-network allied behaviour and prints the balance table ([`play`], [`summary`]),
//! records them ([`replay`]), re-simulates recordings bit for bit ([`verify`]) and trains
//! the victims (QMIX, VDN, MAPPO: [`train`]). The RND predictor's training will come here too.
//!
//! The binary `turncoat` is a thin wrapper over [`cli`].

/// mimalloc instead of the system allocator, for every binary that links the host (the CLI,
/// its tests, the benches): candle allocates a fresh buffer per tensor op, and glibc hands
/// large freed buffers back to the kernel, so each op of a training update page-faults its
/// output in again (about a fifth of an update's time on `8m`). mimalloc keeps them.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

pub mod cli;
pub mod env;
pub mod figures;
pub mod fixture;
pub mod play;
pub mod read_capped;
pub mod replay;
pub mod rnd;
pub mod shipped;
pub mod stack;
pub mod study;
pub mod summary;
pub mod train;
pub mod traitors;
pub mod verify;
pub mod view;
