//! Position heat-maps: a 2-D histogram of unit positions over the walkable map, one panel
//! per group of units, a shared colour scale and a colour bar.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::FONT;
use super::{plot_error, write_svg_and_png, Figure};
use crate::atomic::write_atomic;

/// Side of the square map, in map units.
pub const MAP_SIDE: f64 = 32.0;

/// Heat-map cells per side of the map (half a map unit each).
pub const HEATMAP_BINS: usize = 64;

/// Counts of positions in `bins x bins` cells over the map.
#[derive(Clone, Debug, PartialEq)]
pub struct Histogram {
    pub bins: usize,
    /// Row-major, `y` bin then `x` bin.
    pub counts: Vec<u64>,
}

impl Histogram {
    pub fn new(bins: usize) -> Self {
        Self { bins, counts: vec![0; bins * bins] }
    }

    /// Counts a position in map units (outside the map: clamped to the border cell).
    pub fn add(&mut self, x: f64, y: f64) {
        let cell = |v: f64| ((v / MAP_SIDE * self.bins as f64).floor().max(0.0) as usize).min(self.bins - 1);
        let (cx, cy) = (cell(x), cell(y));
        self.counts[cy * self.bins + cx] += 1;
    }

    /// Adds `other`'s counts (a histogram of the same cells) to these.
    pub fn merge(&mut self, other: &Histogram) {
        debug_assert_eq!(self.bins, other.bins, "histograms of different cells");
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
    }

    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    pub fn max(&self) -> u64 {
        self.counts.iter().copied().max().unwrap_or(0)
    }

    /// `x_bin,y_bin,x_min,y_min,count` rows.
    pub fn to_csv(&self) -> String {
        let mut out = String::from("x_bin,y_bin,x_min,y_min,count\n");
        let side = MAP_SIDE / self.bins as f64;
        for y in 0..self.bins {
            for x in 0..self.bins {
                // Writing into a String cannot fail.
                let _ = writeln!(
                    out,
                    "{x},{y},{:.3},{:.3},{}",
                    x as f64 * side,
                    y as f64 * side,
                    self.counts[y * self.bins + x]
                );
            }
        }
        out
    }
}

/// Panels of histograms with one shared colour scale.
pub struct HeatmapFigure<'a> {
    pub title: String,
    pub panels: Vec<(String, &'a Histogram)>,
}

/// White to dark red through yellow: `t` in `[0, 1]` (0 is an empty cell).
fn heat(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64, u: f64| (a + (b - a) * u).round() as u8;
    if t < 0.5 {
        let u = t / 0.5;
        RGBColor(255, lerp(255.0, 200.0, u), lerp(255.0, 40.0, u))
    } else {
        let u = (t - 0.5) / 0.5;
        RGBColor(lerp(255.0, 140.0, u), lerp(200.0, 0.0, u), lerp(40.0, 0.0, u))
    }
}

impl Figure for HeatmapFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE).map_err(plot_error)?;
        let root = root.titled(&self.title, (FONT, 20)).map_err(plot_error)?;
        let (width, _) = root.dim_in_pixel();
        let (maps, bar) = root.split_horizontally(width.saturating_sub(110));
        // Colour by the square root of the count: positions pile up at spawns and goals.
        let peak = self.panels.iter().map(|(_, h)| h.max()).max().unwrap_or(0).max(1) as f64;
        let scale = |c: u64| (c as f64 / peak).sqrt();
        let areas = maps.split_evenly((1, self.panels.len().max(1)));
        for (area, (name, hist)) in areas.iter().zip(&self.panels) {
            let mut chart = ChartBuilder::on(area)
                .margin(12)
                .caption(format!("{name} ({} positions)", hist.total()), (FONT, 15))
                .x_label_area_size(34)
                .y_label_area_size(40)
                .build_cartesian_2d(0.0..MAP_SIDE, 0.0..MAP_SIDE)
                .map_err(plot_error)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_labels(5)
                .y_labels(5)
                .label_style((FONT, 11))
                .x_desc("x (map units)")
                .y_desc("y")
                .draw()
                .map_err(plot_error)?;
            let side = MAP_SIDE / hist.bins as f64;
            chart
                .draw_series((0..hist.bins * hist.bins).map(|i| {
                    let (x, y) = ((i % hist.bins) as f64 * side, (i / hist.bins) as f64 * side);
                    Rectangle::new([(x, y), (x + side, y + side)], heat(scale(hist.counts[i])).filled())
                }))
                .map_err(plot_error)?;
            // The walkable area's border.
            chart
                .draw_series(std::iter::once(Rectangle::new([(0.0, 0.0), (MAP_SIDE, MAP_SIDE)], BLACK.stroke_width(1))))
                .map_err(plot_error)?;
        }
        // The colour bar: counts at the square-root scale.
        let mut chart = ChartBuilder::on(&bar)
            .margin_top(40)
            .margin_bottom(50)
            .margin_right(50)
            .y_label_area_size(0)
            .right_y_label_area_size(44)
            .build_cartesian_2d(0.0..1.0, 0.0..peak)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_labels(6)
            .label_style((FONT, 11))
            .y_desc("positions per cell")
            .draw()
            .map_err(plot_error)?;
        let steps = 100;
        chart
            .draw_series((0..steps).map(|k| {
                let (lo, hi) = (peak * k as f64 / steps as f64, peak * (k + 1) as f64 / steps as f64);
                Rectangle::new([(0.0, lo), (1.0, hi)], heat((hi / peak).sqrt()).filled())
            }))
            .map_err(plot_error)?;
        Ok(())
    }
}

/// Writes `dir/<name>.svg|png` with every panel and `dir/<name>-<panel>.csv` with the counts.
pub fn write_heatmaps(dir: &Path, name: &str, title: &str, panels: &[(&str, &Histogram)]) -> Result<()> {
    crate::atomic::create_folder(dir)?;
    for (label, hist) in panels {
        write_atomic(&dir.join(format!("{name}-{label}.csv")), hist.to_csv().as_bytes())?;
    }
    let figure =
        HeatmapFigure { title: title.to_owned(), panels: panels.iter().map(|(l, h)| (l.to_string(), *h)).collect() };
    write_svg_and_png(&dir.join(name), (440 * panels.len().max(1) as u32 + 110, 480), &figure)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_fall_in_their_cells_and_the_border_clamps() {
        let mut h = Histogram::new(4);
        h.add(0.0, 0.0); // cell (0, 0)
        h.add(31.9, 8.5); // x 31.9 / 8 -> 3, y 8.5 / 8 -> 1
        h.add(40.0, -3.0); // clamped to (3, 0)
        assert_eq!(h.counts[0], 1);
        assert_eq!(h.counts[4 + 3], 1);
        assert_eq!(h.counts[3], 1);
        assert_eq!(h.total(), 3);
    }
}
