//! Sharded light-field builds: one N-th of the st rows of the slabs traced
//! by each shard ([`build_shard`]), the shards merged into the light field
//! the unsharded build writes, byte for byte ([`merge_shards`]).
//!
//! The units of work are the (slab, st row) pairs, in the order of
//! `params.slabs` and then rows. A pilot traces one path through an 8×8
//! grid of uv cells of four st images of every unit (about 0.03 % of a
//! default build) and counts its rays; the units are split into N
//! contiguous runs of about equal ray count ([`lf_core::shard::partition`]);
//! the grid is coarser where the N shards' pilots would otherwise exceed
//! 1/64 of a small build.
//! A shard stores its units' samples as traced — radiance rounded to half
//! precision, depth, normal and denoising key — and the merge assembles the
//! slabs, denoises them (denoising looks across st rows, so it cannot run in
//! a shard) and attaches the geometry proxy, exactly as
//! [`crate::build_light_field`] and the command line's build do.

use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use lf_core::shard::{ShardData, ShardReport, ShardSet, ShardSpec, ShardStats};
use lf_core::{Progress, Rng};
use lf_scene::embed::SceneRecord;
use lf_scene::{Bounds, Scene};
use lf_trace::{PathStats, TraceParams};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::build::{finish_slab, looked_up, path_traced, trace_slab_rows, SampleEstimator, TracedRows};
use crate::geometry::{padded_box, SlabGeometry, SlabId};
use crate::{BuildStats, Denoise, LightField, ProxyChoice, SlabError, SlabParams};

/// The `kind` of a light-field shard's job.
pub const LIGHT_FIELD_KIND: &str = "light-field";

/// Sections per unit: radiance (f16 LE × 3), depth (f32 LE), normal
/// (f32 LE × 3), key (u32 LE), albedo (f32 LE × 3).
const SECTIONS: usize = 5;

/// The geometry proxy a sharded build attaches at the merge, made by the
/// shard as the unsharded build makes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProxyJob {
    /// [`ProxyChoice`] in its command-line form.
    pub choice: String,
    /// Whether per-sample depth is kept beside it.
    pub keep_depth: bool,
    /// The proxy's scene (its triangles, as [`crate::Proxy::triangle_bytes`]
    /// gives them, are the shard's one shared section).
    pub scene: SceneRecord,
}

/// Everything a sharded light field depends on, equal in every shard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightFieldJob {
    /// Always [`LIGHT_FIELD_KIND`].
    pub kind: String,
    /// What the merged manifest names as its scene.
    pub source: String,
    /// CRC-32 of the source: the scene's triangles and materials
    /// ([`lf_scene::embed::checksum`]), or a `.vlf` file's header.
    pub source_checksum: u32,
    /// The program that traced the shard, with its build
    /// (different builds may trace differently).
    pub producer: String,
    /// What fills the samples: `path tracer`, or `lookup:<filter>`.
    pub estimator: String,
    /// st resolution M.
    pub st: u32,
    /// uv resolution N.
    pub uv: u32,
    /// Paths (or lookups) per sample.
    pub spp: u32,
    /// Seed.
    pub seed: u64,
    /// Path tracer's maximum depth.
    pub max_depth: u32,
    /// Path tracer's first Russian-roulette bounce.
    pub rr_depth: u32,
    /// Slabs, in build order.
    pub slabs: Vec<String>,
    /// Denoising (done by the merge), in command-line form.
    pub denoise: String,
    /// The padded box of the slabs as f32 bit patterns: min x, y, z, max
    /// x, y, z (bits, so that the merged manifest is exact).
    pub box_bits: [u32; 6],
    /// The geometry proxy, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub proxy: Option<ProxyJob>,
    /// [`SlabParams::own_surface`].
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub own_surface: bool,
}

impl LightFieldJob {
    fn params(&self) -> Result<SlabParams, SlabError> {
        let slabs = self
            .slabs
            .iter()
            .map(|s| SlabId::parse(s).ok_or_else(|| format!("unknown slab `{s}`")))
            .collect::<Result<Vec<_>, _>>();
        let denoise = Denoise::parse(&self.denoise);
        let (slabs, denoise) = match (slabs, denoise) {
            (Ok(s), Ok(d)) => (s, d),
            (Err(m), _) | (_, Err(m)) => {
                return Err(SlabError::Param {
                    name: "shard",
                    message: format!("the shards' job is malformed: {m}"),
                })
            }
        };
        let params = SlabParams {
            st: self.st,
            uv: self.uv,
            spp: self.spp,
            seed: self.seed,
            trace: TraceParams {
                max_depth: self.max_depth,
                rr_depth: self.rr_depth,
            },
            slabs,
            denoise,
            own_surface: self.own_surface,
        };
        params.validate()?;
        Ok(params)
    }

    fn bounds(&self) -> Bounds {
        let f = |k: usize| f32::from_bits(self.box_bits[k]);
        Bounds {
            min: glam::Vec3::new(f(0), f(1), f(2)),
            max: glam::Vec3::new(f(3), f(4), f(5)),
        }
    }
}

/// What a sharded light field is filled from.
pub enum ShardSource<'a> {
    /// The path tracer on a scene (`lf build-slabs`).
    Scene(&'a Scene),
    /// Lookups in another radiance field (`vlf export-slabs`), through
    /// `filter`, around `bounds` (the scene the field shows).
    Field {
        /// The field.
        field: &'a dyn lf_core::RadianceField,
        /// Its scene's box.
        bounds: Bounds,
        /// The lookup.
        filter: lf_core::Filter,
    },
}

/// A sharded light-field build: the source, the parameters, and what
/// identifies them across the shards.
pub struct ShardedBuild<'a> {
    /// What fills the samples.
    pub source: ShardSource<'a>,
    /// The name the merged manifest gives as its scene.
    pub name: String,
    /// A checksum of the source (see [`LightFieldJob::source_checksum`]).
    pub checksum: u32,
    /// The program and build (see [`LightFieldJob::producer`]).
    pub producer: String,
    /// The light field's parameters (denoising runs at the merge).
    pub params: SlabParams,
    /// The geometry proxy to attach: its scene, kind, and whether depth is
    /// kept beside it.
    pub proxy: Option<(&'a Scene, ProxyChoice, bool)>,
}

/// The light field a merge produced.
pub struct MergedLightField {
    /// The light field, proxy attached.
    pub field: LightField,
    /// The name for its manifest's `scene`.
    pub name: String,
    /// The shards' work, summed.
    pub shard_stats: ShardStats,
    /// Denoising at the merge.
    pub build: BuildStats,
    /// Shards merged, and their files' bytes.
    pub shards: (u32, u64),
    /// Wall time of reading and assembling the samples (reading,
    /// decompressing, placing; the set's checks apart), seconds: the
    /// merge's own cost, beside the denoising and writing that the
    /// unsharded build does too.
    pub read_seconds: f64,
    /// Bytes of sample data assembled (26 per sample).
    pub sample_bytes: u64,
}

/// Pilot paths per unit: 4 st images × 8 × 8 uv cells.
const PILOT_IMAGES: u32 = 4;
const PILOT_GRID: u32 = 8;
/// Salt of the pilot's random streams (never those of a sample).
const PILOT_SEED: u64 = 0x5A4D_7069_6C6F_7421;

fn estimator<'a>(source: &'a ShardSource<'a>, params: &SlabParams) -> (Box<dyn SampleEstimator + 'a>, Bounds) {
    match source {
        ShardSource::Scene(scene) => (Box::new(path_traced(scene, params)), scene.bounds()),
        ShardSource::Field { field, bounds, filter } => (Box::new(looked_up(*field, *filter)), *bounds),
    }
}

/// The units of a build, in order: (slab, st row).
fn units(params: &SlabParams) -> Vec<(SlabId, u32)> {
    params
        .slabs
        .iter()
        .flat_map(|&id| (0..params.st).map(move |j| (id, j)))
        .collect()
}

/// Estimated cost of every unit: rays (plus one per path, for lookups that
/// trace none) of a small deterministic pilot.
fn pilot_costs(bounds: Bounds, params: &SlabParams, est: &dyn SampleEstimator, shards: u32) -> Vec<u64> {
    let (m, n) = (params.st, params.uv);
    let images = PILOT_IMAGES.min(m);
    // Every shard runs the whole pilot: at most 1/64 of a unit's paths
    // over the shard count, so that all pilots together stay within 1/64
    // of the build.
    let budget = (m as u64 * (n as u64).pow(2) * params.spp as u64 / (64 * shards as u64 * images as u64)).max(1);
    let grid = PILOT_GRID.min(n).min(budget.isqrt() as u32).max(1);
    units(params)
        .par_iter()
        .enumerate()
        .map(|(u, &(id, j))| {
            let g = SlabGeometry::new(id, bounds, m, n);
            let mut stats = PathStats::default();
            let mut p = 0u64;
            for a in 0..images {
                let i = (a * m + m / 2) / images;
                for b in 0..grid * grid {
                    let k = ((b % grid) * n + n / 2) / grid;
                    let l = ((b / grid) * n + n / 2) / grid;
                    let mut rng = Rng::sobol(params.seed ^ PILOT_SEED, u as u64, p);
                    let ray = g.line(i as f32, j as f32, k as f32, l as f32);
                    est.radiance(&ray, &mut rng, &mut stats);
                    p += 1;
                }
            }
            stats.rays + p
        })
        .collect()
}

fn job_of(b: &ShardedBuild<'_>, bounds: Bounds, proxy: Option<&crate::Proxy>) -> LightFieldJob {
    let p = &b.params;
    LightFieldJob {
        kind: LIGHT_FIELD_KIND.into(),
        source: b.name.clone(),
        source_checksum: b.checksum,
        producer: b.producer.clone(),
        estimator: match &b.source {
            ShardSource::Scene(_) => "path tracer".into(),
            ShardSource::Field { filter, .. } => format!("lookup:{}", filter.name()),
        },
        st: p.st,
        uv: p.uv,
        spp: p.spp,
        seed: p.seed,
        max_depth: p.trace.max_depth,
        rr_depth: p.trace.rr_depth,
        slabs: p.slabs.iter().map(|s| s.name().to_string()).collect(),
        denoise: p.denoise.to_string(),
        box_bits: [bounds.min, bounds.max]
            .map(|v| v.to_array().map(f32::to_bits))
            .concat()
            .try_into()
            .expect("six"),
        proxy: b.proxy.zip(proxy).map(|((_, choice, keep_depth), p)| ProxyJob {
            choice: choice.to_string(),
            keep_depth,
            scene: SceneRecord::of(p.scene()),
        }),
        own_surface: p.own_surface,
    }
}

/// Builds shard `spec` of `build` and writes it to `out`: recomputes the
/// job's plan by the pilot, traces this shard's units, and stores them
/// with the job (see the module documentation). Refuses, before tracing, a
/// shard larger than the available memory and more shards than units.
pub fn build_shard(
    build: &ShardedBuild<'_>,
    spec: ShardSpec,
    out: &lf_core::fsio::Output,
    progress: &dyn Progress,
) -> Result<ShardReport, SlabError> {
    let params = &build.params;
    params.validate()?;
    let proxy = match build.proxy {
        Some((scene, choice, _)) => crate::Proxy::of_scene(scene, choice)?,
        None => None,
    };
    let start = Instant::now();
    let (est, bounds) = estimator(&build.source, params);
    let bounds = padded_box(bounds);
    let costs = pilot_costs(bounds, params, est.as_ref(), spec.count);
    let plan = lf_core::shard::partition(&costs, spec.count)?;
    let pilot_seconds = start.elapsed().as_secs_f64();
    let all = units(params);
    let mine = spec.units(&plan);
    let (m, n) = (params.st as u64, params.uv as u64);
    let samples = mine.len() as u64 * m * n * n;
    // Traced samples (28 bytes) and their stored copies (about as much).
    lf_core::check_memory(samples * 56, "this shard")?;
    progress.start("shard", mine.len() as u64 * m);
    // Each slab's run of rows in one parallel loop (a loop per row would
    // wait for the slowest st image of every row), then encoded in
    // parallel, unit by unit.
    let mut stats = PathStats::default();
    let mut data = Vec::with_capacity(mine.len());
    let per_unit = (m * n * n) as usize;
    let mut u = mine.start;
    while u < mine.end {
        let (id, j0) = all[u as usize];
        let run = (u..mine.end).take_while(|&v| all[v as usize].0 == id).count() as u32;
        let (t, s) = trace_slab_rows(bounds, params, est.as_ref(), id, j0..j0 + run, progress);
        stats.paths += s.paths;
        stats.rays += s.rays;
        data.par_extend(
            (0..run as usize)
                .into_par_iter()
                .map(|k| encode(&t, k * per_unit..(k + 1) * per_unit)),
        );
        u += run;
    }
    progress.finish();
    let shared = proxy.iter().map(crate::Proxy::triangle_bytes).collect();
    let shard_stats = ShardStats {
        paths: stats.paths,
        rays: stats.rays,
        seconds: start.elapsed().as_secs_f64(),
        pilot_seconds,
    };
    let job = job_of(build, bounds, proxy.as_ref());
    let file_bytes =
        lf_core::shard::write_shard(out, spec, &plan, &job, &ShardData { shared, units: data }, shard_stats)?;
    Ok(ShardReport {
        units: (mine.len() as u32, all.len() as u32),
        stats: shard_stats,
        file_bytes,
    })
}

/// Little-endian bytes of `items`, `W` bytes each as `put` writes them.
fn bytes_of<T, const W: usize>(items: &[T], put: impl Fn(&T) -> [u8; W]) -> Vec<u8> {
    let mut out = vec![0u8; items.len() * W];
    for (o, x) in out.chunks_exact_mut(W).zip(items) {
        o.copy_from_slice(&put(x));
    }
    out
}

fn word(b: &[u8], at: usize) -> [u8; 4] {
    [b[at], b[at + 1], b[at + 2], b[at + 3]]
}

/// The sections of samples `at` of `t`.
fn encode(t: &TracedRows, at: std::ops::Range<usize>) -> Vec<Vec<u8>> {
    let half = |x: f32| lf_core::f16::from_f32(x).to_le_bytes();
    let rgb = bytes_of(&t.rgb[at.clone()], |c| {
        let [r, g, b] = [half(c[0]), half(c[1]), half(c[2])];
        [r[0], r[1], g[0], g[1], b[0], b[1]]
    });
    let depth = bytes_of(&t.depth[at.clone()], |x| x.to_le_bytes());
    let vec3 = |v: &glam::Vec3| {
        let [x, y, z] = v.to_array().map(f32::to_le_bytes);
        [x[0], x[1], x[2], x[3], y[0], y[1], y[2], y[3], z[0], z[1], z[2], z[3]]
    };
    let normal = bytes_of(&t.normal[at.clone()], vec3);
    let key = bytes_of(&t.key[at.clone()], |x| x.to_le_bytes());
    let albedo = bytes_of(&t.albedo[at], vec3);
    vec![rgb, depth, normal, key, albedo]
}

/// Samples `at` of `t` from their sections.
fn decode(d: &[Vec<u8>], t: &mut TracedRows, at: std::ops::Range<usize>) {
    let vec3 = |b: &[u8]| glam::Vec3::from_array([0, 4, 8].map(|k| f32::from_le_bytes(word(b, k))));
    let half = |b: &[u8], at: usize| lf_core::f16::from_le_bytes([b[at], b[at + 1]]).to_f32();
    for (c, b) in t.rgb[at.clone()].iter_mut().zip(d[0].chunks_exact(6)) {
        *c = [half(b, 0), half(b, 2), half(b, 4)];
    }
    for (x, b) in t.depth[at.clone()].iter_mut().zip(d[1].chunks_exact(4)) {
        *x = f32::from_le_bytes(word(b, 0));
    }
    for (v, b) in t.normal[at.clone()].iter_mut().zip(d[2].chunks_exact(12)) {
        *v = vec3(b);
    }
    for (k, b) in t.key[at.clone()].iter_mut().zip(d[3].chunks_exact(4)) {
        *k = u32::from_le_bytes(word(b, 0));
    }
    for (v, b) in t.albedo[at].iter_mut().zip(d[4].chunks_exact(12)) {
        *v = vec3(b);
    }
}

/// Merges shard files of one light-field job into the light field the
/// unsharded build makes: checks the set ([`ShardSet::open`]: complete,
/// consistent, non-overlapping), assembles every slab, denoises it and
/// attaches the proxy. Refuses, before allocating, a light field larger
/// than the available memory. The caller saves the result under
/// [`MergedLightField::name`].
pub fn merge_shards(paths: &[PathBuf], progress: &dyn Progress) -> Result<MergedLightField, SlabError> {
    let set = ShardSet::<LightFieldJob>::open(paths, SECTIONS)?;
    let job = &set.job;
    let shard_error = |m: String| SlabError::Core(lf_core::CoreError::Shards { message: m });
    if job.kind != LIGHT_FIELD_KIND {
        return Err(shard_error(format!(
            "these are shards of a `{}` job, not of a light field",
            job.kind
        )));
    }
    let params = job.params()?;
    let want_shared = usize::from(job.proxy.is_some());
    if set.shards.iter().any(|(_, h)| h.shared.len() != want_shared) {
        return Err(shard_error("a shard's proxy scene section is missing or extra".into()));
    }
    let all = units(&params);
    if *set.plan.last().expect("a plan") as usize != all.len() {
        return Err(shard_error(format!(
            "the plan covers {} units, the job has {}",
            set.plan.last().expect("a plan"),
            all.len()
        )));
    }
    lf_core::check_memory(params.build_memory_bytes(), "this light field")?;
    let bounds = job.bounds();
    let (m, n) = (params.st as usize, params.uv as usize);
    let per_unit = m * n * n;
    // Slab by slab, as the unsharded build goes: its samples as traced,
    // read from the shards that hold its rows, then denoised and packed
    // before the next slab is read (so the peak memory is the unsharded
    // build's, [`SlabParams::build_memory_bytes`]).
    progress.start("merge", all.len() as u64);
    let sizes = vec![
        6 * per_unit as u64,
        4 * per_unit as u64,
        12 * per_unit as u64,
        4 * per_unit as u64,
        12 * per_unit as u64,
    ];
    let mut build = BuildStats::default();
    let mut read_seconds = 0.0;
    let mut slabs = Vec::with_capacity(params.slabs.len());
    for (pos, &id) in params.slabs.iter().enumerate() {
        let read = Instant::now();
        let traced = Mutex::new(TracedRows::zeroed(m * per_unit));
        let first = (pos * m) as u32;
        set.read_units(
            first..first + m as u32,
            |_| sizes.clone(),
            |u, d| {
                let j = (u - first) as usize;
                let at = j * per_unit..(j + 1) * per_unit;
                decode(&d, &mut traced.lock().expect("no panics while held"), at);
                progress.advance(1);
                Ok(())
            },
        )?;
        read_seconds += read.elapsed().as_secs_f64();
        let g = SlabGeometry::new(id, bounds, params.st, params.uv);
        let traced = traced.into_inner().expect("no panics while held");
        slabs.push(finish_slab(g, traced, params.denoise, &mut build));
    }
    progress.finish();
    let mut field = LightField {
        params,
        bounds,
        slabs,
        proxy: None,
        import: None,
    };
    if let Some(p) = &job.proxy {
        let bytes = set.read_shared(&[p.scene.byte_len().unwrap_or(u64::MAX)])?;
        let corrupt = |m: String| {
            SlabError::Core(lf_core::CoreError::Corrupt {
                path: set.shards[0].0.clone(),
                message: m,
            })
        };
        let choice = ProxyChoice::parse(&p.choice).map_err(|m| corrupt(format!("the proxy kind: {m}")))?;
        let bytes = bytes.into_iter().next().expect("one shared section");
        let proxy = crate::Proxy::from_embedded(choice, &p.scene, bytes)
            .map_err(|m| corrupt(format!("the geometry proxy: {m}")))?;
        field.keep_proxy(Some(proxy), p.keep_depth)?;
    }
    Ok(MergedLightField {
        field,
        name: job.source.clone(),
        shard_stats: set.stats(),
        build,
        shards: (set.shards.len() as u32, set.file_bytes()),
        read_seconds,
        sample_bytes: (all.len() * per_unit * 26) as u64,
    })
}
