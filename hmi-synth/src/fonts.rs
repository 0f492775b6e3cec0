//! The vendored fonts (see `fonts/licenses/`), embedded in the binary so that rendering needs no
//! files at run time.

use ab_glyph::FontRef;

/// What a font can draw, which decides the texts it is given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FontKind {
    /// A proportional font with the whole printable ASCII set.
    Proportional,
    /// A monospaced font with the whole printable ASCII set.
    Mono,
    /// A seven-segment LCD font: digits, sign, decimal point, colon and a few letters.
    SevenSegment,
    /// A fourteen-segment LCD font: upper-case letters, digits and some punctuation.
    FourteenSegment,
}

/// Which half of the data a font belongs to: held-out fonts are never used for training.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    /// Used to make training data.
    Train,
    /// Used only to measure (never seen in training).
    Heldout,
}

/// One vendored font.
#[derive(Debug, Clone, Copy)]
pub struct FontSpec {
    /// File name under `hmi-synth/fonts/`.
    pub name: &'static str,
    /// What it can draw.
    pub kind: FontKind,
    /// Training or held-out.
    pub split: Split,
    /// A training font added after the first models were trained: only generators asked for
    /// them ([`training_fonts`] with `extended`) draw with it, so older recipes make the same
    /// data as before.
    pub extra: bool,
    bytes: &'static [u8],
}

impl FontSpec {
    /// The parsed font. The vendored files are checked by a test, so this cannot fail for them.
    pub fn font(&self) -> Result<FontRef<'static>, crate::SynthError> {
        FontRef::try_from_slice(self.bytes).map_err(|_| crate::SynthError::Font(self.name))
    }
}

macro_rules! font {
    ($name:literal, $kind:ident, $split:ident) => {
        FontSpec {
            name: $name,
            kind: FontKind::$kind,
            split: Split::$split,
            extra: false,
            bytes: include_bytes!(concat!("../fonts/", $name)),
        }
    };
    ($name:literal, $kind:ident, $split:ident, extra) => {
        FontSpec {
            name: $name,
            kind: FontKind::$kind,
            split: Split::$split,
            extra: true,
            bytes: include_bytes!(concat!("../fonts/", $name)),
        }
    };
}

/// Every vendored font with its kind and split.
pub const FONTS: &[FontSpec] = &[
    font!("DejaVuSans.ttf", Proportional, Train),
    font!("DejaVuSans-Bold.ttf", Proportional, Train),
    font!("DejaVuSansMono.ttf", Mono, Train),
    font!("DejaVuSansMono-Bold.ttf", Mono, Train),
    font!("DejaVuSansCondensed.ttf", Proportional, Train),
    font!("LiberationMono-Regular.ttf", Mono, Train),
    font!("LiberationSans-Bold.ttf", Proportional, Train),
    font!("Hack-Regular.ttf", Mono, Train),
    font!("Hack-Bold.ttf", Mono, Train),
    font!("TerminusTTF-4.46.0.ttf", Mono, Train),
    font!("NotoSansMono-Regular.ttf", Mono, Train),
    font!("OCRA.ttf", Mono, Train),
    font!("DSEG7Classic-Regular.ttf", SevenSegment, Train),
    font!("DSEG7Classic-Bold.ttf", SevenSegment, Train),
    font!("DSEG14Classic-Regular.ttf", FourteenSegment, Train),
    font!("LiberationSans-Regular.ttf", Proportional, Heldout),
    font!("DejaVuSansCondensed-Bold.ttf", Proportional, Heldout),
    font!("LiberationMono-Bold.ttf", Mono, Heldout),
    font!("NotoMono-Regular.ttf", Mono, Heldout),
    font!("Inconsolata.otf", Mono, Heldout),
    font!("DSEG7Modern-Regular.ttf", SevenSegment, Heldout),
    font!("DSEG14Modern-Regular.ttf", FourteenSegment, Heldout),
    // Other weights, slants and widths of the training families (session 9), for a model that
    // generalises to faces it never saw. None is a variant of a held-out file's own design
    // (no DSEG Modern, Inconsolata, NotoMono, nor the held-out Liberation and DejaVu faces'
    // slants).
    font!("DSEG14Classic-Bold.ttf", FourteenSegment, Train, extra),
    font!("DSEG14Classic-Light.ttf", FourteenSegment, Train, extra),
    font!("DSEG14Classic-Italic.ttf", FourteenSegment, Train, extra),
    font!(
        "DSEG14ClassicMini-Regular.ttf",
        FourteenSegment,
        Train,
        extra
    ),
    font!("DSEG7Classic-Light.ttf", SevenSegment, Train, extra),
    font!("DSEG7Classic-Italic.ttf", SevenSegment, Train, extra),
    font!("DSEG7ClassicMini-Regular.ttf", SevenSegment, Train, extra),
    font!("DejaVuSans-ExtraLight.ttf", Proportional, Train, extra),
    font!("DejaVuSerif.ttf", Proportional, Train, extra),
    font!("LiberationSerif-Regular.ttf", Proportional, Train, extra),
    font!("DejaVuSansMono-Oblique.ttf", Mono, Train, extra),
    font!("NotoSansMono-Bold.ttf", Mono, Train, extra),
    font!("Hack-Italic.ttf", Mono, Train, extra),
];

/// The fonts of one split, without the extra training fonts.
pub fn fonts_of(split: Split) -> Vec<&'static FontSpec> {
    FONTS
        .iter()
        .filter(|f| f.split == split && !f.extra)
        .collect()
}

/// The training fonts; with `extended`, the extra ones too.
pub fn training_fonts(extended: bool) -> Vec<&'static FontSpec> {
    FONTS
        .iter()
        .filter(|f| f.split == Split::Train && (extended || !f.extra))
        .collect()
}

/// Looks a font up by file name.
pub fn font_named(name: &str) -> Option<&'static FontSpec> {
    FONTS.iter().find(|f| f.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ab_glyph::Font;

    #[test]
    fn every_vendored_font_parses_and_has_digits() {
        for spec in FONTS {
            let font = spec.font().unwrap();
            for c in "0123456789".chars() {
                assert_ne!(font.glyph_id(c).0, 0, "{} lacks {c}", spec.name);
            }
        }
    }

    #[test]
    fn both_splits_have_every_kind() {
        for split in [Split::Train, Split::Heldout] {
            for kind in [
                FontKind::Proportional,
                FontKind::Mono,
                FontKind::SevenSegment,
            ] {
                assert!(
                    fonts_of(split).iter().any(|f| f.kind == kind),
                    "{split:?} {kind:?}"
                );
            }
        }
    }
}
