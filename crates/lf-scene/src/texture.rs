//! Image textures for materials (`map_Kd`, `map_Ke`, `map_d`): decoded by
//! the `image` crate, 8-bit colour held as sRGB and decoded to linear on
//! lookup, filtered bilinearly in linear space, wrapped as MTL defines
//! (repeat, or clamp with `-clamp on`).

use std::path::Path;
use std::sync::{Arc, OnceLock};

use glam::{Vec2, Vec4};

/// Largest accepted texture side, texels.
pub const MAX_TEXTURE_SIDE: u32 = 16384;
/// Largest accepted texture file, bytes.
pub const MAX_TEXTURE_BYTES: u64 = 1 << 30;

/// The texels of a texture.
#[derive(Debug, Clone, PartialEq)]
pub enum Texels {
    /// 8-bit RGBA, colour channels sRGB-encoded, alpha linear.
    Srgb8(Vec<[u8; 4]>),
    /// Linear RGBA (16-bit and floating-point images).
    Linear(Vec<[f32; 4]>),
}

/// A decoded image texture. Row 0 is the top of the image; texture
/// coordinate v = 0 is its bottom (the OBJ convention).
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    /// The file it was read from, as the MTL named it (for messages).
    pub name: String,
    /// Width, texels.
    pub width: u32,
    /// Height, texels.
    pub height: u32,
    /// Whether the image has an alpha channel (else alpha is 1).
    pub has_alpha: bool,
    /// The texels, row-major from the top.
    pub texels: Texels,
}

fn srgb_table() -> &'static [f32; 256] {
    static TABLE: OnceLock<[f32; 256]> = OnceLock::new();
    TABLE.get_or_init(|| std::array::from_fn(|i| lf_core::srgb_decode(i as f32 / 255.0)))
}

impl Texture {
    /// Reads and decodes the image at `path` (PNG, JPEG or GIF); the error
    /// says why not (unreadable, not an image, too large).
    pub fn load(path: &Path) -> Result<Texture, String> {
        let bytes = lf_core::fsio::read_input(path, MAX_TEXTURE_BYTES, "texture").map_err(|e| match e {
            lf_core::CoreError::Read { message, .. } => message,
            e => e.to_string(),
        })?;
        let mut reader = image::ImageReader::new(std::io::Cursor::new(&bytes))
            .with_guessed_format()
            .map_err(|e| e.to_string())?;
        let mut limits = image::Limits::default();
        limits.max_image_width = Some(MAX_TEXTURE_SIDE);
        limits.max_image_height = Some(MAX_TEXTURE_SIDE);
        limits.max_alloc = Some(4 << 30);
        reader.limits(limits);
        if reader.format().is_none() {
            return Err("not an image in a supported format (PNG, JPEG, GIF)".into());
        }
        let img = reader.decode().map_err(|e| format!("cannot decode the image ({e})"))?;
        let (width, height) = (img.width(), img.height());
        if width == 0 || height == 0 {
            return Err("the image is empty".into());
        }
        let has_alpha = img.color().has_alpha();
        let eight_bit = matches!(
            img.color(),
            image::ColorType::L8 | image::ColorType::La8 | image::ColorType::Rgb8 | image::ColorType::Rgba8
        );
        let texels = if eight_bit {
            Texels::Srgb8(img.to_rgba8().pixels().map(|p| p.0).collect())
        } else {
            // 16-bit integer images are sRGB-encoded like 8-bit ones.
            let table = |c: f32| lf_core::srgb_decode(c);
            Texels::Linear(
                img.to_rgba32f()
                    .pixels()
                    .map(|p| [table(p.0[0]), table(p.0[1]), table(p.0[2]), p.0[3]])
                    .collect(),
            )
        };
        Ok(Texture {
            name: path.display().to_string(),
            width,
            height,
            has_alpha,
            texels,
        })
    }

    /// A texture from linear RGBA texels (row-major from the top), for
    /// tests and programs that make their own.
    pub fn from_linear(name: &str, width: u32, height: u32, texels: Vec<[f32; 4]>) -> Texture {
        assert_eq!(texels.len(), width as usize * height as usize, "one texel per pixel");
        Texture {
            name: name.into(),
            width,
            height,
            has_alpha: texels.iter().any(|t| t[3] != 1.0),
            texels: Texels::Linear(texels),
        }
    }

    /// The texel at column `x`, row `y` (from the top), linear RGBA.
    #[inline]
    pub fn texel(&self, x: u32, y: u32) -> Vec4 {
        let i = y as usize * self.width as usize + x as usize;
        match &self.texels {
            Texels::Srgb8(t) => {
                let [r, g, b, a] = t[i];
                let lut = srgb_table();
                Vec4::new(lut[r as usize], lut[g as usize], lut[b as usize], a as f32 / 255.0)
            }
            Texels::Linear(t) => Vec4::from_array(t[i]),
        }
    }

    /// Bilinearly filtered linear RGBA at texture coordinates `uv` (texel
    /// centres at half-integers), repeating outside [0, 1)² or, with
    /// `clamp`, holding the border.
    pub fn bilinear(&self, uv: Vec2, clamp: bool) -> Vec4 {
        let (w, h) = (self.width as f32, self.height as f32);
        let uv = if clamp { uv.clamp(Vec2::ZERO, Vec2::ONE) } else { uv };
        let x = uv.x * w - 0.5;
        let y = (1.0 - uv.y) * h - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let index = |i: f32, n: u32| -> u32 {
            if !i.is_finite() {
                return 0;
            }
            let n = n as i64;
            let i = i as i64;
            if clamp {
                i.clamp(0, n - 1) as u32
            } else {
                i.rem_euclid(n) as u32
            }
        };
        let (xa, xb) = (index(x0, self.width), index(x0 + 1.0, self.width));
        let (ya, yb) = (index(y0, self.height), index(y0 + 1.0, self.height));
        let top = self.texel(xa, ya).lerp(self.texel(xb, ya), fx);
        let bottom = self.texel(xa, yb).lerp(self.texel(xb, yb), fx);
        top.lerp(bottom, fy)
    }

    /// Bytes of texel data held.
    pub fn bytes(&self) -> usize {
        match &self.texels {
            Texels::Srgb8(t) => t.len() * 4,
            Texels::Linear(t) => t.len() * 16,
        }
    }
}

/// A texture as one material statement uses it: the image and the
/// statement's options (`-clamp`, `-o`, `-s`).
#[derive(Debug, Clone, PartialEq)]
pub struct TextureMap {
    /// The image (shared by every statement that names the same file).
    pub texture: Arc<Texture>,
    /// `-clamp on`: hold the border instead of repeating.
    pub clamp: bool,
    /// `-o u v`: added to the texture coordinates (after the scale).
    pub offset: Vec2,
    /// `-s u v`: multiplies the texture coordinates.
    pub scale: Vec2,
}

impl TextureMap {
    /// The map of `texture` with no options.
    pub fn new(texture: Arc<Texture>) -> TextureMap {
        TextureMap {
            texture,
            clamp: false,
            offset: Vec2::ZERO,
            scale: Vec2::ONE,
        }
    }

    /// Filtered linear RGBA at texture coordinates `uv`.
    #[inline]
    pub fn lookup(&self, uv: Vec2) -> Vec4 {
        self.texture.bilinear(uv * self.scale + self.offset, self.clamp)
    }

    /// The scalar a `map_d` reads: alpha where the image has an alpha
    /// channel, else luminance.
    #[inline]
    pub fn scalar(&self, uv: Vec2) -> f32 {
        let t = self.lookup(uv);
        if self.texture.has_alpha {
            t.w
        } else {
            lf_core::luminance(t.truncate())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker() -> Texture {
        // 2×2: top row red, green; bottom row blue, white.
        Texture::from_linear(
            "checker",
            2,
            2,
            vec![
                [1.0, 0.0, 0.0, 1.0],
                [0.0, 1.0, 0.0, 1.0],
                [0.0, 0.0, 1.0, 1.0],
                [1.0, 1.0, 1.0, 1.0],
            ],
        )
    }

    #[test]
    fn texel_centres_are_exact_and_v_points_up() {
        let t = checker();
        assert_eq!(t.bilinear(Vec2::new(0.25, 0.75), false), Vec4::new(1.0, 0.0, 0.0, 1.0));
        assert_eq!(t.bilinear(Vec2::new(0.75, 0.75), false), Vec4::new(0.0, 1.0, 0.0, 1.0));
        assert_eq!(t.bilinear(Vec2::new(0.25, 0.25), false), Vec4::new(0.0, 0.0, 1.0, 1.0));
        // Halfway between red and green.
        let mid = t.bilinear(Vec2::new(0.5, 0.75), false);
        assert!((mid - Vec4::new(0.5, 0.5, 0.0, 1.0)).length() < 1e-6);
    }

    #[test]
    fn repeat_and_clamp_differ_at_the_border() {
        let t = checker();
        // u = 0 lies between the last and first columns when repeating.
        let rep = t.bilinear(Vec2::new(0.0, 0.75), false);
        assert!((rep - Vec4::new(0.5, 0.5, 0.0, 1.0)).length() < 1e-6);
        let cl = t.bilinear(Vec2::new(0.0, 0.75), true);
        assert_eq!(cl, Vec4::new(1.0, 0.0, 0.0, 1.0));
        // Repeating: one period further is the same value.
        assert_eq!(
            t.bilinear(Vec2::new(1.25, -0.25), false),
            t.bilinear(Vec2::new(0.25, 0.75), false)
        );
    }

    #[test]
    fn srgb_texels_decode_to_linear() {
        let t = Texture {
            name: "s".into(),
            width: 1,
            height: 1,
            has_alpha: false,
            texels: Texels::Srgb8(vec![[255, 188, 0, 255]]),
        };
        let v = t.texel(0, 0);
        assert_eq!(v.x, 1.0);
        // sRGB 188/255 ≈ 0.737 encodes linear ≈ 0.503.
        assert!((v.y - 0.503).abs() < 0.002, "{}", v.y);
        assert_eq!(v.z, 0.0);
    }
}
