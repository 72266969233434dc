//! The learning curve: one row per evaluation, written as `metrics.csv`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use super::atomic::write_atomic;
use super::evaluate::EvalReport;

/// One evaluation of the greedy policy.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricsRow {
    /// Env steps trained on when the evaluation ran.
    pub steps: u64,
    pub test: EvalReport,
    /// Wall-clock seconds of training so far (summed over resumed sessions).
    pub wall_seconds: f64,
}

/// The CSV header of `metrics.csv`.
pub const CSV_HEADER: &str =
    "steps,test_win_rate,test_return,test_mean_allied_deaths,test_mean_steps,test_episodes,wall_seconds";

/// `rows` as CSV text.
pub fn to_csv(rows: &[MetricsRow]) -> String {
    let mut out = String::from(CSV_HEADER);
    out.push('\n');
    for r in rows {
        let t = &r.test;
        // Writing into a String cannot fail.
        let _ = writeln!(
            out,
            "{},{:.4},{:.4},{:.4},{:.2},{},{:.1}",
            r.steps, t.win_rate, t.mean_return, t.mean_allied_deaths, t.mean_steps, t.episodes, r.wall_seconds
        );
    }
    out
}

/// Rewrites `path` with every row so far (atomically, so a kill leaves the last good curve).
pub fn write_csv(path: &Path, rows: &[MetricsRow]) -> Result<()> {
    write_atomic(path, to_csv(rows).as_bytes())
}
