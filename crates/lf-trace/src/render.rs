use glam::Vec2;
use lf_core::{Camera, Film, Progress, Rgb, Rng};
use rayon::prelude::*;

use crate::{PathStats, PathTracer};

/// Largest accepted samples per pixel.
pub const MAX_SPP: u32 = 1 << 20;

/// Parameters of an image render.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderParams {
    /// Paths per pixel, jittered over the pixel (box filter) and the lens.
    pub spp: u32,
    /// Seed: the image is a function of (scene, camera, params) alone.
    pub seed: u64,
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams { spp: 64, seed: 0 }
    }
}

/// Renders an image with the path tracer, in parallel over rows. Sample k of
/// pixel p uses the random stream (seed, p, k), so the image is bit-identical
/// at any thread count; its pixel and lens position, and the light point and
/// direction of each bounce, come from the pixel's scrambled Sobol sequence
/// ([`Rng::sobol`]), stratified across the pixel's samples. Depth is the distance to the first surface along the
/// pixel-centre ray. Returns the film and the work counts.
pub fn render(
    tracer: &PathTracer<'_>,
    camera: &Camera,
    params: &RenderParams,
    progress: &dyn Progress,
) -> (Film, PathStats) {
    progress.start("render", camera.height as u64);
    let (rgb, depth, total) = render_rows(tracer, camera, params, 0..camera.height, progress);
    progress.finish();
    let film = Film {
        width: camera.width,
        height: camera.height,
        rgb,
        depth: Some(depth),
    };
    (film, total)
}

/// Rows `rows` of the image [`render`] makes, bit for bit (the unit of
/// work of a sharded render, [`crate::shard`]): radiance and depth, row by
/// row, and the work counts. One row is one step of `progress` (which the
/// caller starts and finishes).
pub fn render_rows(
    tracer: &PathTracer<'_>,
    camera: &Camera,
    params: &RenderParams,
    rows: std::ops::Range<u32>,
    progress: &dyn Progress,
) -> (Vec<Rgb>, Vec<f32>, PathStats) {
    let w = camera.width as usize;
    let spp = params.spp.max(1);
    let rows: Vec<(Vec<Rgb>, Vec<f32>, PathStats)> = rows
        .into_par_iter()
        .map(|y| {
            let y = y as usize;
            let mut stats = PathStats::default();
            let mut row = Vec::with_capacity(w);
            let mut drow = Vec::with_capacity(w);
            for x in 0..w {
                let pixel = (y * w + x) as u64;
                let mut sum = Rgb::ZERO;
                for k in 0..spp {
                    let mut rng = Rng::sobol(params.seed, pixel, k as u64);
                    let [jx, jy, lx, ly] = rng.next_4d();
                    let ray = camera.ray(x as f32 + jx, y as f32 + jy, Vec2::new(lx, ly));
                    sum += tracer.trace(&ray, &mut rng, &mut stats).0;
                }
                let centre = camera.ray(x as f32 + 0.5, y as f32 + 0.5, Vec2::splat(0.5));
                stats.rays += 1;
                drow.push(
                    tracer
                        .scene()
                        .intersect(&centre, f32::INFINITY)
                        .map_or(f32::INFINITY, |h| h.t),
                );
                row.push(sum / spp as f32);
            }
            progress.advance(1);
            (row, drow, stats)
        })
        .collect();
    let mut rgb = Vec::with_capacity(w * rows.len());
    let mut depth = Vec::with_capacity(w * rows.len());
    let mut total = PathStats::default();
    for (row, drow, s) in rows {
        rgb.extend(row);
        depth.extend(drow);
        total.paths += s.paths;
        total.rays += s.rays;
    }
    (rgb, depth, total)
}
