//! Frames: a radiance field imaged straight into 32-bit pixels, at full or
//! reduced resolution, in parallel over rows.

use std::time::Instant;

use lf_core::{srgb8, Camera, PixelSampler, RadianceField, ResolvedCamera, Rgb, ViewOptions};
use rayon::prelude::*;

/// Packs an 8-bit sRGB pixel as the window expects it: `0x00RRGGBB`.
#[inline]
pub fn pack(rgb: Rgb, exposure: f32) -> u32 {
    let (r, g, b) = (srgb8(rgb.x, exposure), srgb8(rgb.y, exposure), srgb8(rgb.z, exposure));
    ((r as u32) << 16) | ((g as u32) << 8) | b as u32
}

/// The RGB bytes (row-major, 3 per pixel) of `0x00RRGGBB` pixels.
pub fn unpack_rgb8(pixels: &[u32]) -> Vec<u8> {
    let mut out = Vec::with_capacity(pixels.len() * 3);
    for &p in pixels {
        out.extend([(p >> 16) as u8, (p >> 8) as u8, p as u8]);
    }
    out
}

/// Bytes the viewer holds per frame of `width`×`height`: its own frame
/// and the window's surface, 4 bytes a pixel each.
pub fn frame_memory_bytes(width: u32, height: u32) -> u64 {
    width as u64 * height as u64 * 8
}

/// One frame of pixels, `0x00RRGGBB`, row-major from the top-left.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The pixels.
    pub pixels: Vec<u32>,
    /// The reduction it was rendered at: 1 is full resolution; s means one
    /// rendered pixel shown as an s×s block.
    pub reduction: u32,
    /// Seconds the rendering took.
    pub seconds: f64,
}

impl Frame {
    /// Writes the frame as an 8-bit sRGB PNG, atomically.
    pub fn write_png(&self, out: &lf_core::fsio::Output) -> Result<(), lf_core::CoreError> {
        lf_core::write_png_rgb8(out, self.width, self.height, &unpack_rgb8(&self.pixels))
    }
}

/// Images `field` through `camera` into `frame` (resized as needed), with
/// the exposure of a PNG, rendering one pixel per `reduction`×`reduction`
/// block.
///
/// At reduction 1 every pixel is [`PixelSampler::sample`] (row by row,
/// [`PixelSampler::sample_row`]) followed by the
/// PNG writer's sRGB encoding, so the frame is bit for bit the PNG that
/// [`lf_core::render_field`] and [`lf_core::Film::write`] give for the same camera.
/// At reduction s the field is imaged through the same camera at
/// ⌈w/s⌉×⌈h/s⌉ pixels (same field of view) and each pixel is repeated over
/// its block, cropped at the right and bottom edges.
pub fn render_frame<F: RadianceField + ?Sized>(
    field: &F,
    camera: &ResolvedCamera,
    opts: &ViewOptions,
    exposure: f32,
    reduction: u32,
    frame: &mut Frame,
) {
    let start = Instant::now();
    let (w, h) = (camera.width as usize, camera.height as usize);
    let s = reduction.max(1) as usize;
    let low = ResolvedCamera {
        width: w.div_ceil(s) as u32,
        height: h.div_ceil(s) as u32,
        ..*camera
    };
    let sampler = PixelSampler::new(&Camera::new(&low), opts);
    frame.width = camera.width;
    frame.height = camera.height;
    frame.reduction = s as u32;
    frame.pixels.resize(w * h, 0);
    if w == 0 || h == 0 {
        frame.seconds = start.elapsed().as_secs_f64();
        return;
    }
    let low_w = low.width as usize;
    frame.pixels.par_chunks_mut(w * s).enumerate().for_each(|(ly, block)| {
        let (first, rest) = block.split_at_mut(w);
        let mut got = vec![(Rgb::ZERO, 0.0); low_w];
        sampler.sample_row(field, ly as u32, &mut got);
        for (run, (rgb, _)) in first.chunks_mut(s).zip(got) {
            run.fill(pack(rgb, exposure));
        }
        for row in rest.chunks_mut(w) {
            row.copy_from_slice(first);
        }
    });
    frame.seconds = start.elapsed().as_secs_f64();
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use lf_core::{FieldSample, Filter, Ray};

    /// Radiance that varies with direction in every channel.
    struct Swirl;
    impl RadianceField for Swirl {
        fn radiance(&self, ray: &Ray, _: Filter) -> Option<FieldSample> {
            let d = ray.dir;
            (d.z < 0.0).then(|| FieldSample {
                radiance: Vec3::new(0.5 + 0.5 * (7.0 * d.x).sin(), (3.0 * d.y).cos().abs(), d.x * d.y * 4.0),
                depth: 1.0,
            })
        }
        fn supports(&self, _: Filter) -> bool {
            true
        }
    }

    fn cam(w: u32, h: u32, aperture: f32) -> ResolvedCamera {
        lf_core::CameraSpec {
            eye: Some([0.0, 0.0, 0.0]),
            target: Some([0.3, 0.1, -1.0]),
            vfov_deg: Some(100.0),
            width: Some(w),
            height: Some(h),
            aperture: Some(aperture),
            ..Default::default()
        }
        .resolve()
        .unwrap()
    }

    #[test]
    fn a_full_resolution_frame_is_the_png_of_render_field() {
        for aperture in [0.0, 0.05] {
            let c = cam(37, 23, aperture);
            let opts = ViewOptions {
                background: Vec3::new(0.1, 0.2, 0.3),
                ..Default::default()
            };
            let mut frame = Frame::default();
            render_frame(&Swirl, &c, &opts, 1.7, 1, &mut frame);
            let film = lf_core::render_field(&Swirl, &Camera::new(&c), &opts);
            assert_eq!(unpack_rgb8(&frame.pixels), film.to_srgb8(1.7));
            assert_eq!(frame.reduction, 1);
        }
    }

    #[test]
    fn a_reduced_frame_repeats_the_pixels_of_the_smaller_image() {
        let c = cam(37, 23, 0.0);
        let opts = ViewOptions::default();
        let mut frame = Frame::default();
        render_frame(&Swirl, &c, &opts, 1.0, 4, &mut frame);
        assert_eq!((frame.width, frame.height, frame.pixels.len()), (37, 23, 37 * 23));
        let small = ResolvedCamera {
            width: 10,
            height: 6,
            ..c
        };
        let film = lf_core::render_field(&Swirl, &Camera::new(&small), &opts);
        let bytes = film.to_srgb8(1.0);
        for y in 0..23 {
            for x in 0..37 {
                let i = 3 * ((y / 4) * 10 + x / 4);
                let want = ((bytes[i] as u32) << 16) | ((bytes[i + 1] as u32) << 8) | bytes[i + 2] as u32;
                assert_eq!(frame.pixels[y * 37 + x], want, "pixel {x},{y}");
            }
        }
    }

    #[test]
    fn a_frame_survives_any_size_change() {
        let mut frame = Frame::default();
        // A window resized to nothing (minimised) gives an empty frame.
        let zero = |w, h| ResolvedCamera {
            width: w,
            height: h,
            ..cam(8, 8, 0.0)
        };
        for (w, h, s) in [(64, 48, 1), (1, 1, 8), (0, 0, 1), (5, 300, 3), (0, 7, 2), (64, 48, 2)] {
            render_frame(&Swirl, &zero(w, h), &ViewOptions::default(), 1.0, s, &mut frame);
            assert_eq!(frame.pixels.len(), (w * h) as usize);
            assert_eq!((frame.width, frame.height), (w, h));
        }
    }
}
