//! The font of the figures: DejaVu Sans, embedded in the binary and registered with plotters'
//! `ab_glyph` support (no system font is needed), and the font sizes.

use std::sync::OnceLock;

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use super::render::{Area, DResult};

/// The embedded font, registered as plotters' "sans-serif".
const FONT_BYTES: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/DejaVuSans.ttf"
));

/// Family name the font is registered under.
pub(crate) const FONT: &str = "sans-serif";

/// Register the embedded font once; `false` if it could not be parsed.
pub(crate) fn font_ready() -> bool {
    static READY: OnceLock<bool> = OnceLock::new();
    *READY.get_or_init(|| register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok())
}

/// Font sizes, px.
pub(crate) const TITLE_FONT: u32 = 28;
pub(crate) const LEGEND_FONT: u32 = 22;
pub(crate) const PANEL_TITLE_FONT: u32 = 24;
pub(crate) const AXIS_DESC_FONT: u32 = 20;
pub(crate) const TICK_FONT: u32 = 18;

/// The largest font size (at most `max`, at least 14) at which `text` fits in `width` px.
pub(crate) fn fitted_font(area: &Area<'_>, text: &str, max: u32, width: u32) -> DResult<u32> {
    let mut size = max;
    while size > 14 {
        let style = TextStyle::from((FONT, size).into_font());
        if area.estimate_text_size(text, &style)?.0 <= width {
            break;
        }
        size -= 1;
    }
    Ok(size)
}
