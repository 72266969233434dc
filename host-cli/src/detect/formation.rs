//! Where the allies start. The kernel spawns allied unit `k` in slot `k` of its formation,
//! so the traitors, who come last, always start in the back row: a detector that saw the
//! kernel's spawns would learn the slot, which is the unit index by another name. Training
//! episodes therefore deal the allies' spawn points out at random (the same points, in a
//! permuted order), so that a starting position says nothing about the label; tests may
//! use either formation.

use anyhow::{anyhow, Result};
use turncoat_kernel::capacity::MAX_SNAPSHOT_BYTES;
use turncoat_kernel::tmdp::traitor_env::{TraitorEnv, TRAITOR_SNAPSHOT_BYTES};
use turncoat_kernel::{Point, World};

use super::episodes::shuffled_order;

/// Generator stream of the dealt spawn points (the unit order uses another).
const FORMATION_RNG_STREAM: u64 = 5;

/// How the allies start an episode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
pub enum Formation {
    /// The kernel's: ally `k` in slot `k`, traitors in the back row.
    #[default]
    Kernel,
    /// The kernel's spawn points dealt to the allies in an order drawn from the seed.
    Shuffled,
}

impl Formation {
    pub fn name(self) -> &'static str {
        match self {
            Self::Kernel => "kernel",
            Self::Shuffled => "shuffled",
        }
    }
}

/// Deals `world`'s allied spawn points out in an order drawn from `seed` (at the reset).
pub fn deal_spawns(world: &mut World, seed: u64) -> Result<()> {
    let allies = world.scenario().allies();
    let points: Vec<Point> = world.units()[..allies].iter().map(|u| u.pos).collect();
    for (unit, &from) in shuffled_order(allies, seed, FORMATION_RNG_STREAM).iter().enumerate() {
        world.place_unit(unit, points[from]).map_err(|e| anyhow!("cannot place ally {unit}: {e}"))?;
    }
    Ok(())
}

/// [`deal_spawns`] inside a traitor environment at its reset, through its snapshot: the
/// world inside is replaced by the dealt one, everything else is restored as it was.
pub fn deal_spawns_in(env: &mut TraitorEnv, seed: u64) -> Result<()> {
    let mut buf = vec![0u8; TRAITOR_SNAPSHOT_BYTES];
    let n = env.snapshot(&mut buf).map_err(|e| anyhow!("traitor snapshot: {e}"))?;
    let bytes = &buf[..n];
    let malformed = |e: postcard::Error| anyhow!("traitor snapshot: {e}");
    // Magic, version, method byte and RND victims come before the world (traitor_env's table).
    let (_, rest) = postcard::take_from_bytes::<([u8; 4], u16, u8, u8)>(bytes).map_err(malformed)?;
    let head = n - rest.len();
    let (world_bytes, tail) = postcard::take_from_bytes::<&[u8]>(rest).map_err(malformed)?;
    let mut world = World::from_snapshot(world_bytes).map_err(|e| anyhow!("world snapshot: {e}"))?;
    deal_spawns(&mut world, seed)?;
    let mut world_buf = vec![0u8; MAX_SNAPSHOT_BYTES];
    let world_len = world.snapshot(&mut world_buf).map_err(|e| anyhow!("world snapshot: {e}"))?;
    let mut out = bytes[..head].to_vec();
    out.extend(postcard::to_stdvec(&world_buf[..world_len]).map_err(malformed)?);
    out.extend_from_slice(tail);
    env.restore(&out).map_err(|e| anyhow!("cannot restore the dealt formation: {e}"))
}
