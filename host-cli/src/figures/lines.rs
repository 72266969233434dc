//! Line charts: panels side by side, each with several named series (a line, dots, an
//! optional band such as a spread over seeds, optionally dashed), a legend and axes.

use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::{steps_label, FONT};
use super::{draw_legend, panel_chart, plot_error, Figure};

/// One series of a panel.
#[derive(Clone, Debug)]
pub struct Series {
    pub name: String,
    /// `(x, y)` points in x order.
    pub points: Vec<(f64, f64)>,
    /// `(x, low, high)`: a shaded band (e.g. min-max over seeds); empty for none.
    pub band: Vec<(f64, f64, f64)>,
    pub colour: RGBColor,
    /// A dashed line without dots (a reference level).
    pub dashed: bool,
}

impl Series {
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>, colour: RGBColor) -> Self {
        Self { name: name.into(), points, band: Vec::new(), colour, dashed: false }
    }

    /// A horizontal dashed reference at `y` from `x0` to `x1`.
    pub fn reference(name: impl Into<String>, y: f64, x0: f64, x1: f64, colour: RGBColor) -> Self {
        Self { name: name.into(), points: vec![(x0, y), (x1, y)], band: Vec::new(), colour, dashed: true }
    }
}

/// One panel: a title, an axis label, a y range and its series.
#[derive(Clone, Debug)]
pub struct Panel {
    pub title: String,
    pub y_label: String,
    pub y_range: (f64, f64),
    pub series: Vec<Series>,
    /// The legend in the lower right corner instead of the upper right.
    pub legend_below: bool,
}

/// Panels side by side against env steps.
#[derive(Clone, Debug)]
pub struct LineChart {
    pub x_label: String,
    pub panels: Vec<Panel>,
}

/// A palette that tells methods apart (and prints in grey scale distinctly enough); the
/// last four tell apart the many recipes of an RND ablation.
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(90, 90, 90),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
];

impl LineChart {
    /// The largest x of any series (at least 1).
    fn x_max(&self) -> f64 {
        let xs = self.panels.iter().flat_map(|p| p.series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
        xs.fold(1.0, f64::max)
    }
}

impl Figure for LineChart {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE).map_err(plot_error)?;
        let x_max = self.x_max();
        let areas = root.split_evenly((1, self.panels.len().max(1)));
        for (area, panel) in areas.iter().zip(&self.panels) {
            let (y0, y1) = panel.y_range;
            let mut chart = panel_chart(area, &panel.title, 0.0..x_max, y0..y1)?;
            chart
                .configure_mesh()
                .x_labels(6)
                .y_labels(11)
                .max_light_lines(0)
                .x_label_formatter(&|x| steps_label(*x))
                .label_style((FONT, 12))
                .x_desc(&self.x_label)
                .y_desc(&panel.y_label)
                .draw()
                .map_err(plot_error)?;
            for s in &panel.series {
                let colour = s.colour;
                if !s.band.is_empty() {
                    let mut outline: Vec<(f64, f64)> = s.band.iter().map(|&(x, _, hi)| (x, hi)).collect();
                    outline.extend(s.band.iter().rev().map(|&(x, lo, _)| (x, lo)));
                    chart
                        .draw_series(std::iter::once(Polygon::new(outline, colour.mix(0.18).filled())))
                        .map_err(plot_error)?;
                }
                let style = colour.stroke_width(2);
                let drawn = if s.dashed {
                    chart
                        .draw_series(DashedLineSeries::new(s.points.iter().copied(), 8, 6, style))
                        .map_err(plot_error)?
                } else {
                    chart
                        .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                        .map_err(plot_error)?;
                    chart.draw_series(LineSeries::new(s.points.iter().copied(), style)).map_err(plot_error)?
                };
                drawn
                    .label(&s.name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2)));
            }
            let position =
                if panel.legend_below { SeriesLabelPosition::LowerRight } else { SeriesLabelPosition::UpperRight };
            draw_legend(&mut chart, position)?;
        }
        Ok(())
    }
}
