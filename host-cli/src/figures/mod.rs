//! Figures: line charts with several series and bands (learning curves of either side, the
//! RND pre-training curve), means with 95% interval bars against a count (final values
//! against the number of traitors), position heat-maps and episode trajectories, as SVG and
//! PNG.
//!
//! Text in the PNGs is DejaVu Sans embedded in the binary (see [`style`]).

pub mod heatmap;
pub mod intervals;
pub mod lines;
pub mod style;
pub mod trajectory;

use std::path::Path;

use anyhow::{anyhow, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::atomic::write_atomic;
use style::register_embedded_font;

/// Something drawn on any plotters backend.
pub trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static;
}

/// Draws `figure` into `stem.svg` and `stem.png` of `size` pixels (each written atomically).
pub fn write_svg_and_png(stem: &Path, size: (u32, u32), figure: &impl Figure) -> Result<()> {
    register_embedded_font()?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        figure.draw(&root)?;
        root.present().map_err(|e| anyhow!("svg figure: {e}"))?;
    }
    write_atomic(&stem.with_extension("svg"), svg.as_bytes())?;
    // The encoder picks the format from the extension, so the temporary name ends in .png.
    let temp = stem.with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&temp, size).into_drawing_area();
        figure.draw(&root)?;
        root.present().map_err(|e| anyhow!("png figure: {e}"))?;
    }
    std::fs::rename(&temp, stem.with_extension("png"))?;
    Ok(())
}

/// A panel's frame: its title and axes' label areas, on `x` and `y`.
pub fn panel_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    title: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> Result<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>>
where
    DB::ErrorType: 'static,
{
    ChartBuilder::on(area)
        .margin(16)
        .caption(title, (style::FONT, 18))
        .x_label_area_size(40)
        .y_label_area_size(52)
        .build_cartesian_2d(x, y)
        .map_err(plot_error)
}

/// The series' legend at `position`, on a translucent white box.
pub fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font((style::FONT, 12))
        .draw()
        .map_err(plot_error)
}

/// A plotters error as an anyhow error.
pub fn plot_error<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> anyhow::Error {
    anyhow!("figure: {e}")
}
