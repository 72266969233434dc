//! What every figure shares: the font and how step counts read.
//!
//! plotters' `ttf` feature needs the system's fontconfig and FreeType, so the bitmap text is
//! rasterised by its `ab_glyph` feature from DejaVu Sans embedded in the binary (the `dejavu`
//! crate): the PNG carries the same titles and labels as the SVG on any machine.

use std::sync::OnceLock;

use anyhow::{anyhow, Result};
use plotters::style::FontStyle;

/// The family every figure's text uses; SVG viewers resolve it themselves.
pub const FONT: &str = "sans-serif";

/// Registers the embedded DejaVu Sans as [`FONT`] for the bitmap backend, once per process.
pub fn register_embedded_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok());
    if ok {
        Ok(())
    } else {
        Err(anyhow!("the embedded DejaVu Sans font does not parse"))
    }
}

/// `1250000` -> `1.25M`, `50000` -> `50k`: step counts as a reader says them.
pub fn steps_label(steps: f64) -> String {
    if steps >= 1e6 {
        format!("{}M", trim(steps / 1e6))
    } else if steps >= 1e3 {
        format!("{}k", trim(steps / 1e3))
    } else {
        trim(steps)
    }
}

fn trim(value: f64) -> String {
    let text = format!("{value:.2}");
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_labels_read_like_counts() {
        assert_eq!(steps_label(0.0), "0");
        assert_eq!(steps_label(50_000.0), "50k");
        assert_eq!(steps_label(1_250_000.0), "1.25M");
        assert_eq!(steps_label(2_050_000.0), "2.05M");
        assert_eq!(steps_label(400.0), "400");
    }
}
