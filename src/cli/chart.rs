//! What the benchmark charts share: the font.

/// The font family the charts use (registered by [`register_font`]).
pub const FONT: &str = "sans-serif";

/// Register the bundled DejaVu Sans as plotters' [`FONT`] (charts need a font).
pub fn register_font() -> anyhow::Result<()> {
    static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
    plotters::style::register_font(FONT, plotters::style::FontStyle::Normal, FONT_BYTES)
        .map_err(|_| anyhow::anyhow!("the bundled chart font is invalid"))
}
