use std::sync::Once;

static REGISTER: Once = Once::new();

/// The font family name plots should use.
pub const FAMILY: &str = "sans-serif";

/// Registers the embedded DejaVu Sans as `sans-serif` (once per process). Must run before any
/// text is drawn on a bitmap: plotters panics on text without a registered font.
pub fn ensure_registered() {
    REGISTER.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../data/fonts/DejaVuSans.ttf");
        // The font is compiled in and known to parse; a failure here is a build defect.
        if plotters::style::register_font(FAMILY, plotters::style::FontStyle::Normal, bytes)
            .is_err()
        {
            panic!("embedded DejaVuSans.ttf failed to register");
        }
    });
}
