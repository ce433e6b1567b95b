//! plotters' ab_glyph text needs a registered font and bundles none: DejaVu Sans from the
//! system (Debian `fonts-dejavu-core`, which `cargo xtask setup` installs), registered once as
//! "sans-serif" for every figure of the process.

use plotters::style::FontStyle;

const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Register DejaVu Sans as "sans-serif"; later calls return the first call's outcome.
pub fn register_sans() -> anyhow::Result<()> {
    static DONE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    DONE.get_or_init(|| {
        let bytes = FONT_PATHS
            .iter()
            .find_map(|p| std::fs::read(p).ok())
            .ok_or_else(|| {
                format!(
                    "no DejaVu Sans in {FONT_PATHS:?} (Debian: apt-get install fonts-dejavu-core)"
                )
            })?;
        // plotters keeps the font for the life of the process.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| "DejaVu Sans did not load".to_string())
    })
    .clone()
    .map_err(anyhow::Error::msg)
}

/// plotters' drawing errors carry no `std::error::Error` bound usable with `?`: their Debug.
pub fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("{e:?}")
}

#[cfg(test)]
mod tests {
    #[test]
    fn registering_twice_gives_the_same_answer() {
        let first = super::register_sans().map_err(|e| e.to_string());
        let second = super::register_sans().map_err(|e| e.to_string());
        assert_eq!(first, second);
    }
}
