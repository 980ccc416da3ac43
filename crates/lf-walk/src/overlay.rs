//! Text over the frame: the status line, messages, the help and notices,
//! drawn with the public-domain 8×8 bitmap font of `font8x8`.

use font8x8::legacy::BASIC_LEGACY;

/// A pixel buffer to draw on (`0x00RRGGBB`, row-major).
pub struct Canvas<'a> {
    /// The pixels.
    pub pixels: &'a mut [u32],
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

/// Text colour.
pub const WHITE: u32 = 0x00ff_ffff;
/// Colour of warnings.
pub const AMBER: u32 = 0x00ff_c040;

impl Canvas<'_> {
    /// The glyph scale for this size: 2 on large windows, else 1.
    pub fn scale(&self) -> u32 {
        if self.width >= 1000 && self.height >= 700 {
            2
        } else {
            1
        }
    }

    /// Height of one line of text, pixels.
    pub fn line_height(&self) -> u32 {
        10 * self.scale()
    }

    /// Width of `text` in pixels.
    pub fn text_width(&self, text: &str) -> u32 {
        text.chars().count() as u32 * 8 * self.scale()
    }

    /// Halves the brightness of a rectangle (clipped to the canvas), so that
    /// text over it reads on any image.
    pub fn shade(&mut self, x: i64, y: i64, w: u32, h: u32) {
        let x0 = x.clamp(0, self.width as i64) as usize;
        let x1 = (x + w as i64).clamp(0, self.width as i64) as usize;
        let y0 = y.clamp(0, self.height as i64) as usize;
        let y1 = (y + h as i64).clamp(0, self.height as i64) as usize;
        for row in y0..y1 {
            let start = row * self.width as usize;
            for p in &mut self.pixels[start + x0..start + x1] {
                *p = (*p >> 2) & 0x003f_3f3f;
            }
        }
    }

    /// Draws `text` with its top-left corner at (x, y), clipped to the
    /// canvas. Characters outside ASCII are drawn as `?`.
    pub fn text(&mut self, x: i64, y: i64, text: &str, colour: u32) {
        let s = self.scale() as i64;
        for (i, ch) in text.chars().enumerate() {
            let code = if ch.is_ascii() { ch as usize } else { '?' as usize };
            let glyph = BASIC_LEGACY[code];
            let gx = x + i as i64 * 8 * s;
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) == 0 {
                        continue;
                    }
                    for dy in 0..s {
                        for dx in 0..s {
                            self.put(gx + col * s + dx, y + row as i64 * s + dy, colour);
                        }
                    }
                }
            }
        }
    }

    fn put(&mut self, x: i64, y: i64, colour: u32) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            self.pixels[y as usize * self.width as usize + x as usize] = colour;
        }
    }

    /// Draws lines of text on a shaded panel; `anchor` places the panel:
    /// (0, 0) top-left, (1, 1) bottom-right, (0.5, 0.5) centred.
    pub fn panel(&mut self, lines: &[(String, u32)], anchor: (f32, f32)) {
        if lines.is_empty() {
            return;
        }
        let pad = 6 * self.scale();
        let lh = self.line_height();
        let w = lines.iter().map(|(l, _)| self.text_width(l)).max().unwrap_or(0) + 2 * pad;
        let h = lines.len() as u32 * lh + 2 * pad - (lh - 8 * self.scale());
        let x = ((self.width as f32 - w as f32) * anchor.0).max(0.0) as i64;
        let y = ((self.height as f32 - h as f32) * anchor.1).max(0.0) as i64;
        self.shade(x, y, w, h);
        for (i, (line, colour)) in lines.iter().enumerate() {
            self.text(x + pad as i64, y + pad as i64 + (i as u32 * lh) as i64, line, *colour);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_drawn_clipped_and_the_panel_darkens_behind_it() {
        let mut pixels = vec![0x0080_8080u32; 64 * 32];
        let mut c = Canvas {
            pixels: &mut pixels,
            width: 64,
            height: 32,
        };
        // 'I' of the 8x8 font lights pixels in its middle columns.
        c.text(0, 0, "I", WHITE);
        let lit = c.pixels[..8 * 64].iter().filter(|&&p| p == WHITE).count();
        assert!(lit > 6, "{lit}");
        // Clipped at every edge without a panic.
        c.text(-5, -3, "clip", WHITE);
        c.text(60, 30, "clip", WHITE);
        c.text(1000, 1000, "gone", WHITE);
        // A panel shades its box and leaves the rest alone.
        let mut pixels = vec![0x0080_8080u32; 64 * 32];
        let mut c = Canvas {
            pixels: &mut pixels,
            width: 64,
            height: 32,
        };
        c.panel(&[("ab".into(), WHITE)], (0.0, 0.0));
        assert_eq!(c.pixels[0], 0x0020_2020);
        assert_eq!(c.pixels[63], 0x0080_8080);
        assert!(c.pixels.contains(&WHITE));
        assert_eq!(c.text_width("ab°"), 24);
    }
}
