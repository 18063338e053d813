//! The one font every plot uses: DejaVu Sans (Bitstream Vera licence, see
//! `src/plot/fonts/LICENSE`), compiled in so that plots render the same on a
//! fresh machine with no system fonts.

use std::sync::OnceLock;

/// The font family name plots ask for.
pub const FAMILY: &str = "sans-serif";

static REGISTERED: OnceLock<bool> = OnceLock::new();

/// Registers the shipped font with plotters under [`FAMILY`] (once; later calls are
/// free). Returns whether it is available.
pub fn register() -> bool {
    *REGISTERED.get_or_init(|| {
        plotters::style::register_font(
            FAMILY,
            plotters::style::FontStyle::Normal,
            include_bytes!("plot/fonts/DejaVuSans.ttf"),
        )
        .is_ok()
    })
}
