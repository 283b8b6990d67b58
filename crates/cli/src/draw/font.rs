//! The one font of every picture: DejaVu Sans, embedded in the binary and registered with plotters, so
//! that no picture depends on the machine's fonts.

use anyhow::{anyhow, Result};
use plotters::style::FontStyle;

/// The family name the embedded font is registered under.
pub const FAMILY: &str = "sans-serif";

static BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Registers the embedded font with plotters (the first call does the work); call before drawing text.
pub fn ensure_registered() -> Result<()> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok =
        *REGISTERED.get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, BYTES).is_ok());
    ok.then_some(()).ok_or_else(|| anyhow!("the embedded font does not load"))
}
