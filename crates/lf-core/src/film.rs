use std::path::Path;
use std::sync::OnceLock;

use glam::Vec3;

use crate::fsio::Output;
use crate::{CoreError, ExrChannel, ExrChannels, Rgb};

/// Refuses an exposure multiplier that is not finite and > 0: it scales
/// radiance before the sRGB encoding, so 0 or a negative gives a black
/// image and NaN or ∞ a meaningless one.
pub fn check_exposure(exposure: f32) -> Result<(), CoreError> {
    if exposure.is_finite() && exposure > 0.0 {
        Ok(())
    } else {
        Err(CoreError::Param {
            name: "exposure",
            message: format!(
                "{exposure} must be a finite number > 0 (it multiplies radiance before the sRGB encoding)"
            ),
        })
    }
}

/// Bytes rendering a `width`×`height` image holds at its peak: the film's
/// radiance and depth, and as much again in per-row buffers.
pub fn image_memory_bytes(width: u32, height: u32) -> u64 {
    width as u64 * height as u64 * 32
}

/// Refuses, before allocating, an image the process cannot hold
/// ([`image_memory_bytes`], [`crate::check_memory`]); `what` names it.
pub fn check_image_memory(width: u32, height: u32, what: &str) -> Result<(), CoreError> {
    crate::check_memory(image_memory_bytes(width, height), what)
}

/// Output image formats, chosen by file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// OpenEXR: linear float RGB plus `Z` where depth is known.
    Exr,
    /// PNG: 8-bit sRGB after an exposure multiplier and clamping.
    Png,
}

impl ImageFormat {
    /// The format for a path's extension, or an error naming the supported ones.
    pub fn from_path(path: &Path) -> Result<ImageFormat, CoreError> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
        {
            Some(e) if e == "exr" => Ok(ImageFormat::Exr),
            Some(e) if e == "png" => Ok(ImageFormat::Png),
            _ => Err(CoreError::UnsupportedImage {
                path: path.to_path_buf(),
            }),
        }
    }
}

/// A rendered image: linear RGB radiance per pixel, row 0 at the top, and
/// optionally the distance from the eye to the first surface (`Z`;
/// infinite where nothing was hit).
#[derive(Debug, Clone, PartialEq)]
pub struct Film {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Radiance, row-major from the top-left pixel.
    pub rgb: Vec<Rgb>,
    /// Depth per pixel, same layout, where known.
    pub depth: Option<Vec<f32>>,
}

/// The sRGB transfer curve (linear → encoded, both in [0, 1]).
#[inline]
pub fn srgb_encode(x: f32) -> f32 {
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// The inverse sRGB transfer curve (encoded → linear, both in [0, 1]): how
/// colour textures and PNG views are read.
#[inline]
pub fn srgb_decode(x: f32) -> f32 {
    if x <= 0.040_45 {
        x / 12.92
    } else {
        ((x + 0.055) / 1.055).powf(2.4)
    }
}

/// The 8-bit sRGB code of linear radiance `v` after an exposure multiplier:
/// `round(255 · srgb_encode(clamp(v · exposure, 0, 1)))`, and 0 where `v` is
/// not finite. This is what every PNG and the walk viewer's window show.
///
/// It reads a table instead of calling `powf` (2.6 ns a value against 11 ns
/// on the development machine, `cargo bench -p lf-core --bench srgb`) and
/// gives exactly the formula's byte for every f32 (checked exhaustively by a
/// test): the table holds, for each run of 2¹⁵ consecutive f32 bit patterns in
/// [2⁻¹⁴, 1], the byte at the run's start and the first value where the byte
/// steps up (at most once per run; the constructor checks it). Below 2⁻¹⁴ the
/// formula's byte is 0.
#[inline]
pub fn srgb8(v: f32, exposure: f32) -> u8 {
    if !v.is_finite() {
        return 0;
    }
    let x = v * exposure;
    // NaN (from an infinite or NaN exposure), negatives and tiny values.
    if x.is_nan() || x < SRGB8_TABLE_MIN {
        return 0;
    }
    if x >= 1.0 {
        return 255;
    }
    let (byte, step) = srgb8_table()[((x.to_bits() >> SRGB8_RUN_BITS) - SRGB8_TABLE_BASE) as usize];
    byte + (x >= step) as u8
}

/// Writes 8-bit RGB bytes (row-major, 3 per pixel) as a PNG, atomically:
/// the encoder behind every PNG the project writes.
pub fn write_png_rgb8(out: &Output, width: u32, height: u32, rgb: &[u8]) -> Result<(), CoreError> {
    crate::fsio::write_atomic(out, |w| {
        image::write_buffer_with_format(
            w,
            rgb,
            width,
            height,
            image::ExtendedColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .map_err(|e| e.to_string())
    })
}

/// The exact formula [`srgb8`] tabulates (on a value already multiplied by
/// the exposure and clamped).
fn srgb8_formula(x: f32) -> u8 {
    (srgb_encode(x) * 255.0 + 0.5) as u8
}

const SRGB8_RUN_BITS: u32 = 15;
/// 2⁻¹⁴: below it the formula gives 0 (12.92 · 2⁻¹⁴ · 255 + 0.5 < 1).
const SRGB8_TABLE_MIN: f32 = 1.0 / 16384.0;
const SRGB8_TABLE_BASE: u32 = SRGB8_TABLE_MIN.to_bits() >> SRGB8_RUN_BITS;

fn srgb8_table() -> &'static [(u8, f32)] {
    static TABLE: OnceLock<Vec<(u8, f32)>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let last = 1.0f32.to_bits() >> SRGB8_RUN_BITS;
        (SRGB8_TABLE_BASE..last)
            .map(|run| {
                let lo = run << SRGB8_RUN_BITS;
                let hi = lo + (1 << SRGB8_RUN_BITS) - 1;
                let byte = srgb8_formula(f32::from_bits(lo));
                let top = srgb8_formula(f32::from_bits(hi));
                assert!(top - byte <= 1, "sRGB table: more than one step in a run");
                if top == byte {
                    return (byte, f32::INFINITY);
                }
                // The first bit pattern in (lo, hi] whose byte is above `byte`.
                let (mut a, mut b) = (lo, hi);
                while b - a > 1 {
                    let mid = a + (b - a) / 2;
                    if srgb8_formula(f32::from_bits(mid)) > byte {
                        b = mid;
                    } else {
                        a = mid;
                    }
                }
                (byte, f32::from_bits(b))
            })
            .collect()
    })
}

impl Film {
    /// A black film.
    pub fn new(width: u32, height: u32) -> Film {
        Film {
            width,
            height,
            rgb: vec![Vec3::ZERO; width as usize * height as usize],
            depth: None,
        }
    }

    /// The radiance at pixel (x, y).
    pub fn pixel(&self, x: u32, y: u32) -> Rgb {
        self.rgb[(y * self.width + x) as usize]
    }

    /// 8-bit sRGB bytes (RGB, row-major) after multiplying by `exposure`
    /// (see [`srgb8`]).
    pub fn to_srgb8(&self, exposure: f32) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.rgb.len() * 3);
        for c in &self.rgb {
            out.extend(c.to_array().map(|v| srgb8(v, exposure)));
        }
        out
    }

    /// Writes the film to `out`, in the format its extension names,
    /// atomically. `exposure` (PNG only, but checked for both) must be
    /// finite and > 0.
    pub fn write(&self, out: &Output, exposure: f32) -> Result<(), CoreError> {
        check_exposure(exposure)?;
        match ImageFormat::from_path(out.path())? {
            ImageFormat::Png => write_png_rgb8(out, self.width, self.height, &self.to_srgb8(exposure)),
            ImageFormat::Exr => self.write_exr(out),
        }
    }

    fn write_exr(&self, out: &Output) -> Result<(), CoreError> {
        let mut channels = vec![
            ("R".to_string(), ExrChannel::F32(self.rgb.iter().map(|c| c.x).collect())),
            ("G".to_string(), ExrChannel::F32(self.rgb.iter().map(|c| c.y).collect())),
            ("B".to_string(), ExrChannel::F32(self.rgb.iter().map(|c| c.z).collect())),
        ];
        if let Some(d) = &self.depth {
            channels.push(("Z".to_string(), ExrChannel::F32(d.clone())));
        }
        crate::write_exr_channels(
            out,
            ExrChannels {
                width: self.width as usize,
                height: self.height as usize,
                channels,
            },
        )
    }

    /// Peak signal-to-noise ratio (dB) of this film against `reference`, on
    /// radiance clamped to [0, 1] (the displayable range), over RGB.
    pub fn psnr(&self, reference: &Film) -> f64 {
        assert_eq!(
            (self.width, self.height),
            (reference.width, reference.height),
            "PSNR of films of different sizes"
        );
        let mse = self.mse(reference);
        if mse == 0.0 {
            f64::INFINITY
        } else {
            10.0 * (1.0 / mse).log10()
        }
    }

    /// Structural similarity (SSIM, 1 = identical) of this film against
    /// `reference`, both shown as 8-bit sRGB at exposure 1, on the luma of
    /// the displayed image (Rec. 601 weights): the mean SSIM index of Wang,
    /// Bovik, Sheikh and Simoncelli (2004) as their reference code computes
    /// it ([`ssim_luma`]).
    pub fn ssim(&self, reference: &Film) -> f64 {
        assert_eq!(
            (self.width, self.height),
            (reference.width, reference.height),
            "SSIM of films of different sizes"
        );
        let luma = |f: &Film| -> Vec<f64> {
            f.to_srgb8(1.0)
                .chunks_exact(3)
                .map(|p| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64)
                .collect()
        };
        ssim_luma(&luma(self), &luma(reference), self.width as usize, self.height as usize)
    }

    /// Mean squared error against `reference` on radiance clamped to [0, 1].
    pub fn mse(&self, reference: &Film) -> f64 {
        let mut sum = 0.0f64;
        for (a, b) in self.rgb.iter().zip(&reference.rgb) {
            let d = a.clamp(Vec3::ZERO, Vec3::ONE) - b.clamp(Vec3::ZERO, Vec3::ONE);
            sum += d.length_squared() as f64;
        }
        sum / (3 * self.rgb.len()) as f64
    }
}

/// The mean SSIM index (Wang, Bovik, Sheikh and Simoncelli, *Image
/// quality assessment: from error visibility to structural similarity*,
/// IEEE TIP 2004) of two `width`×`height` grey images with values in
/// [0, 255], `a` against `b`: local means, variances and the covariance
/// under an 11×11 Gaussian window of σ = 1.5 (normalised weights), at every
/// position where the window lies inside the image, give
/// ((2μaμb + C1)(2σab + C2)) / ((μa² + μb² + C1)(σa² + σb² + C2)) with
/// C1 = (0.01·255)² and C2 = (0.03·255)², averaged over those positions.
/// Images narrower than 11 pixels use the largest odd window that fits.
///
/// (The `image-compare` crate's "SSIM", used here before, sums the squared
/// deviations over its 8×8 windows instead of averaging them, which weighs
/// noise 64 times as much against C2: it scored a view 0.82 that SSIM puts
/// at 0.97.)
pub fn ssim_luma(a: &[f64], b: &[f64], width: usize, height: usize) -> f64 {
    assert!(
        a.len() == width * height && b.len() == width * height,
        "SSIM of images of different sizes"
    );
    if width == 0 || height == 0 {
        return 1.0;
    }
    const SIGMA: f64 = 1.5;
    const C1: f64 = (0.01 * 255.0) * (0.01 * 255.0);
    const C2: f64 = (0.03 * 255.0) * (0.03 * 255.0);
    let r = 5.min((width.min(height) - 1) / 2);
    let mut g: Vec<f64> = (0..=2 * r)
        .map(|k| {
            let x = k as f64 - r as f64;
            (-x * x / (2.0 * SIGMA * SIGMA)).exp()
        })
        .collect();
    let total: f64 = g.iter().sum();
    g.iter_mut().for_each(|w| *w /= total);
    let (ow, oh) = (width - 2 * r, height - 2 * r);
    // The five local moments, filtered along rows and then along columns
    // (the window is separable).
    let moments = |f: &dyn Fn(usize) -> f64| -> Vec<f64> {
        let mut rows = vec![0.0; ow * height];
        for y in 0..height {
            for x in 0..ow {
                rows[y * ow + x] = g.iter().enumerate().map(|(k, w)| w * f(y * width + x + k)).sum();
            }
        }
        let mut out = vec![0.0; ow * oh];
        for y in 0..oh {
            for x in 0..ow {
                out[y * ow + x] = g.iter().enumerate().map(|(k, w)| w * rows[(y + k) * ow + x]).sum();
            }
        }
        out
    };
    let ma = moments(&|i| a[i]);
    let mb = moments(&|i| b[i]);
    let saa = moments(&|i| a[i] * a[i]);
    let sbb = moments(&|i| b[i] * b[i]);
    let sab = moments(&|i| a[i] * b[i]);
    let sum: f64 = (0..ow * oh)
        .map(|i| {
            let (mx, my) = (ma[i], mb[i]);
            let (vx, vy, cxy) = (saa[i] - mx * mx, sbb[i] - my * my, sab[i] - mx * my);
            ((2.0 * mx * my + C1) * (2.0 * cxy + C2)) / ((mx * mx + my * my + C1) * (vx + vy + C2))
        })
        .sum();
    sum / (ow * oh) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table gives the formula's byte for every f32 from 0 to 1 and
    /// beyond (in release builds every bit pattern; debug builds stride).
    #[test]
    fn srgb8_table_equals_the_formula_for_every_f32() {
        use rayon::prelude::*;
        let stride = if cfg!(debug_assertions) { 61 } else { 1 };
        let end = 1.0f32.to_bits() + 1000;
        let bad = (0..end / stride)
            .into_par_iter()
            .map(|i| f32::from_bits(i * stride))
            .filter(|&v| srgb8(v, 1.0) != srgb8_formula(v.clamp(0.0, 1.0)))
            .count();
        assert_eq!(bad, 0);
        // Exposure, out-of-range and non-finite values as `to_srgb8` had them.
        for (v, e, want) in [
            (0.25f32, 2.0f32, srgb8_formula(0.5)),
            (-1.0, 1.0, 0),
            (f32::NAN, 1.0, 0),
            (f32::INFINITY, 1.0, 0),
            (f32::NEG_INFINITY, 1.0, 0),
            (f32::MAX, 2.0, 255),
            (0.5, f32::NAN, 0),
            (0.0, f32::INFINITY, 0),
        ] {
            assert_eq!(srgb8(v, e), want, "v {v} exposure {e}");
        }
        assert_eq!(srgb8(1.0, 1.0), 255);
        assert_eq!(srgb8(0.0, 1.0), 0);
    }

    /// Two flat images differ only in luminance: SSIM is the luminance
    /// term alone, (2ab + C1)/(a² + b² + C1).
    #[test]
    fn ssim_of_flat_images_is_the_luminance_term() {
        let (w, h) = (40, 30);
        let (a, b) = (vec![100.0; w * h], vec![120.0; w * h]);
        let c1 = (0.01f64 * 255.0).powi(2);
        let want = (2.0 * 100.0 * 120.0 + c1) / (100.0f64.powi(2) + 120.0f64.powi(2) + c1);
        assert!((ssim_luma(&a, &b, w, h) - want).abs() < 1e-12);
        assert!((ssim_luma(&a, &a, w, h) - 1.0).abs() < 1e-12);
    }

    /// Noise of variance σ² over a flat image: each window's variance is
    /// about σ²(1 − Σw²) (the weighted variance of independent samples;
    /// Σw² ≈ 1/(4π·1.5²) for the Gaussian window), the covariance with the
    /// flat image 0, so SSIM ≈ C2 / (σ²(1 − Σw²) + C2) — averaged over
    /// windows, slightly above it (1/x is convex). A score that summed the
    /// squared deviations over the window instead of averaging them (as
    /// `image-compare`'s does) would come out near 0.02.
    #[test]
    fn ssim_of_noise_on_a_flat_image_is_c2_over_the_noise_variance() {
        let (w, h) = (128, 128);
        let mut rng = crate::Rng::new(7, 0, 0);
        let flat = vec![128.0; w * h];
        for sd in [2.0f64, 8.0] {
            // Uniform noise on [−√3σ, √3σ] has variance σ².
            let noisy: Vec<f64> = flat
                .iter()
                .map(|v| v + sd * 3f64.sqrt() * (2.0 * rng.next_f32() as f64 - 1.0))
                .collect();
            let c2 = (0.03f64 * 255.0).powi(2);
            let sum_w2 = 1.0 / (4.0 * std::f64::consts::PI * 1.5 * 1.5);
            let want = c2 / (sd * sd * (1.0 - sum_w2) + c2);
            let got = ssim_luma(&noisy, &flat, w, h);
            assert!((got - want).abs() < 0.01, "σ {sd}: SSIM {got}, expected about {want}");
        }
    }

    #[test]
    fn ssim_is_one_for_identical_films_and_falls_with_noise() {
        let mut a = Film::new(32, 32);
        for (i, c) in a.rgb.iter_mut().enumerate() {
            *c = Vec3::splat(((i % 32) as f32 / 32.0 + (i / 32) as f32 / 64.0) % 1.0);
        }
        assert!((a.ssim(&a) - 1.0).abs() < 1e-9);
        let mut b = a.clone();
        let mut rng = crate::Rng::new(1, 2, 3);
        for c in &mut b.rgb {
            *c += Vec3::splat(0.3 * (rng.next_f32() - 0.5));
        }
        let (s, p) = (b.ssim(&a), b.psnr(&a));
        assert!(s < 0.9 && s > 0.0, "ssim {s}");
        assert!(p < 30.0, "psnr {p}");
    }

    #[test]
    fn writes_png_and_exr_and_rejects_others() {
        let dir = tempfile::tempdir().unwrap();
        let mut f = Film::new(3, 2);
        f.rgb[1] = Vec3::new(0.5, 1.0, 2.0);
        f.depth = Some(vec![1.0, 2.0, 3.0, 4.0, 5.0, f32::INFINITY]);
        f.write(
            &crate::fsio::Output::new(&dir.path().join("a.png"), crate::fsio::IMAGE).unwrap(),
            1.0,
        )
        .unwrap();
        let png = image::open(dir.path().join("a.png")).unwrap().to_rgb8();
        // 0.5 linear is 0.7354 in sRGB → 188; 2.0 clamps to 255.
        assert_eq!(png.get_pixel(1, 0).0, [188, 255, 255]);
        f.write(
            &crate::fsio::Output::new(&dir.path().join("a.exr"), crate::fsio::IMAGE).unwrap(),
            1.0,
        )
        .unwrap();
        let mut ch = crate::read_exr_channels(&dir.path().join("a.exr")).unwrap();
        match ch.take("Z", &dir.path().join("a.exr")).unwrap() {
            ExrChannel::F32(z) => assert_eq!(z[4], 5.0),
            _ => panic!("Z should be f32"),
        }
        match ch.take("B", &dir.path().join("a.exr")).unwrap() {
            ExrChannel::F32(b) => assert_eq!(b[1], 2.0),
            _ => panic!("B should be f32"),
        }
        let e = f
            .write(
                &crate::fsio::Output::new(&dir.path().join("a.jpg"), crate::fsio::IMAGE).unwrap(),
                1.0,
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains(".exr") && e.contains(".png"), "{e}");
    }
}
