//! Interval charts: a final value against a small count (the number of traitors), one series
//! per method, each point a mean with its 95% confidence interval as an error bar, panels
//! side by side.

use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::style::FONT;
use super::{draw_legend, panel_chart, plot_error, Figure};

/// A mean at `x` and, where it can be drawn, its interval `(low, high)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    pub x: f64,
    pub mean: f64,
    pub bounds: Option<(f64, f64)>,
}

/// One method's points in x order.
#[derive(Clone, Debug)]
pub struct IntervalSeries {
    pub name: String,
    pub points: Vec<Interval>,
    pub colour: RGBColor,
}

/// One panel: a title, an axis label and range, and its series.
#[derive(Clone, Debug)]
pub struct IntervalPanel {
    pub title: String,
    pub y_label: String,
    pub y_range: (f64, f64),
    pub series: Vec<IntervalSeries>,
}

/// Panels side by side against integer counts from `x_min` to `x_max`.
#[derive(Clone, Debug)]
pub struct IntervalChart {
    pub x_label: String,
    pub x_min: u32,
    pub x_max: u32,
    pub panels: Vec<IntervalPanel>,
}

impl IntervalChart {
    /// Series side by side at each x (a small offset per series), so that their bars do not
    /// hide each other.
    fn offset(&self, series: usize, of: usize) -> f64 {
        if of <= 1 {
            return 0.0;
        }
        let spread = 0.3;
        -spread / 2.0 + spread * series as f64 / (of - 1) as f64
    }
}

impl Figure for IntervalChart {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE).map_err(plot_error)?;
        let areas = root.split_evenly((1, self.panels.len().max(1)));
        let (x0, x1) = (f64::from(self.x_min) - 0.5, f64::from(self.x_max) + 0.5);
        for (area, panel) in areas.iter().zip(&self.panels) {
            let (y0, y1) = panel.y_range;
            let mut chart = panel_chart(area, &panel.title, x0..x1, y0..y1)?;
            chart
                .configure_mesh()
                .x_labels((self.x_max - self.x_min + 1) as usize)
                .x_label_formatter(&|x| if (x - x.round()).abs() < 1e-9 { format!("{x:.0}") } else { String::new() })
                .y_labels(11)
                .max_light_lines(0)
                .label_style((FONT, 12))
                .x_desc(&self.x_label)
                .y_desc(&panel.y_label)
                .draw()
                .map_err(plot_error)?;
            let of = panel.series.len();
            for (k, s) in panel.series.iter().enumerate() {
                let colour = s.colour;
                let dx = self.offset(k, of);
                let at: Vec<(f64, f64)> = s.points.iter().map(|p| (p.x + dx, p.mean)).collect();
                chart
                    .draw_series(s.points.iter().filter_map(|p| {
                        p.bounds
                            .map(|(lo, hi)| ErrorBar::new_vertical(p.x + dx, lo, p.mean, hi, colour.stroke_width(2), 8))
                    }))
                    .map_err(plot_error)?;
                chart.draw_series(at.iter().map(|&p| Circle::new(p, 4, colour.filled()))).map_err(plot_error)?;
                chart
                    .draw_series(LineSeries::new(at.iter().copied(), colour.stroke_width(1)))
                    .map_err(plot_error)?
                    .label(&s.name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2)));
            }
            draw_legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_sit_side_by_side_around_each_count() {
        let chart = IntervalChart { x_label: String::new(), x_min: 1, x_max: 3, panels: Vec::new() };
        assert_eq!(chart.offset(0, 1), 0.0);
        assert_eq!((chart.offset(0, 3), chart.offset(1, 3), chart.offset(2, 3)), (-0.15, 0.0, 0.15));
    }
}
