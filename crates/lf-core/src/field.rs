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

    /// [`RadianceField::radiance`] for each of `rays`, into `out` (of the
    /// same length); the default asks for each ray alone, and a field that
    /// overrides it must give the same answers. [`PixelSampler`] passes the
    /// rays of one image row of a pinhole camera (one origin, one plane, in
    /// order along the row), so that a field can share the work of such
    /// rays: a light field with a geometry proxy casts the whole row
    /// against it at once.
    fn radiance_many(&self, rays: &[Ray], filter: Filter, out: &mut [Option<FieldSample>]) {
        for (r, o) in rays.iter().zip(out.iter_mut()) {
            *o = self.radiance(r, filter);
        }
    }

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
    /// The sample positions across a row of the camera's width.
    xs: Vec<f32>,
}

/// The pixel positions of `s` samples across each of `w` pixels of a row.
fn row_positions(w: usize, s: usize) -> Vec<f32> {
    let mut xs = Vec::with_capacity(w * s);
    for x in 0..w {
        for i in 0..s {
            xs.push(x as f32 + (i as f32 + 0.5) / s as f32);
        }
    }
    xs
}

impl PixelSampler {
    /// Prepares the lens pattern of `opts` for `camera`.
    pub fn new(camera: &Camera, opts: &ViewOptions) -> PixelSampler {
        PixelSampler {
            camera: *camera,
            opts: *opts,
            lens: disc_pattern(opts.lens_samples as usize).collect(),
            xs: row_positions(
                camera.width as usize,
                opts.pixel_samples.clamp(1, MAX_PIXEL_SAMPLES) as usize,
            ),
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

    /// [`PixelSampler::sample`] for pixels (0, y) to (out.len() − 1, y),
    /// into `out`, the same bit for bit. For a pinhole camera the rays of
    /// each row of sub-pixel positions go to the field together
    /// ([`RadianceField::radiance_many`]), in order along the row.
    pub fn sample_row<F: RadianceField + ?Sized>(&self, field: &F, y: u32, out: &mut [(Rgb, f32)]) {
        if self.camera.is_thin_lens() {
            for (x, o) in out.iter_mut().enumerate() {
                *o = self.sample(field, x as u32, y);
            }
            return;
        }
        let s = self.opts.pixel_samples.clamp(1, MAX_PIXEL_SAMPLES) as usize;
        let w = out.len();
        let mut rays = Vec::with_capacity(w * s);
        let mut got = vec![None; w * s];
        let mut sums = vec![(Rgb::ZERO, 0.0f32, 0u32); if s == 1 { 0 } else { w }];
        let other;
        let xs = if self.xs.len() == w * s {
            &self.xs
        } else {
            other = row_positions(w, s);
            &other
        };
        for j in 0..s {
            let py = y as f32 + (j as f32 + 0.5) / s as f32;
            rays.clear();
            self.camera.pinhole_rays(py, xs, &mut rays);
            field.radiance_many(&rays, self.opts.filter, &mut got);
            let value = |g: &Option<FieldSample>| match g {
                Some(g) => (g.radiance, g.depth),
                None => (self.opts.background, f32::INFINITY),
            };
            if s == 1 {
                for (o, g) in out.iter_mut().zip(&got) {
                    *o = value(g);
                }
                return;
            }
            for (sum, g) in sums.iter_mut().zip(got.chunks_exact(s)) {
                for g in g {
                    let (l, d) = value(g);
                    sum.0 += l;
                    if d.is_finite() {
                        sum.1 += d;
                        sum.2 += 1;
                    }
                }
            }
        }
        for (o, (sum, depth, hits)) in out.iter_mut().zip(sums) {
            *o = (
                sum / (s * s) as f32,
                if hits > 0 { depth / hits as f32 } else { f32::INFINITY },
            );
        }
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

/// Images a radiance field through a camera, in parallel over rows, each
/// row by [`PixelSampler::sample_row`] (the pixels of [`PixelSampler::sample`]).
/// Rows are computed alone, so the image is the same bit for bit at any
/// thread count. Depth is written where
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
            let mut got = vec![(Rgb::ZERO, 0.0); w];
            sampler.sample_row(field, y as u32, &mut got);
            for ((r, d), g) in row.iter_mut().zip(drow.iter_mut()).zip(got) {
                (*r, *d) = g;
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

    /// Radiance that varies with every component of the direction, given
    /// per ray or per batch; the batches are recorded, to see that each is
    /// one row of sub-pixel positions from one origin.
    struct Swirl {
        batches: std::sync::Mutex<Vec<(usize, bool)>>,
    }
    impl RadianceField for Swirl {
        fn radiance(&self, ray: &Ray, _: Filter) -> Option<FieldSample> {
            let d = ray.dir;
            (d.y < -0.1).then(|| FieldSample {
                radiance: Rgb::new((9.0 * d.x).sin().abs(), d.y * d.y, (5.0 * d.x * d.y).cos()),
                depth: 1.0 + d.x.abs(),
            })
        }
        fn supports(&self, _: Filter) -> bool {
            true
        }
        fn radiance_many(&self, rays: &[Ray], filter: Filter, out: &mut [Option<FieldSample>]) {
            let fan =
                rays.iter().all(|r| r.origin == rays[0].origin) && rays.windows(2).all(|w| w[1].dir.x > w[0].dir.x);
            self.batches.lock().unwrap().push((rays.len(), fan));
            for (r, o) in rays.iter().zip(out.iter_mut()) {
                *o = self.radiance(r, filter);
            }
        }
    }

    /// A row sampled at once is the pixels sampled one by one, bit for bit
    /// (radiance and depth, background where the field has nothing), at
    /// one ray and at S×S rays per pixel; a pinhole's rows reach the field
    /// as fans of w·S rays (S per pixel row), a thin lens's pixel by pixel.
    #[test]
    fn rows_are_their_pixels() {
        for (s, aperture) in [(1, 0.0), (3, 0.0), (2, 0.05)] {
            let cam = Camera::new(&ResolvedCamera {
                eye: Vec3::new(0.1, 0.2, 0.3),
                target: Vec3::new(0.0, -0.1, -1.0),
                up: Vec3::Y,
                vfov_deg: 50.0,
                width: 23,
                height: 9,
                aperture,
                focus_distance: 1.5,
                shift: glam::Vec2::ZERO,
            });
            let opts = ViewOptions {
                pixel_samples: s,
                background: Rgb::new(0.25, 0.5, 0.75),
                ..Default::default()
            };
            let field = Swirl {
                batches: Default::default(),
            };
            let sampler = PixelSampler::new(&cam, &opts);
            let mut background = 0;
            for y in 0..9 {
                let mut row = vec![(Rgb::ZERO, 0.0); 23];
                sampler.sample_row(&field, y, &mut row);
                for (x, got) in row.iter().enumerate() {
                    let alone = sampler.sample(&field, x as u32, y);
                    assert_eq!(got.0.to_array().map(f32::to_bits), alone.0.to_array().map(f32::to_bits));
                    assert_eq!(got.1.to_bits(), alone.1.to_bits(), "({x}, {y})");
                    background += usize::from(got.0 == opts.background);
                }
            }
            assert!(background > 0 && background < 23 * 9, "{background} background pixels");
            let batches = field.batches.into_inner().unwrap();
            if aperture == 0.0 {
                assert_eq!(batches.len(), 9 * s as usize);
                assert!(
                    batches.iter().all(|&(n, fan)| n == 23 * s as usize && fan),
                    "{batches:?}"
                );
            } else {
                assert!(batches.is_empty());
            }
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
