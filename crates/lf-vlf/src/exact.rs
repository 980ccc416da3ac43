//! Exact-visibility views (docs/METHOD.md §3.4): each camera ray is traced
//! against the scene the field was solved from, and the radiance leaving
//! the exact hit point is reconstructed from the T-intersections of the
//! same object around it. The discretisation of the ray space then no
//! longer decides where edges lie, only how finely shading varies.

use glam::{Vec2, Vec3};
use half::f16;
use lf_core::{disc_pattern, Ray, Rgb};
use lf_scene::{Bsdf, Hit, Scene, Surface};

use crate::field::VirtualLightField;

/// Settings of the exact-visibility view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExactOptions {
    /// Final-gather rays per diffuse hit (0: none). With K > 0 the radiance
    /// leaving a diffuse hit is `Ke + Kd · (mean of the radiance arriving
    /// along K cosine-distributed directions)`, each direction traced to its
    /// own exact hit and shaded there from the field.
    pub gather: u32,
    /// Most mirror bounces traced exactly; a deeper reflection reads the
    /// field's interpolated lookup along the reflected ray.
    pub mirror_depth: u32,
    /// Radius, in grid cells, of the tent filter over the rays around a hit
    /// that shade it (1: bilinear over the four nearest rays).
    pub radius: u32,
}

impl Default for ExactOptions {
    fn default() -> Self {
        ExactOptions {
            gather: 0,
            mirror_depth: 8,
            radius: DEFAULT_SMOOTH,
        }
    }
}

/// Largest angle between the normal at a hit and the triangle normal of a
/// T-intersection that may shade it: wider than the faceting of a smooth
/// mesh at the resolutions used, narrower than the corner of a box.
pub const SAME_SURFACE_DEG: f32 = 30.0;

/// The default [`ExactOptions::radius`], chosen by measurement
/// (docs/DECISIONS.md).
pub const DEFAULT_SMOOTH: u32 = 4;

/// Largest accepted [`ExactOptions::radius`].
pub const MAX_SMOOTH: u32 = 16;

/// Largest accepted [`ExactOptions::gather`].
pub const MAX_GATHER: u32 = 4096;
/// Largest accepted [`ExactOptions::mirror_depth`].
pub const MAX_MIRROR_DEPTH: u32 = 64;

/// A hash of a ray's bits, to rotate the gather pattern per pixel: the
/// pattern is deterministic for a ray, and neighbouring pixels do not share
/// its structure.
fn ray_hash(ray: &Ray) -> u32 {
    let mut h: u32 = 0x811c_9dc5;
    for v in ray.origin.to_array().into_iter().chain(ray.dir.to_array()) {
        h ^= v.to_bits();
        h = h.wrapping_mul(0x0100_0193);
        h ^= h >> 15;
    }
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^ (h >> 12)
}

/// The outgoing radiance of the field's diffuse surfaces, resampled once
/// onto a lattice over every triangle ([`VirtualLightField::surface_radiance`]
/// with the tent filter at each lattice point), so that a view reads it
/// with one barycentric interpolation per hit. Lattice spacing: one grid
/// cell of the ray space.
#[derive(Debug, Clone)]
pub(crate) struct SurfaceCache {
    /// Per triangle (in the scene's order): its first lattice point and its
    /// subdivision N (points (i, j), i + j ≤ N, at barycentrics (i/N, j/N)).
    start: Vec<u32>,
    res: Vec<u32>,
    /// Per lattice point: radiance; NaN where no T-intersection was near.
    rgb: Vec<Rgb>,
}

/// Lattice points of a triangle subdivided N times.
fn lattice_points(n: u32) -> u32 {
    (n + 1) * (n + 2) / 2
}

/// The index of lattice point (i, j) within its triangle.
#[inline]
fn lattice_index(n: u32, i: u32, j: u32) -> u32 {
    j * (n + 1) - j * j.saturating_sub(1) / 2 + i
}

/// Deepest glass split (reflection and refraction both traced) in exact
/// views: 2⁶ rays at most per camera ray.
pub const MAX_GLASS_SPLITS: u32 = 6;

/// The diffuse reflectance the field uses for material `m` (of triangle
/// `t`) at barycentrics `bary`: its texture read there, scaled as
/// [`crate::solve::material_parts`] scales the plain `Kd`.
fn diffuse_at(scene: &Scene, t: u32, m: &lf_scene::Material, bary: Vec2) -> Rgb {
    let kd = crate::solve::material_parts(m).0;
    if m.map_kd.is_none() || m.kd == Rgb::ZERO {
        return kd;
    }
    m.kd_at(scene.uv_at(t, bary)) * kd / m.kd.max(Rgb::splat(1e-30))
}

/// The barycentrics of a hit (recomputed where the scene keeps none).
fn hit_bary(scene: &Scene, hit: &Hit) -> Vec2 {
    if scene.uvs().is_some() || scene.normals().is_some() {
        hit.bary
    } else {
        scene.triangles()[hit.triangle as usize].barycentric(hit.point)
    }
}

/// Largest subdivision of one triangle in the surface cache.
const MAX_LATTICE: u32 = 1024;

impl SurfaceCache {
    /// Bytes the cache takes.
    pub(crate) fn bytes(&self) -> u64 {
        (self.start.len() * 8 + self.rgb.len() * 12) as u64
    }

    /// Each triangle's first lattice point and subdivision at spacing `h`
    /// (unit ball), and the total point count; triangles that neither
    /// reflect diffusely nor emit (pure mirrors, black) get none.
    fn layout(vlf: &VirtualLightField, scene: &Scene, h: f32) -> (Vec<u32>, Vec<u32>, u64) {
        let mats = scene.materials();
        let mut start = Vec::with_capacity(scene.triangles().len());
        let mut res = Vec::with_capacity(scene.triangles().len());
        let mut total = 0u64;
        for (t, c) in scene.triangles().iter().zip(scene.corners()) {
            let m = &mats[t.material as usize];
            let n = if crate::solve::material_parts(m).0 == Rgb::ZERO && m.ke == Rgb::ZERO {
                0
            } else {
                let p = c.map(|v| vlf.norm.apply(v));
                let longest = (p[1] - p[0])
                    .length()
                    .max((p[2] - p[1]).length())
                    .max((p[0] - p[2]).length());
                ((longest / h).ceil() as u32).clamp(1, MAX_LATTICE)
            };
            start.push(total.min(u32::MAX as u64) as u32);
            res.push(n);
            total += if n == 0 { 0 } else { lattice_points(n) as u64 };
        }
        (start, res, total)
    }

    /// Resamples the diffuse radiance of `vlf` onto the triangles of `scene`.
    pub(crate) fn build(vlf: &VirtualLightField, scene: &Scene) -> SurfaceCache {
        use rayon::prelude::*;
        // One lattice point per grid cell; coarser where that would take
        // more than one point per eight T-intersections (long slivers at a
        // fine grid), so that the cache stays small beside the field.
        let budget = (vlf.t.len() as u64 / 8).max(1 << 20);
        let mut h = 2.0 / vlf.space.n() as f32;
        let (start, res) = loop {
            let (start, res, total) = Self::layout(vlf, scene, h);
            if total <= budget || h > 4.0 {
                break (start, res);
            }
            h *= 1.5;
        };
        let total = res
            .iter()
            .map(|&n| if n == 0 { 0 } else { lattice_points(n) as usize })
            .sum::<usize>();
        let objects = scene.triangle_objects();
        let tris = scene.triangles();
        let corners = scene.corners();
        let mats = scene.materials();
        let mut rgb = vec![Rgb::ZERO; total];
        // Triangles in parallel; each fills its own span.
        let mut spans: Vec<(usize, &mut [Rgb])> = Vec::with_capacity(tris.len());
        let mut rest: &mut [Rgb] = &mut rgb;
        for (k, &n) in res.iter().enumerate() {
            let len = if n == 0 { 0 } else { lattice_points(n) as usize };
            let (a, b) = rest.split_at_mut(len);
            spans.push((k, a));
            rest = b;
        }
        spans.into_par_iter().for_each(|(k, out)| {
            let n = res[k];
            if n == 0 {
                return;
            }
            let p = corners[k].map(|v| vlf.norm.apply(v));
            let nrm = tris[k].normal;
            let m = &mats[tris[k].material as usize];
            for j in 0..=n {
                for i in 0..=(n - j) {
                    let (b1, b2) = (i as f32 / n as f32, j as f32 / n as f32);
                    let x = p[0] + b1 * (p[1] - p[0]) + b2 * (p[2] - p[0]);
                    let mut c = vlf.surface_radiance(x, nrm, true, objects[k], nrm).unwrap_or(Rgb::NAN);
                    if m.map_kd.is_some() {
                        // Textured: keep what reaches the point, (L − Ke)/Kd,
                        // for the lookup to multiply by the texture at the
                        // exact hit (so the texture stays sharp). Kd is the
                        // texture as the filter over elements saw it: its
                        // tent average over the filter's reach.
                        let half = vlf.exact.radius.max(1) as f32 * 2.0 / (vlf.space.n() as f32 * vlf.norm.scale);
                        let p_scene = vlf.norm.invert(x);
                        let scale = crate::solve::material_parts(m).0 / m.kd.max(Rgb::splat(1e-30));
                        let kd = crate::solve::mean_kd(scene, k as u32, m, p_scene, half, true) * scale;
                        c = if kd.min_element() > 0.0 {
                            (c - m.ke).max(Rgb::ZERO) / kd
                        } else {
                            Rgb::NAN
                        };
                    }
                    out[lattice_index(n, i, j) as usize] = c;
                }
            }
        });
        SurfaceCache { start, res, rgb }
    }

    /// The cached radiance at barycentrics (b1, b2) of triangle `t`,
    /// interpolated over the valid corners of its lattice cell; `None` where
    /// the triangle has no lattice or none of the corners is valid.
    #[inline]
    pub(crate) fn lookup(&self, t: usize, b1: f32, b2: f32) -> Option<Rgb> {
        let n = self.res[t];
        if n == 0 {
            return None;
        }
        let nf = n as f32;
        let (a, b) = ((b1 * nf).clamp(0.0, nf), (b2 * nf).clamp(0.0, nf));
        let (i, j) = ((a as u32).min(n - 1), (b as u32).min(n - 1));
        let (fa, fb) = (a - i as f32, b - j as f32);
        let corners = if fa + fb <= 1.0 || i + j + 2 > n {
            [(i, j, 1.0 - fa - fb), (i + 1, j, fa), (i, j + 1, fb)]
        } else {
            [
                (i + 1, j + 1, fa + fb - 1.0),
                (i, j + 1, 1.0 - fa),
                (i + 1, j, 1.0 - fb),
            ]
        };
        let base = self.start[t] as usize;
        let mut sum = Rgb::ZERO;
        let mut wsum = 0.0;
        for (ci, cj, w) in corners {
            if ci + cj > n {
                continue;
            }
            let c = self.rgb[base + lattice_index(n, ci, cj) as usize];
            let w = w.max(0.0) + 1e-6;
            if c.is_finite() {
                sum += w * c;
                wsum += w;
            }
        }
        (wsum > 0.0).then(|| sum / wsum)
    }
}

impl VirtualLightField {
    /// The radiance leaving the surface point `x` (unit ball) of `object`,
    /// whose normal is `normal`, along the T-intersections of the rays
    /// around the line through `x` along `axis`: bilinearly over the (up to
    /// four) discrete directions around `axis` and, in each subfield, with a
    /// tent of radius [`ExactOptions::radius`] grid cells around the line
    /// (the four nearest rays at radius 1). Each ray contributes its
    /// T-intersection nearest to `x` (within two cells) that lies on the
    /// same object, on a triangle whose normal is within
    /// [`SAME_SURFACE_DEG`] of `normal`, with its normal side the one asked
    /// (along `axis`, `normal_along_axis`, or against it), and that light
    /// has reached (radiance not exactly zero). `None` where no such
    /// T-intersection exists nearby.
    pub(crate) fn surface_radiance(
        &self,
        x: Vec3,
        axis: Vec3,
        normal_along_axis: bool,
        object: u32,
        normal: Vec3,
    ) -> Option<Rgb> {
        let object = object & 0xffff;
        let cos_same = SAME_SURFACE_DEG.to_radians().cos();
        let space = &self.space;
        let n = space.n() as i64;
        let reach = 2.0 / n as f32;
        let mut sum = Rgb::ZERO;
        let mut wsum = 0.0f32;
        for (d, wd) in space.directions().neighbours(axis) {
            if wd <= 0.0 {
                continue;
            }
            let Some((g, t_eye, right)) = space.in_subfield(d, x, axis) else {
                continue;
            };
            // The side of the wanted T-intersections, as the sign of t.
            let positive = right == normal_along_axis;
            let r = self.exact.radius.max(1) as i64;
            let rf = r as f32;
            let (x0, y0) = (g.x.floor() as i64, g.y.floor() as i64);
            for (i, j) in (y0 - r + 1..=y0 + r).flat_map(|j| (x0 - r + 1..=x0 + r).map(move |i| (i, j))) {
                let w =
                    (1.0 - (i as f32 - g.x).abs() / rf).max(0.0) * (1.0 - (j as f32 - g.y).abs() / rf).max(0.0) * wd;
                if w <= 0.0 || i < 0 || j < 0 || i >= n || j >= n {
                    continue;
                }
                let id = (d * n as usize + j as usize) * n as usize + i as usize;
                let (a, b) = (self.offsets[id] as usize, self.offsets[id + 1] as usize);
                let mut best: Option<(usize, f32)> = None;
                for k in a..b {
                    let t = self.t[k];
                    let surface = self.surface[k];
                    // Radiance exactly zero: light never reached it (the
                    // floor under a box, the inside of a closed object);
                    // blended in, it would darken the visible surface
                    // around the contact.
                    if t.is_sign_positive() != positive
                        || surface >> 16 != object
                        || self.radiance[k] == [f16::ZERO; 3]
                        || lf_core::oct_decode(surface as u16).dot(normal) < cos_same
                    {
                        continue;
                    }
                    let dist = (t.abs() - t_eye).abs();
                    if dist <= reach && best.is_none_or(|(_, d)| dist < d) {
                        best = Some((k, dist));
                    }
                }
                if let Some((k, _)) = best {
                    sum += w * self.rgb(k);
                    wsum += w;
                }
            }
        }
        (wsum > 0.0).then(|| sum / wsum)
    }

    /// The radiance of an exact-visibility view along `ray` (scene units),
    /// with the distance to the hit; `None` where the ray leaves the scene.
    pub(crate) fn exact_radiance(&self, scene: &Scene, ray: &Ray) -> Option<(Rgb, f32)> {
        let hit = scene.intersect(ray, f32::INFINITY)?;
        Some((self.shade(scene, ray, &hit, 0, self.exact.gather), hit.t))
    }

    /// The radiance leaving glass at `hit` back along `ray`: the reflected
    /// and the refracted rays both traced exactly (to the mirror depth, at
    /// most [`MAX_GLASS_SPLITS`] deep), weighted by the Fresnel terms.
    fn shade_glass(&self, scene: &Scene, ray: &Ray, hit: &Hit, bounce: u32, gather: u32) -> Rgb {
        let m = scene.material_of(hit);
        let sp = scene.surface(hit);
        let bsdf = Bsdf::new(m, Rgb::ZERO, hit.normal, sp.normal, -ray.dir);
        if bounce >= self.exact.mirror_depth.min(MAX_GLASS_SPLITS) {
            // Past the depth: what the field holds straight through.
            let x = self.norm.apply(hit.point);
            return self.interpolated_radiance(x, ray.dir).map_or(Rgb::ZERO, |(l, _)| l);
        }
        let fr = bsdf.glass_reflectance();
        let eps = scene.epsilon();
        let ng = bsdf.geometric_normal();
        let follow = |u: f32, weight: f32| -> Rgb {
            if weight <= 0.0 {
                return Rgb::ZERO;
            }
            let Some(s) = bsdf.sample_delta(u) else {
                return Rgb::ZERO;
            };
            let origin = hit.point + if s.transmitted { -ng } else { ng } * eps;
            let next = Ray::new(origin, s.wi);
            match scene.intersect(&next, f32::INFINITY) {
                Some(h) => s.weight * weight * self.shade(scene, &next, &h, bounce + 1, gather),
                None => Rgb::ZERO,
            }
        };
        m.emitted(hit.normal.dot(-ray.dir)) + follow(0.0, fr) + follow(1.0 - f32::EPSILON, 1.0 - fr)
    }

    /// The radiance leaving `hit` back along `ray`.
    fn shade(&self, scene: &Scene, ray: &Ray, hit: &Hit, bounce: u32, gather: u32) -> Rgb {
        let m = scene.material_of(hit);
        if let Surface::Glass { .. } = m.surface {
            return self.shade_glass(scene, ray, hit, bounce, gather);
        }
        let nrm = hit.normal;
        if ray.dir.dot(nrm) >= 0.0 {
            // The field keeps radiance on the normal side only: the back of
            // a surface absorbs what reaches it and sends nothing.
            return Rgb::ZERO;
        }
        let object = scene.triangle_objects()[hit.triangle as usize];
        let x = self.norm.apply(hit.point);
        let eps = scene.epsilon();
        let (kd, ks, _) = crate::solve::material_parts(m);
        let textured = m.map_kd.is_some();
        let kd_here = if textured {
            diffuse_at(scene, hit.triangle, m, hit_bary(scene, hit))
        } else {
            kd
        };
        let diffuse = kd != Rgb::ZERO;
        let mirror = ks != Rgb::ZERO;
        if gather > 0 && diffuse && !mirror {
            return m.ke + kd_here * self.gather(scene, ray, hit, bounce, gather);
        }
        // The radiance of the elements around the point, on the rays along
        // the normal (the rays that define the elements, docs/METHOD.md
        // §3.3), resampled onto the triangle once.
        let cached = |this: &Self| {
            let t = hit.triangle as usize;
            let [v0, v1, v2] = scene.corners()[t];
            let (e1, e2, d) = (v1 - v0, v2 - v0, hit.point - v0);
            let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
            let (d1, d2) = (d.dot(e1), d.dot(e2));
            let det = d11 * d22 - d12 * d12;
            let (b1, b2) = ((d22 * d1 - d12 * d2) / det, (d11 * d2 - d12 * d1) / det);
            match this.surface_cache(scene).lookup(t, b1, b2) {
                Some(c) if textured => Some(m.ke + c * kd_here),
                Some(c) => Some(c),
                None => this.surface_radiance(x, nrm, true, object, nrm),
            }
        };
        if !mirror {
            return cached(self)
                .or_else(|| self.surface_radiance(x, ray.dir, false, object, nrm))
                .unwrap_or(m.ke);
        }
        // A mirror part: the reflection traced exactly.
        let r = ray.dir - 2.0 * ray.dir.dot(nrm) * nrm;
        let reflected = if bounce < self.exact.mirror_depth {
            let next = Ray::new(hit.point + eps * nrm, r);
            match scene.intersect(&next, f32::INFINITY) {
                Some(h) => self.shade(scene, &next, &h, bounce + 1, gather),
                None => Rgb::ZERO,
            }
        } else {
            self.interpolated_radiance(x, r).map_or(Rgb::ZERO, |(l, _)| l)
        };
        // A diffuse part beside it: the elements hold Kd·E/π plus Ks times
        // the radiance arriving along their own (near-normal) rays; taking
        // that radiance to be the mean incident radiance E/π, the diffuse
        // part is Kd/(Kd + Ks) of what they hold beyond the emission (an
        // approximation, exact where incident light is uniform).
        let diffuse_part = if diffuse {
            cached(self).map_or(Rgb::ZERO, |c| {
                ((c - m.ke).max(Rgb::ZERO) * kd_here / (kd_here + ks).max(Rgb::splat(1e-6))).max(Rgb::ZERO)
            })
        } else {
            Rgb::ZERO
        };
        m.ke + ks * reflected + diffuse_part
    }
    /// The mean radiance arriving at `hit` along `k` cosine-distributed
    /// directions (Malley's method over an equal-area disc pattern, rotated
    /// per ray), each traced to its exact hit and shaded there without a
    /// further gather.
    fn gather(&self, scene: &Scene, ray: &Ray, hit: &Hit, bounce: u32, k: u32) -> Rgb {
        let nrm = hit.normal;
        let (t, b) = lf_core::orthonormal_basis(nrm);
        let angle = ray_hash(ray) as f32 * (std::f32::consts::TAU / 4_294_967_296.0);
        let (s, c) = angle.sin_cos();
        let origin = hit.point + scene.epsilon() * nrm;
        let mut sum = Rgb::ZERO;
        for p in disc_pattern(k as usize) {
            let p = Vec2::new(c * p.x - s * p.y, s * p.x + c * p.y);
            let z = (1.0 - p.length_squared()).max(0.0).sqrt();
            let w = (p.x * t + p.y * b + z * nrm).normalize();
            let g = Ray::new(origin, w);
            if let Some(h) = scene.intersect(&g, f32::INFINITY) {
                sum += self.shade(scene, &g, &h, bounce, 0);
            }
        }
        sum / k.min(lf_core::MAX_DISC_POINTS as u32) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lattice numbering covers 0..points once, and a lookup at a
    /// lattice point returns that point's value; between points it is the
    /// barycentric (linear) interpolation, so a linear function is exact.
    #[test]
    fn lattice_lookups_interpolate_linearly() {
        for n in [1u32, 2, 3, 7] {
            let mut seen = vec![false; lattice_points(n) as usize];
            for j in 0..=n {
                for i in 0..=(n - j) {
                    let k = lattice_index(n, i, j) as usize;
                    assert!(!seen[k], "n {n}: ({i}, {j}) twice");
                    seen[k] = true;
                }
            }
            assert!(seen.iter().all(|&s| s), "n {n}");
            let f = |b1: f32, b2: f32| Rgb::new(1.0 + 2.0 * b1 - b2, 0.5 + b2, 3.0 - b1);
            let mut rgb = vec![Rgb::ZERO; lattice_points(n) as usize];
            for j in 0..=n {
                for i in 0..=(n - j) {
                    rgb[lattice_index(n, i, j) as usize] = f(i as f32 / n as f32, j as f32 / n as f32);
                }
            }
            let cache = SurfaceCache {
                start: vec![0],
                res: vec![n],
                rgb,
            };
            for (b1, b2) in [
                (0.0, 0.0),
                (1.0, 0.0),
                (0.0, 1.0),
                (0.3, 0.2),
                (0.61, 0.38),
                (0.1, 0.85),
                (0.5, 0.5),
                (0.2, 0.25),
            ] {
                let got = cache.lookup(0, b1, b2).unwrap();
                assert!(
                    (got - f(b1, b2)).abs().max_element() < 1e-4,
                    "n {n} at ({b1}, {b2}): {got}"
                );
            }
        }
    }
}
