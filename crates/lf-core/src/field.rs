use std::sync::OnceLock;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::{Camera, Film, Ray, Rgb};

/// Reconstruction filters a [`RadianceField`] may offer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Filter {
    /// The nearest discrete ray.
    Nearest,
    /// Linear interpolation between the neighbouring discrete rays
    /// (quadrilinear over (s,t,u,v) in a light slab).
    Linear,
    /// Depth-corrected interpolation (the lumigraph), where depth is stored.
    DepthCorrected,
    /// Exact visibility: the ray is traced against the geometry the field
    /// carries, and the radiance leaving the exact hit point is
    /// reconstructed from the field's samples on that surface.
    Exact,
}

impl Filter {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Filter::Nearest => "nearest",
            Filter::Linear => "quadrilinear",
            Filter::DepthCorrected => "depth",
            Filter::Exact => "exact",
        }
    }

    /// Every filter, in the order the walk viewer's number keys choose them.
    pub const ALL: [Filter; 4] = [Filter::Nearest, Filter::Linear, Filter::DepthCorrected, Filter::Exact];
}

/// What a radiance field answers for one query ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldSample {
    /// Radiance arriving at the ray's origin from its direction.
    pub radiance: Rgb,
    /// Distance along the ray to the first surface, where known
    /// (`f32::INFINITY` otherwise).
    pub depth: f32,
}

/// A finite set of discrete rays: the common skeleton of a light slab and
/// a virtual light field.
pub trait RaySpace {
    /// The index of one discrete ray.
    type Index: Copy + PartialEq + std::fmt::Debug;
    /// How many discrete rays there are.
    fn ray_count(&self) -> u64;
    /// The discrete ray nearest to a real ray, in constant time, or `None`
    /// where the ray lies outside the space's domain.
    fn nearest(&self, ray: &Ray) -> Option<Self::Index>;
    /// The real ray of a discrete index.
    fn ray(&self, index: Self::Index) -> Ray;
}

/// Radiance defined on (some) rays, queried along real rays with a
/// reconstruction filter chosen by the caller.
pub trait RadianceField: Sync {
    /// Radiance arriving at `ray.origin` from `ray.dir`, or `None` where the
    /// field does not represent that ray (the caller shows background).
    /// A filter the field does not support falls back to the nearest
    /// supported one; check [`RadianceField::supports`] first to refuse.
    fn radiance(&self, ray: &Ray, filter: Filter) -> Option<FieldSample>;
    /// Whether `filter` is offered.
    fn supports(&self, filter: Filter) -> bool;

    /// Whether views from `eye` are valid views of this field. A light field
    /// holds only the rays that leave its scene's box, so it represents the
    /// views from outside that box; a virtual light field holds every line
    /// through its space and represents views from anywhere (the default).
    fn represents_viewpoint(&self, _eye: Vec3) -> bool {
        true
    }

    /// Radiance reaching one pixel through a thin lens: the mean over the
    /// lens disc of the radiance along the rays from the lens towards the
    /// pixel's point of focus (depth of field, refocusing). Rays the field
    /// does not represent contribute `background`; `None` where it represents
    /// none of them. `depth` is that of the lens centre's ray.
    ///
    /// The default averages [`RadianceField::radiance`] over the rays through
    /// the points `lens` of the unit disc. A field may integrate its own
    /// discrete samples instead (a light field sums over the st samples that
    /// the aperture covers, as Isaksen, McMillan and Gortler do).
    fn radiance_through_aperture(
        &self,
        aperture: &Aperture,
        filter: Filter,
        lens: &[Vec2],
        background: Rgb,
    ) -> Option<FieldSample> {
        let mut sum = Rgb::ZERO;
        let mut hit = false;
        for &p in lens {
            match self.radiance(&aperture.ray(p), filter) {
                Some(s) => {
                    sum += s.radiance;
                    hit = true;
                }
                None => sum += background,
            }
        }
        hit.then(|| FieldSample {
            radiance: sum / lens.len().max(1) as f32,
            depth: self
                .radiance(&aperture.central_ray(), Filter::Nearest)
                .map_or(f32::INFINITY, |s| s.depth),
        })
    }
}

/// The thin lens as one pixel sees it: a disc of radius `radius` centred on
/// the eye, spanned by the camera's right and up vectors, and the point of
/// the focal plane on which every ray through this pixel converges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aperture {
    /// Centre of the lens (the eye).
    pub center: Vec3,
    /// Unit vector of the lens plane (the camera's right).
    pub right: Vec3,
    /// Unit vector of the lens plane (the camera's true up).
    pub up: Vec3,
    /// Lens radius, > 0.
    pub radius: f32,
    /// The pixel's point on the focal plane.
    pub focus: Vec3,
}

impl Aperture {
    /// The point of the lens at `p` in the unit disc.
    #[inline]
    pub fn lens_point(&self, p: Vec2) -> Vec3 {
        self.center + self.radius * (p.x * self.right + p.y * self.up)
    }

    /// The ray from the lens point `p` (in the unit disc) through the focus.
    #[inline]
    pub fn ray(&self, p: Vec2) -> Ray {
        let o = self.lens_point(p);
        Ray::new(o, self.focus - o)
    }

    /// The ray from the lens centre through the focus (the pinhole ray).
    #[inline]
    pub fn central_ray(&self) -> Ray {
        Ray::new(self.center, self.focus - self.center)
    }
}

/// Largest point count of [`disc_pattern`].
pub const MAX_DISC_POINTS: usize = 4096;

fn spiral() -> &'static [Vec2] {
    static SPIRAL: OnceLock<Vec<Vec2>> = OnceLock::new();
    SPIRAL.get_or_init(|| {
        let golden = std::f32::consts::PI * (3.0 - 5.0f32.sqrt());
        (0..MAX_DISC_POINTS)
            .map(|i| {
                let (s, c) = (i as f32 * golden).sin_cos();
                (i as f32 + 0.5).sqrt() * Vec2::new(c, s)
            })
            .collect()
    })
}

/// `n` points spread evenly over the unit disc (a Vogel sunflower spiral:
/// point i at radius √((i+½)/n), angle i·137.5°), each standing for an equal
/// area; `n` is clamped to 1..=[`MAX_DISC_POINTS`], and a single point is the
/// centre. Deterministic, so every pixel and every run uses the same pattern.
pub fn disc_pattern(n: usize) -> impl ExactSizeIterator<Item = Vec2> + Clone {
    let n = n.clamp(1, MAX_DISC_POINTS);
    let scale = if n == 1 { 0.0 } else { 1.0 / (n as f32).sqrt() };
    spiral()[..n].iter().map(move |&p| p * scale)
}

/// How to image a radiance field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewOptions {
    /// Reconstruction filter.
    pub filter: Filter,
    /// Lens points per pixel for a thin-lens camera, where the field has no
    /// integration of its own over the aperture (see
    /// [`RadianceField::radiance_through_aperture`]); a pinhole always uses
    /// one ray through the pixel centre.
    pub lens_samples: u32,
    /// Radiance given to rays that the field does not represent.
    pub background: Rgb,
    /// Pixel supersampling: S gives S×S sub-pixel positions (cell centres
    /// of an S×S grid over the pixel) averaged with equal weights, the box
    /// filter of `lf render`; 1 is one position, the pixel centre. Clamped
    /// to 1..=[`MAX_PIXEL_SAMPLES`].
    pub pixel_samples: u32,
}

/// Largest [`ViewOptions::pixel_samples`] (256 positions per pixel).
pub const MAX_PIXEL_SAMPLES: u32 = 16;

/// The [`ViewOptions::pixel_samples`] that `lf view` and `vlf view` use for
/// a still image (4×4 rays per pixel): at one ray per pixel the
/// error left along edges is aliasing against the box filter of `lf
/// render`, not the field (docs/DECISIONS.md). Camera paths and the walk
/// viewer use 1.
pub const STILL_PIXEL_SAMPLES: u32 = 4;

impl Default for ViewOptions {
    fn default() -> Self {
        ViewOptions {
            filter: Filter::Linear,
            lens_samples: 16,
            background: Rgb::ZERO,
            pixel_samples: 1,
        }
    }
}

/// One pixel of a view: the camera, the filter and the lens pattern that
/// [`render_field`] uses, for callers that image a field into their own
/// buffers (the walk viewer renders straight into its window this way, and
/// so shows exactly what `render_field` computes).
#[derive(Debug, Clone)]
pub struct PixelSampler {
    camera: Camera,
    opts: ViewOptions,
    lens: Vec<Vec2>,
}

impl PixelSampler {
    /// Prepares the lens pattern of `opts` for `camera`.
    pub fn new(camera: &Camera, opts: &ViewOptions) -> PixelSampler {
        PixelSampler {
            camera: *camera,
            opts: *opts,
            lens: disc_pattern(opts.lens_samples as usize).collect(),
        }
    }

    /// The camera this sampler images through.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// Radiance and depth of pixel (x, y): a pinhole looks up one ray
    /// through the pixel centre; a thin lens asks the field for the radiance
    /// through the aperture ([`RadianceField::radiance_through_aperture`]).
    /// Rays the field does not represent get the background and infinite
    /// depth. With [`ViewOptions::pixel_samples`] S > 1 this is the mean
    /// over the S×S sub-pixel positions, and the depth the mean of the
    /// finite ones (infinite where none is).
    #[inline]
    pub fn sample<F: RadianceField + ?Sized>(&self, field: &F, x: u32, y: u32) -> (Rgb, f32) {
        let s = self.opts.pixel_samples.clamp(1, MAX_PIXEL_SAMPLES);
        if s == 1 {
            return self.sample_at(field, x as f32 + 0.5, y as f32 + 0.5);
        }
        let (mut sum, mut depth, mut hits) = (Rgb::ZERO, 0.0f32, 0u32);
        for j in 0..s {
            for i in 0..s {
                let (px, py) = (
                    x as f32 + (i as f32 + 0.5) / s as f32,
                    y as f32 + (j as f32 + 0.5) / s as f32,
                );
                let (l, d) = self.sample_at(field, px, py);
                sum += l;
                if d.is_finite() {
                    depth += d;
                    hits += 1;
                }
            }
        }
        (
            sum / (s * s) as f32,
            if hits > 0 { depth / hits as f32 } else { f32::INFINITY },
        )
    }

    /// Radiance and depth at the continuous pixel position (px, py).
    #[inline]
    fn sample_at<F: RadianceField + ?Sized>(&self, field: &F, px: f32, py: f32) -> (Rgb, f32) {
        let camera = &self.camera;
        let sample = if camera.is_thin_lens() {
            field.radiance_through_aperture(
                &camera.aperture(px, py),
                self.opts.filter,
                &self.lens,
                self.opts.background,
            )
        } else {
            field.radiance(&camera.ray(px, py, Vec2::ZERO), self.opts.filter)
        };
        match sample {
            Some(s) => (s.radiance, s.depth),
            None => (self.opts.background, f32::INFINITY),
        }
    }
}

/// Images a radiance field through a camera, in parallel over rows, one
/// [`PixelSampler::sample`] per pixel. Every pixel is computed alone, so the
/// image is the same bit for bit at any thread count. Depth is written where
/// the field knows it.
pub fn render_field<F: RadianceField + ?Sized>(field: &F, camera: &Camera, opts: &ViewOptions) -> Film {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let sampler = PixelSampler::new(camera, opts);
    let mut rgb = vec![Rgb::ZERO; w * h];
    let mut depth = vec![f32::INFINITY; w * h];
    rgb.par_chunks_mut(w)
        .zip(depth.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, (row, drow))| {
            for x in 0..w {
                (row[x], drow[x]) = sampler.sample(field, x as u32, y as u32);
            }
        });
    Film {
        width: camera.width,
        height: camera.height,
        rgb,
        depth: Some(depth),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ResolvedCamera;

    /// Radiance 1 at depth 2 where a ray runs towards +x, nothing
    /// elsewhere: an edge along the image's vertical centre line.
    struct HalfPlane;
    impl RadianceField for HalfPlane {
        fn radiance(&self, ray: &Ray, _: Filter) -> Option<FieldSample> {
            (ray.dir.x > 0.0).then_some(FieldSample {
                radiance: Rgb::ONE,
                depth: 2.0,
            })
        }
        fn supports(&self, _: Filter) -> bool {
            true
        }
    }

    /// Supersampling is a box filter over the pixel: the pixel the edge
    /// halves shows 1/2 at S = 2 and S = 4 (against 0 or 1 with one ray),
    /// its neighbours stay 0 and 1; depth is the mean of the positions that
    /// hit, infinite where none does.
    #[test]
    fn supersampling_averages_over_the_pixel() {
        let cam = Camera::new(&ResolvedCamera {
            eye: Vec3::ZERO,
            target: -Vec3::Z,
            up: Vec3::Y,
            vfov_deg: 40.0,
            width: 3,
            height: 1,
            aperture: 0.0,
            focus_distance: 1.0,
            shift: glam::Vec2::ZERO,
        });
        for s in [2, 4] {
            let film = render_field(
                &HalfPlane,
                &cam,
                &ViewOptions {
                    pixel_samples: s,
                    ..Default::default()
                },
            );
            assert_eq!(film.pixel(0, 0), Rgb::ZERO);
            assert!(
                (film.pixel(1, 0) - Rgb::splat(0.5)).abs().max_element() < 1e-6,
                "{}",
                film.pixel(1, 0)
            );
            assert_eq!(film.pixel(2, 0), Rgb::ONE);
            let depth = film.depth.unwrap();
            assert_eq!(depth[0], f32::INFINITY);
            assert_eq!((depth[1], depth[2]), (2.0, 2.0));
        }
    }

    #[test]
    fn disc_pattern_covers_the_disc_evenly() {
        let n = 1000;
        let pts: Vec<Vec2> = disc_pattern(n).collect();
        assert_eq!(pts.len(), n);
        assert!(pts.iter().all(|p| p.length() < 1.0));
        // Equal-area points: the fraction inside radius r is r².
        for r in [0.3f32, 0.5, 0.8] {
            let inside = pts.iter().filter(|p| p.length() < r).count() as f32 / n as f32;
            assert!((inside - r * r).abs() < 0.01, "r {r}: {inside}");
        }
        // The centroid is the centre.
        let mean = pts.iter().sum::<Vec2>() / n as f32;
        assert!(mean.length() < 0.01, "{mean}");
        assert_eq!(disc_pattern(1).collect::<Vec<_>>(), vec![Vec2::ZERO]);
    }
}
