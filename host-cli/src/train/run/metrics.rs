//! The learning curve: one row per evaluation, written as `metrics.csv`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use super::csv_records::{csv_records, CsvRecord};
use super::victim_evaluation::EvalReport;
use crate::atomic::write_atomic;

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
    let records = csv_records(text, CSV_HEADER, "a metrics.csv")?;
    let row = |r: &CsvRecord| -> Result<MetricsRow> {
        Ok(MetricsRow {
            steps: r.parse(0)?,
            test: EvalReport {
                win_rate: r.float(1)?,
                mean_return: r.float(2)?,
                mean_allied_deaths: r.float(3)?,
                mean_steps: r.float(4)?,
                episodes: r.parse(5)?,
            },
            wall_seconds: r.float(6)?,
        })
    };
    records.iter().map(row).collect()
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
