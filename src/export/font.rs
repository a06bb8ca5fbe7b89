//! The bundled font (DejaVu Sans, from Debian's fonts-dejavu-core; licence in
//! `assets/DejaVuSans.LICENSE`). plotters' `ab_glyph` backend draws no text until a font is
//! registered, so every plot calls [`register`] first.

use std::sync::Once;

/// DejaVu Sans, TrueType.
pub static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Registers DejaVu Sans as plotters' `sans-serif` (and `serif`, `monospace`) font, once.
pub fn register() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for family in ["sans-serif", "serif", "monospace"] {
            for style in [plotters::style::FontStyle::Normal, plotters::style::FontStyle::Bold] {
                // Registration only fails on an invalid font; the bundled one is valid.
                let _ = plotters::style::register_font(family, style, DEJAVU_SANS);
            }
        }
    });
}
