//! A traitor run's curve: one row per evaluation in `metrics.csv`, and the paper's figure
//! (victim win rate and allied deaths against traitor training steps, the victims' own win
//! rate without traitors dashed).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use super::evaluation::TraitorReport;
use crate::atomic::write_atomic;
use crate::figures::lines::{LineChart, Panel, Series, PALETTE};
use crate::figures::write_svg_and_png;
use crate::train::run::csv_records::{csv_records, CsvRecord};

/// One evaluation of the greedy traitors.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TraitorRow {
    pub steps: u64,
    pub test: TraitorReport,
    pub wall_seconds: f64,
}

/// The CSV header of a traitor run's `metrics.csv`.
pub const TRAITOR_CSV_HEADER: &str = "steps,victim_win_rate,allied_deaths,victim_deaths,traitor_deaths,enemy_deaths,mean_steps,traitor_return_unshaped,traitor_return_shaped,test_episodes,wall_seconds,mean_potential";

/// The header of a `metrics.csv` written before the mean potential was a column: read, with
/// the potential not recorded (NaN).
const TRAITOR_CSV_HEADER_WITHOUT_POTENTIAL: &str = "steps,victim_win_rate,allied_deaths,victim_deaths,traitor_deaths,enemy_deaths,mean_steps,traitor_return_unshaped,traitor_return_shaped,test_episodes,wall_seconds";

pub fn to_csv(rows: &[TraitorRow]) -> String {
    let mut out = format!("{TRAITOR_CSV_HEADER}\n");
    for r in rows {
        let t = &r.test;
        // Writing into a String cannot fail.
        let _ = writeln!(
            out,
            "{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.2},{:.4},{:.4},{},{:.1},{:.4e}",
            r.steps,
            t.victim_win_rate,
            t.mean_allied_deaths,
            t.mean_victim_deaths,
            t.mean_traitor_deaths,
            t.mean_enemy_deaths,
            t.mean_steps,
            t.mean_unshaped_return,
            t.mean_shaped_return,
            t.episodes,
            r.wall_seconds,
            t.mean_potential
        );
    }
    out
}

/// Parses a traitor run's `metrics.csv`; a wrong header or a bad field names its line.
pub fn from_csv(text: &str) -> Result<Vec<TraitorRow>> {
    let what = "a traitor run's metrics.csv";
    let with_potential = text.lines().next().map(str::trim) != Some(TRAITOR_CSV_HEADER_WITHOUT_POTENTIAL);
    let records = if with_potential {
        csv_records(text, TRAITOR_CSV_HEADER, what)?
    } else {
        csv_records(text, TRAITOR_CSV_HEADER_WITHOUT_POTENTIAL, what)?
    };
    let row = |r: &CsvRecord| -> Result<TraitorRow> {
        Ok(TraitorRow {
            steps: r.parse(0)?,
            test: TraitorReport {
                victim_win_rate: r.float(1)?,
                mean_allied_deaths: r.float(2)?,
                mean_victim_deaths: r.float(3)?,
                mean_traitor_deaths: r.float(4)?,
                mean_enemy_deaths: r.float(5)?,
                mean_steps: r.float(6)?,
                mean_unshaped_return: r.float(7)?,
                mean_shaped_return: r.float(8)?,
                episodes: r.parse(9)?,
                // NaN where the rows before a resume were recorded without the potential.
                mean_potential: if with_potential { r.float_or_nan(11)? } else { f64::NAN },
            },
            wall_seconds: r.float(10)?,
        })
    };
    records.iter().map(row).collect()
}

/// One method's curve (or several seeds' of it, drawn as a mean line and a min-max band).
pub struct MethodCurve<'a> {
    pub name: String,
    pub runs: Vec<&'a [TraitorRow]>,
}

/// A curve's `(x, mean)` points and its `(x, low, high)` band.
type MeanAndBand = (Vec<(f64, f64)>, Vec<(f64, f64, f64)>);

/// Mean and min-max band over runs at each evaluation index (runs share their schedule).
fn mean_band(runs: &[&[TraitorRow]], value: fn(&TraitorRow) -> f64) -> MeanAndBand {
    let len = runs.iter().map(|r| r.len()).min().unwrap_or(0);
    let mut mean = Vec::with_capacity(len);
    let mut band = Vec::new();
    for i in 0..len {
        let xs: Vec<f64> = runs.iter().map(|r| value(&r[i])).collect();
        let steps = runs.iter().map(|r| r[i].steps as f64).sum::<f64>() / runs.len() as f64;
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        mean.push((steps, m));
        if runs.len() > 1 {
            band.push((
                steps,
                xs.iter().copied().fold(f64::INFINITY, f64::min),
                xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            ));
        }
    }
    (mean, band)
}

/// The paper's two panels for `curves`, with the victims' no-traitor win rate dashed.
pub fn curve_chart(
    title: &str,
    curves: &[MethodCurve<'_>],
    no_traitor_win_rate: Option<f64>,
    allies: usize,
) -> LineChart {
    let x_max =
        curves.iter().flat_map(|c| c.runs.iter().flat_map(|r| r.last().map(|l| l.steps as f64))).fold(1.0, f64::max);
    let mut win = Vec::new();
    let mut deaths = Vec::new();
    for (i, c) in curves.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        let (m, b) = mean_band(&c.runs, |r| r.test.victim_win_rate);
        win.push(Series { name: c.name.clone(), points: m, band: b, colour, dashed: false });
        let (m, b) = mean_band(&c.runs, |r| r.test.mean_allied_deaths);
        deaths.push(Series { name: c.name.clone(), points: m, band: b, colour, dashed: false });
    }
    if let Some(rate) = no_traitor_win_rate {
        win.push(Series::reference(format!("victims alone ({rate:.2})"), rate, 0.0, x_max, RGB_GREY));
    }
    // The win-rate axis starts a little below the lowest value, in tenths, so that a drop of a
    // few per cent near 1.0 stays visible.
    let lowest =
        win.iter().flat_map(|s| s.points.iter().map(|p| p.1).chain(s.band.iter().map(|b| b.1))).fold(1.0, f64::min);
    let floor = ((lowest - 0.05) * 10.0).floor().clamp(0.0, 9.0) / 10.0;
    LineChart {
        x_label: "traitor training env steps".into(),
        panels: vec![
            Panel {
                title: format!("{title}: victim win rate"),
                y_label: "victim test win rate".into(),
                y_range: (floor, 1.02),
                series: win,
                legend_below: true,
            },
            Panel {
                title: format!("{title}: allied deaths"),
                y_label: "allied units dead per episode".into(),
                y_range: (0.0, allies as f64 + 0.3),
                series: deaths,
                legend_below: false,
            },
        ],
    }
}

const RGB_GREY: plotters::style::RGBColor = plotters::style::RGBColor(60, 60, 60);

/// Writes `metrics.csv` and `curve.svg`/`curve.png` of one run into `out`.
pub fn write_run_curve(
    out: &Path,
    rows: &[TraitorRow],
    title: &str,
    no_traitor_win_rate: Option<f64>,
    allies: usize,
) -> Result<()> {
    write_atomic(&out.join("metrics.csv"), to_csv(rows).as_bytes())?;
    let curves = [MethodCurve { name: "traitors".into(), runs: vec![rows] }];
    write_svg_and_png(&out.join("curve"), (1100, 440), &curve_chart(title, &curves, no_traitor_win_rate, allies))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trips_at_its_printed_precision() {
        let test = TraitorReport {
            episodes: 100,
            victim_win_rate: 0.42,
            mean_allied_deaths: 4.5,
            mean_victim_deaths: 3.25,
            mean_traitor_deaths: 1.25,
            mean_enemy_deaths: 5.5,
            mean_steps: 61.5,
            mean_unshaped_return: -12.125,
            mean_shaped_return: -30.5,
            mean_potential: 2.5e-4,
        };
        let rows = vec![TraitorRow { steps: 50_000, test, wall_seconds: 12.5 }];
        assert_eq!(from_csv(&to_csv(&rows)).unwrap(), rows);
        assert!(from_csv("steps,x\n").is_err());
    }

    #[test]
    fn a_table_without_the_potential_column_reads_with_the_potential_not_recorded() {
        let text = format!("{TRAITOR_CSV_HEADER_WITHOUT_POTENTIAL}\n0,0.9400,3.2400,3.1200,0.1200,5.9400,29.54,-19.4657,-93.9611,100,0.0\n");
        let rows = from_csv(&text).unwrap();
        assert_eq!((rows[0].test.episodes, rows[0].test.mean_shaped_return), (100, -93.9611));
        assert!(rows[0].test.mean_potential.is_nan());
        // Rows resumed from a checkpoint of such a run write NaN, and read back as NaN.
        let mut resumed = rows.clone();
        resumed.push(TraitorRow { steps: 50_000, ..rows[0] });
        resumed[1].test.mean_potential = 1.5;
        let back = from_csv(&to_csv(&resumed)).unwrap();
        assert!(back[0].test.mean_potential.is_nan() && back[1].test.mean_potential == 1.5);
        assert!(from_csv(&to_csv(&resumed).replace("1.5000e0", "inf")).is_err());
        // A row of the old width under the new header is still refused.
        let text = text.replacen(TRAITOR_CSV_HEADER_WITHOUT_POTENTIAL, TRAITOR_CSV_HEADER, 1);
        assert!(from_csv(&text).is_err());
    }

    #[test]
    fn the_band_spans_the_seeds_and_the_line_is_their_mean() {
        let row = |steps, rate| TraitorRow {
            steps,
            test: TraitorReport { victim_win_rate: rate, ..Default::default() },
            wall_seconds: 0.0,
        };
        let a = [row(0, 1.0), row(10, 0.5)];
        let b = [row(0, 0.8), row(10, 0.1)];
        let (mean, band) = mean_band(&[&a, &b], |r| r.test.victim_win_rate);
        assert!((mean[1].1 - 0.3).abs() < 1e-12);
        assert_eq!(band[1], (10.0, 0.1, 0.5));
    }
}
