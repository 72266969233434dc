//! `turncoat plot-curve`: redraw a run's figures from its metrics.csv.

use anyhow::Result;

use super::PlotArgs;

/// `turncoat plot-curve`: the run's curve from its metrics.csv.
pub fn plot_curve(args: &PlotArgs) -> Result<()> {
    let csv = args.dir.join("metrics.csv");
    let text = crate::read_capped::read_capped_text(&csv, crate::read_capped::TEXT_CAP, "metrics table")?;
    let rows = crate::train::metrics::from_csv(&text)?;
    anyhow::ensure!(!rows.is_empty(), "{} has no evaluations to plot", csv.display());
    let title = match &args.title {
        Some(title) => title.clone(),
        None => args.dir.file_name().map_or_else(|| "training run".into(), |n| n.to_string_lossy().into_owned()),
    };
    crate::train::plot::write_plots(&args.dir.join("curve"), &rows, &title)?;
    println!("wrote {0}/curve.svg and {0}/curve.png ({1} evaluations)", args.dir.display(), rows.len());
    Ok(())
}
