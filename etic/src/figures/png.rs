//! PNG figures: our own SVG rasterised by resvg at twice its size, its text set in the machine's
//! fonts. One drawing code (the SVG) serves both formats, so the two never disagree.

use resvg::tiny_skia::{Pixmap, Transform};
use resvg::usvg::{self, fontdb};

/// Pixels per SVG unit: twice the figure's size, so a PNG stays crisp in a paper column.
pub const SCALE: u32 = 2;

/// The first eight bytes of every PNG file.
pub const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

/// Sans-serif families to fall back on, in order, when the fontconfig alias for `sans-serif`
/// names a family that is not installed (our figures ask for Helvetica, Arial, sans-serif).
const SANS_FALLBACKS: [&str; 4] = ["DejaVu Sans", "Liberation Sans", "Noto Sans", "FreeSans"];

/// Why a figure could not be rasterised.
#[derive(Debug, thiserror::Error)]
pub enum PngError {
    /// The figure's SVG did not parse: a fault in our figure code, not in the user's input.
    #[error("the figure's SVG could not be read: {0}")]
    Svg(#[from] usvg::Error),
    /// The figure's size at `SCALE` is zero or too large to allocate.
    #[error("a {width} x {height} px image cannot be allocated")]
    Size {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
    /// The PNG encoder failed.
    #[error("encoding the PNG: {0}")]
    Encode(String),
}

/// Rasterises SVG documents with one font database, loaded once for all the figures of a command.
pub struct PngRenderer {
    options: usvg::Options<'static>,
}

impl PngRenderer {
    /// A renderer with the system's fonts (fontconfig's directories, else the usual ones).
    pub fn with_system_fonts() -> Self {
        let mut db = fontdb::Database::new();
        db.load_system_fonts();
        Self::with_fonts(db)
    }

    /// A renderer with the given fonts; with none, text is left out of the image.
    pub fn with_fonts(mut db: fontdb::Database) -> Self {
        choose_sans_serif(&mut db);
        let mut options = usvg::Options::default();
        *options.fontdb_mut() = db;
        Self { options }
    }

    /// Whether any font was found: without one the PNG has no text (the caller warns).
    pub fn has_fonts(&self) -> bool {
        !self.options.fontdb.is_empty()
    }

    /// The SVG document as a PNG file of `SCALE` times its size.
    pub fn render(&self, svg: &str) -> Result<Vec<u8>, PngError> {
        let tree = usvg::Tree::from_str(svg, &self.options)?;
        let size = tree.size().to_int_size();
        let (width, height) = (
            size.width().saturating_mul(SCALE),
            size.height().saturating_mul(SCALE),
        );
        let mut pixmap = Pixmap::new(width, height).ok_or(PngError::Size { width, height })?;
        let scale = SCALE as f32;
        resvg::render(
            &tree,
            Transform::from_scale(scale, scale),
            &mut pixmap.as_mut(),
        );
        pixmap
            .encode_png()
            .map_err(|e| PngError::Encode(e.to_string()))
    }
}

/// Points the generic `sans-serif` family at an installed face. fontdb takes the family from
/// fontconfig's aliases when it can, else assumes Arial; if that is not installed, usvg would fall
/// back to a serif face, or to no text at all.
fn choose_sans_serif(db: &mut fontdb::Database) {
    let finds = |db: &fontdb::Database, family: fontdb::Family| {
        db.query(&fontdb::Query {
            families: &[family],
            ..fontdb::Query::default()
        })
        .is_some()
    };
    if db.is_empty() || finds(db, fontdb::Family::SansSerif) {
        return;
    }
    let installed = SANS_FALLBACKS
        .iter()
        .find(|name| finds(db, fontdb::Family::Name(name)))
        .map(|name| name.to_string())
        .or_else(|| {
            db.faces()
                .find_map(|f| f.families.first().map(|(name, _)| name.clone()))
        });
    if let Some(name) = installed {
        db.set_sans_serif_family(name);
    }
}

/// Width and height of a PNG file, from its header (`None` if it is not one).
pub fn png_size(png: &[u8]) -> Option<(u32, u32)> {
    // Signature, then the IHDR chunk: length (4), type (4), width (4), height (4).
    if png.len() < 24 || png[..8] != PNG_SIGNATURE || &png[12..16] != b"IHDR" {
        return None;
    }
    let word = |at: usize| u32::from_be_bytes([png[at], png[at + 1], png[at + 2], png[at + 3]]);
    Some((word(16), word(20)))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SVG: &str = r#"<svg xmlns="http://www.w3.org/2000/svg" width="50" height="32" viewBox="0 0 50 32" font-family="Helvetica, Arial, sans-serif"><rect width="50" height="32" fill="white"/><text x="4" y="20" font-size="14">x(t)</text></svg>"#;

    /// Pixels that are not white.
    fn inked(png: &[u8]) -> usize {
        let pixmap = Pixmap::decode_png(png).unwrap();
        pixmap
            .pixels()
            .iter()
            .filter(|p| (p.red(), p.green(), p.blue()) != (255, 255, 255))
            .count()
    }

    #[test]
    fn a_png_has_the_signature_and_twice_the_size() {
        let png = PngRenderer::with_system_fonts().render(SVG).unwrap();
        assert_eq!(png[..8], PNG_SIGNATURE);
        assert_eq!(png_size(&png), Some((100, 64)));
    }

    #[test]
    fn text_is_drawn_with_system_fonts_and_left_out_without_any() {
        let renderer = PngRenderer::with_system_fonts();
        // This machine has fonts (DejaVu); a machine without would only lose the first check.
        if renderer.has_fonts() {
            assert!(inked(&renderer.render(SVG).unwrap()) > 20);
        }
        let bare = PngRenderer::with_fonts(fontdb::Database::new());
        assert!(!bare.has_fonts());
        let png = bare.render(SVG).unwrap();
        assert_eq!(png_size(&png), Some((100, 64)));
        assert_eq!(inked(&png), 0);
    }

    #[test]
    fn bad_svg_and_empty_size_are_errors_not_panics() {
        let r = PngRenderer::with_fonts(fontdb::Database::new());
        assert!(matches!(r.render("<svg"), Err(PngError::Svg(_))));
        let empty = r#"<svg xmlns="http://www.w3.org/2000/svg" width="0" height="0"/>"#;
        assert!(r.render(empty).is_err());
        assert_eq!(png_size(b"GIF89a"), None);
    }
}
