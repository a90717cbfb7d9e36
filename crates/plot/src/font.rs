//! The bundled font, registered once with plotters' `ab_glyph` text renderer.

use std::sync::OnceLock;

use plotters::style::{FontStyle, register_font};

use crate::PlotError;

/// The family name the font is registered under: our own, so that it neither replaces nor
/// depends on whatever another user of plotters registers as `"sans-serif"`.
pub(crate) const FAMILY: &str = "cloudfit-dejavu-sans";

/// DejaVu Sans 2.37 (Bitstream Vera licence with the Arev addendum: `fonts/LICENSE`).
static DEJAVU_SANS: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");

/// Registers the font on the first call; later calls only report how that went.
pub(crate) fn register() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let registered =
        *REGISTERED.get_or_init(|| register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok());
    if registered {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}
