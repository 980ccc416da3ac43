//! Sharded renders: one N-th of an image's rows path-traced by each shard
//! ([`render_shard`]), the shards merged into the image [`crate::render`]
//! makes, bit for bit ([`merge_image_shards`]).
//!
//! The units are the image rows. A pilot traces one path through every
//! 64th pixel of every row (at least one per row; sparser where N shards at
//! few paths per pixel would make the N pilots more than 1/64 of the
//! render) and counts its rays; the
//! rows are split into N contiguous bands of about equal ray count
//! ([`lf_core::shard::partition`]). A shard stores its rows' radiance and
//! depth as f32; the merge assembles the film.

use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use glam::Vec2;
use lf_core::shard::{ShardData, ShardReport, ShardSet, ShardSpec, ShardStats};
use lf_core::{Camera, CameraSpec, CoreError, Film, Progress, ResolvedCamera, Rgb, Rng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{render_rows, PathStats, PathTracer, RenderParams};

/// The `kind` of an image shard's job.
pub const IMAGE_KIND: &str = "image";

/// Everything a sharded image depends on, equal in every shard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageJob {
    /// Always [`IMAGE_KIND`].
    pub kind: String,
    /// The scene, as given.
    pub source: String,
    /// The scene's checksum ([`lf_scene::embed::checksum`]).
    pub source_checksum: u32,
    /// The program that rendered the shard, with its build.
    pub producer: String,
    /// The camera, every field resolved.
    pub camera: CameraSpec,
    /// Paths per pixel.
    pub spp: u32,
    /// Seed.
    pub seed: u64,
    /// Path tracer's maximum depth.
    pub max_depth: u32,
    /// Path tracer's first Russian-roulette bounce.
    pub rr_depth: u32,
    /// Exposure of a PNG made by the merge.
    pub exposure: f32,
}

/// A sharded render: the tracer, camera and parameters, and what
/// identifies them across the shards.
pub struct ShardedRender<'a> {
    /// The path tracer (its scene and settings).
    pub tracer: &'a PathTracer<'a>,
    /// The camera.
    pub camera: &'a ResolvedCamera,
    /// Samples and seed.
    pub params: RenderParams,
    /// The scene's name, as given.
    pub name: String,
    /// The scene's checksum ([`lf_scene::embed::checksum`]).
    pub checksum: u32,
    /// The program and build.
    pub producer: String,
    /// Exposure of a PNG made by the merge.
    pub exposure: f32,
}

/// The image a merge produced.
pub struct MergedImage {
    /// The film, as [`crate::render`] makes it.
    pub film: Film,
    /// Exposure for PNG output, as the shards were given it.
    pub exposure: f32,
    /// The shards' work, summed.
    pub shard_stats: ShardStats,
    /// Shards merged, and their files' bytes.
    pub shards: (u32, u64),
}

/// Pixels of a row between pilot paths, at least: every shard runs the
/// whole pilot, so the stride grows with the shard count over the samples
/// per pixel, keeping the pilots of all shards together within 1/64 of the
/// render.
const PILOT_STRIDE: u32 = 64;
/// Salt of the pilot's random streams.
const PILOT_SEED: u64 = 0x5A4D_7069_6C6F_7449;

fn pilot_costs(tracer: &PathTracer<'_>, camera: &Camera, seed: u64, stride: u32) -> Vec<u64> {
    (0..camera.height)
        .into_par_iter()
        .map(|y| {
            let mut stats = PathStats::default();
            let mut paths = 0;
            for x in (stride / 2..camera.width.max(stride / 2 + 1)).step_by(stride as usize) {
                let x = x.min(camera.width - 1);
                let mut rng = Rng::sobol(seed ^ PILOT_SEED, y as u64, x as u64);
                let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5, Vec2::splat(0.5));
                tracer.trace(&ray, &mut rng, &mut stats);
                paths += 1;
            }
            stats.rays + paths
        })
        .collect()
}

/// Renders shard `spec` of `job` and writes it to `out`: recomputes the
/// plan by the pilot, renders this shard's rows, and stores them with the
/// job.
pub fn render_shard(
    job: &ShardedRender<'_>,
    spec: ShardSpec,
    out: &lf_core::fsio::Output,
    progress: &dyn Progress,
) -> Result<ShardReport, CoreError> {
    let start = Instant::now();
    let camera = Camera::new(job.camera);
    let spp = job.params.spp.max(1) as u64;
    let stride = (PILOT_STRIDE as u64 * spec.count as u64)
        .div_ceil(spp)
        .clamp(PILOT_STRIDE as u64, 1 << 20) as u32;
    let costs = pilot_costs(job.tracer, &camera, job.params.seed, stride);
    let plan = lf_core::shard::partition(&costs, spec.count)?;
    let pilot_seconds = start.elapsed().as_secs_f64();
    let rows = spec.units(&plan);
    progress.start("shard", rows.len() as u64);
    let (rgb, depth, stats) = render_rows(job.tracer, &camera, &job.params, rows.clone(), progress);
    progress.finish();
    let w = camera.width as usize;
    let units = rgb
        .chunks_exact(w)
        .zip(depth.chunks_exact(w))
        .map(|(r, d)| {
            vec![
                r.iter()
                    .flat_map(|c| c.to_array().into_iter().flat_map(f32::to_le_bytes))
                    .collect(),
                d.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ]
        })
        .collect();
    let shard_stats = ShardStats {
        paths: stats.paths,
        rays: stats.rays,
        seconds: start.elapsed().as_secs_f64(),
        pilot_seconds,
    };
    let header = ImageJob {
        kind: IMAGE_KIND.into(),
        source: job.name.clone(),
        source_checksum: job.checksum,
        producer: job.producer.clone(),
        camera: job.camera.to_spec(),
        spp: job.params.spp,
        seed: job.params.seed,
        max_depth: job.tracer.params().max_depth,
        rr_depth: job.tracer.params().rr_depth,
        exposure: job.exposure,
    };
    let file_bytes = lf_core::shard::write_shard(
        out,
        spec,
        &plan,
        &header,
        &ShardData { shared: vec![], units },
        shard_stats,
    )?;
    Ok(ShardReport {
        units: (rows.len() as u32, camera.height),
        stats: shard_stats,
        file_bytes,
    })
}

/// Merges shard files of one render into its film: checks the set
/// ([`ShardSet::open`]), then reads every row. Refuses, before allocating,
/// an image larger than the available memory.
pub fn merge_image_shards(paths: &[PathBuf], progress: &dyn Progress) -> Result<MergedImage, CoreError> {
    let set = ShardSet::<ImageJob>::open(paths, 2)?;
    let job = &set.job;
    let shards = |m: String| CoreError::Shards { message: m };
    if job.kind != IMAGE_KIND {
        return Err(shards(format!(
            "these are shards of a `{}` job, not of an image",
            job.kind
        )));
    }
    let camera = job.camera.resolve()?;
    let (w, h) = (camera.width, camera.height);
    if *set.plan.last().expect("a plan") != h || set.shards.iter().any(|(_, s)| !s.shared.is_empty()) {
        return Err(shards(format!("the shards' plan does not cover the image's {h} rows")));
    }
    lf_core::check_image_memory(w, h, "this image")?;
    let film = Mutex::new(Film {
        width: w,
        height: h,
        rgb: vec![Rgb::ZERO; w as usize * h as usize],
        depth: Some(vec![0.0; w as usize * h as usize]),
    });
    progress.start("merge", h as u64);
    let f = |b: &[u8]| f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    set.read_units(
        0..h,
        |_| vec![12 * w as u64, 4 * w as u64],
        |y, d| {
            let row: Vec<Rgb> = d[0]
                .chunks_exact(12)
                .map(|b| Rgb::new(f(&b[0..]), f(&b[4..]), f(&b[8..])))
                .collect();
            let depth: Vec<f32> = d[1].chunks_exact(4).map(f).collect();
            let at = y as usize * w as usize..(y as usize + 1) * w as usize;
            let mut film = film.lock().expect("no panics while held");
            film.rgb[at.clone()].copy_from_slice(&row);
            film.depth.as_mut().expect("depth")[at].copy_from_slice(&depth);
            progress.advance(1);
            Ok(())
        },
    )?;
    progress.finish();
    Ok(MergedImage {
        film: film.into_inner().expect("no panics while held"),
        exposure: job.exposure,
        shard_stats: set.stats(),
        shards: (set.shards.len() as u32, set.file_bytes()),
    })
}
