//! MAPPO (placeholder until implemented).

use std::collections::HashMap;

use anyhow::{bail, Result};
use candle_core::Tensor;
use turncoat_kernel::rng::KernelRng;

use super::options::TrainOptions;
use super::session::{Algorithm, Counters, RoundReport};

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MappoConfig;

pub struct MappoAlgorithm;

impl MappoAlgorithm {
    pub fn new(_opts: &TrainOptions, _config: MappoConfig, _init: &mut KernelRng) -> Result<Self> {
        bail!("mappo is not implemented yet")
    }
}

impl Algorithm for MappoAlgorithm {
    fn round(&mut self, _: &Counters, _: &mut KernelRng) -> Result<RoundReport> {
        bail!("mappo is not implemented yet")
    }
    fn victim_blob(&self) -> Result<Vec<u8>> {
        bail!("mappo is not implemented yet")
    }
    fn export(&self, _: &mut HashMap<String, Tensor>) -> Result<()> {
        Ok(())
    }
    fn import(&mut self, _: &HashMap<String, Tensor>) -> Result<()> {
        Ok(())
    }
    fn state(&self) -> Result<serde_json::Value> {
        Ok(serde_json::Value::Null)
    }
    fn diagnostics(&self) -> String {
        String::new()
    }
    fn restore_state(&mut self, _: serde_json::Value) -> Result<()> {
        Ok(())
    }
}
