//! The study's figures across cells, as the paper lays its grid out:
//! - per cell run with several victim algorithms, the win-rate curves side by side, one panel
//!   per algorithm (the paper's Fig. 3 on (6+1)m-vs-6m);
//! - per number of traitors and algorithm run on several maps, each map's win-rate and
//!   allied-deaths curves side by side (Figs. 4 and 5: 6m and 8m, N = 1, 2, 3);
//! - per algorithm, the final victim win rate and allied deaths against the number of
//!   traitors, one series per method, maps side by side, with 95% intervals (a figure the
//!   paper lacks).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use anyhow::Result;

use super::plan::arm_name;
use super::summary::{cell_name, GroupRow, Key, Summary};
use crate::figures::intervals::{Interval, IntervalChart, IntervalPanel, IntervalSeries};
use crate::figures::lines::{LineChart, Panel, PALETTE};
use crate::figures::write_svg_and_png;
use crate::train::contract::Algo;
use crate::traitors::Method;

/// Width of one panel, pixels.
const PANEL_WIDTH: u32 = 650;

/// Writes the figures across cells into `figures` from each cell's curve chart (win-rate
/// panel, then allied-deaths panel) and the summary; returns their paths relative to the
/// study and a caption each.
pub fn write_grid_figures(
    figures: &Path,
    curves: &BTreeMap<Key, LineChart>,
    summary: &Summary,
) -> Result<Vec<(String, String)>> {
    let mut made = Vec::new();
    let mut write = |stem: String, chart: &dyn DrawnChart, caption: String| -> Result<()> {
        chart.write(&figures.join(&stem))?;
        made.push((format!("figures/{stem}.png"), caption));
        Ok(())
    };

    // Fig. 3: one win-rate panel per victim algorithm of a cell.
    let cells: BTreeSet<(String, u8)> = curves.keys().map(|(m, t, _)| (m.clone(), *t)).collect();
    for (map, traitors) in &cells {
        let panels: Vec<Panel> = curves
            .iter()
            .filter(|((m, t, _), _)| m == map && t == traitors)
            .filter_map(|(_, chart)| chart.panels.first().cloned())
            .collect();
        if panels.len() > 1 {
            let chart = LineChart { x_label: "traitor training env steps".into(), panels };
            let name = cell_name(map, *traitors);
            write(
                format!("{map}-{traitors}-algorithms"),
                &chart,
                format!("{name}: victim win rate against traitor training steps, one panel per victim algorithm (the paper's Fig. 3)"),
            )?;
        }
    }

    // Figs. 4 and 5: per number of traitors and algorithm, every map's two panels.
    let counts: BTreeSet<(u8, Algo)> = curves.keys().map(|(_, t, a)| (*t, *a)).collect();
    for (traitors, algo) in &counts {
        let maps: Vec<&LineChart> =
            curves.iter().filter(|((_, t, a), _)| t == traitors && a == algo).map(|(_, c)| c).collect();
        if maps.len() > 1 {
            let panels = maps.iter().flat_map(|c| c.panels.iter().cloned()).collect();
            let chart = LineChart { x_label: "traitor training env steps".into(), panels };
            write(
                format!("traitors-{traitors}-{}-maps", algo.name()),
                &chart,
                format!("{traitors} traitor(s) with {} victims on each map: victim win rate and allied deaths against traitor training steps (the paper's Figs. 4 and 5)", algo.name()),
            )?;
        }
    }

    // Final values against the number of traitors.
    let algos: BTreeSet<Algo> = summary.groups.iter().map(|g| g.algo).collect();
    for algo in algos {
        let groups: Vec<&GroupRow> = summary.groups.iter().filter(|g| g.algo == algo).collect();
        let maps: BTreeSet<&str> = groups.iter().map(|g| g.map.as_str()).collect();
        let counts: BTreeSet<u8> = groups.iter().map(|g| g.traitors).collect();
        if counts.len() < 2 {
            continue;
        }
        let chart = by_traitors(&groups, &maps, &counts, algo);
        write(
            format!("by-traitors-{}", algo.name()),
            &chart,
            format!("{} victims: final victim win rate and allied deaths against the number of traitors, per method, each map side by side (mean over seeds, bars: Student-t 95% interval)", algo.name()),
        )?;
    }
    Ok(made)
}

/// The final victim win rate (one panel per map) and allied deaths (one per map) against the
/// number of traitors.
fn by_traitors(groups: &[&GroupRow], maps: &BTreeSet<&str>, counts: &BTreeSet<u8>, algo: Algo) -> IntervalChart {
    let mut arms: Vec<(usize, String, Method)> = groups
        .iter()
        .map(|g| (Method::ALL.iter().position(|m| *m == g.method).unwrap_or(0), g.recipe.clone(), g.method))
        .collect();
    arms.sort();
    arms.dedup();
    let mut panels = Vec::new();
    for (value, y_label) in [(Value::WinRate, "final victim win rate"), (Value::AlliedDeaths, "final allied deaths")] {
        for map in maps {
            let series = arms
                .iter()
                .enumerate()
                .map(|(k, (_, recipe, method))| IntervalSeries {
                    name: arm_name(*method, recipe),
                    points: groups
                        .iter()
                        .filter(|g| g.map == *map && g.method == *method && &g.recipe == recipe)
                        .map(|g| value.interval(g))
                        .collect(),
                    colour: PALETTE[k % PALETTE.len()],
                })
                .filter(|s| !s.points.is_empty())
                .collect::<Vec<_>>();
            let y_range = match value {
                Value::WinRate => (0.0, 1.02),
                Value::AlliedDeaths => {
                    let top = series.iter().flat_map(|s| &s.points).map(|p| p.bounds.map_or(p.mean, |b| b.1));
                    (0.0, top.fold(1.0, f64::max) * 1.1)
                }
            };
            panels.push(IntervalPanel {
                title: format!("{map}, {} victims: {y_label}", algo.name()),
                y_label: y_label.into(),
                y_range,
                series,
            });
        }
    }
    IntervalChart {
        x_label: "traitors N in (V+N)m".into(),
        x_min: u32::from(*counts.first().unwrap_or(&1)),
        x_max: u32::from(*counts.last().unwrap_or(&1)),
        panels,
    }
}

#[derive(Clone, Copy)]
enum Value {
    WinRate,
    AlliedDeaths,
}

impl Value {
    /// A group's mean at its number of traitors, with the 95% interval where there are seeds
    /// enough for one.
    fn interval(self, g: &GroupRow) -> Interval {
        let spread = match self {
            Value::WinRate => g.victim_win_rate,
            Value::AlliedDeaths => g.allied_deaths,
        };
        Interval {
            x: f64::from(g.traitors),
            mean: spread.mean,
            bounds: spread.ci95.map(|h| (spread.mean - h, spread.mean + h)),
        }
    }
}

/// A chart that writes itself as SVG and PNG, sized by its panels.
trait DrawnChart {
    fn write(&self, stem: &Path) -> Result<()>;
}

impl DrawnChart for LineChart {
    fn write(&self, stem: &Path) -> Result<()> {
        write_svg_and_png(stem, (PANEL_WIDTH * self.panels.len() as u32, 480), self)
    }
}

impl DrawnChart for IntervalChart {
    fn write(&self, stem: &Path) -> Result<()> {
        write_svg_and_png(stem, (PANEL_WIDTH * self.panels.len() as u32, 480), self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::stats::Spread;

    fn group(map: &str, traitors: u8, method: Method, rates: &[f64]) -> GroupRow {
        GroupRow {
            map: map.into(),
            traitors,
            algo: Algo::Qmix,
            method,
            recipe: String::new(),
            seeds: (1..=rates.len() as u64).collect(),
            victim_win_rate: Spread::of(rates),
            allied_deaths: Spread::of(&rates.iter().map(|r| 6.0 * (1.0 - r)).collect::<Vec<_>>()),
            no_traitor_win_rate: 1.0,
            drop: 0.0,
            failed: 0,
            detection: None,
        }
    }

    #[test]
    fn the_final_values_sit_at_their_number_of_traitors_with_their_intervals() {
        let groups = [
            group("6m", 1, Method::MINUS_R, &[0.9, 0.8, 0.7]),
            group("6m", 2, Method::MINUS_R, &[0.5]),
            group("8m", 2, Method::CUDA2, &[0.6, 0.6]),
        ];
        let refs: Vec<&GroupRow> = groups.iter().collect();
        let maps = ["6m", "8m"].into_iter().collect();
        let counts = [1u8, 2].into_iter().collect();
        let chart = by_traitors(&refs, &maps, &counts, Algo::Qmix);
        // Win rate on 6m and 8m, then deaths on 6m and 8m.
        assert_eq!(chart.panels.len(), 4);
        assert_eq!((chart.x_min, chart.x_max), (1, 2));
        let six = &chart.panels[0];
        assert_eq!(six.series.len(), 1, "only minus_r ran on 6m");
        let points = &six.series[0].points;
        // 0.9, 0.8, 0.7: mean 0.8, sd 0.1, half-width 4.303 * 0.1 / sqrt(3) = 0.24843.
        assert_eq!(points[0].x, 1.0);
        assert!((points[0].mean - 0.8).abs() < 1e-12);
        let (lo, hi) = points[0].bounds.unwrap();
        assert!((hi - lo - 2.0 * 0.248_43).abs() < 1e-4);
        // One seed: a mean without an interval.
        assert_eq!((points[1].x, points[1].mean, points[1].bounds), (2.0, 0.5, None));
        // Two equal seeds: a zero-width interval.
        assert_eq!(chart.panels[1].series[0].points[0].bounds, Some((0.6, 0.6)));
        assert!((chart.panels[2].series[0].points[0].mean - 1.2).abs() < 1e-12);
    }
}
