//! The learning-curve figure: test win rate and test return against env steps, as SVG and
//! PNG.
//!
//! plotters is built without its font features so the crate builds anywhere from crates.io
//! alone (its `ttf` feature needs the system's fontconfig and FreeType). SVG text is left to
//! the viewer's fonts, so the SVG carries titles and axis labels; the bitmap backend would
//! need a rasterising font, so the PNG is drawn without text: the same curves on the same
//! grid, whose horizontal lines are at every tenth of the axes (win rate 0, 0.1, ..., 1;
//! return 0, 2, ..., 20) and vertical lines at round step counts (the SVG names them).

use std::path::Path;

use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::atomic::write_atomic;
use super::metrics::MetricsRow;

/// SMAC's best possible return (rewards are scaled so a perfect win sums to 20).
const MAX_RETURN: f64 = 20.0;
const SIZE: (u32, u32) = (1000, 420);

/// Writes `stem.svg` and `stem.png` for `rows` (each atomically).
pub fn write_plots(stem: &Path, rows: &[MetricsRow], title: &str) -> Result<()> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        draw(&root, rows, Some(title))?;
        root.present().map_err(|e| anyhow!("svg plot: {e}"))?;
    }
    write_atomic(&stem.with_extension("svg"), svg.as_bytes())?;

    let png = stem.with_extension("png");
    // The encoder picks the format from the extension, so the temporary name ends in .png.
    let temp = stem.with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&temp, SIZE).into_drawing_area();
        draw(&root, rows, None)?;
        root.present().map_err(|e| anyhow!("png plot: {e}"))?;
    }
    std::fs::rename(&temp, &png)?;
    Ok(())
}

/// One panel: where, its label, the top of its y axis, the value plotted, the colour.
type Panel<'a, DB> = (&'a DrawingArea<DB, Shift>, &'a str, f64, fn(&MetricsRow) -> f64, RGBColor);

/// Both panels on `root`; `title` None draws no text at all.
fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, rows: &[MetricsRow], title: Option<&str>) -> Result<()>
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
        let text = title.is_some();
        let mut builder = ChartBuilder::on(area);
        builder.margin(16);
        if let Some(title) = title {
            builder.caption(format!("{title}: {label}"), ("sans-serif", 18));
            builder.x_label_area_size(36).y_label_area_size(48);
        }
        let mut chart = builder.build_cartesian_2d(0.0..max_steps, 0.0..y_max).map_err(err)?;
        let mut mesh = chart.configure_mesh();
        mesh.x_labels(11).y_labels(11).max_light_lines(0);
        if text {
            mesh.x_desc("env steps").y_desc(label);
        }
        mesh.draw().map_err(err)?;
        chart
            .draw_series(LineSeries::new(rows.iter().map(|r| (r.steps as f64, value(r))), colour.stroke_width(2)))
            .map_err(err)?;
        chart
            .draw_series(rows.iter().map(|r| Circle::new((r.steps as f64, value(r)), 3, colour.filled())))
            .map_err(err)?;
    }
    Ok(())
}
