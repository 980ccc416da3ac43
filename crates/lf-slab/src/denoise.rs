//! Denoising a light slab across its views (docs/METHOD.md §2).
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

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::geometry::SlabGeometry;
use crate::SlabError;

/// Default st radius of [`Denoise::Views`] (chosen by measurement,
/// docs/DECISIONS.md).
pub const DEFAULT_DENOISE_RADIUS: u32 = 2;
/// Largest accepted st radius.
pub const MAX_DENOISE_RADIUS: u32 = 16;
/// Smallest cosine between the normals of two samples that may share
/// radiance (about 25°).
pub const DENOISE_NORMAL_COS: f32 = 0.9;

/// What `build-slabs` does with the path-traced samples once a slab is
/// traced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Denoise {
    /// Keep every sample's own path-traced mean.
    None,
    /// Replace each sample whose surface looks the same from every
    /// direction by the mean of the samples of the st images within
    /// `radius` st nodes (a (2·radius+1)² window) that see the same point
    /// ([`denoise_slab`]).
    Views {
        /// Half-width of the st window, in st nodes.
        radius: u32,
    },
}

impl Default for Denoise {
    fn default() -> Self {
        Denoise::Views {
            radius: DEFAULT_DENOISE_RADIUS,
        }
    }
}

impl Denoise {
    /// Parses the command-line and manifest form: `none`, `views` (the
    /// default radius) or `views:R`.
    pub fn parse(s: &str) -> Result<Denoise, String> {
        let bad = || {
            format!("`{s}` is not a denoise mode (expected `none`, `views` or `views:R` with R in 1..={MAX_DENOISE_RADIUS})")
        };
        match s.split_once(':') {
            None if s == "none" => Ok(Denoise::None),
            None if s == "views" => Ok(Denoise::default()),
            Some(("views", r)) => match r.parse::<u32>() {
                Ok(radius) if (1..=MAX_DENOISE_RADIUS).contains(&radius) => Ok(Denoise::Views { radius }),
                _ => Err(bad()),
            },
            _ => Err(bad()),
        }
    }

    /// Checks the radius.
    pub fn validate(&self) -> Result<(), SlabError> {
        match *self {
            Denoise::Views { radius } if !(1..=MAX_DENOISE_RADIUS).contains(&radius) => Err(SlabError::Param {
                name: "denoise",
                message: format!("radius {radius} is outside the accepted range 1..={MAX_DENOISE_RADIUS}"),
            }),
            _ => Ok(()),
        }
    }
}

impl std::fmt::Display for Denoise {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Denoise::None => write!(f, "none"),
            Denoise::Views { radius } => write!(f, "views:{radius}"),
        }
    }
}

/// What [`denoise_slab`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DenoiseStats {
    /// Samples replaced by a mean over views.
    pub filtered: u64,
    /// Samples kept as they were (view-dependent, or seeing nothing).
    pub kept: u64,
    /// Sum over filtered samples of the total weight of their mean (in
    /// samples: 1 is the sample alone).
    pub weight: f64,
}

impl DenoiseStats {
    /// Adds another slab's counts.
    pub fn add(&mut self, o: &DenoiseStats) {
        self.filtered += o.filtered;
        self.kept += o.kept;
        self.weight += o.weight;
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

/// Bytes of working memory per sample of one slab that [`denoise_slab`]
/// needs beside the samples (surface points, normals, interior flags, the
/// packed candidates, the output).
pub const DENOISE_BYTES_PER_SAMPLE: u64 = 12 + 12 + 1 + 16 + 12;

/// A candidate of [`denoise_slab`]'s inner loop: its surface point and, for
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

/// Denoises one slab across views. `rgb` and `depth` are the slab's samples
/// in [`SlabGeometry::index`] order; `normal` and `key` the surface of each
/// sample's line ([`SampleSurface`](crate::SampleSurface)). Returns the new
/// radiance (rounded to half precision, as the files keep it).
///
/// A sample is filtered, and used, only inside a surface: where its four
/// uv neighbours in its own st image see the same surface as it does (same
/// key, within τ of its tangent plane, normals within
/// [`DENOISE_NORMAL_COS`]); a sample whose uv cell may straddle an edge
/// holds a mix of two surfaces' radiance and keeps it.
///
/// For sample (i, j, k, l) with key ≠ 0 and finite depth, X is the point
/// its line meets. For every st node (i′, j′) within `radius` (both
/// indices), the line from (i′, j′) through X meets the uv plane at a
/// continuous uv position; each of the four uv nodes around it whose own
/// surface point X′ has the same key, lies within the depth tolerance τ of
/// X's tangent plane and has a normal within about 25° of X's (compared in
/// the packed form of [`crate::pack_surface`]) contributes with its
/// bilinear weight, if it is itself inside a surface. The result is the weighted mean
/// (the sample itself contributes with weight 1). Samples with key 0 or
/// infinite depth keep their radiance.
pub fn denoise_slab(
    g: &SlabGeometry,
    rgb: &[[f32; 3]],
    depth: &[f32],
    normal: &[Vec3],
    key: &[u32],
    radius: u32,
) -> (Vec<[f32; 3]>, DenoiseStats) {
    let count = g.sample_count();
    assert!(
        rgb.len() == count && depth.len() == count && normal.len() == count && key.len() == count,
        "denoise_slab: arrays do not match the slab's sample count"
    );
    let (m, n) = (g.m, g.n);
    let per_image = g.uv_count();
    let d = g.st_distance;
    let st_scale = 2.0 * g.st_half / m.as_vec2();
    let st_offset = (Vec2::ONE / m.as_vec2() - 1.0) * g.st_half;
    let uv_scale = 2.0 * g.uv_half / n.as_vec2();
    let uv_offset = (Vec2::ONE / n.as_vec2() - 1.0) * g.uv_half;
    let inv_uv_scale = Vec2::ONE / uv_scale;
    let st_of = |i: u32, j: u32| Vec2::new(i as f32, j as f32) * st_scale + st_offset;
    let tau = g.depth_tolerance();
    // Surface points and normals in the slab's frame (e1, e2, height).
    let local = |v: Vec3| Vec3::new(v.dot(g.e1), v.dot(g.e2), v.dot(g.normal));
    let mut point = vec![Vec3::splat(f32::NAN); count];
    point.par_chunks_mut(per_image).enumerate().for_each(|(img, out)| {
        let st = st_of(img as u32 % m.x, img as u32 / m.x).extend(d);
        for l in 0..n.y {
            for k in 0..n.x {
                let x = (l * n.x + k) as usize;
                let s = img * per_image + x;
                if key[s] != 0 && depth[s].is_finite() {
                    let uv = (Vec2::new(k as f32, l as f32) * uv_scale + uv_offset).extend(0.0);
                    out[x] = st + (uv - st).normalize() * depth[s];
                }
            }
        }
    });
    let normal_world = normal;
    let normal: Vec<Vec3> = normal.par_iter().map(|&v| local(v)).collect();
    // A sample whose uv cell may straddle an edge (a neighbour in its own st
    // image sees another material, another plane or another orientation)
    // holds a mix of two surfaces' radiance under the key of one: it is
    // neither filtered nor used, so that edges neither bleed nor grow.
    let same_surface = |a: usize, b: usize| {
        key[a] == key[b]
            && (point[b] - point[a]).dot(normal[a]).abs() <= tau
            && normal[b].dot(normal[a]) >= DENOISE_NORMAL_COS
    };
    let mut interior = vec![false; count];
    interior.par_chunks_mut(per_image).enumerate().for_each(|(img, out)| {
        let base = img * per_image;
        let (nx, ny) = (n.x as usize, n.y as usize);
        for l in 0..ny {
            for k in 0..nx {
                let x = l * nx + k;
                let s = base + x;
                if point[s].x.is_nan() {
                    continue;
                }
                let mut ok = true;
                if k > 0 {
                    ok &= same_surface(s, s - 1);
                }
                if k + 1 < nx {
                    ok &= same_surface(s, s + 1);
                }
                if l > 0 {
                    ok &= same_surface(s, s - nx);
                }
                if l + 1 < ny {
                    ok &= same_surface(s, s + nx);
                }
                out[x] = ok;
            }
        }
    });
    // What the inner loop reads of a candidate, in one 16-byte record: its
    // surface point, and its key where it is an interior sample (else 0).
    let cells: Vec<Cell> = (0..count)
        .into_par_iter()
        .map(|s| Cell {
            p: point[s],
            id: if interior[s] {
                crate::pack_surface(key[s], normal_world[s])
            } else {
                0
            },
        })
        .collect();
    drop(point);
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
                    let st = st_of(ii, jj);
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
