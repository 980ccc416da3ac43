//! The ray-space core shared by every method in the toolkit: rays, cameras,
//! film and image output, and the two interfaces that the classic light field
//! and the virtual light field both implement.
//!
//! * [`Ray`] — an origin and a unit direction.
//! * [`Camera`] — pinhole or thin-lens camera, built from a [`CameraSpec`]
//!   (the camera JSON of the project's conventions, optionally overridden by
//!   command-line flags).
//! * [`Film`] — linear RGB plus optional depth, written as EXR (`R,G,B,Z`,
//!   float) or PNG (8-bit sRGB after an exposure multiplier), atomically.
//! * [`RaySpace`] — a finite set of discrete rays with a constant-time nearest
//!   discrete ray of any real ray.
//! * [`RadianceField`] — radiance along a query ray, with a reconstruction
//!   [`Filter`] chosen by the caller; [`render_field`] images any radiance
//!   field through any camera, pinhole or thin lens ([`Aperture`]).
//! * [`CameraPath`] — keyframed walkthroughs; [`render_path`] writes one as
//!   numbered frames plus an animated preview, [`render_focal_stack`] a
//!   focal stack.
//!
//! # Example
//!
//! A radiance field that is a constant sky, viewed through a pinhole camera:
//!
//! ```
//! use lf_core::{Camera, CameraSpec, FieldSample, Filter, RadianceField, Ray, Rgb, ViewOptions, render_field};
//!
//! struct Sky;
//! impl RadianceField for Sky {
//!     fn radiance(&self, _ray: &Ray, _filter: Filter) -> Option<FieldSample> {
//!         Some(FieldSample { radiance: Rgb::new(0.2, 0.4, 0.8), depth: f32::INFINITY })
//!     }
//!     fn supports(&self, filter: Filter) -> bool { filter == Filter::Nearest }
//! }
//!
//! let spec: CameraSpec = serde_json::from_str(
//!     r#"{"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0],
//!         "vfov_deg": 40, "width": 8, "height": 6}"#).unwrap();
//! let camera = Camera::new(&spec.resolve().unwrap());
//! let film = render_field(&Sky, &camera, &ViewOptions { filter: Filter::Nearest, ..Default::default() });
//! assert_eq!((film.width, film.height), (8, 6));
//! assert_eq!(film.pixel(3, 2), Rgb::new(0.2, 0.4, 0.8));
//! ```

#![warn(missing_docs)]

mod camera;
pub mod container;
mod error;
mod exrio;
mod field;
mod film;
pub mod fsio;
pub mod memory;
mod octahedral;
mod path;
pub mod quilt;
mod ray;
mod rng;
mod sequence;
pub mod shard;
pub mod views;

/// The half-precision float of [`ExrChannel::F16`] (the `half` crate's, as
/// `exr` uses it).
pub use exr::prelude::f16;
/// The vector crate of the public API (`Vec3`, `Vec2`, …; [`Rgb`] is a
/// `glam::Vec3`), re-exported so that users need not pin it themselves.
pub use glam;

pub use camera::{Camera, CameraSpec, ResolvedCamera, MAX_CAMERA_COORD, MAX_CAMERA_FILE, MAX_IMAGE_SIDE, MAX_SHIFT};
pub use error::CoreError;
pub use exrio::{decode_exr_channels, read_exr_channels, write_exr_channels, ExrChannel, ExrChannels};
pub use field::{
    disc_pattern, render_field, Aperture, FieldSample, Filter, PixelSampler, RadianceField, RaySpace, ViewOptions,
    MAX_DISC_POINTS, MAX_PIXEL_SAMPLES, STILL_PIXEL_SAMPLES,
};
pub use film::{
    check_exposure, check_image_memory, image_memory_bytes, srgb8, srgb_decode, srgb_encode, ssim_luma, write_png_rgb8,
    Film, ImageFormat,
};
pub use memory::{available_memory, check_memory};
pub use octahedral::{oct_decode, oct_encode};
pub use path::{CameraPath, CameraPathSpec, Keyframe, KeyframeSpec, MAX_FPS, MAX_FRAMES};
pub use quilt::{QuiltLayout, QUILT_PRESETS};
pub use ray::{orthonormal_basis, Ray};
pub use rng::{concentric_disk, Rng, QMC_BLOCKS};
pub use sequence::{
    focus_sweep, frame_file, render_focal_stack, render_path, SequenceStats, StackEntry, StackOutput, MAX_STACK,
    PREVIEW_FILE, PREVIEW_SIDE, STACK_INDEX,
};
pub use views::{export_views, ViewGrid, ViewsMeta, ViewsOutput, ViewsStats};

/// Linear RGB radiance. Linear throughout the code; the sRGB curve is applied
/// only when writing 8-bit images.
pub type Rgb = glam::Vec3;

/// Luminance of a linear Rec. 709 RGB value.
#[inline]
pub fn luminance(c: Rgb) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// `a` where `c` holds, else `b`, chosen by masking their bits rather than
/// by a branch: for a condition that is random from one call to the next
/// (which side of a diagonal a sample falls on, which emitter it picks), a
/// branch would be mispredicted about half the time. Bit for bit `a` or
/// `b`, NaN payloads and signed zeros included.
#[inline(always)]
pub fn select(c: bool, a: f32, b: f32) -> f32 {
    #[cfg(target_arch = "x86_64")]
    {
        // In SSE registers, which the compiler does not turn back into a
        // branch as it does the scalar form.
        use std::arch::x86_64::*;
        // SAFETY: SSE2 is part of x86-64.
        unsafe {
            let m = _mm_castsi128_ps(_mm_cvtsi32_si128(-i32::from(c)));
            _mm_cvtss_f32(_mm_or_ps(_mm_and_ps(m, _mm_set_ss(a)), _mm_andnot_ps(m, _mm_set_ss(b))))
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let m = u32::from(c).wrapping_neg();
        f32::from_bits((a.to_bits() & m) | (b.to_bits() & !m))
    }
}

/// Progress reporting for long work, implemented by the binaries (a progress
/// bar) and ignored by default. Implementations must be cheap and thread-safe:
/// `advance` is called from worker threads.
pub trait Progress: Sync {
    /// Starts a phase of `total` units of work, named for display.
    fn start(&self, _phase: &str, _total: u64) {}
    /// Marks `n` more units of the current phase as done.
    fn advance(&self, _n: u64) {}
    /// Ends the current phase.
    fn finish(&self) {}
}

/// A [`Progress`] that reports nothing.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoProgress;
impl Progress for NoProgress {}

/// Formats a number for people: plainly, or in scientific notation where
/// that would be very long (`3e38`, not 39 digits).
pub fn human_number(x: f32) -> String {
    if x != 0.0 && x.is_finite() && !(1e-4..1e7).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// Formats a byte count for people (binary units).
pub fn human_bytes(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = bytes as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{bytes} B")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn select_is_bit_for_bit_one_of_its_operands() {
        let nan = f32::from_bits(0x7fc0_1234);
        for (a, b) in [
            (1.5f32, -2.0f32),
            (-0.0, 0.0),
            (nan, f32::INFINITY),
            (f32::MIN_POSITIVE / 2.0, 3.0),
        ] {
            assert_eq!(super::select(true, a, b).to_bits(), a.to_bits());
            assert_eq!(super::select(false, a, b).to_bits(), b.to_bits());
        }
    }
}
