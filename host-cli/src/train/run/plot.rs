//! The learning-curve figure: test win rate and test return against env steps, as SVG and
//! PNG.
//!
//! Its text is DejaVu Sans embedded in the binary ([`crate::figures::style`]).

use std::path::Path;

use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::metrics::MetricsRow;
use crate::figures::style::{steps_label, FONT};
use crate::figures::{write_svg_and_png, Figure};

/// SMAC's best possible return (rewards are scaled so a perfect win sums to 20).
const MAX_RETURN: f64 = 20.0;
const SIZE: (u32, u32) = (1000, 420);

/// The victims' learning curve of `rows`.
struct VictimCurve<'a> {
    rows: &'a [MetricsRow],
    title: &'a str,
}

impl Figure for VictimCurve<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        draw(root, self.rows, self.title)
    }
}

/// Writes `stem.svg` and `stem.png` for `rows` (each atomically).
pub fn write_plots(stem: &Path, rows: &[MetricsRow], title: &str) -> Result<()> {
    write_svg_and_png(stem, SIZE, &VictimCurve { rows, title })
}

/// One panel: where, its label, the top of its y axis, the value plotted, the colour.
type Panel<'a, DB> = (&'a DrawingArea<DB, Shift>, &'a str, f64, fn(&MetricsRow) -> f64, RGBColor);

/// Both panels on `root`.
fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, rows: &[MetricsRow], title: &str) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("plot: {e}");
    root.fill(&WHITE).map_err(err)?;
    let max_steps = rows.iter().map(|r| r.steps).max().unwrap_or(1).max(1) as f64;
    let (left, right) = root.split_horizontally(SIZE.0 / 2);
    let panels: [Panel<'_, DB>; 2] = [
        (&left, "test win rate", 1.0, |r| r.test.win_rate, BLUE),
        (&right, "test return", MAX_RETURN, |r| r.test.mean_return, RED),
    ];
    for (area, label, y_max, value, colour) in panels {
        let mut chart = ChartBuilder::on(area)
            .margin(16)
            .caption(format!("{title}: {label}"), (FONT, 18))
            .x_label_area_size(36)
            .y_label_area_size(48)
            .build_cartesian_2d(0.0..max_steps, 0.0..y_max)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_labels(6)
            .y_labels(11)
            .max_light_lines(0)
            .x_label_formatter(&|steps| steps_label(*steps))
            .label_style((FONT, 12))
            .x_desc("env steps")
            .y_desc(label)
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(rows.iter().map(|r| (r.steps as f64, value(r))), colour.stroke_width(2)))
            .map_err(err)?;
        chart
            .draw_series(rows.iter().map(|r| Circle::new((r.steps as f64, value(r)), 3, colour.filled())))
            .map_err(err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::style::register_embedded_font;

    #[test]
    fn the_bitmap_carries_the_caption_text() {
        register_embedded_font().unwrap();
        let rows: Vec<MetricsRow> = Vec::new();
        let mut pixels = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut pixels, SIZE).into_drawing_area();
            draw(&root, &rows, "qmix 8m").unwrap();
            root.present().unwrap();
        }
        // The caption sits in the top 16 + 18 rows above the plot frame, centred in each
        // panel; without a font those rows would be white.
        let row_bytes = (SIZE.0 * 3) as usize;
        let dark = pixels[16 * row_bytes..34 * row_bytes].chunks(3).filter(|p| p.iter().all(|&c| c < 128)).count();
        assert!(dark > 100, "only {dark} dark pixels where the captions are");
    }
}
