//! Vector-quantised light fields (Levoy & Hanrahan): every slab is cut into
//! tiles of samples in (s, t, u, v), a codebook is trained on a random draw
//! of tiles with k-means, every tile is replaced by the index of its nearest
//! codeword, and the index stream is entropy-coded (zstd). Views are
//! rendered straight from the compressed form: a sample is a codebook
//! lookup inside the same reconstruction code as the raw light field's.
//!
//! * [`compress`] — [`VqParams`] in, [`CompressedLightField`] out;
//!   [`CompressedLightField::save`] / [`CompressedLightField::load`] — the
//!   `.lfz` container (docs/FORMAT.md).
//! * [`CompressedLightField`] — a [`lf_core::RadianceField`];
//!   [`CompressedLightField::decompress`] restores a raw
//!   [`lf_slab::LightField`].
//! * [`AnyLightField`] — opens either form, for programs that take both.
//!
//! # Example
//!
//! ```
//! use glam::Vec3;
//! use lf_core::{NoProgress, RadianceField, Ray, Filter};
//! use lf_scene::{Material, Scene};
//! use lf_slab::{build_light_field, SlabId, SlabParams};
//! use lf_vq::{compress, TileShape, VqParams};
//!
//! let (a, b, c, d) = (Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(1.0, 1.0, 0.0), Vec3::new(-1.0, 1.0, 0.0));
//! let glow = Material { kd: Vec3::ZERO, ke: Vec3::new(1.0, 0.5, 0.25), ..Material::default() };
//! let scene = Scene::from_triangles(vec![[a, b, c], [a, c, d]], vec![0, 0], vec![glow]).unwrap();
//! let params = SlabParams { st: 4, uv: 16, spp: 1, slabs: vec![SlabId::parse("+z").unwrap()], ..SlabParams::default() };
//! let (field, _) = build_light_field(&scene, &params, &NoProgress).unwrap();
//!
//! let vq = VqParams { codebook: 8, tile: TileShape::parse("2x2x2x2").unwrap(), ..VqParams::default() };
//! let out = compress(&field, &vq, "two triangles", &NoProgress).unwrap();
//! assert!(out.stats.file_bytes < out.stats.raw_rgb24_bytes);
//! let small = out.field;
//! // Views come straight from the codebook, and agree with the decompressed field.
//! let ray = Ray::new(Vec3::new(0.1, 0.0, 3.0), Vec3::new(0.0, 0.0, -1.0));
//! let direct = small.radiance(&ray, Filter::Linear).unwrap();
//! let restored = small.decompress().radiance(&ray, Filter::Linear).unwrap();
//! assert_eq!(direct, restored);
//! ```

#![warn(missing_docs)]

mod codebook;
mod container;
mod field;

use std::path::PathBuf;
use std::time::Instant;

use lf_core::{Progress, Rng};
use lf_slab::{to_half_precision, LightField, SlabSamples};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use codebook::{train, Codebook, TrainStats, SEARCH_BLOCK};
pub use container::{
    Encoded, LfzHeader, LfzInfo, LfzSlab, Section, LFZ, LFZ_FORMAT, LFZ_MAGIC, LFZ_OUTPUT, LFZ_VERSION, ZSTD_LEVEL,
};
pub use field::{AnyLightField, CompressedLightField, CompressedSlab, Quality};

/// Largest codebook: indices are stored as 16-bit integers.
pub const MAX_CODEBOOK: usize = 65_536;
/// Largest tile side along any axis.
pub const MAX_TILE_SIDE: u32 = 16;
/// Most times the asked training size that [`compress`] draws while looking
/// for K distinct tiles.
pub const MAX_TRAIN_GROWTH: usize = 16;
/// Largest code of the quantised depth (12 bits; [`DEPTH_INFINITY`] means
/// infinity). The error, at most d_max/8188 (0.6 mm in a 5 m scene), is
/// 3 % of the depth tolerance of depth correction.
pub const DEPTH_LEVELS: u32 = 4094;
/// Depth code of a line that meets nothing.
pub const DEPTH_INFINITY: u16 = 4095;

/// Errors of compression and of `.lfz` files; each names the parameter or file.
#[derive(Debug, thiserror::Error)]
pub enum VqError {
    /// A parameter is out of range.
    #[error("--{name}: {message}")]
    Param {
        /// The parameter, as on the command line.
        name: &'static str,
        /// What is wrong.
        message: String,
    },
    /// k-means failed.
    #[error("codebook training failed: {0}")]
    Train(String),
    /// A `.lfz` file is unreadable, truncated, corrupted or of another version.
    #[error("compressed light field {path}: {message}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An error of the raw light field.
    #[error(transparent)]
    Slab(#[from] lf_slab::SlabError),
    /// An error from the core (writing files).
    #[error(transparent)]
    Core(#[from] lf_core::CoreError),
}

/// Shape of a tile in samples along (s, t, u, v).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TileShape {
    /// Samples along s.
    pub s: u32,
    /// Samples along t.
    pub t: u32,
    /// Samples along u.
    pub u: u32,
    /// Samples along v.
    pub v: u32,
}

impl TileShape {
    /// Parses `SxTxUxV`, for example `2x2x2x2`.
    pub fn parse(text: &str) -> Result<TileShape, String> {
        let parts: Vec<u32> = text
            .split(['x', 'X'])
            .map(|p| p.trim().parse::<u32>())
            .collect::<Result<_, _>>()
            .map_err(|_| format!("`{text}` is not SxTxUxV (four whole numbers, for example 2x2x2x2)"))?;
        let [s, t, u, v] = parts[..] else {
            return Err(format!(
                "`{text}` is not SxTxUxV (four whole numbers, for example 2x2x2x2)"
            ));
        };
        if [s, t, u, v].iter().any(|&x| x == 0 || x > MAX_TILE_SIDE) {
            return Err(format!("`{text}`: every side must be 1..={MAX_TILE_SIDE}"));
        }
        Ok(TileShape { s, t, u, v })
    }

    /// Samples per tile.
    pub fn samples(&self) -> usize {
        (self.s * self.t * self.u * self.v) as usize
    }

    /// Values per tile (RGB per sample).
    pub fn dim(&self) -> usize {
        3 * self.samples()
    }

    /// The name as parsed.
    pub fn name(&self) -> String {
        format!("{}x{}x{}x{}", self.s, self.t, self.u, self.v)
    }
}

impl Default for TileShape {
    /// 1×1×2×2: one st sample, 2×2 in uv. On the quick-start light field
    /// with its geometry proxy, imaged as `lf view` images stills, this
    /// was the one shape measured whose depth-corrected views stay within
    /// 1 dB of the uncompressed ones at 100:1 or more (101:1 at K = 1024
    /// with [`DEFAULT_TRAIN`] training tiles; docs/DECISIONS.md).
    fn default() -> Self {
        TileShape { s: 1, t: 1, u: 2, v: 2 }
    }
}

/// Compression parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct VqParams {
    /// Codewords K.
    pub codebook: usize,
    /// Tile shape.
    pub tile: TileShape,
    /// Training tiles drawn (deterministically from `seed`); more are drawn,
    /// up to [`MAX_TRAIN_GROWTH`] times as many, where the draw holds fewer
    /// than `codebook` distinct tiles.
    pub train: usize,
    /// Seed of the training draw.
    pub seed: u64,
    /// Most Lloyd iterations.
    pub iterations: u64,
    /// Stop when codewords move less than this (RMS per coordinate, in the
    /// training space).
    pub tolerance: f32,
    /// Keep what depth-corrected views need: the geometry proxy where the
    /// light field has one (then no per-sample depth is stored), else the
    /// per-sample depth and surfaces. Without it the file is smaller and
    /// views fall back to quadrilinear.
    pub keep_depth: bool,
}

impl Default for VqParams {
    fn default() -> Self {
        VqParams {
            codebook: 1024,
            tile: TileShape::default(),
            train: DEFAULT_TRAIN,
            seed: 0,
            iterations: 20,
            tolerance: 1e-4,
            keep_depth: true,
        }
    }
}

/// What compression measured: the distortion and timings the file records
/// ([`Quality`]) and the sizes of the encoded file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompressStats {
    /// Distortion and timings, as recorded in the file.
    pub quality: Quality,
    /// Tiles encoded, all slabs.
    pub tiles: u64,
    /// Bytes of the compressed file (all sections and the header).
    pub file_bytes: u64,
    /// The radiance as raw 24-bit RGB, bytes.
    pub raw_rgb24_bytes: u64,
    /// `raw_rgb24_bytes / file_bytes`.
    pub ratio_rgb24: f64,
    /// Per slab (in slab order): raw 24-bit RGB bytes over the slab's
    /// compressed index and depth bytes.
    pub slab_ratios: Vec<f64>,
    /// Bytes of the entropy-coded depth and surfaces, all slabs.
    pub depth_bytes: u64,
    /// Bytes of the compressed geometry proxy.
    pub proxy_bytes: u64,
}

/// The result of [`compress`]: the compressed light field, what compression
/// measured, and the file bytes (encoded once; write them with
/// [`Encoded::save`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Compressed {
    /// The compressed light field.
    pub field: CompressedLightField,
    /// Measurements.
    pub stats: CompressStats,
    /// The `.lfz` file, ready to write.
    pub encoded: Encoded,
}

/// The training space of a codebook: how radiance is mapped, per
/// channel, into [0, 1) before k-means and the nearest-codeword search,
/// recorded in the `.lfz` header as `transform` (docs/FORMAT.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Transform {
    /// y = x/(1+x): highlights compressed (the light is 17 times brighter
    /// than the walls), so that the codebook is not spent on the light.
    /// What files written before the cube root was chosen hold.
    Reinhard,
    /// y = (x/(1+x))^(1/3): as [`Transform::Reinhard`], with the dark
    /// levels spread apart as a display's sRGB curve spreads them, so that
    /// squared distances weigh errors about as a viewer sees them. The
    /// default: on the quick-start light field it gains 0.6–0.9 dB of view
    /// PSNR at the same rate (docs/DECISIONS.md).
    #[default]
    ReinhardCubeRoot,
}

impl Transform {
    /// Every transform a reader knows.
    pub const ALL: [Transform; 2] = [Transform::Reinhard, Transform::ReinhardCubeRoot];

    /// Its name in the header.
    pub fn name(self) -> &'static str {
        match self {
            Transform::Reinhard => "x/(1+x)",
            Transform::ReinhardCubeRoot => "(x/(1+x))^(1/3)",
        }
    }

    /// The transform named `name` in a header.
    pub fn parse(name: &str) -> Option<Transform> {
        Transform::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Radiance `x` (negative taken as 0) in the training space.
    #[inline]
    pub fn encode(self, x: f32) -> f32 {
        let y = x.max(0.0) / (1.0 + x.max(0.0));
        match self {
            Transform::Reinhard => y,
            Transform::ReinhardCubeRoot => y.cbrt(),
        }
    }

    /// The radiance of training-space value `y` (the inverse of
    /// [`Transform::encode`]).
    #[inline]
    pub fn decode(self, y: f32) -> f32 {
        let y = match self {
            Transform::Reinhard => y,
            Transform::ReinhardCubeRoot => y * y * y,
        }
        .clamp(0.0, 1.0 - 1e-7);
        y / (1.0 - y)
    }
}

/// Default training tiles of [`VqParams::train`]: twice the 65 536 that
/// were the default with larger tiles, since a 4-sample tile repeats more
/// often (the draw holds fewer distinct tiles); on the quick-start light
/// field 0.1–0.2 dB of view PSNR for 6 s more compression.
pub const DEFAULT_TRAIN: usize = 131_072;

/// Tiles of one slab: counts along each axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TileGrid {
    /// Shape of a tile.
    pub shape: TileShape,
    /// Tiles along s, t, u, v.
    pub counts: [u32; 4],
    /// st resolution (columns, rows).
    pub m: glam::UVec2,
    /// uv resolution (columns, rows).
    pub n: glam::UVec2,
}

impl TileGrid {
    /// The tiling of a slab of `m` st and `n` uv samples (columns, rows).
    pub fn new(shape: TileShape, m: glam::UVec2, n: glam::UVec2) -> TileGrid {
        TileGrid {
            shape,
            counts: [
                m.x.div_ceil(shape.s),
                m.y.div_ceil(shape.t),
                n.x.div_ceil(shape.u),
                n.y.div_ceil(shape.v),
            ],
            m,
            n,
        }
    }

    /// Number of tiles.
    pub fn len(&self) -> usize {
        self.counts.iter().map(|&c| c as usize).product()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether the tiles cover the grid exactly (no padding).
    pub fn divides(&self) -> bool {
        self.m.x % self.shape.s == 0
            && self.m.y % self.shape.t == 0
            && self.n.x % self.shape.u == 0
            && self.n.y % self.shape.v == 0
    }

    /// The tile holding sample (i, j, k, l), and the sample's place in it.
    #[inline(always)]
    pub fn locate(&self, i: u32, j: u32, k: u32, l: u32) -> (usize, usize) {
        let sh = &self.shape;
        let (ti, tj, tk, tl) = (i / sh.s, j / sh.t, k / sh.u, l / sh.v);
        let tile = ((tj * self.counts[0] + ti) as usize * self.counts[3] as usize + tl as usize)
            * self.counts[2] as usize
            + tk as usize;
        let (di, dj, dk, dl) = (i - ti * sh.s, j - tj * sh.t, k - tk * sh.u, l - tl * sh.v);
        let offset = (((di * sh.t + dj) * sh.u + dk) * sh.v + dl) as usize;
        (tile, offset)
    }

    /// Tile number `tile` as (ti, tj, tk, tl).
    pub fn tile_coords(&self, tile: usize) -> [u32; 4] {
        let c = self.counts.map(|x| x as usize);
        let tk = tile % c[2];
        let rest = tile / c[2];
        let tl = rest % c[3];
        let rest = rest / c[3];
        let ti = rest % c[0];
        let tj = rest / c[0];
        [ti as u32, tj as u32, tk as u32, tl as u32]
    }

    /// The samples of tile `tile`, in tile order, clamped to the grid (edge
    /// tiles repeat their last sample).
    pub fn samples_of(&self, tile: usize) -> impl Iterator<Item = (u32, u32, u32, u32)> + '_ {
        let [ti, tj, tk, tl] = self.tile_coords(tile);
        let sh = self.shape;
        (0..sh.s).flat_map(move |di| {
            (0..sh.t).flat_map(move |dj| {
                (0..sh.u).flat_map(move |dk| {
                    (0..sh.v).map(move |dl| {
                        (
                            (ti * sh.s + di).min(self.m.x - 1),
                            (tj * sh.t + dj).min(self.m.y - 1),
                            (tk * sh.u + dk).min(self.n.x - 1),
                            (tl * sh.v + dl).min(self.n.y - 1),
                        )
                    })
                })
            })
        })
    }
}

/// The training-space vector of one tile of a slab, in the default
/// [`Transform`] (what [`compress`] writes).
fn tile_vector<S: SlabSamples>(slab: &S, grid: &TileGrid, tile: usize, out: &mut Vec<f32>) {
    let t = Transform::default();
    for (i, j, k, l) in grid.samples_of(tile) {
        let c = slab.rgb_at(i, j, k, l);
        out.extend([t.encode(c.x), t.encode(c.y), t.encode(c.z)]);
    }
}

/// Checks parameters against a light field before any work.
pub fn validate(field: &LightField, p: &VqParams) -> Result<(), VqError> {
    let tiles: usize = field
        .slabs
        .iter()
        .map(|s| TileGrid::new(p.tile, s.geometry.m, s.geometry.n).len())
        .sum();
    if p.codebook < 1 || p.codebook > MAX_CODEBOOK {
        return Err(VqError::Param {
            name: "codebook",
            message: format!("{} is outside the accepted range 1..={MAX_CODEBOOK}", p.codebook),
        });
    }
    if p.codebook > tiles {
        return Err(VqError::Param {
            name: "codebook",
            message: format!(
                "{} codewords for a light field of only {tiles} tiles of {}: use at most {tiles}",
                p.codebook,
                p.tile.name()
            ),
        });
    }
    if p.train < p.codebook {
        return Err(VqError::Param {
            name: "train",
            message: format!("{} training tiles cannot train {} codewords", p.train, p.codebook),
        });
    }
    if p.iterations == 0 || p.iterations > 10_000 {
        return Err(VqError::Param {
            name: "iterations",
            message: format!("{} is outside the accepted range 1..=10000", p.iterations),
        });
    }
    if !(p.tolerance.is_finite() && p.tolerance > 0.0) {
        return Err(VqError::Param {
            name: "tolerance",
            message: format!("{} must be finite and > 0", p.tolerance),
        });
    }
    Ok(())
}

/// Quantises a slab's depth to 12 bits: d ↦ round(d / d_max · 4094), with
/// [`DEPTH_INFINITY`] for infinity; returns the codes and d_max.
fn quantise_depth(depth: &[f32]) -> (Vec<u16>, f32) {
    let dmax = depth
        .iter()
        .copied()
        .filter(|d| d.is_finite())
        .fold(0.0f32, f32::max)
        .max(1e-30);
    let codes = depth
        .iter()
        .map(|&d| {
            if d.is_finite() {
                (d.max(0.0) / dmax * DEPTH_LEVELS as f32)
                    .round()
                    .min(DEPTH_LEVELS as f32) as u16
            } else {
                DEPTH_INFINITY
            }
        })
        .collect();
    (codes, dmax)
}

/// Compresses a light field: trains the codebook on `params.train` tiles
/// drawn uniformly from all slabs (seeded), encodes every tile to its
/// nearest codeword, quantises depth to 12 bits, encodes the `.lfz` file
/// (recording `scene` as its source) and measures the result.
/// Deterministic: the same light field and parameters give the same
/// compressed light field at any thread count. `progress` sees the phases
/// `train` and `encode`.
pub fn compress(
    field: &LightField,
    params: &VqParams,
    scene: &str,
    progress: &dyn Progress,
) -> Result<Compressed, VqError> {
    validate(field, params)?;
    let grids: Vec<TileGrid> = field
        .slabs
        .iter()
        .map(|s| TileGrid::new(params.tile, s.geometry.m, s.geometry.n))
        .collect();
    let total: usize = grids.iter().map(TileGrid::len).sum();
    let dim = params.tile.dim();

    // Training draw: `train` tiles (with repetition where there are fewer).
    let t0 = Instant::now();
    let mut rng = Rng::new(params.seed, 0x7a11, 0);
    let mut train_set = Vec::with_capacity(params.train.min(total) * dim);
    let draw = params.train.min(total);
    let mut picks: Vec<usize> = if draw == total {
        (0..total).collect()
    } else {
        (0..draw)
            .map(|_| ((rng.next_u32() as u64 * total as u64) >> 32) as usize)
            .collect()
    };
    // Shuffle (Fisher–Yates) so that the distinct-tile initialisation is a
    // random choice, not the first slab's corner.
    for i in (1..picks.len()).rev() {
        let j = ((rng.next_u32() as u64 * (i as u64 + 1)) >> 32) as usize;
        picks.swap(i, j);
    }
    let locate = |global: usize| {
        let (mut s, mut t) = (0, global);
        while t >= grids[s].len() {
            t -= grids[s].len();
            s += 1;
        }
        (s, t)
    };
    let key = |v: &[f32]| {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        v.iter().for_each(|x| x.to_bits().hash(&mut h));
        h.finish()
    };
    let mut distinct = std::collections::HashSet::new();
    for &global in &picks {
        let (s, t) = locate(global);
        let start = train_set.len();
        tile_vector(&field.slabs[s], &grids[s], t, &mut train_set);
        distinct.insert(key(&train_set[start..]));
    }
    // Light fields repeat tiles (black lines, flat walls): keep drawing
    // until the set holds K distinct tiles, up to MAX_TRAIN_GROWTH times
    // the asked size or every tile.
    let limit = (params.train * MAX_TRAIN_GROWTH).min(total);
    let mut drawn = picks.len();
    while distinct.len() < params.codebook && drawn < limit {
        let global = ((rng.next_u32() as u64 * total as u64) >> 32) as usize;
        let (s, t) = locate(global);
        let start = train_set.len();
        tile_vector(&field.slabs[s], &grids[s], t, &mut train_set);
        distinct.insert(key(&train_set[start..]));
        drawn += 1;
    }
    let (codebook, tstats) = train(
        &train_set,
        dim,
        params.codebook,
        params.iterations,
        params.tolerance,
        params.seed,
        progress,
    )?;
    drop(train_set);
    let train_seconds = t0.elapsed().as_secs_f64();

    // Encoding, in parallel over chunks of tiles.
    let t1 = Instant::now();
    progress.start("encode", total as u64);
    const CHUNK: usize = 16 * SEARCH_BLOCK;
    let mut slabs_idx = Vec::with_capacity(field.slabs.len());
    for (slab, grid) in field.slabs.iter().zip(&grids) {
        let chunks: Vec<Vec<u16>> = (0..grid.len())
            .step_by(CHUNK)
            .collect::<Vec<_>>()
            .par_iter()
            .map(|&start| {
                let end = (start + CHUNK).min(grid.len());
                let mut xs = Vec::with_capacity((end - start) * dim);
                for t in start..end {
                    tile_vector(slab, grid, t, &mut xs);
                }
                let (best, _) = codebook.nearest(&xs);
                progress.advance((end - start) as u64);
                best.into_iter().map(|b| b as u16).collect()
            })
            .collect();
        slabs_idx.push(chunks.concat());
    }
    progress.finish();
    let encode_seconds = t1.elapsed().as_secs_f64();

    let decoded = CompressedLightField::decode_codebook(&codebook, Transform::default(), params.tile);
    let mut slabs = Vec::with_capacity(field.slabs.len());
    for ((slab, grid), indices) in field.slabs.iter().zip(grids).zip(slabs_idx) {
        // With a geometry proxy, depth and surfaces come from it: neither
        // is stored.
        let (depth, depth_max) = if !slab.depth.is_empty() && params.keep_depth && field.proxy.is_none() {
            quantise_depth(&slab.depth)
        } else {
            (Vec::new(), 0.0)
        };
        // Surfaces serve depth-corrected views only: kept with the depth.
        let surface = if depth.is_empty() {
            Vec::new()
        } else {
            slab.surface.clone()
        };
        slabs.push(CompressedSlab::new(
            slab.geometry,
            grid,
            indices,
            depth,
            depth_max,
            surface,
            decoded.clone(),
        ));
    }
    let mut compressed = CompressedLightField {
        params: field.params.clone(),
        bounds: field.bounds,
        tile: params.tile,
        codebook,
        transform: Transform::default(),
        slabs,
        scene: scene.to_string(),
        quality: None,
        proxy: None,
        import: field.import.clone(),
    };
    compressed.set_proxy(if params.keep_depth { field.proxy.clone() } else { None });
    // Distortion of the decoded samples, on radiance clamped to [0, 1].
    let mut se = 0.0f64;
    let mut count = 0u64;
    for (raw, vq) in field.slabs.iter().zip(&compressed.slabs) {
        let g = raw.geometry;
        let part: f64 = (0..g.m.x * g.m.y)
            .into_par_iter()
            .map(|ij| {
                let (i, j) = (ij % g.m.x, ij / g.m.x);
                let mut s = 0.0f64;
                for l in 0..g.n.y {
                    for k in 0..g.n.x {
                        let d = raw.rgb_at(i, j, k, l).clamp(glam::Vec3::ZERO, glam::Vec3::ONE)
                            - vq.rgb_at(i, j, k, l).clamp(glam::Vec3::ZERO, glam::Vec3::ONE);
                        s += d.length_squared() as f64;
                    }
                }
                s
            })
            .sum();
        se += part;
        count += 3 * g.sample_count() as u64;
    }
    let mse = se / count.max(1) as f64;
    let raw_rgb24: u64 = field.slabs.iter().map(|s| 3 * s.geometry.sample_count() as u64).sum();
    let padded = !compressed.slabs.iter().all(|s| s.grid.divides());
    // Identical samples give an infinite PSNR, which JSON cannot hold: cap it.
    let psnr_db = if mse == 0.0 {
        999.0
    } else {
        (10.0 * (1.0 / mse).log10()).min(999.0)
    };
    let quality = Quality {
        psnr_db,
        train_vectors: tstats.vectors,
        train_seconds,
        encode_seconds,
        padded,
    };
    compressed.quality = Some(quality.clone());
    let encoded = compressed.to_bytes()?;
    let file_bytes = encoded.total_bytes();
    let stats = CompressStats {
        quality,
        tiles: total as u64,
        file_bytes,
        raw_rgb24_bytes: raw_rgb24,
        ratio_rgb24: raw_rgb24 as f64 / file_bytes as f64,
        slab_ratios: compressed
            .slabs
            .iter()
            .zip(&encoded.slab_bytes)
            .map(|(s, &b)| (3 * s.geometry.sample_count()) as f64 / b.max(1) as f64)
            .collect(),
        depth_bytes: encoded.depth_bytes,
        proxy_bytes: encoded.proxy_bytes,
    };
    Ok(Compressed {
        field: compressed,
        stats,
        encoded,
    })
}

/// The radiance of training-space value `y` of `transform`, rounded to the
/// precision raw light fields keep.
#[inline]
pub(crate) fn decode_value(transform: Transform, y: f32) -> f32 {
    to_half_precision(transform.decode(y))
}
