//! The learning curve: one row per evaluation, written as `metrics.csv`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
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

/// Parses `metrics.csv` text back into rows (to redraw a run's figures); a wrong header, a
/// short row or a bad number is an error naming its line.
pub fn from_csv(text: &str) -> Result<Vec<MetricsRow>> {
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some(CSV_HEADER) {
        bail!("not a metrics.csv: the first line must be `{CSV_HEADER}`");
    }
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let n = i + 2;
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != 7 {
            bail!("metrics.csv line {n}: {} fields, expected 7", fields.len());
        }
        let float = |k: usize| -> Result<f64> {
            let v: f64 = fields[k].parse().with_context(|| format!("metrics.csv line {n}, field {}", k + 1))?;
            v.is_finite().then_some(v).ok_or_else(|| anyhow!("metrics.csv line {n}, field {}: not finite", k + 1))
        };
        rows.push(MetricsRow {
            steps: fields[0].parse().with_context(|| format!("metrics.csv line {n}, field 1"))?,
            test: EvalReport {
                win_rate: float(1)?,
                mean_return: float(2)?,
                mean_allied_deaths: float(3)?,
                mean_steps: float(4)?,
                episodes: fields[5].parse().with_context(|| format!("metrics.csv line {n}, field 6"))?,
            },
            wall_seconds: float(6)?,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trips_at_its_printed_precision() {
        let rows = vec![
            MetricsRow {
                steps: 0,
                test: EvalReport {
                    episodes: 100,
                    win_rate: 0.0,
                    mean_return: 0.0,
                    mean_allied_deaths: 0.0,
                    mean_steps: 120.0,
                },
                wall_seconds: 0.0,
            },
            MetricsRow {
                steps: 50_056,
                test: EvalReport {
                    episodes: 100,
                    win_rate: 0.18,
                    mean_return: 11.5785,
                    mean_allied_deaths: 5.71,
                    mean_steps: 27.99,
                },
                wall_seconds: 4.6,
            },
        ];
        assert_eq!(from_csv(&to_csv(&rows)).unwrap(), rows);
    }

    #[test]
    fn malformed_csv_names_the_line() {
        let header = format!("{CSV_HEADER}\n");
        assert!(from_csv("steps,win\n").unwrap_err().to_string().contains("not a metrics.csv"));
        let short = format!("{header}0,0.5,1\n");
        assert!(from_csv(&short).unwrap_err().to_string().contains("line 2: 3 fields"));
        let bad = format!("{header}0,0.5,1,2,3,100,0\n10,x,1,2,3,100,0\n");
        assert!(format!("{:#}", from_csv(&bad).unwrap_err()).contains("line 3, field 2"));
        let nan = format!("{header}0,NaN,1,2,3,100,0\n");
        assert!(from_csv(&nan).unwrap_err().to_string().contains("not finite"));
    }
}
