//! An unbiased path tracer: the ground truth that light-field views are
//! measured against, the renderer that fills light slabs, and a useful
//! renderer on its own.
//!
//! Next-event estimation on the area emitters is combined with BSDF sampling
//! by multiple importance sampling (power heuristic); materials are every
//! MTL model [`lf_scene::Surface`] has — Lambertian, Phong glossy, mirror,
//! Fresnel mirror, glass — with textures and smooth shading normals,
//! scattered through [`lf_scene::Bsdf`] (per bounce the delta or the smooth
//! part, in proportion to their albedos); paths end by Russian roulette or at
//! [`TraceParams::max_depth`]. Every random number derives from (seed,
//! pixel or ray, sample), so output is bit-identical at any thread count.
//!
//! # Example
//!
//! A closed box whose every surface has Kd 0.5 and Ke 1 (a "furnace") has
//! radiance 1 / (1 − 0.5) = 2 everywhere:
//!
//! ```
//! use glam::Vec3;
//! use lf_core::{Ray, Rng};
//! use lf_scene::{Material, Scene};
//! use lf_trace::{PathTracer, TraceParams};
//!
//! let (lo, hi) = (Vec3::splat(-1.0), Vec3::splat(1.0));
//! let scene = Scene::from_triangles(lf_trace::box_inward(lo, hi), vec![0; 12],
//!     vec![Material { kd: Vec3::splat(0.5), ke: Vec3::ONE, ..Material::default() }]).unwrap();
//! let tracer = PathTracer::new(&scene, TraceParams { max_depth: 256, ..TraceParams::default() });
//! let n = 4000;
//! let mean: f32 = (0..n).map(|i| {
//!     let mut rng = Rng::new(1, i, 0);
//!     tracer.radiance(&Ray::new(Vec3::ZERO, Vec3::new(0.3, 0.5, 0.8)), &mut rng).x
//! }).sum::<f32>() / n as f32;
//! assert!((mean - 2.0).abs() < 0.05, "{mean}");
//! ```

#![warn(missing_docs)]

mod integrator;
mod render;
pub mod shard;

pub use integrator::{PathStats, PathTracer, TraceParams};
pub use render::{render, render_rows, RenderParams, MAX_SPP};

use glam::Vec3;

/// The twelve triangles of the box [lo, hi] with normals facing inwards
/// (a closed room), for tests and examples.
pub fn box_inward(lo: Vec3, hi: Vec3) -> Vec<[Vec3; 3]> {
    let c = |x: usize, y: usize, z: usize| Vec3::new([lo.x, hi.x][x], [lo.y, hi.y][y], [lo.z, hi.z][z]);
    // Each face as (a, b, c, d), listed clockwise seen from inside; the
    // triangles below reverse it, so that normals face inwards.
    let faces = [
        [c(0, 0, 0), c(1, 0, 0), c(1, 0, 1), c(0, 0, 1)], // floor, normal +y
        [c(0, 1, 0), c(0, 1, 1), c(1, 1, 1), c(1, 1, 0)], // ceiling, normal −y
        [c(0, 0, 0), c(0, 0, 1), c(0, 1, 1), c(0, 1, 0)], // x = lo, normal +x
        [c(1, 0, 0), c(1, 1, 0), c(1, 1, 1), c(1, 0, 1)], // x = hi, normal −x
        [c(0, 0, 0), c(0, 1, 0), c(1, 1, 0), c(1, 0, 0)], // z = lo, normal +z
        [c(0, 0, 1), c(1, 0, 1), c(1, 1, 1), c(0, 1, 1)], // z = hi, normal −z
    ];
    faces
        .iter()
        .flat_map(|[a, b, c, d]| [[*a, *c, *b], [*a, *d, *c]])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_normals_face_inwards() {
        let (lo, hi) = (Vec3::splat(-1.0), Vec3::new(2.0, 1.0, 3.0));
        let centre = 0.5 * (lo + hi);
        for [a, b, c] in box_inward(lo, hi) {
            let n = (b - a).cross(c - a);
            assert!(n.dot(centre - a) > 0.0);
        }
    }
}
