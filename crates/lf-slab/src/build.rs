use glam::{Vec2, Vec3};
use lf_core::{Progress, Rng};
use lf_scene::Scene;
use lf_trace::{PathStats, PathTracer, TraceParams};
use rayon::prelude::*;

use crate::denoise::{Denoise, DenoiseStats, DENOISE_BYTES_PER_SAMPLE};
use crate::geometry::{padded_box, SlabGeometry, SlabId};
use crate::{LightField, LightSlab, SlabError};

/// What building a light field did: path-tracer counts and denoising.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BuildStats {
    /// Paths traced.
    pub paths: u64,
    /// Rays traced (path segments, shadow rays, depth rays).
    pub rays: u64,
    /// What denoising did (all zero for [`Denoise::NONE`]).
    pub denoise: DenoiseStats,
    /// Wall time spent denoising, in seconds.
    pub denoise_seconds: f64,
}

/// Largest accepted st resolution M.
pub const MAX_ST: u32 = 256;
/// Largest accepted uv resolution N.
pub const MAX_UV: u32 = 4096;
/// Largest accepted paths per sample.
pub const MAX_SPP: u32 = 65_536;
/// Largest accepted path depth.
pub const MAX_DEPTH: u32 = 1024;
/// Bytes of memory per stored sample (RGB f32 + depth f32 + packed
/// surface u32).
pub const BYTES_PER_SAMPLE: u64 = 20;

/// Parameters of a light field: grid resolutions, sampling, and which slabs.
#[derive(Debug, Clone, PartialEq)]
pub struct SlabParams {
    /// st grid resolution M (M×M camera positions per slab).
    pub st: u32,
    /// uv grid resolution N (N×N pixels per st image).
    pub uv: u32,
    /// Paths per sample, from the st node, jittered over the sample's uv cell.
    pub spp: u32,
    /// Seed of every random number.
    pub seed: u64,
    /// Path tracer settings.
    pub trace: TraceParams,
    /// Slabs to build.
    pub slabs: Vec<SlabId>,
    /// What is done with the samples once a slab is traced.
    pub denoise: Denoise,
    /// Whether a sample whose uv cell straddles an edge between surfaces
    /// holds the radiance of its own line's surface alone (the mean over
    /// the paths that meet that surface) instead of the mean over the whole
    /// cell. Right for light fields that keep a geometry proxy, whose views
    /// find every ray's surface exactly (`lf build-slabs` sets it unless
    /// `--proxy none`); see [`fill_light_field`].
    pub own_surface: bool,
}

impl Default for SlabParams {
    fn default() -> Self {
        SlabParams {
            st: 16,
            uv: 128,
            spp: 4,
            seed: 0,
            trace: TraceParams::default(),
            slabs: SlabId::ALL.to_vec(),
            denoise: Denoise::default(),
            own_surface: true,
        }
    }
}

fn range_check(name: &'static str, v: u32, lo: u32, hi: u32) -> Result<(), SlabError> {
    if v < lo || v > hi {
        Err(SlabError::Param {
            name,
            message: format!("{v} is outside the accepted range {lo}..={hi}"),
        })
    } else {
        Ok(())
    }
}

impl SlabParams {
    /// Checks every parameter against its accepted range.
    pub fn validate(&self) -> Result<(), SlabError> {
        range_check("st", self.st, 1, MAX_ST)?;
        range_check("uv", self.uv, 1, MAX_UV)?;
        range_check("spp", self.spp, 1, MAX_SPP)?;
        range_check("max_depth", self.trace.max_depth, 0, MAX_DEPTH)?;
        self.denoise.validate()?;
        if self.slabs.is_empty() {
            return Err(SlabError::Param {
                name: "slabs",
                message: "no slab selected".into(),
            });
        }
        Ok(())
    }

    /// Samples in one slab, M²N².
    pub fn samples_per_slab(&self) -> u64 {
        (self.st as u64).pow(2) * (self.uv as u64).pow(2)
    }

    /// Memory the light field needs, in bytes.
    pub fn memory_bytes(&self) -> u64 {
        self.samples_per_slab() * self.slabs.len() as u64 * BYTES_PER_SAMPLE
    }

    /// Memory building it needs at most: the light field, and one slab's
    /// surface features and denoising work space.
    pub fn build_memory_bytes(&self) -> u64 {
        // The normals, keys and albedos of the slab being built (28 bytes),
        // and the denoiser's work space.
        let work = if self.denoise.is_none() {
            28
        } else {
            28 + DENOISE_BYTES_PER_SAMPLE
        };
        self.memory_bytes() + self.samples_per_slab() * work
    }
}

/// Most mirror reflections followed by [`unfolded_depth`].
pub const MAX_UNFOLDED_MIRRORS: u32 = 8;

/// What a sample's line sees, for depth correction and denoising: the
/// depth (see [`unfolded_depth`]), the normal of the surface found there
/// (turned towards the line that reaches it), its albedo, and a key that says which
/// samples may share their radiance. Key 0: the radiance depends on the
/// direction of view (a glossy or partly mirror surface, an escaped line,
/// more mirrors than [`MAX_UNFOLDED_MIRRORS`]), so the sample keeps its own.
/// Otherwise the surface and every mirror on the way are of the kinds whose
/// radiance is the same from every direction that reaches the same point
/// (diffuse or emitting surfaces without a mirror part, seen directly or
/// through perfect mirrors without a diffuse part), and the key names the
/// chain of materials, so that two samples with the same key that see the
/// same point see the same radiance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleSurface {
    /// Distance along the line to the (unfolded) surface; infinite for none.
    pub depth: f32,
    /// Unit normal of the surface, facing the ray that meets it (zero where
    /// `depth` is infinite).
    pub normal: glam::Vec3,
    /// 0, or the chain of materials (mirrors, then the surface) as a hash.
    pub key: u32,
    /// The diffuse reflectance seen: the surface's `Kd` (its texture at the
    /// point) times the `Ks` of the mirrors on the way; zero for an
    /// emitting surface, and wherever the key is 0. The filter within st
    /// images divides by it and multiplies it back
    /// ([`denoise`](crate::denoise)).
    pub albedo: glam::Vec3,
}

impl SampleSurface {
    /// The surface of a line that meets nothing.
    pub const NONE: SampleSurface = SampleSurface {
        depth: f32::INFINITY,
        normal: glam::Vec3::ZERO,
        key: 0,
        albedo: glam::Vec3::ZERO,
    };

    /// Whether `other`, met at point `b`, is this surface, met at point
    /// `a`: both shareable (key ≠ 0) with the same key, `b` within `tau` of
    /// this one's tangent plane, normals within about 25° (the test the
    /// denoiser uses for "the same surface").
    #[inline]
    pub fn same_as(&self, a: glam::Vec3, other: &SampleSurface, b: glam::Vec3, tau: f32) -> bool {
        if self.key == 0 || other.key != self.key || !self.depth.is_finite() || !other.depth.is_finite() {
            return false;
        }
        (b - a).dot(self.normal).abs() <= tau && other.normal.dot(self.normal) >= crate::DENOISE_NORMAL_COS
    }
}

/// The depth stored with a sample: the distance along `ray` to the first
/// surface, where a surface that is mostly mirror (Ks above Kd, not
/// emitting) is unfolded — the reflected ray is followed and its length
/// added, up to [`MAX_UNFOLDED_MIRRORS`] times. What a sample sees in a
/// planar mirror is the virtual image at that unfolded distance behind the
/// mirror, so this is the depth at which depth correction must look for
/// it; for diffuse surfaces it is the plain distance. Infinite where the
/// ray escapes.
pub fn unfolded_depth(scene: &Scene, ray: lf_core::Ray) -> f32 {
    unfolded_surface(scene, ray).depth
}

/// The surface a sample's line sees, unfolded through mirrors as
/// [`unfolded_depth`] does, with its normal and denoising key
/// ([`SampleSurface`]).
pub fn unfolded_surface(scene: &Scene, ray: lf_core::Ray) -> SampleSurface {
    unfolded(scene, ray, true).0
}

/// [`unfolded_surface`], with the albedo left zero unless `albedo` asks for
/// it (reconstruction needs none, and it costs a texture lookup), and the
/// index of the triangle met where the line met no mirror on the way
/// (`None` where it was unfolded, or met nothing).
pub(crate) fn unfolded(scene: &Scene, ray: lf_core::Ray, albedo: bool) -> (SampleSurface, Option<u32>) {
    unfolded_from(scene, ray, scene.intersect(&ray, f32::INFINITY), albedo)
}

/// [`unfolded`] with the line's first hit already found (`first`, as
/// [`Scene::intersect`] gives it).
pub(crate) fn unfolded_from(
    scene: &Scene,
    mut ray: lf_core::Ray,
    first: Option<lf_scene::Hit>,
    albedo: bool,
) -> (SampleSurface, Option<u32>) {
    let mut total = 0.0;
    let mut direct = true;
    // FNV-1a over the material ids of the chain.
    let mut hash: u32 = 0x811c_9dc5;
    let mut shareable = true;
    let mut through = glam::Vec3::ONE;
    let mut next = first;
    for _ in 0..=MAX_UNFOLDED_MIRRORS {
        let Some(h) = next else {
            return (SampleSurface::NONE, None);
        };
        total += h.t;
        let m = scene.material_of(&h);
        hash = (hash ^ h.material).wrapping_mul(0x0100_0193);
        let ns = if ray.dir.dot(h.normal) < 0.0 {
            h.normal
        } else {
            -h.normal
        };
        let unfold = matches!(m.surface, lf_scene::Surface::Mirror)
            && m.ks.max_element() > m.kd.max_element()
            && m.ke == glam::Vec3::ZERO;
        if !unfold {
            // Glossy, Fresnel, glass, a mirror over a stronger diffuse part,
            // and cut-outs (which some lines pass and others not) look
            // different from different directions.
            shareable &= !m.view_dependent() && !m.has_cutout();
            let albedo = if albedo && shareable && !m.is_emitter() {
                through * m.kd_at(scene.surface(&h).uv)
            } else {
                glam::Vec3::ZERO
            };
            let surface = SampleSurface {
                depth: total,
                normal: ns,
                key: if shareable { hash | 1 } else { 0 },
                albedo,
            };
            return (surface, direct.then_some(h.triangle));
        }
        direct = false;
        shareable &= m.kd == glam::Vec3::ZERO;
        through *= m.ks;
        let dir = ray.dir - 2.0 * ray.dir.dot(ns) * ns;
        ray = lf_core::Ray::new(h.point + ns * scene.epsilon(), dir);
        next = scene.intersect(&ray, f32::INFINITY);
    }
    let surface = SampleSurface {
        depth: total,
        key: 0,
        ..SampleSurface::NONE
    };
    (surface, None)
}

/// What fills the samples of a light field: the radiance along one ray of
/// a sample (a path-traced estimate, or a lookup in another radiance field)
/// and the depth along the sample's own line. [`fill_light_field`] is the
/// one loop that uses it.
pub trait SampleEstimator: Sync {
    /// Radiance along `ray`, with `rng` the sample's path's own random
    /// stream (already advanced past the uv jitter); counts go to `stats`.
    fn radiance(&self, ray: &lf_core::Ray, rng: &mut Rng, stats: &mut PathStats) -> lf_core::Rgb;
    /// What the sample's line (through its st node and uv node) sees: the
    /// distance to the surface (infinite where none), and its normal and
    /// key for denoising ([`SampleSurface`]; key 0 where unknown).
    fn surface(&self, line: &lf_core::Ray, stats: &mut PathStats) -> SampleSurface;
}

/// The path tracer as a [`SampleEstimator`]: unbiased radiance, and the
/// depth unfolded through mirrors ([`unfolded_depth`]).
struct Traced<'a> {
    scene: &'a Scene,
    tracer: PathTracer<'a>,
}

impl SampleEstimator for Traced<'_> {
    fn radiance(&self, ray: &lf_core::Ray, rng: &mut Rng, stats: &mut PathStats) -> lf_core::Rgb {
        self.tracer.trace(ray, rng, stats).0
    }
    fn surface(&self, line: &lf_core::Ray, stats: &mut PathStats) -> SampleSurface {
        stats.rays += 1;
        unfolded_surface(self.scene, *line)
    }
}

/// Another radiance field as a [`SampleEstimator`].
struct Looked<'a> {
    field: &'a dyn lf_core::RadianceField,
    filter: lf_core::Filter,
}

impl SampleEstimator for Looked<'_> {
    fn radiance(&self, ray: &lf_core::Ray, _: &mut Rng, _: &mut PathStats) -> lf_core::Rgb {
        self.field
            .radiance(ray, self.filter)
            .map_or(lf_core::Rgb::ZERO, |s| s.radiance)
    }
    fn surface(&self, line: &lf_core::Ray, _: &mut PathStats) -> SampleSurface {
        SampleSurface {
            depth: self
                .field
                .radiance(line, lf_core::Filter::Nearest)
                .map_or(f32::INFINITY, |s| s.depth),
            ..SampleSurface::NONE
        }
    }
}

/// The samples of a run of st rows of one slab as traced, before
/// denoising: st image (i, j) of the rows `rows` is at image index
/// `(j - rows.start) * M + i`, each image N×N samples in the order of
/// [`SlabGeometry::index`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TracedRows {
    /// Radiance, rounded to half precision.
    pub rgb: Vec<[f32; 3]>,
    /// Depth along each sample's line ([`SampleSurface::depth`]).
    pub depth: Vec<f32>,
    /// Normal seen ([`SampleSurface::normal`]).
    pub normal: Vec<glam::Vec3>,
    /// Denoising key ([`SampleSurface::key`]).
    pub key: Vec<u32>,
    /// Albedo seen ([`SampleSurface::albedo`]).
    pub albedo: Vec<glam::Vec3>,
}

impl TracedRows {
    /// Room for `count` samples, zeroed.
    pub fn zeroed(count: usize) -> TracedRows {
        TracedRows {
            rgb: vec![[0.0; 3]; count],
            depth: vec![0.0; count],
            normal: vec![glam::Vec3::ZERO; count],
            key: vec![0; count],
            albedo: vec![glam::Vec3::ZERO; count],
        }
    }
}

/// Traces st rows `rows` of slab `g` (the `slab`-th in the sample
/// numbering, [`SlabId::index`]) from `estimator`, in parallel over st
/// images, into `out` (which holds exactly those rows). One image is one
/// step of `progress`. See [`fill_light_field`] for what a sample is.
fn trace_rows(
    g: &SlabGeometry,
    params: &SlabParams,
    estimator: &dyn SampleEstimator,
    rows: std::ops::Range<u32>,
    out: &mut TracedRows,
    progress: &dyn Progress,
) -> PathStats {
    let (m, n) = (params.st, params.uv);
    let per_image = (n as usize) * (n as usize);
    let first_image = rows.start as usize * m as usize;
    let id = g.kind.box_id().expect("slabs are built around a scene's box");
    let slab_base = id.index() as u64 * params.samples_per_slab();
    let TracedRows {
        rgb,
        depth,
        normal,
        key,
        albedo,
    } = out;
    let stats: Vec<PathStats> = rgb
        .par_chunks_mut(per_image)
        .zip(depth.par_chunks_mut(per_image))
        .zip(normal.par_chunks_mut(per_image).zip(key.par_chunks_mut(per_image)))
        .zip(albedo.par_chunks_mut(per_image))
        .enumerate()
        .map(|(local_img, (((rgb, depth), (normal, key)), albedo))| {
            let img = first_image + local_img;
            let (i, j) = ((img % m as usize) as f32, (img / m as usize) as f32);
            let mut stats = PathStats::default();
            // What every sample's own line sees, and where, first: a
            // sample on an edge (a neighbour in this st image sees another
            // surface) keeps only its own surface's paths where
            // `own_surface`.
            let (surfaces, points): (Vec<SampleSurface>, Vec<Vec3>) = (0..per_image as u32)
                .map(|x| {
                    let line = g.line(i, j, (x % n) as f32, (x / n) as f32);
                    let s = estimator.surface(&line, &mut stats);
                    (s, line.at(s.depth))
                })
                .unzip();
            let tau = g.depth_tolerance();
            let on_edge = |k: u32, l: u32| {
                let at = (l * n + k) as usize;
                let differs = |k2: u32, l2: u32| {
                    let other = (l2 * n + k2) as usize;
                    !surfaces[at].same_as(points[at], &surfaces[other], points[other], tau)
                };
                (k > 0 && differs(k - 1, l))
                    || (k + 1 < n && differs(k + 1, l))
                    || (l > 0 && differs(k, l - 1))
                    || (l + 1 < n && differs(k, l + 1))
            };
            for l in 0..n {
                for k in 0..n {
                    let local = (l * n + k) as usize;
                    let sample = slab_base + (img * per_image + local) as u64;
                    let surface = surfaces[local];
                    let own_only = params.own_surface && surface.key != 0 && on_edge(k, l);
                    let (mut sum, mut own, mut own_paths) = (lf_core::Rgb::ZERO, lf_core::Rgb::ZERO, 0u32);
                    for p in 0..params.spp {
                        let mut rng = Rng::sobol(params.seed, sample, p as u64);
                        let [a, b, _, _] = rng.next_4d();
                        let uv = Vec2::new(a, b) - Vec2::splat(0.5);
                        let ray = g.line(i, j, k as f32 + uv.x, l as f32 + uv.y);
                        let radiance = estimator.radiance(&ray, &mut rng, &mut stats);
                        sum += radiance;
                        let seen = |s: SampleSurface| surface.same_as(points[local], &s, ray.at(s.depth), tau);
                        if own_only && seen(estimator.surface(&ray, &mut stats)) {
                            own += radiance;
                            own_paths += 1;
                        }
                    }
                    let mean = if own_paths > 0 {
                        own / own_paths as f32
                    } else {
                        sum / params.spp as f32
                    };
                    rgb[local] = mean.to_array().map(crate::io::to_half_precision);
                    depth[local] = surface.depth;
                    normal[local] = surface.normal;
                    key[local] = surface.key;
                    albedo[local] = surface.albedo;
                }
            }
            progress.advance(1);
            stats
        })
        .collect();
    stats.into_iter().fold(PathStats::default(), |a, s| PathStats {
        paths: a.paths + s.paths,
        rays: a.rays + s.rays,
    })
}

/// A slab from all its traced samples: denoised as `denoise` says (stats
/// into `total`), surfaces packed where the estimator knew any.
pub(crate) fn finish_slab(g: SlabGeometry, traced: TracedRows, denoise: Denoise, total: &mut BuildStats) -> LightSlab {
    let TracedRows {
        mut rgb,
        depth,
        normal,
        key,
        albedo,
    } = traced;
    if !denoise.is_none() {
        let start = std::time::Instant::now();
        let (filtered, ds) = crate::denoise::denoise(&g, &rgb, &depth, &normal, &key, &albedo, denoise);
        drop(albedo);
        rgb = filtered;
        total.denoise.add(&ds);
        total.denoise_seconds += start.elapsed().as_secs_f64();
    }
    // Packed surfaces, where the estimator knows any (the path tracer
    // does; a lookup in another field does not).
    let surface = if key.iter().all(|&k| k == 0) {
        Vec::new()
    } else {
        normal
            .iter()
            .zip(&key)
            .map(|(&n, &k)| crate::pack_surface(k, n))
            .collect()
    };
    LightSlab {
        geometry: g,
        rgb,
        depth,
        surface,
        proxied: None,
    }
}

/// Fills every slab of a light field around `bounds` (padded as
/// [`padded_box`] does) from `estimator`, in parallel over st images:
/// sample (slab, i, j, k, l) is the mean of `params.spp` rays from the st
/// node (s_i, t_j) through points jittered uniformly over the uv cell
/// (u_k, v_l) — st image (i, j) is a pinhole image centred on its st node,
/// box-filtered over its pixels (docs/METHOD.md §2) — and its
/// depth is that of the node's own line.
///
/// With `params.own_surface`, a sample on an edge of its st image (one of
/// its four uv neighbours sees another surface, by
/// [`SampleSurface::same_as`]) whose own line sees a shareable surface is
/// instead the mean over those of its rays that meet that same surface
/// (each ray's surface found by one more cast), or over all its rays where
/// none does: its radiance is then that of one surface, never a mix of a
/// lamp and the ceiling around it, and depth-corrected views with a
/// geometry proxy, which know the surface of every viewing ray, keep such
/// edges where they are (docs/METHOD.md §2). Path p of global sample index g
/// uses the random stream (seed, g, p) for its jitter and its path — the
/// jitter and each bounce's light point and direction from sample g's
/// scrambled Sobol sequence at index p ([`Rng::sobol`]), stratified across
/// the sample's paths — so the result is bit-identical at any thread count
/// (and in shards, [`crate::shard`]). Radiance is rounded to the
/// half precision the files keep. Refuses, before allocating, a light field
/// larger than the available memory.
pub fn fill_light_field(
    bounds: lf_scene::Bounds,
    params: &SlabParams,
    estimator: &dyn SampleEstimator,
    progress: &dyn Progress,
) -> Result<(LightField, BuildStats), SlabError> {
    params.validate()?;
    lf_core::check_memory(params.build_memory_bytes(), "this light field")?;
    let bounds = padded_box(bounds);
    let m = params.st;
    progress.start("slabs", params.slabs.len() as u64 * (m as u64).pow(2));
    let mut slabs = Vec::new();
    let mut total = BuildStats::default();
    for &id in &params.slabs {
        let g = SlabGeometry::new(id, bounds, m, params.uv);
        let mut traced = TracedRows::zeroed(g.sample_count());
        let s = trace_rows(&g, params, estimator, 0..m, &mut traced, progress);
        total.paths += s.paths;
        total.rays += s.rays;
        slabs.push(finish_slab(g, traced, params.denoise, &mut total));
    }
    progress.finish();
    Ok((
        LightField {
            params: params.clone(),
            bounds,
            slabs,
            proxy: None,
            import: None,
        },
        total,
    ))
}

/// Traces the st rows `rows` of slab `id` of the light field around
/// `bounds` (already padded) into a new [`TracedRows`]: the unit of work of
/// a shard ([`crate::shard`]), equal bit for bit to the same rows of
/// [`fill_light_field`].
pub(crate) fn trace_slab_rows(
    bounds: lf_scene::Bounds,
    params: &SlabParams,
    estimator: &dyn SampleEstimator,
    id: SlabId,
    rows: std::ops::Range<u32>,
    progress: &dyn Progress,
) -> (TracedRows, PathStats) {
    let g = SlabGeometry::new(id, bounds, params.st, params.uv);
    let count = rows.len() * params.st as usize * (params.uv as usize).pow(2);
    let mut traced = TracedRows::zeroed(count);
    let stats = trace_rows(&g, params, estimator, rows, &mut traced, progress);
    (traced, stats)
}

/// The path tracer as a [`SampleEstimator`] for `scene`.
pub(crate) fn path_traced<'a>(scene: &'a Scene, params: &SlabParams) -> impl SampleEstimator + 'a {
    Traced {
        scene,
        tracer: PathTracer::new(scene, params.trace),
    }
}

/// Another radiance field as a [`SampleEstimator`], looked up through
/// `filter`.
pub(crate) fn looked_up(field: &dyn lf_core::RadianceField, filter: lf_core::Filter) -> impl SampleEstimator + '_ {
    Looked { field, filter }
}

/// Renders the light field of `scene` with the path tracer
/// ([`fill_light_field`] with unbiased path-traced radiance and depth
/// unfolded through mirrors, [`unfolded_depth`]).
pub fn build_light_field(
    scene: &Scene,
    params: &SlabParams,
    progress: &dyn Progress,
) -> Result<(LightField, BuildStats), SlabError> {
    fill_light_field(scene.bounds(), params, &path_traced(scene, params), progress)
}

/// Fills a light field from any radiance field instead of the path tracer
/// (the bridge from the virtual light field): [`fill_light_field`] with
/// lookups through `filter`, and the field's depth along each sample's line
/// (infinity where unknown). `bounds` are those of the scene the field
/// shows; `params.trace`, `params.denoise` and `params.own_surface` are
/// ignored.
pub fn sample_light_field(
    field: &dyn lf_core::RadianceField,
    bounds: lf_scene::Bounds,
    filter: lf_core::Filter,
    params: &SlabParams,
    progress: &dyn Progress,
) -> Result<LightField, SlabError> {
    // Lookups are neither denoised nor split by surface (a field's samples
    // carry no surface keys).
    let params = SlabParams {
        denoise: Denoise::NONE,
        own_surface: false,
        ..params.clone()
    };
    Ok(fill_light_field(bounds, &params, &looked_up(field, filter), progress)?.0)
}
