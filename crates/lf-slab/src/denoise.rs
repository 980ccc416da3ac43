//! Denoising a light slab across its views, then within each st image
//! (docs/METHOD.md §2).
//!
//! Every diffuse surface point is seen by many st images of a slab, each
//! with its own independent path-traced estimate of the same radiance. The
//! stored depth says where each sample's line meets the surface, so the
//! samples of the neighbouring st images that see the same point are found
//! by reprojection and confirmed by their own surface: same material chain
//! (the key of [`SampleSurface`](crate::SampleSurface)), a point on the
//! sample's tangent plane, a normal that agrees. Their mean replaces the
//! sample's radiance. Weights depend on the geometry alone, never on the
//! radiance, so the filter is linear in the samples and leaves the
//! expectation of every sample unchanged wherever the radiance is
//! constant over the sample's footprint; samples whose radiance depends on
//! the direction of view (key 0) keep their own.
//!
//! What the views cannot share (a point seen by few st images, the noise
//! left after their mean) the filter within images (see [`denoise`])
//! smooths further: an edge-aware à-trous filter over each st image's uv
//! samples, on the incident light (radiance divided by the albedo), gated
//! by the same surface tests and, unlike the filter across views, by the
//! luminance, so that shadow edges stay.

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::geometry::SlabGeometry;
use crate::SlabError;

/// Default st radius of [`Denoise`] across views (chosen by measurement,
/// docs/DECISIONS.md).
pub const DEFAULT_DENOISE_RADIUS: u32 = 1;
/// Largest accepted st radius.
pub const MAX_DENOISE_RADIUS: u32 = 16;
/// Smallest cosine between the normals of two samples that may share
/// radiance (about 25°).
pub const DENOISE_NORMAL_COS: f32 = 0.9;

/// What `build-slabs` does with the path-traced samples once a slab is
/// traced ([`denoise`]): across views, then within each st image. Radius 0
/// and no `image` is
/// [`Denoise::NONE`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Denoise {
    /// Half-width of the st window of the filter across views, in st nodes
    /// (a (2·radius+1)² window); 0: no filtering across views.
    pub radius: u32,
    /// Whether each st image is then filtered on its own.
    pub image: bool,
}

impl Default for Denoise {
    fn default() -> Self {
        Denoise {
            radius: DEFAULT_DENOISE_RADIUS,
            image: true,
        }
    }
}

impl Denoise {
    /// Every sample keeps its own path-traced mean.
    pub const NONE: Denoise = Denoise {
        radius: 0,
        image: false,
    };

    /// Across views only, with st radius `radius`.
    pub const fn views(radius: u32) -> Denoise {
        Denoise { radius, image: false }
    }

    /// Whether anything is done to the samples.
    pub fn is_none(&self) -> bool {
        *self == Denoise::NONE
    }

    /// Parses the command-line and manifest form: `none`, `views`,
    /// `views:R` (`views` alone takes the default radius), `image`, or one
    /// of each joined by `+` (`views:2+image`).
    pub fn parse(s: &str) -> Result<Denoise, String> {
        let bad = || {
            format!(
                "`{s}` is not a denoise mode (expected `none`, `views[:R]`, `image` or `views[:R]+image`, with R in 1..={MAX_DENOISE_RADIUS})"
            )
        };
        if s == "none" {
            return Ok(Denoise::NONE);
        }
        let mut d = Denoise::NONE;
        for part in s.split('+') {
            match part.split_once(':') {
                _ if part == "image" && !d.image => d.image = true,
                _ if part == "views" && d.radius == 0 => d.radius = DEFAULT_DENOISE_RADIUS,
                Some(("views", r)) if d.radius == 0 => {
                    d.radius = r.parse::<u32>().map_err(|_| bad())?;
                    if !(1..=MAX_DENOISE_RADIUS).contains(&d.radius) {
                        return Err(bad());
                    }
                }
                _ => return Err(bad()),
            }
        }
        Ok(d)
    }

    /// Checks the radius (0, no filter across views, is a valid one).
    pub fn validate(&self) -> Result<(), SlabError> {
        if self.radius > MAX_DENOISE_RADIUS {
            return Err(SlabError::Param {
                name: "denoise",
                message: format!(
                    "radius {} is outside the accepted range 0..={MAX_DENOISE_RADIUS} (0: not across views)",
                    self.radius
                ),
            });
        }
        Ok(())
    }
}

impl std::fmt::Display for Denoise {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.radius, self.image) {
            (0, false) => write!(f, "none"),
            (r, false) => write!(f, "views:{r}"),
            (0, true) => write!(f, "image"),
            (r, true) => write!(f, "views:{r}+image"),
        }
    }
}

/// What [`denoise`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DenoiseStats {
    /// Samples replaced by a mean over views.
    pub filtered: u64,
    /// Samples kept as they were by the filter across views
    /// (view-dependent, or seeing nothing).
    pub kept: u64,
    /// Sum over filtered samples of the total weight of their mean (in
    /// samples: 1 is the sample alone).
    pub weight: f64,
    /// Samples filtered within their st image.
    pub image_filtered: u64,
    /// Samples looked at (every sample of the slabs denoised).
    pub samples: u64,
}

impl DenoiseStats {
    /// Adds another slab's counts.
    pub fn add(&mut self, o: &DenoiseStats) {
        self.filtered += o.filtered;
        self.kept += o.kept;
        self.weight += o.weight;
        self.image_filtered += o.image_filtered;
        self.samples += o.samples;
    }

    /// Fraction of the samples filtered across views.
    pub fn views_fraction(&self) -> f64 {
        self.filtered as f64 / self.samples.max(1) as f64
    }

    /// Fraction of the samples filtered within their st image.
    pub fn image_fraction(&self) -> f64 {
        self.image_filtered as f64 / self.samples.max(1) as f64
    }

    /// Mean number of samples that each filtered sample was averaged over.
    pub fn mean_views(&self) -> f64 {
        if self.filtered == 0 {
            0.0
        } else {
            self.weight / self.filtered as f64
        }
    }
}

/// Bytes of working memory per sample of one slab that [`denoise`]
/// needs beside the samples (surface points, normals, interior flags, the
/// packed candidates, the output).
pub const DENOISE_BYTES_PER_SAMPLE: u64 = 12 + 12 + 1 + 16 + 12;

/// A candidate of the inner loop of the filter across views: its surface point and, for
/// an interior sample, its packed surface ([`crate::pack_surface`]; 0
/// otherwise).
#[derive(Clone, Copy)]
#[repr(C, align(16))]
struct Cell {
    p: Vec3,
    id: u32,
}

/// Largest difference per octahedral coordinate between the packed normals
/// of two samples that share radiance (about [`DENOISE_NORMAL_COS`]).
const DENOISE_NORMAL_STEPS: i32 = 32;

#[inline(always)]
fn normals_near(a: u32, b: u32) -> bool {
    let d = |s: u32| (((a >> s) & 0xff) as i32 - ((b >> s) & 0xff) as i32).abs() <= DENOISE_NORMAL_STEPS;
    d(8) && d(0)
}

/// Denoises one slab as `mode` says: across views, then within each st
/// image, on surface features found once. `rgb` and `depth` are the slab's
/// samples in [`SlabGeometry::index`] order; `normal`, `key` and `albedo`
/// what each sample's line sees ([`SampleSurface`](crate::SampleSurface)).
/// Returns the new radiance (rounded to half precision, as the files keep
/// it) and what was done. `albedo` is read only with `mode.image`.
///
/// # Across views
///
/// With `mode.radius` = R > 0.
///
/// A sample is filtered, and used, only inside a surface: where its four
/// uv neighbours in its own st image see the same surface as it does (same
/// key, within τ of its tangent plane, normals within
/// [`DENOISE_NORMAL_COS`]); a sample whose uv cell may straddle an edge
/// holds a mix of two surfaces' radiance and keeps it.
///
/// For sample (i, j, k, l) with key ≠ 0 and finite depth, X is the point
/// its line meets. For every st node (i′, j′) within R (both
/// indices), the line from (i′, j′) through X meets the uv plane at a
/// continuous uv position; each of the four uv nodes around it whose own
/// surface point X′ has the same key, lies within the depth tolerance τ of
/// X's tangent plane and has a normal within about 25° of X's (compared in
/// the packed form of [`crate::pack_surface`]) contributes with its
/// bilinear weight, if it is itself inside a surface. The result is the weighted mean
/// (the sample itself contributes with weight 1). Samples with key 0 or
/// infinite depth keep their radiance.
///
/// # Within st images
///
/// With `mode.image`, after the filter across views: each st image on its
/// own, with an edge-aware 5×5 filter — one level of the à-trous wavelet
/// filter of Dammertz et al. (*Edge-Avoiding À-Trous Wavelet Transform for
/// fast Global Illumination Filtering*, HPG 2010), with the luminance weight
/// guided by a variance estimate as in spatiotemporal variance-guided
/// filtering (Schied et al., HPG 2017).
///
/// - **What is filtered:** samples inside a surface (as
///   defined above) with a key ≠ 0 and an albedo > 0: the
///   view-independent, non-emitting ones. Everything else keeps its value
///   and is not used.
/// - **Demodulated:** the filter works on radiance / albedo (the
///   incident light, which texture does not modulate) and multiplies the
///   albedo back, so that texture stays as sharp as the samples hold it.
/// - **Weights:** the 5×5 samples around the sample in its st image, with
///   the B3-spline weights (1, 4, 6, 4, 1)/16 in each direction, times 0
///   unless the other sample lies on the same surface (same key, within
///   the depth tolerance of the sample's tangent plane, normals within
///   about 25°), times about exp(−|ℓ − ℓ′| / (4σ)) of the luminances ℓ.
///   σ² estimates the noise of ℓ: the mean over the sample's same-surface
///   5×5 neighbourhood of (ℓ − the mean ℓ of the 4-neighbours)², scaled by
///   k/(k + 1) for k neighbours — a local linear change of the light
///   cancels, so clean samples keep their slopes.
/// - **Energy kept:** the luminance weight takes less from a bright
///   outlier than it gives it, which alone would darken noisy surfaces by
///   1–2 %; the filtered samples of each surface (key) in each 8×8 tile of
///   an image are scaled, per channel, so that their sum is what it was
///   before.
///
/// One level only: further levels (taps 2, 4, … cells apart) darkened
/// views by 2–8 %, because the luminance weight then sees the smooth
/// fall-off of light over a surface as an edge and favours its darker
/// side (docs/DECISIONS.md).
pub fn denoise(
    g: &SlabGeometry,
    rgb: &[[f32; 3]],
    depth: &[f32],
    normal: &[Vec3],
    key: &[u32],
    albedo: &[Vec3],
    mode: Denoise,
) -> (Vec<[f32; 3]>, DenoiseStats) {
    let f = Features::new(g, depth, normal, key);
    let (mut out, mut stats) = if mode.radius > 0 {
        across_views(g, &f, rgb, normal, key, mode.radius)
    } else {
        (rgb.to_vec(), DenoiseStats::default())
    };
    if mode.image {
        stats.image_filtered = within_images(g, &f, &mut out, key, albedo);
    }
    stats.samples = g.sample_count() as u64;
    (out, stats)
}

/// Where a slab's st and uv nodes lie, in its plane's coordinates (e1, e2).
struct Nodes {
    st_scale: Vec2,
    st_offset: Vec2,
    uv_scale: Vec2,
    uv_offset: Vec2,
}

impl Nodes {
    fn of(g: &SlabGeometry) -> Nodes {
        let (m, n) = (g.m.as_vec2(), g.n.as_vec2());
        Nodes {
            st_scale: 2.0 * g.st_half / m,
            st_offset: (Vec2::ONE / m - 1.0) * g.st_half,
            uv_scale: 2.0 * g.uv_half / n,
            uv_offset: (Vec2::ONE / n - 1.0) * g.uv_half,
        }
    }

    /// St node (i, j).
    fn st(&self, i: u32, j: u32) -> Vec2 {
        Vec2::new(i as f32, j as f32) * self.st_scale + self.st_offset
    }
}

/// What both filters know of each sample of a slab: where its line meets
/// its surface and the surface's normal (both in the slab's frame: e1, e2,
/// height above the uv plane; NaN where not filtered), and whether it lies
/// inside a surface.
struct Features {
    point: Vec<Vec3>,
    normal: Vec<Vec3>,
    interior: Vec<bool>,
    tau: f32,
}

impl Features {
    fn new(g: &SlabGeometry, depth: &[f32], normal: &[Vec3], key: &[u32]) -> Features {
        let count = g.sample_count();
        assert!(
            depth.len() == count && normal.len() == count && key.len() == count,
            "denoise: arrays do not match the slab's sample count"
        );
        let (m, n) = (g.m, g.n);
        let per_image = g.uv_count();
        let d = g.st_distance;
        let nodes = Nodes::of(g);
        let tau = g.depth_tolerance();
        let local = |v: Vec3| Vec3::new(v.dot(g.e1), v.dot(g.e2), v.dot(g.normal));
        let mut point = vec![Vec3::splat(f32::NAN); count];
        point.par_chunks_mut(per_image).enumerate().for_each(|(img, out)| {
            let st = nodes.st(img as u32 % m.x, img as u32 / m.x).extend(d);
            for l in 0..n.y {
                for k in 0..n.x {
                    let x = (l * n.x + k) as usize;
                    let s = img * per_image + x;
                    if key[s] != 0 && depth[s].is_finite() {
                        let uv = (Vec2::new(k as f32, l as f32) * nodes.uv_scale + nodes.uv_offset).extend(0.0);
                        out[x] = st + (uv - st).normalize() * depth[s];
                    }
                }
            }
        });
        let normal: Vec<Vec3> = normal.par_iter().map(|&v| local(v)).collect();
        // A sample whose uv cell may straddle an edge (a neighbour in its own
        // st image sees another material, another plane or another
        // orientation) holds a mix of two surfaces' radiance under the key of
        // one: it is neither filtered nor used, so that edges neither bleed
        // nor grow.
        let mut interior = vec![false; count];
        let f = Features {
            point,
            normal,
            interior: Vec::new(),
            tau,
        };
        interior.par_chunks_mut(per_image).enumerate().for_each(|(img, out)| {
            let base = img * per_image;
            let (nx, ny) = (n.x as usize, n.y as usize);
            for l in 0..ny {
                for k in 0..nx {
                    let x = l * nx + k;
                    let s = base + x;
                    if f.point[s].x.is_nan() {
                        continue;
                    }
                    let mut ok = true;
                    if k > 0 {
                        ok &= f.same_surface(key, s, s - 1);
                    }
                    if k + 1 < nx {
                        ok &= f.same_surface(key, s, s + 1);
                    }
                    if l > 0 {
                        ok &= f.same_surface(key, s, s - nx);
                    }
                    if l + 1 < ny {
                        ok &= f.same_surface(key, s, s + nx);
                    }
                    out[x] = ok;
                }
            }
        });
        Features { interior, ..f }
    }

    /// Whether samples `a` and `b` see the same surface: same key, b's
    /// point within τ of a's tangent plane, normals within about 25°.
    #[inline(always)]
    fn same_surface(&self, key: &[u32], a: usize, b: usize) -> bool {
        key[a] == key[b]
            && (self.point[b] - self.point[a]).dot(self.normal[a]).abs() <= self.tau
            && self.normal[b].dot(self.normal[a]) >= DENOISE_NORMAL_COS
    }
}

/// Smallest albedo (in its largest channel) that the filter within images
/// divides by; darker samples keep their own value.
const MIN_ALBEDO: f32 = 1e-3;

/// The B3-spline taps of the à-trous filter.
const ATROUS: [f32; 5] = [1.0 / 16.0, 1.0 / 4.0, 3.0 / 8.0, 1.0 / 4.0, 1.0 / 16.0];

/// The luminance edge weight's fall-off with x = |Δℓ|/(σ_l σ): the
/// reciprocal of the cubic Taylor polynomial of eˣ, which is e^−x to
/// within 2 % for x < 0.5 and falls off as 6/x³ beyond, for a fraction of
/// the cost of `exp`.
#[inline(always)]
fn falloff(x: f32) -> f32 {
    1.0 / (1.0 + x * (1.0 + x * (0.5 + x * (1.0 / 6.0))))
}

/// Side, in uv cells, of the tiles of an st image within which
/// the filter within images keeps each surface's energy.
const ENERGY_TILE: usize = 8;

/// σ multiplier of the luminance edge weight (SVGF's σ_l).
const SIGMA_LUMINANCE: f32 = 4.0;

/// One st image as [`within_images`] filters it.
struct Image<'a> {
    f: &'a Features,
    key: &'a [u32],
    /// Which samples of the image are filtered and used.
    valid: &'a [bool],
    /// Index of the image's first sample in the slab.
    base: usize,
    nx: i32,
    ny: i32,
}

impl Image<'_> {
    /// Calls `visit` with each of the 5×5 samples around sample `x` (of
    /// the image) that it may use, and its B3 weight;
    /// returns which they were (bit 5·row + column of the 5×5 window), for
    /// [`Image::taps_again`].
    #[inline(always)]
    fn taps(&self, x: usize, visit: &mut impl FnMut(usize, f32)) -> u32 {
        let (nx, ny, base, f, key) = (self.nx, self.ny, self.base, self.f, self.key);
        let (k, l) = ((x % nx as usize) as i32, (x / nx as usize) as i32);
        let mut mask = 0;
        for (dl, hl) in ATROUS.iter().enumerate() {
            let lq = l + dl as i32 - 2;
            if lq < 0 || lq >= ny {
                continue;
            }
            for (dk, hk) in ATROUS.iter().enumerate() {
                let kq = k + dk as i32 - 2;
                if kq < 0 || kq >= nx {
                    continue;
                }
                let q = (lq * nx + kq) as usize;
                if self.valid[q] && f.same_surface(key, base + x, base + q) {
                    visit(q, hl * hk);
                    mask |= 1 << (dl * 5 + dk);
                }
            }
        }
        mask
    }

    /// [`Image::taps`] again, for the taps in `mask` that it
    /// returned, without the surface tests.
    #[inline(always)]
    fn taps_again(&self, x: usize, mut mask: u32, visit: &mut impl FnMut(usize, f32)) {
        let (k, l) = ((x % self.nx as usize) as i32, (x / self.nx as usize) as i32);
        while mask != 0 {
            let bit = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            let (dl, dk) = (bit / 5, bit % 5);
            let q = ((l + dl as i32 - 2) * self.nx + k + dk as i32 - 2) as usize;
            visit(q, ATROUS[dl] * ATROUS[dk]);
        }
    }
}

/// The filter within st images on the slab's features; filters `rgb` in
/// place and returns the number of samples filtered.
fn within_images(g: &SlabGeometry, f: &Features, rgb: &mut [[f32; 3]], key: &[u32], albedo: &[Vec3]) -> u64 {
    let per_image = g.uv_count();
    assert!(
        rgb.len() == g.sample_count() && albedo.len() == g.sample_count(),
        "denoise: arrays do not match the slab's sample count"
    );
    let (nx, ny) = (g.n.x as i32, g.n.y as i32);
    rgb.par_chunks_mut(per_image)
        .enumerate()
        .map(|(img, rgb)| {
            let base = img * per_image;
            let ok = |x: usize| {
                let s = base + x;
                f.interior[s] && key[s] != 0 && albedo[s].max_element() > MIN_ALBEDO
            };
            let valid: Vec<bool> = (0..per_image).map(ok).collect();
            if !valid.iter().any(|&v| v) {
                return 0;
            }
            // The incident light and its luminance.
            let c: Vec<Vec3> = (0..per_image)
                .map(|x| {
                    if valid[x] {
                        Vec3::from_array(rgb[x]) / albedo[base + x].max(Vec3::splat(1e-6))
                    } else {
                        Vec3::ZERO
                    }
                })
                .collect();
            let l: Vec<f32> = c.iter().map(|&v| lf_core::luminance(v)).collect();
            let image = Image {
                f,
                key,
                valid: &valid,
                base,
                nx,
                ny,
            };
            // The noise of each sample's luminance, freed of the light's
            // slope: its difference from the mean of its same-surface
            // 4-neighbours, squared and scaled to a variance (a sample less
            // the mean of k others of the same variance σ² has variance
            // σ²(1 + 1/k)). A linear change of the light cancels, so where
            // the samples are clean the light's slopes stop the filter as
            // edges do, instead of being blurred.
            let noise: Vec<f32> = (0..per_image)
                .map(|x| {
                    if !valid[x] {
                        return f32::NAN;
                    }
                    let (k, row) = ((x % nx as usize) as i32, (x / nx as usize) as i32);
                    let (mut sum, mut n) = (0.0f32, 0.0f32);
                    for (dk, dl) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
                        let (kq, lq) = (k + dk, row + dl);
                        if kq < 0 || lq < 0 || kq >= nx || lq >= ny {
                            continue;
                        }
                        let q = (lq * nx + kq) as usize;
                        if valid[q] && f.same_surface(key, base + x, base + q) {
                            sum += l[q];
                            n += 1.0;
                        }
                    }
                    if n == 0.0 {
                        return f32::NAN;
                    }
                    let r = l[x] - sum / n;
                    r * r / (1.0 + 1.0 / n)
                })
                .collect();
            // The filtered samples, and per tile of the image and surface
            // (key) in it the sums of their radiance before and after.
            let mut filtered: Vec<(usize, Vec3)> = Vec::new();
            let tiles_x = (nx as usize).div_ceil(ENERGY_TILE);
            let tile_of = |x: usize| (x % nx as usize) / ENERGY_TILE + (x / nx as usize) / ENERGY_TILE * tiles_x;
            let mut sums: Vec<Vec<(u32, Vec3, Vec3)>> = vec![Vec::new(); tiles_x * (ny as usize).div_ceil(ENERGY_TILE)];
            for x in 0..per_image {
                if !valid[x] {
                    continue;
                }
                // The noise variance, the mean over the same-surface 5×5
                // neighbourhood, and which neighbours those are.
                let (mut var, mut n) = (0.0f32, 0.0f32);
                let near = image.taps(x, &mut |q, _| {
                    if !noise[q].is_nan() {
                        var += noise[q];
                        n += 1.0;
                    }
                });
                if near.count_ones() < 2 {
                    continue;
                }
                let sigma = SIGMA_LUMINANCE * (var / n.max(1.0)).sqrt() + 1e-10;
                let (mut sum, mut wsum) = (Vec3::ZERO, 0.0f32);
                image.taps_again(x, near, &mut |q, h| {
                    let w = h * falloff((l[q] - l[x]).abs() / sigma);
                    sum += w * c[q];
                    wsum += w;
                });
                let v = sum / wsum * albedo[base + x];
                let (k, sums) = (key[base + x], &mut sums[tile_of(x)]);
                let at = match sums.iter().position(|e| e.0 == k) {
                    Some(at) => at,
                    None => {
                        sums.push((k, Vec3::ZERO, Vec3::ZERO));
                        sums.len() - 1
                    }
                };
                sums[at].1 += Vec3::from_array(rgb[x]);
                sums[at].2 += v;
                filtered.push((x, v));
            }
            // The luminance weight lets a bright outlier keep less of its
            // light than its neighbours take from it: alone, the filter
            // moves light towards the dark. Each surface of each tile gets
            // back, per channel, the light its samples held before.
            for &(x, v) in &filtered {
                let (_, before, after) = sums[tile_of(x)]
                    .iter()
                    .find(|e| e.0 == key[base + x])
                    .expect("summed above");
                let scale = Vec3::select(
                    after.cmpgt(Vec3::ZERO),
                    *before / after.max(Vec3::splat(f32::MIN_POSITIVE)),
                    Vec3::ONE,
                );
                rgb[x] = (v * scale).to_array().map(crate::io::to_half_precision);
            }
            filtered.len() as u64
        })
        .sum()
}

/// The filter across views on the slab's features.
fn across_views(
    g: &SlabGeometry,
    f: &Features,
    rgb: &[[f32; 3]],
    normal_world: &[Vec3],
    key: &[u32],
    radius: u32,
) -> (Vec<[f32; 3]>, DenoiseStats) {
    let count = g.sample_count();
    assert!(
        rgb.len() == count,
        "denoise: arrays do not match the slab's sample count"
    );
    let (m, n) = (g.m, g.n);
    let per_image = g.uv_count();
    let d = g.st_distance;
    let nodes = Nodes::of(g);
    let (uv_offset, inv_uv_scale) = (nodes.uv_offset, Vec2::ONE / nodes.uv_scale);
    let tau = f.tau;
    let normal = &f.normal;
    // What the inner loop reads of a candidate, in one 16-byte record: its
    // surface point, and its key where it is an interior sample (else 0).
    let cells: Vec<Cell> = (0..count)
        .into_par_iter()
        .map(|s| Cell {
            p: f.point[s],
            id: if f.interior[s] {
                crate::pack_surface(key[s], normal_world[s])
            } else {
                0
            },
        })
        .collect();
    let mut out = vec![[0.0f32; 3]; count];
    let stats: Vec<DenoiseStats> = out
        .par_chunks_mut(per_image)
        .enumerate()
        .map(|(img, out)| {
            let (i, j) = (img as u32 % m.x, img as u32 / m.x);
            let mut stats = DenoiseStats::default();
            let (i0, i1) = (i.saturating_sub(radius), (i + radius).min(m.x - 1));
            let (j0, j1) = (j.saturating_sub(radius), (j + radius).min(m.y - 1));
            let base_s = img * per_image;
            let own = &cells[base_s..base_s + per_image];
            // Per sample: the factor D/(D − z) of its reprojection (0 where
            // it is not filtered), and its running sum and weight.
            let scale: Vec<f32> = own
                .iter()
                .map(|c| {
                    let den = d - c.p.z;
                    if c.id == 0 || den.abs() < 1e-9 {
                        0.0
                    } else {
                        d / den
                    }
                })
                .collect();
            let mut acc = vec![(Vec3::ZERO, 0.0f32); per_image];
            // Neighbour images in the outer loop: the two images in use
            // stay in cache.
            for jj in j0..=j1 {
                for ii in i0..=i1 {
                    let st = nodes.st(ii, jj);
                    let base = (jj as usize * m.x as usize + ii as usize) * per_image;
                    let theirs = &cells[base..base + per_image];
                    for (x, cell) in own.iter().enumerate() {
                        let f = scale[x];
                        if f == 0.0 {
                            continue;
                        }
                        let Cell { p, id } = *cell;
                        let uv = (st + (p.truncate() - st) * f - uv_offset) * inv_uv_scale;
                        if !(uv.x > -1.0 && uv.y > -1.0 && uv.x < n.x as f32 && uv.y < n.y as f32) {
                            continue;
                        }
                        let (k0, l0) = (uv.x.floor() as i64, uv.y.floor() as i64);
                        let (fu, fv) = (uv.x - k0 as f32, uv.y - l0 as f32);
                        let nrm = normal[base_s + x];
                        let (sum, wsum) = &mut acc[x];
                        for (dk, dl, w) in [
                            (0, 0, (1.0 - fu) * (1.0 - fv)),
                            (1, 0, fu * (1.0 - fv)),
                            (0, 1, (1.0 - fu) * fv),
                            (1, 1, fu * fv),
                        ] {
                            let (kq, lq) = (k0 + dk, l0 + dl);
                            if w <= 0.0 || kq < 0 || lq < 0 || kq >= n.x as i64 || lq >= n.y as i64 {
                                continue;
                            }
                            let q = (lq as usize) * n.x as usize + kq as usize;
                            let c = theirs[q];
                            // Interior, same key, a normal that agrees (so
                            // never the other side of a one-quad wall), on
                            // the tangent plane.
                            if c.id == 0
                                || c.id >> 16 != id >> 16
                                || !normals_near(c.id, id)
                                || (c.p - p).dot(nrm).abs() > tau
                            {
                                continue;
                            }
                            *sum += w * Vec3::from_array(rgb[base + q]);
                            *wsum += w;
                        }
                    }
                }
            }
            for (x, out) in out.iter_mut().enumerate() {
                let (sum, wsum) = acc[x];
                if wsum > 0.0 {
                    *out = (sum / wsum).to_array().map(crate::io::to_half_precision);
                    stats.filtered += 1;
                    stats.weight += wsum as f64;
                } else {
                    *out = rgb[base_s + x];
                    stats.kept += 1;
                }
            }
            stats
        })
        .collect();
    let mut total = DenoiseStats::default();
    for s in &stats {
        total.add(s);
    }
    (out, total)
}
