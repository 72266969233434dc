//! One episode drawn on the map: every unit's path, victims, traitors and enemies in their
//! own colours, the start (circle) and the end (square) of each path, a cross where a unit
//! died.

use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::heatmap::MAP_SIDE;
use super::style::FONT;
use super::{draw_legend, plot_error, Figure};

/// Every state's `(x, y, alive)` of every unit (allies first: victims, then traitors).
pub struct TrajectoryFigure<'a> {
    pub title: String,
    pub states: &'a [Vec<(f32, f32, bool)>],
    pub victims: usize,
    pub traitors: usize,
}

const VICTIM: RGBColor = RGBColor(31, 119, 180);
const TRAITOR: RGBColor = RGBColor(214, 39, 40);
const ENEMY: RGBColor = RGBColor(44, 160, 44);

impl Figure for TrajectoryFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(root)
            .margin(14)
            .caption(&self.title, (FONT, 16))
            .x_label_area_size(34)
            .y_label_area_size(40)
            .build_cartesian_2d(0.0..MAP_SIDE, 0.0..MAP_SIDE)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_labels(5)
            .y_labels(5)
            .max_light_lines(0)
            .label_style((FONT, 11))
            .x_desc("x (map units)")
            .y_desc("y")
            .draw()
            .map_err(plot_error)?;
        let units = self.states.first().map_or(0, Vec::len);
        for unit in 0..units {
            let (colour, label) = if unit < self.victims {
                (VICTIM, "victims")
            } else if unit < self.victims + self.traitors {
                (TRAITOR, "traitors")
            } else {
                (ENEMY, "enemies")
            };
            // The path while alive, then the place of death.
            let alive: Vec<(f64, f64)> = self
                .states
                .iter()
                .take_while(|s| s[unit].2)
                .map(|s| (f64::from(s[unit].0), f64::from(s[unit].1)))
                .collect();
            let Some(&start) = alive.first() else { continue };
            let end = *alive.last().unwrap_or(&start);
            let line = chart
                .draw_series(LineSeries::new(alive.iter().copied(), colour.stroke_width(2)))
                .map_err(plot_error)?;
            if unit == 0 || unit == self.victims || unit == self.victims + self.traitors {
                line.label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2)));
            }
            chart.draw_series(std::iter::once(Circle::new(start, 4, colour.filled()))).map_err(plot_error)?;
            let died = alive.len() < self.states.len();
            if died {
                chart.draw_series(std::iter::once(Cross::new(end, 6, BLACK.stroke_width(2)))).map_err(plot_error)?;
            } else {
                let (x, y) = end;
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - 0.35, y - 0.35), (x + 0.35, y + 0.35)],
                        colour.filled(),
                    )))
                    .map_err(plot_error)?;
            }
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    }
}
