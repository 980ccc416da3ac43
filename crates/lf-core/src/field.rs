use glam::Vec2;
use rayon::prelude::*;

use crate::{Camera, Film, Ray, Rgb, Rng};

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
}

impl Filter {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Filter::Nearest => "nearest",
            Filter::Linear => "quadrilinear",
            Filter::DepthCorrected => "depth",
        }
    }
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
}

/// How to image a radiance field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewOptions {
    /// Reconstruction filter.
    pub filter: Filter,
    /// Lens samples per pixel for a thin-lens camera (a pinhole always uses
    /// one ray through the pixel centre).
    pub lens_samples: u32,
    /// Seed of the lens sample pattern.
    pub seed: u64,
    /// Radiance given to rays that the field does not represent.
    pub background: Rgb,
}

impl Default for ViewOptions {
    fn default() -> Self {
        ViewOptions {
            filter: Filter::Linear,
            lens_samples: 16,
            seed: 0,
            background: Rgb::ZERO,
        }
    }
}

/// Images a radiance field through a camera, in parallel over rows. A pinhole
/// looks up one ray through each pixel centre; a thin lens averages
/// `lens_samples` rays over the lens (the same pattern at every pixel, so
/// the result is deterministic). Depth is written where the field knows it.
pub fn render_field<F: RadianceField + ?Sized>(field: &F, camera: &Camera, opts: &ViewOptions) -> Film {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let lens: Vec<Vec2> = if camera.is_thin_lens() {
        let mut rng = Rng::new(opts.seed, 0x1e45, 0);
        let n = opts.lens_samples.max(1);
        // Stratified over a √n × √n grid where n is square, jittered otherwise.
        let k = (n as f32).sqrt() as u32;
        if k * k == n {
            (0..n)
                .map(|i| (Vec2::new((i % k) as f32, (i / k) as f32) + rng.next_2d()) / k as f32)
                .collect()
        } else {
            (0..n).map(|_| rng.next_2d()).collect()
        }
    } else {
        vec![Vec2::ZERO]
    };
    let mut rgb = vec![Rgb::ZERO; w * h];
    let mut depth = vec![f32::INFINITY; w * h];
    rgb.par_chunks_mut(w)
        .zip(depth.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, (row, drow))| {
            for x in 0..w {
                let mut sum = Rgb::ZERO;
                let mut dsum = f32::INFINITY;
                for &l in &lens {
                    let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5, l);
                    match field.radiance(&ray, opts.filter) {
                        Some(s) => {
                            sum += s.radiance;
                            if dsum.is_infinite() && s.depth.is_finite() {
                                dsum = s.depth;
                            }
                        }
                        None => sum += opts.background,
                    }
                }
                row[x] = sum / lens.len() as f32;
                drow[x] = dsum;
            }
        });
    Film {
        width: camera.width,
        height: camera.height,
        rgb,
        depth: Some(depth),
    }
}
