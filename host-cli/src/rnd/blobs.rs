//! The RND blobs a traitor environment's potential is built from: the target, the predictor
//! and the recipe's settings, as `pretrain-rnd` writes them and a traitor run refreshes them.

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use turncoat_kernel::tmdp::rnd::Rnd;
use turncoat_kernel::tmdp::rnd_rules::{PotentialRules, RndSettings, MAX_SETTINGS_BYTES};
use turncoat_kernel::Scenario;

use super::{PREDICTOR_BLOB, SETTINGS_BLOB, TARGET_BLOB};
use crate::atomic::write_atomic;

/// The RND blobs of a `pretrain-rnd` folder (or a refreshed predictor), and the recipe's
/// settings (rules, input statistics, scale).
#[derive(Clone, Debug, PartialEq)]
pub struct RndBlobs {
    pub target: Vec<u8>,
    pub predictor: Vec<u8>,
    pub settings: RndSettings,
}

impl RndBlobs {
    /// Networks of the paper's recipe (identity statistics) for `victims` victims.
    pub fn paper(target: Vec<u8>, predictor: Vec<u8>, victims: usize) -> Self {
        Self { target, predictor, settings: RndSettings::identity(PotentialRules::PAPER, 2 * victims) }
    }

    /// Reads `dir/rnd-target.blob`, `dir/rnd-predictor.blob` and `dir/rnd-settings.blob` (a
    /// folder without settings is of the paper's recipe) and checks them against
    /// `scenario`'s victims.
    pub fn read(dir: &Path, scenario: &Scenario) -> Result<Self> {
        let read = |name: &str| -> Result<Vec<u8>> {
            let path = dir.join(name);
            std::fs::read(&path).with_context(|| {
                format!("cannot read {} (is {} a pretrain-rnd output?)", path.display(), dir.display())
            })
        };
        let settings_path = dir.join(SETTINGS_BLOB);
        let settings = if settings_path.exists() {
            RndSettings::decode(&read(SETTINGS_BLOB)?).map_err(|e| anyhow!("{}: {e}", settings_path.display()))?
        } else {
            RndSettings::identity(PotentialRules::PAPER, 2 * scenario.victims())
        };
        let blobs = Self { target: read(TARGET_BLOB)?, predictor: read(PREDICTOR_BLOB)?, settings };
        blobs.check(scenario).with_context(|| format!("RND blobs in {} refused", dir.display()))?;
        Ok(blobs)
    }

    /// The kernel's module of these blobs for `scenario`'s victims.
    pub fn check(&self, scenario: &Scenario) -> Result<()> {
        self.boxed_rnd(scenario.victims())?;
        Ok(())
    }

    /// The settings' blob.
    pub fn settings_blob(&self) -> Result<Vec<u8>> {
        let mut out = vec![0u8; MAX_SETTINGS_BYTES];
        let n = self.settings.encode(&mut out).map_err(|e| anyhow!("{e}"))?;
        out.truncate(n);
        Ok(out)
    }

    /// Writes the three blobs into `dir` (atomically, each).
    pub fn write(&self, dir: &Path) -> Result<()> {
        write_atomic(&dir.join(TARGET_BLOB), &self.target)?;
        write_atomic(&dir.join(PREDICTOR_BLOB), &self.predictor)?;
        write_atomic(&dir.join(SETTINGS_BLOB), &self.settings_blob()?)
    }

    /// The kernel's RND module of these blobs for `victims` victims, on the heap (it is a few
    /// hundred KiB of inline networks).
    #[inline(never)]
    pub fn boxed_rnd(&self, victims: usize) -> Result<Box<Rnd>> {
        match Rnd::with_settings(&self.target, &self.predictor, self.settings, victims) {
            Ok(rnd) => Ok(Box::new(rnd)),
            Err(e) => Err(anyhow!("RND blobs refused: {e}")),
        }
    }
}
