//! The text overlay: lines of ASCII drawn with the public-domain 8×8 font
//! of `font8x8` into a coverage mask (one byte per pixel) that the
//! presenter blends at the top left.

/// Pixels between lines and around the text.
const PAD: u32 = 4;

/// A coverage mask: `width × height` bytes, 255 where a glyph pixel is.
#[derive(Clone, Debug, PartialEq)]
pub struct Mask {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major coverage.
    pub coverage: Vec<u8>,
}

/// Rasterises `lines` at `scale` (1: 8×8 glyphs), clipped to `max_width`
/// pixels; characters outside ASCII show as `?`.
pub fn rasterise(lines: &[String], scale: u32, max_width: u32) -> Mask {
    let scale = scale.max(1);
    let glyph = 8 * scale;
    let cols = lines.iter().map(|l| l.chars().count()).max().unwrap_or(0) as u32;
    if cols == 0 {
        return Mask {
            width: 0,
            height: 0,
            coverage: Vec::new(),
        };
    }
    let width = (cols * glyph + 2 * PAD).min(max_width.max(1));
    let height = lines.len() as u32 * (glyph + PAD) + PAD;
    let mut coverage = vec![0u8; (width * height) as usize];
    for (row, line) in lines.iter().enumerate() {
        let y0 = PAD + row as u32 * (glyph + PAD);
        for (col, ch) in line.chars().enumerate() {
            let code = if ch.is_ascii() {
                ch as usize
            } else {
                b'?' as usize
            };
            let bits = font8x8::legacy::BASIC_LEGACY[code];
            let x0 = PAD + col as u32 * glyph;
            for (gy, byte) in bits.iter().enumerate() {
                for gx in 0..8u32 {
                    // Bit 0 is the leftmost pixel.
                    if byte >> gx & 1 == 0 {
                        continue;
                    }
                    for sy in 0..scale {
                        for sx in 0..scale {
                            let (x, y) = (x0 + gx * scale + sx, y0 + gy as u32 * scale + sy);
                            if x < width {
                                coverage[(y * width + x) as usize] = 255;
                            }
                        }
                    }
                }
            }
        }
    }
    Mask {
        width,
        height,
        coverage,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glyphs_land_in_their_cells_and_spaces_stay_empty() {
        let m = rasterise(&["I I".into(), "".into()], 1, 1000);
        assert_eq!(m.width, 3 * 8 + 2 * PAD);
        assert_eq!(m.height, 2 * (8 + PAD) + PAD);
        let lit = |x0: u32, x1: u32, y0: u32, y1: u32| {
            (y0..y1)
                .flat_map(|y| (x0..x1).map(move |x| (x, y)))
                .filter(|&(x, y)| m.coverage[(y * m.width + x) as usize] != 0)
                .count()
        };
        let first = lit(PAD, PAD + 8, PAD, PAD + 8);
        assert!(first > 8, "an I has pixels ({first})");
        assert_eq!(
            lit(PAD + 8, PAD + 16, PAD, PAD + 8),
            0,
            "the space is empty"
        );
        assert_eq!(
            lit(PAD + 16, PAD + 24, PAD, PAD + 8),
            first,
            "the same glyph"
        );
        assert_eq!(
            lit(0, m.width, PAD + 8 + PAD, m.height),
            0,
            "the empty line"
        );
    }

    #[test]
    fn scale_multiplies_and_width_clips() {
        let a = rasterise(&["ms".into()], 1, 1000);
        let b = rasterise(&["ms".into()], 2, 1000);
        let count = |m: &Mask| m.coverage.iter().filter(|&&c| c != 0).count();
        assert_eq!(count(&b), 4 * count(&a));
        let c = rasterise(&["a long line of text".into()], 1, 40);
        assert_eq!(c.width, 40);
        assert_eq!(c.coverage.len(), (c.width * c.height) as usize);
        assert_eq!(rasterise(&[], 1, 100).coverage.len(), 0);
        // Non-ASCII is drawn as '?'.
        assert_eq!(
            rasterise(&["é".into()], 1, 100),
            rasterise(&["?".into()], 1, 100)
        );
    }
}
