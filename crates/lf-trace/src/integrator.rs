use glam::{Vec2, Vec3};
use lf_core::{Ray, Rgb, Rng};
use lf_scene::{Bsdf, Scene};

/// Parameters of the path tracer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceParams {
    /// Most bounces a path may take (emission is collected at up to
    /// `max_depth + 1` vertices).
    pub max_depth: u32,
    /// First bounce at which Russian roulette may end a path.
    pub rr_depth: u32,
}

impl Default for TraceParams {
    fn default() -> Self {
        TraceParams {
            max_depth: 16,
            rr_depth: 5,
        }
    }
}

/// Counts of work done, for throughput measurements.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PathStats {
    /// Paths traced.
    pub paths: u64,
    /// Rays cast (nearest-hit and shadow rays).
    pub rays: u64,
}

/// The path tracer over one scene.
#[derive(Debug, Clone, Copy)]
pub struct PathTracer<'a> {
    scene: &'a Scene,
    params: TraceParams,
    eps: f32,
}

#[inline]
fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 == 0.0 {
        0.0
    } else {
        a2 / (a2 + b2)
    }
}

/// What lies between the path's last scattering on a smooth part and its
/// current segment, for the MIS weight of emitters found by way of a
/// planar mirror ([`PathTracer::light_by_mirror`]).
#[derive(Debug, Clone, Copy)]
enum Chain {
    /// The camera ray, or more than one delta scattering (or glass) since:
    /// only the path itself finds such light.
    Other,
    /// Just left smooth vertex `x` along a direction of density `pdf`.
    Smooth { x: Vec3, pdf: f32 },
    /// Then one reflection by planar mirror `plane`, taken with
    /// probability `p_delta`, at distance `dist` from `x`.
    Mirror {
        x: Vec3,
        pdf: f32,
        p_delta: f32,
        plane: u32,
        dist: f32,
    },
}

impl<'a> PathTracer<'a> {
    /// A tracer over `scene`.
    pub fn new(scene: &'a Scene, params: TraceParams) -> PathTracer<'a> {
        PathTracer {
            scene,
            params,
            eps: scene.epsilon(),
        }
    }

    /// The scene.
    pub fn scene(&self) -> &'a Scene {
        self.scene
    }

    /// The settings.
    pub fn params(&self) -> TraceParams {
        self.params
    }

    /// Radiance arriving at `ray.origin` from `ray.dir`: one path sample.
    pub fn radiance(&self, ray: &Ray, rng: &mut Rng) -> Rgb {
        self.trace(ray, rng, &mut PathStats::default()).0
    }

    /// One path sample along `ray`: the radiance estimate and the distance to
    /// the first surface (infinite on a miss); counts work in `stats`.
    ///
    /// At each vertex the path picks the material's delta part (mirror,
    /// glass) or its smooth part (Lambertian, Phong) with the
    /// [`Bsdf`]'s probability; on the smooth part it estimates direct light
    /// by one emitter sample, combined with the BSDF-sampled direction by
    /// the power heuristic.
    pub fn trace(&self, ray: &Ray, rng: &mut Rng, stats: &mut PathStats) -> (Rgb, f32) {
        #[cfg(target_arch = "x86_64")]
        if lf_scene::has_avx2() {
            // SAFETY: the CPU has the features the function enables.
            return unsafe { self.trace_avx2(ray, rng, stats) };
        }
        self.trace_portable(ray, rng, stats)
    }

    /// [`PathTracer::trace`] compiled for AVX2 and the bit instructions
    /// that come with it ([`lf_scene::has_avx2`]): three-operand encodings,
    /// four-wide integer multiplies for the Sobol scramble, one-instruction
    /// bit counts; no fused multiply-adds, so bit for bit the portable
    /// code's result.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,bmi1,lzcnt,popcnt")]
    unsafe fn trace_avx2(&self, ray: &Ray, rng: &mut Rng, stats: &mut PathStats) -> (Rgb, f32) {
        self.trace_portable(ray, rng, stats)
    }

    #[inline(always)]
    fn trace_portable(&self, ray: &Ray, rng: &mut Rng, stats: &mut PathStats) -> (Rgb, f32) {
        let scene = self.scene;
        stats.paths += 1;
        stats.rays += 1;
        let mut hit = scene.intersect(ray, f32::INFINITY);
        let first_t = hit.map_or(f32::INFINITY, |h| h.t);
        let mut dir = ray.dir;
        let mut l = Rgb::ZERO;
        let mut beta = Rgb::ONE;
        let mut specular = true;
        let mut pdf_bsdf = 0.0f32;
        // The product of η² over the refractions so far: Russian roulette
        // looks at beta times it, so that the radiance scale of entering
        // glass (which leaving undoes) does not end paths.
        let mut eta_scale = 1.0f32;
        let mut depth = 0;
        let mut chain = Chain::Other;
        while let Some(h) = hit {
            let m = scene.material_of(&h);
            let wo = -dir;
            let cos_o = h.normal.dot(wo);
            let surface = scene.surface(&h);
            if m.is_emitter() && m.emits_towards(cos_o) {
                let le = m.ke_at(surface.uv);
                if specular {
                    // Light after one planar mirror was also sampled at the
                    // smooth vertex before it: weigh the two strategies.
                    let w = match chain {
                        Chain::Mirror {
                            x,
                            pdf,
                            p_delta,
                            plane,
                            dist,
                        } => {
                            let p_light = self.mirror_light_pdf(plane, x, h.point, h.triangle, dist + h.t, cos_o.abs());
                            power_heuristic(pdf * p_delta, p_light)
                        }
                        _ => 1.0,
                    };
                    l += beta * le * w;
                } else {
                    let pdf_light = scene.emitter_pdf_area(h.triangle) * h.t * h.t / cos_o.abs().max(1e-12);
                    l += beta * le * power_heuristic(pdf_bsdf, pdf_light);
                }
            }
            if depth >= self.params.max_depth {
                break;
            }
            let bsdf = Bsdf::new(m, m.kd_at(surface.uv), h.normal, surface.normal, wo);
            let ng = bsdf.geometric_normal();
            let p_delta = bsdf.delta_probability();
            let u_lobe = rng.next_f32();
            let origin;
            if u_lobe < p_delta {
                let Some(s) = bsdf.sample_delta(u_lobe / p_delta) else {
                    break;
                };
                origin = h.point + if s.transmitted { -ng } else { ng } * self.eps;
                dir = s.wi;
                beta *= s.weight;
                eta_scale *= s.eta * s.eta;
                specular = true;
                chain = match (chain, scene.mirror_plane_of(h.triangle)) {
                    (Chain::Smooth { x, pdf }, Some(plane)) if !s.transmitted => Chain::Mirror {
                        x,
                        pdf,
                        p_delta,
                        plane,
                        dist: h.t,
                    },
                    _ => Chain::Other,
                };
            } else {
                let beta_s = beta / (1.0 - p_delta);
                origin = h.point + ng * self.eps;
                // Next-event estimation. The light (emitter and point) and
                // the BSDF direction are one 4D block: stratified across the
                // samples of a pixel where `rng` is a Sobol stream.
                let [a, b, c, d] = rng.next_4d();
                if bsdf.has_smooth() {
                    let direct = self.direct_light(&bsdf, origin, Vec2::new(a, b));
                    // Light by way of a planar mirror, where the path
                    // itself could still reach it (two more segments).
                    if depth + 1 < self.params.max_depth && !scene.mirror_planes().is_empty() {
                        let u = [rng.next_f32(), rng.next_f32(), rng.next_f32()];
                        let by_mirror = self.light_by_mirror(&bsdf, h.point, origin, u);
                        l += beta_s * self.shadowed(direct, by_mirror, rng, stats);
                    } else if let Some(d) = direct {
                        let (o, dir, t) = d.segments[0];
                        stats.rays += 1;
                        if !scene.occluded(o, dir, t) {
                            l += beta_s * d.value;
                        }
                    }
                }
                let u = if p_delta > 0.0 {
                    ((u_lobe - p_delta) / (1.0 - p_delta)).clamp(0.0, 1.0 - f32::EPSILON)
                } else {
                    u_lobe
                };
                let Some(s) = bsdf.sample_smooth(u, Vec2::new(c, d)) else {
                    break;
                };
                dir = s.wi;
                pdf_bsdf = s.pdf;
                beta = beta_s * s.weight;
                specular = false;
                chain = Chain::Smooth { x: h.point, pdf: s.pdf };
            }
            depth += 1;
            if depth >= self.params.rr_depth {
                let q = (beta.max_element() * eta_scale).min(0.95);
                if rng.next_f32() >= q {
                    break;
                }
                beta /= q;
            }
            stats.rays += 1;
            hit = scene.intersect(&Ray { origin, dir }, f32::INFINITY);
        }
        (l, first_t)
    }

    /// Density, in solid angle at smooth vertex `x`, with which
    /// [`PathTracer::light_by_mirror`] picks the point `y` of emitting
    /// triangle `t` by way of planar mirror `plane`, `dist` away along the
    /// reflected path, seen at cosine `cos_l` from the emitter; zero where
    /// it would not (`x` or `y` on the plane).
    fn mirror_light_pdf(&self, plane: u32, x: Vec3, y: Vec3, t: u32, dist: f32, cos_l: f32) -> f32 {
        let scene = self.scene;
        let planes = scene.mirror_planes();
        let p = &planes[plane as usize];
        if p.distance(x).abs() < self.eps || p.distance(y).abs() < self.eps {
            return 0.0;
        }
        self.through_mirror_pdf(scene.emitter_pdf_area(t), dist * dist, cos_l)
    }

    /// The one density both strategies weigh light through a mirror by:
    /// the emitter point's area density `pdf_area`, turned into solid angle
    /// at the shading point over the unfolded squared distance `dist2` and
    /// the emitter's cosine `cos_l`, times the chance 1/K of the mirror.
    #[inline]
    fn through_mirror_pdf(&self, pdf_area: f32, dist2: f32, cos_l: f32) -> f32 {
        pdf_area * dist2 / cos_l.abs().max(1e-12) / self.scene.mirror_planes().len() as f32
    }

    /// Next-event estimation at a smooth vertex (with `bsdf`; rays leave
    /// from `origin`): an emitter point picked by `u` as
    /// [`Scene::sample_emitter_2d`] does, and its estimate f·cos·Le over the
    /// density in solid angle, weighted by the power heuristic against BSDF
    /// sampling, before the shadow ray; `None` where it adds nothing.
    #[inline(always)]
    fn direct_light(&self, bsdf: &Bsdf, origin: Vec3, u: Vec2) -> Option<LightSample> {
        let scene = self.scene;
        let s = scene.sample_emitter_2d(u)?;
        let to = s.point - origin;
        let dist2 = to.length_squared();
        let dist = dist2.sqrt();
        let wi = to / dist;
        let cos_l = s.normal.dot(-wi);
        let light = &scene.materials()[scene.triangles()[s.triangle as usize].material as usize];
        if !light.emits_towards(cos_l) || s.pdf_area <= 0.0 {
            return None;
        }
        let (f_cos, pdf_b) = bsdf.eval_smooth(wi);
        if f_cos == Rgb::ZERO {
            return None;
        }
        let le = light.ke_at(scene.uv_at(s.triangle, s.bary));
        let pdf_light = s.pdf_area * dist2 / cos_l.abs().max(1e-12);
        let w = power_heuristic(pdf_light, pdf_b);
        Some(LightSample {
            value: f_cos * le * (w / pdf_light),
            segments: [(origin, wi, dist * (1.0 - 1e-4)); 2],
            len: 1,
        })
    }

    /// Light reaching smooth vertex `x` (with `bsdf`; rays leave from
    /// `origin`) by one reflection in a planar mirror, before its two
    /// shadow rays: a mirror is picked uniformly by `u[0]` and an emitter
    /// point by `u[1..]` as for direct light; the point's mirror image
    /// gives the direction, and the line to it must cross the mirror
    /// inside one of its triangles. The estimate (f·cos·R·Le over the
    /// density in solid angle) is weighted by the power heuristic against
    /// the path that finds the same light by sampling the BSDF at `x` and
    /// taking the mirror's delta part (docs/METHOD.md §4).
    #[inline(always)]
    fn light_by_mirror(&self, bsdf: &Bsdf, x: Vec3, origin: Vec3, u: [f32; 3]) -> Option<LightSample> {
        let scene = self.scene;
        let planes = scene.mirror_planes();
        let k = ((u[0] * planes.len() as f32) as usize).min(planes.len() - 1);
        let plane = &planes[k];
        let s = scene.sample_emitter_2d(Vec2::new(u[1], u[2]))?;
        let (dx, dy) = (plane.distance(x), plane.distance(s.point));
        // Both in front of the same side of the mirror, neither on it.
        if dx.abs() < self.eps || dy.abs() < self.eps || (dx > 0.0) != (dy > 0.0) {
            return None;
        }
        let to = plane.reflect_point(s.point) - x;
        let d2 = to.length_squared();
        let d = d2.sqrt();
        let wi = to / d;
        let (f_cos, pdf_b) = bsdf.eval_smooth(wi);
        if f_cos == Rgb::ZERO {
            return None;
        }
        // Where the line to the image crosses the plane.
        let t_m = d * dx / (dx + dy);
        let p_m = x + wi * t_m;
        let tm = plane.triangle_at(scene.triangles(), p_m)?;
        let y = s.point;
        let wr = (y - p_m).normalize();
        let cos_l = s.normal.dot(-wr);
        let light = &scene.materials()[scene.triangles()[s.triangle as usize].material as usize];
        if !light.emits_towards(cos_l) || s.pdf_area <= 0.0 {
            return None;
        }
        // The mirror seen from x: its reflectance, and how often the path
        // takes its delta part there.
        let mt = &scene.triangles()[tm as usize];
        let mm = &scene.materials()[mt.material as usize];
        let bary = mt.barycentric(p_m);
        let mirror = Bsdf::new(mm, mm.kd_at(scene.uv_at(tm, bary)), mt.normal, mt.normal, -wi);
        let r = mirror.mirror_reflectance();
        if r == Rgb::ZERO {
            return None;
        }
        // Both segments, each stopped just short of the surface it ends on
        // (the mirror's plane along wi from the lifted origin; the light).
        let to_plane = -plane.distance(origin) / plane.normal.dot(wi);
        if to_plane.is_nan() || to_plane <= 0.0 {
            return None;
        }
        let from = p_m + plane.normal * (self.eps * dx.signum());
        let back = y - from;
        let dist = back.length();
        let le = light.ke_at(scene.uv_at(s.triangle, s.bary));
        let p_light = self.through_mirror_pdf(s.pdf_area, d2, cos_l);
        let w = power_heuristic(p_light, pdf_b * mirror.delta_probability());
        Some(LightSample {
            value: f_cos * r * le * (w / p_light),
            segments: [
                (origin, wi, to_plane * (1.0 - 1e-4)),
                (from, back / dist, dist * (1.0 - 1e-4)),
            ],
            len: 2,
        })
    }

    /// What the light samples of a smooth vertex add once their shadow
    /// rays are cast. With both a direct and a mirror sample, only one of
    /// them is tested, picked in proportion to its unshadowed estimate
    /// (summed over the channels) and divided by that chance: unbiased, as
    /// the expectation over the pick is the sum of both shadowed
    /// estimates, and where both are clear the estimate is the same sum,
    /// for one or two shadow rays instead of three.
    #[inline(always)]
    fn shadowed(
        &self,
        direct: Option<LightSample>,
        by_mirror: Option<LightSample>,
        rng: &mut Rng,
        stats: &mut PathStats,
    ) -> Rgb {
        let (pick, scale) = match (direct, by_mirror) {
            (Some(d), Some(m)) => {
                let (sd, sm) = (d.weight(), m.weight());
                let total = sd + sm;
                // Both zero (a black texel of the emitter), or a value
                // that cannot be weighed: nothing to pick.
                if !(total > 0.0 && total.is_finite()) {
                    return Rgb::ZERO;
                }
                if rng.next_f32() * total < sd {
                    (d, total / sd)
                } else {
                    (m, total / sm)
                }
            }
            (Some(one), None) | (None, Some(one)) => (one, 1.0),
            (None, None) => return Rgb::ZERO,
        };
        for &(o, dir, t) in &pick.segments[..pick.len] {
            stats.rays += 1;
            if self.scene.occluded(o, dir, t) {
                return Rgb::ZERO;
            }
        }
        pick.value * scale
    }
}

/// A light sample's estimate before its shadow rays, and the segments
/// (origin, unit direction, length) that must be clear for it to count.
#[derive(Debug, Clone, Copy)]
struct LightSample {
    value: Rgb,
    segments: [(Vec3, Vec3, f32); 2],
    len: usize,
}

impl LightSample {
    /// The sum of the estimate's channels.
    fn weight(&self) -> f32 {
        self.value.x + self.value.y + self.value.z
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use lf_scene::{Material, Surface};
    use std::f32::consts::PI;

    fn furnace(kd: f32, ke: f32) -> Scene {
        let m = Material {
            kd: Vec3::splat(kd),
            ke: Vec3::splat(ke),
            ..Material::default()
        };
        Scene::from_triangles(
            crate::box_inward(Vec3::splat(-1.0), Vec3::splat(1.0)),
            vec![0; 12],
            vec![m],
        )
        .unwrap()
    }

    /// A black emitter of radiance `le` (grey).
    fn emitter(le: f32) -> Material {
        Material {
            kd: Vec3::ZERO,
            ke: Vec3::splat(le),
            ..Material::default()
        }
    }

    /// A grey Lambertian surface of reflectance `rho`.
    fn diffuse(rho: f32) -> Material {
        Material {
            kd: Vec3::splat(rho),
            ..Material::default()
        }
    }

    /// The square of half-side `half` centred on (cx, 0, z), counter-
    /// clockwise seen from above.
    fn square(cx: f32, half: f32, z: f32) -> [Vec3; 4] {
        [
            Vec3::new(cx - half, -half, z),
            Vec3::new(cx + half, -half, z),
            Vec3::new(cx + half, half, z),
            Vec3::new(cx - half, half, z),
        ]
    }

    /// Square `light` facing up, a floor at z = 0 facing up and a mirror
    /// ceiling at `mirror_h` facing down, both 100 wide: two triangles
    /// each, in that order.
    fn light_floor_and_mirror(light: [Vec3; 4], mirror_h: f32) -> Vec<[Vec3; 3]> {
        let (q, f, m) = (light, square(0.0, 50.0, 0.0), square(0.0, 50.0, mirror_h));
        vec![
            [q[0], q[1], q[2]],
            [q[0], q[2], q[3]],
            [f[0], f[1], f[2]],
            [f[0], f[2], f[3]],
            [m[0], m[2], m[1]],
            [m[0], m[3], m[2]],
        ]
    }

    /// Paths of at most `max_depth` bounces, with no Russian roulette: for
    /// the closed forms of one or two bounces.
    fn bounces(max_depth: u32) -> TraceParams {
        TraceParams {
            max_depth,
            rr_depth: 10,
        }
    }

    /// Mean and standard error of `n` independent estimates.
    fn estimate(n: u64, mut f: impl FnMut(u64) -> f32) -> (f64, f64) {
        let (mut s, mut s2) = (0.0f64, 0.0f64);
        for i in 0..n {
            let x = f(i) as f64;
            s += x;
            s2 += x * x;
        }
        let mean = s / n as f64;
        let var = (s2 / n as f64 - mean * mean).max(0.0) * n as f64 / (n - 1) as f64;
        (mean, (var / n as f64).sqrt())
    }

    #[test]
    fn furnace_converges_to_le_over_one_minus_rho() {
        // Le / (1 − ρ) = 1 / 0.5 = 2, from anywhere, in any direction. The
        // truncation bias at 200 bounces is ρ^201 ≈ 1e-60: nil.
        let scene = furnace(0.5, 1.0);
        let tracer = PathTracer::new(
            &scene,
            TraceParams {
                max_depth: 200,
                rr_depth: 3,
            },
        );
        for (k, (o, d)) in [
            (Vec3::ZERO, Vec3::Z),
            (Vec3::new(0.9, -0.5, 0.2), Vec3::new(-1.0, 2.0, 0.5)),
        ]
        .into_iter()
        .enumerate()
        {
            let ray = Ray::new(o, d);
            let (mean, se) = estimate(40_000, |i| tracer.radiance(&ray, &mut Rng::new(11, k as u64, i)).y);
            // 4.5 standard errors: a false alarm about once in 150 000 runs.
            assert!((mean - 2.0).abs() < 4.5 * se, "mean {mean} ± {se}");
            assert!(se < 0.01, "estimator too noisy: se {se}");
        }
    }

    #[test]
    fn mirror_furnace_with_emitting_walls() {
        // Walls emit Le = 1 and reflect half as a mirror: still 1/(1 − 0.5).
        let m = Material {
            surface: Surface::Mirror,
            kd: Vec3::ZERO,
            ks: Vec3::splat(0.5),
            ke: Vec3::ONE,
            ..Material::default()
        };
        let scene = Scene::from_triangles(
            crate::box_inward(Vec3::splat(-1.0), Vec3::splat(1.0)),
            vec![0; 12],
            vec![m],
        )
        .unwrap();
        let tracer = PathTracer::new(
            &scene,
            TraceParams {
                max_depth: 200,
                rr_depth: 3,
            },
        );
        // A generic direction: a path through a box edge would leave the box.
        let ray = Ray::new(Vec3::new(0.123, 0.234, 0.291), Vec3::new(0.317, -0.433, 1.0));
        let (mean, se) = estimate(20_000, |i| tracer.radiance(&ray, &mut Rng::new(5, 0, i)).x);
        assert!((mean - 2.0).abs() < 4.5 * se.max(1e-4), "mean {mean} ± {se}");
    }

    #[test]
    fn emitter_seen_directly_and_only_from_its_front() {
        let light = Material {
            kd: Vec3::ZERO,
            ke: Vec3::new(3.0, 2.0, 1.0),
            ..Material::default()
        };
        let (a, b, c) = (
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        );
        let scene = Scene::from_triangles(vec![[a, b, c]], vec![0], vec![light]).unwrap();
        let tracer = PathTracer::new(&scene, TraceParams::default());
        let mut rng = Rng::new(0, 0, 0);
        let front = tracer.trace(
            &Ray::new(Vec3::new(0.0, 0.0, 2.0), -Vec3::Z),
            &mut rng,
            &mut PathStats::default(),
        );
        assert_eq!(front, (Vec3::new(3.0, 2.0, 1.0), 2.0));
        assert_eq!(
            tracer.radiance(&Ray::new(Vec3::new(0.0, 0.0, -2.0), Vec3::Z), &mut rng),
            Vec3::ZERO
        );
    }

    #[test]
    fn direct_lighting_of_a_diffuse_plane_matches_the_form_factor() {
        // A small emitter of area A and radiance Le at height h above a white
        // (Kd 1) plane: irradiance at the point below ≈ Le·A/h², so the
        // reflected radiance is Kd/π·Le·A/h². Single bounce only.
        let h = 4.0;
        let s = 0.05;
        let light = Material {
            kd: Vec3::ZERO,
            ke: Vec3::splat(10.0),
            ..Material::default()
        };
        let white = Material {
            kd: Vec3::ONE,
            ..Material::default()
        };
        let (la, lb, lc, ld) = (
            Vec3::new(-s, h, -s),
            Vec3::new(-s, h, s),
            Vec3::new(s, h, s),
            Vec3::new(s, h, -s),
        );
        let big = 100.0;
        let (pa, pb, pc, pd) = (
            Vec3::new(-big, 0.0, -big),
            Vec3::new(-big, 0.0, big),
            Vec3::new(big, 0.0, big),
            Vec3::new(big, 0.0, -big),
        );
        // Light faces down (−y): counter-clockwise seen from below.
        let tris = vec![[la, ld, lc], [la, lc, lb], [pa, pb, pc], [pa, pc, pd]];
        let scene = Scene::from_triangles(tris, vec![0, 0, 1, 1], vec![light, white]).unwrap();
        assert!(scene
            .triangles()
            .iter()
            .all(|t| scene.materials()[t.material as usize].ke == Vec3::ZERO || t.normal.y < 0.0));
        let tracer = PathTracer::new(&scene, bounces(1));
        let ray = Ray::new(Vec3::new(0.0, 1.0, 0.0), -Vec3::Y);
        let (mean, se) = estimate(20_000, |i| tracer.radiance(&ray, &mut Rng::new(3, 0, i)).x);
        let expected = 1.0 / PI as f64 * 10.0 * (2.0 * s as f64).powi(2) / (h as f64 * h as f64);
        assert!(
            (mean - expected).abs() < 4.5 * se + 0.002 * expected,
            "{mean} ± {se} vs {expected}"
        );
    }

    #[test]
    fn light_by_way_of_a_planar_mirror_matches_its_mirror_image() {
        // A square emitter facing up (away from the floor), under a mirror
        // ceiling of reflectance ks: the floor at the origin sees the light
        // only in the mirror, as if it came from the emitter's image, so
        // the answer is ρ/π · ks · E(image) in closed form. Two bounces
        // (floor, mirror), so nothing else reaches it.
        let (rho, ks, le) = (0.7f32, 0.8f32, 6.0f32);
        let (h, mirror_h, c, s) = (1.0f32, 2.0f32, 1.0f32, 0.2f32);
        let q = square(c, s, h);
        // The light faces up (counter-clockwise from above), the floor
        // up, the mirror down.
        let tris = light_floor_and_mirror(q, mirror_h);
        let (light, floor) = (emitter(le), diffuse(rho));
        let mirror = Material {
            surface: Surface::Mirror,
            kd: Vec3::ZERO,
            ks: Vec3::splat(ks),
            ..Material::default()
        };
        let scene = Scene::from_triangles(tris, vec![0, 0, 1, 1, 2, 2], vec![light, floor, mirror]).unwrap();
        assert_eq!(scene.mirror_planes().len(), 1, "the ceiling is one planar mirror");
        let tracer = PathTracer::new(&scene, bounces(2));
        let ray = Ray::new(Vec3::new(0.0, 0.0, 0.5), -Vec3::Z);
        // The emitter's image in the mirror, seen from the shading point
        // (lifted by the scene's epsilon).
        let lift = Vec3::Z * scene.epsilon();
        let image: Vec<Vec3> = q
            .iter()
            .map(|v| Vec3::new(v.x, v.y, 2.0 * mirror_h - v.z) - lift)
            .collect();
        let expected = rho as f64 / PI as f64 * ks as f64 * polygon_irradiance(&image, le as f64);
        let (mean, se) = estimate(20_000, |i| tracer.radiance(&ray, &mut Rng::new(9, 0, i)).x);
        assert!(
            (mean - expected).abs() < 4.5 * se + 1e-3 * expected,
            "{mean} ± {se} against {expected}"
        );
        // Sampled through the mirror, the estimate is tight; by BSDF
        // sampling alone (hitting a light of 0.4 % of the hemisphere's
        // projected solid angle) its standard error would be about 15 % of
        // the mean at this count.
        assert!(se < 0.01 * expected, "standard error {se} of {expected}");
    }

    #[test]
    fn one_shadow_ray_for_direct_and_mirror_light_stays_unbiased() {
        // A two-sided square emitter between a diffuse floor and a mirror
        // ceiling: the floor at the origin sees the emitter's underside
        // directly and its upper side in the mirror, so it receives
        // E(emitter) + ks · E(image) in closed form. Only one of the two
        // light samples gets its shadow rays, picked by its unshadowed
        // estimate; a black square then blocks the direct view alone, so
        // the picked direct sample is shadowed where the mirror one would
        // not be: the answer drops to ks · E(image), and a pick that is
        // not divided by its chance misses it in both cases.
        let (rho, ks, le) = (0.7f32, 0.8f32, 6.0f32);
        let (h, mirror_h, c, s) = (1.0f32, 2.0f32, 1.0f32, 0.2f32);
        let q = square(c, s, h);
        // The direct lines from the origin to the emitter cross z = 0.5
        // within x ∈ [0.4, 0.6], |y| ≤ 0.1; those to its image within
        // x ∈ [0.13, 0.2].
        let blocker = square(0.5, 0.2, 0.5);
        let mut tris = light_floor_and_mirror(q, mirror_h);
        let light = Material {
            two_sided: true,
            ..emitter(le)
        };
        let mirror = Material {
            surface: Surface::Mirror,
            kd: Vec3::ZERO,
            ks: Vec3::splat(ks),
            ..Material::default()
        };
        let materials = vec![light, diffuse(rho), mirror, diffuse(0.0)];
        for blocked in [false, true] {
            let mut ids = vec![0, 0, 1, 1, 2, 2];
            if blocked {
                tris.extend([
                    [blocker[0], blocker[1], blocker[2]],
                    [blocker[0], blocker[2], blocker[3]],
                ]);
                ids.extend([3, 3]);
            }
            let scene = Scene::from_triangles(tris.clone(), ids, materials.clone()).unwrap();
            assert_eq!(scene.mirror_planes().len(), 1);
            // The emitter and its image seen from the shading point (lifted
            // by the scene's epsilon).
            let lift = Vec3::Z * scene.epsilon();
            let below: Vec<Vec3> = q.iter().map(|&v| v - lift).collect();
            let image: Vec<Vec3> = q
                .iter()
                .map(|v| Vec3::new(v.x, v.y, 2.0 * mirror_h - v.z) - lift)
                .collect();
            let (ed, ei) = (
                polygon_irradiance(&below, le as f64),
                polygon_irradiance(&image, le as f64),
            );
            let expected = rho as f64 / PI as f64 * (if blocked { 0.0 } else { ed } + ks as f64 * ei);
            let tracer = PathTracer::new(&scene, bounces(2));
            let ray = Ray::new(Vec3::new(0.0, 0.0, 0.25), -Vec3::Z);
            let (mean, se) = estimate(40_000, |i| tracer.radiance(&ray, &mut Rng::new(13, 0, i)).x);
            assert!(
                (mean - expected).abs() < 4.5 * se + 1e-3 * expected,
                "blocked {blocked}: {mean} ± {se} against {expected}"
            );
            assert!(
                se < 0.02 * expected,
                "blocked {blocked}: standard error {se} of {expected}"
            );
        }
    }

    /// The path loop compiled for AVX2 gives the portable code's result
    /// bit for bit (no fused multiply-adds; the same operations in the
    /// same order), with light through a mirror, a glossy mirror's lobes
    /// and Sobol streams all taken.
    #[test]
    fn the_avx2_path_loop_is_bit_for_bit_the_portable_one() {
        let diffuse = Material {
            kd: Vec3::new(0.6, 0.5, 0.4),
            ke: Vec3::splat(0.5),
            ..Material::default()
        };
        let mirror = Material {
            surface: Surface::Mirror,
            kd: Vec3::splat(0.05),
            ks: Vec3::splat(0.9),
            ..Material::default()
        };
        let tris = crate::box_inward(Vec3::splat(-1.0), Vec3::splat(1.0));
        let ids: Vec<u32> = (0..tris.len()).map(|k| u32::from(k >= 2)).collect();
        let scene = Scene::from_triangles(tris, ids, vec![mirror, diffuse]).unwrap();
        assert_eq!(scene.mirror_planes().len(), 1);
        let tracer = PathTracer::new(&scene, TraceParams::default());
        for i in 0..2000u64 {
            let mut r = Rng::new(4, 0, i);
            let o = Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * 1.6 - 0.8;
            let d = (Vec3::new(r.next_f32(), r.next_f32(), r.next_f32()) * 2.0 - 1.0).normalize_or(Vec3::Z);
            let ray = Ray::new(o, d);
            let (mut sa, mut sb) = (PathStats::default(), PathStats::default());
            let a = tracer.trace(&ray, &mut Rng::sobol(7, i % 13, i), &mut sa);
            let b = tracer.trace_portable(&ray, &mut Rng::sobol(7, i % 13, i), &mut sb);
            assert_eq!(
                (a.0.to_array().map(f32::to_bits), a.1.to_bits()),
                (b.0.to_array().map(f32::to_bits), b.1.to_bits()),
                "ray {i}"
            );
            assert_eq!(sa, sb);
        }
    }

    #[test]
    fn a_furnace_with_one_mirror_wall_stays_at_le_over_one_minus_rho() {
        // Five diffuse walls and one mirror wall, all emitting Le and
        // reflecting ρ: L = Le/(1 − ρ) everywhere. Light reaches the
        // diffuse walls both by the mirror strategy and by the paths that
        // bounce off the mirror; a wrong weight between them shows here.
        let (rho, le) = (0.5f32, 1.0f32);
        let diffuse = Material {
            kd: Vec3::splat(rho),
            ke: Vec3::splat(le),
            ..Material::default()
        };
        let mirror = Material {
            surface: Surface::Mirror,
            kd: Vec3::ZERO,
            ks: Vec3::splat(rho),
            ke: Vec3::splat(le),
            ..Material::default()
        };
        let tris = crate::box_inward(Vec3::splat(-1.0), Vec3::splat(1.0));
        // The first face's two triangles are the mirror.
        let ids: Vec<u32> = (0..tris.len()).map(|k| u32::from(k >= 2)).collect();
        let scene = Scene::from_triangles(tris, ids, vec![mirror, diffuse]).unwrap();
        assert_eq!(scene.mirror_planes().len(), 1);
        let tracer = PathTracer::new(
            &scene,
            TraceParams {
                max_depth: 200,
                rr_depth: 5,
            },
        );
        for (k, (o, d)) in [
            (Vec3::ZERO, Vec3::new(0.3, -0.2, 1.0)),
            (Vec3::new(0.5, 0.4, -0.3), Vec3::new(-1.0, 0.3, -0.6)),
        ]
        .into_iter()
        .enumerate()
        {
            let ray = Ray::new(o, d.normalize());
            let (mean, se) = estimate(40_000, |i| tracer.radiance(&ray, &mut Rng::new(21, k as u64, i)).y);
            assert!((mean - 2.0).abs() < 4.5 * se, "ray {k}: mean {mean} ± {se}");
            assert!(se < 0.01, "estimator too noisy: se {se}");
        }
    }

    /// Irradiance at the origin (normal +z) from a one-sided polygonal
    /// emitter of radiance `le` facing it: Lambert's contour integral,
    /// E = (Le/2) |Σ θ_i (n · ĝ_i)|, θ_i the angle edge i subtends and ĝ_i
    /// the unit normal of the plane through the point and the edge.
    fn polygon_irradiance(verts: &[Vec3], le: f64) -> f64 {
        let n = glam::DVec3::Z;
        let mut sum = 0.0;
        for i in 0..verts.len() {
            let (a, b) = (
                verts[i].as_dvec3().normalize(),
                verts[(i + 1) % verts.len()].as_dvec3().normalize(),
            );
            let theta = a.dot(b).clamp(-1.0, 1.0).acos();
            sum += theta * n.dot(a.cross(b).normalize());
        }
        0.5 * le * sum.abs()
    }

    #[test]
    fn sobol_streams_are_unbiased_for_a_polygon_light_in_closed_form() {
        // A hexagonal emitter at height 0.5, off to the side of the shaded
        // point, over a diffuse floor; one bounce (direct light by NEE and
        // BSDF sampling under MIS), so the answer is ρ/π · E exactly.
        let (rho, le) = (0.6f32, 5.0f32);
        let centre = Vec3::new(0.4, 0.2, 0.5);
        let hex: Vec<Vec3> = (0..6)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / 6.0;
                centre + 0.3 * Vec3::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        // Facing down: clockwise seen from above.
        let mut tris: Vec<[Vec3; 3]> = (0..6).map(|k| [centre, hex[(k + 1) % 6], hex[k]]).collect();
        let big = 50.0;
        let (pa, pb, pc, pd) = (
            Vec3::new(-big, -big, 0.0),
            Vec3::new(big, -big, 0.0),
            Vec3::new(big, big, 0.0),
            Vec3::new(-big, big, 0.0),
        );
        tris.extend([[pa, pb, pc], [pa, pc, pd]]);
        let (light, floor) = (emitter(le), diffuse(rho));
        let scene = Scene::from_triangles(tris, vec![0, 0, 0, 0, 0, 0, 1, 1], vec![light, floor]).unwrap();
        assert!(scene
            .triangles()
            .iter()
            .all(|t| scene.materials()[t.material as usize].ke == Vec3::ZERO || t.normal.z < 0.0));
        let tracer = PathTracer::new(&scene, bounces(1));
        // A ray that meets the floor at the origin without crossing the light.
        let ray = Ray::new(Vec3::new(-0.5, -0.5, 0.6), Vec3::new(0.5, 0.5, -0.6).normalize());
        // The tracer shades from the hit point lifted by the scene's epsilon
        // along the normal; the closed form is taken there.
        let lifted: Vec<Vec3> = hex.iter().map(|v| *v - Vec3::Z * scene.epsilon()).collect();
        let expected = rho as f64 / std::f64::consts::PI * polygon_irradiance(&lifted, le as f64);
        // 32 independent streams (different scrambles) of 1024 stratified
        // samples each: the spread of the stream means bounds the error.
        let stream_means = |make: fn(u64, u64) -> Rng| {
            let means: Vec<f64> = (0..32)
                .map(|stream| {
                    (0..1024)
                        .map(|k| tracer.radiance(&ray, &mut make(stream, k)).x as f64)
                        .sum::<f64>()
                        / 1024.0
                })
                .collect();
            let m = means.iter().sum::<f64>() / 32.0;
            let se = (means.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (31.0 * 32.0)).sqrt();
            (m, se)
        };
        let (m, se) = stream_means(|stream, k| Rng::sobol(17, stream, k));
        assert!(
            (m - expected).abs() < 4.5 * se + 1e-4 * expected,
            "{m} ± {se} vs {expected}"
        );
        // The same number of independent samples: also unbiased, but with
        // more spread; the stratification pays.
        let (mi, se_indep) = stream_means(|stream, k| Rng::new(17, stream, k));
        assert!(
            (mi - expected).abs() < 4.5 * se_indep + 1e-4 * expected,
            "{mi} ± {se_indep} vs {expected}"
        );
        assert!(se < 0.7 * se_indep, "Sobol {se} vs independent {se_indep}");
    }

    /// The box [lo, hi] with outward normals (a solid object).
    fn box_outward(lo: Vec3, hi: Vec3) -> Vec<[Vec3; 3]> {
        crate::box_inward(lo, hi)
            .into_iter()
            .map(|[a, b, c]| [a, c, b])
            .collect()
    }

    /// A furnace room (walls Kd 0.5, Ke 1: radiance 2 everywhere) holding
    /// a solid cube of `inner`.
    fn furnace_with(inner: Material) -> Scene {
        let walls = Material {
            kd: Vec3::splat(0.5),
            ke: Vec3::ONE,
            ..Material::default()
        };
        let mut tris = crate::box_inward(Vec3::splat(-1.0), Vec3::splat(1.0));
        tris.extend(box_outward(Vec3::splat(-0.4), Vec3::new(0.3, 0.35, 0.4)));
        let mut ids = vec![0; 12];
        ids.extend([1; 12]);
        Scene::from_triangles(tris, ids, vec![walls, inner]).unwrap()
    }

    fn deep() -> TraceParams {
        TraceParams {
            max_depth: 400,
            rr_depth: 3,
        }
    }

    #[test]
    fn glass_in_a_furnace_changes_nothing() {
        // A lossless lobe in equilibrium radiance keeps it: seen from
        // outside, through the glass (with refraction, total internal
        // reflection and the η² radiance scale inside), still 2.
        for ior in [1.5f32, 1.0] {
            let glass = Material::new("glass", Surface::Glass { ior }, Vec3::ZERO, Vec3::ZERO);
            let scene = furnace_with(glass);
            let tracer = PathTracer::new(&scene, deep());
            let ray = Ray::new(Vec3::new(0.8, 0.7, 0.9), Vec3::new(-0.9, -0.75, -1.0));
            assert_eq!(scene.intersect(&ray, f32::INFINITY).unwrap().material, 1);
            let (mean, se) = estimate(20_000, |i| tracer.radiance(&ray, &mut Rng::new(21, 0, i)).y);
            assert!((mean - 2.0).abs() < 4.5 * se.max(1e-3), "ior {ior}: {mean} ± {se}");
        }
    }

    #[test]
    fn glossy_and_fresnel_surfaces_reflect_their_albedo_of_uniform_light() {
        // A flat patch inside a room whose walls emit Le = 1 and reflect
        // nothing: it reflects exactly its directional albedo. Phong at
        // normal incidence: Kd + Ks (the lobe is centred on the normal).
        // Fresnel mirror at θ: F(θ) + Kd·g(θ)·20/21, g(θ) = 1 − (1 − cos θ)⁵,
        // F = Ks + (1 − Ks)(1 − cos θ)⁵, 20/21 = ∫ g cos/π over the hemisphere.
        let walls = Material {
            kd: Vec3::ZERO,
            ke: Vec3::ONE,
            ..Material::default()
        };
        let (kd, ks) = (0.2f32, 0.3f32);
        for (m, dir) in [
            (
                Material::new(
                    "glossy",
                    Surface::Glossy { exponent: 30.0 },
                    Vec3::splat(kd),
                    Vec3::splat(ks),
                ),
                -Vec3::Z,
            ),
            (
                Material::new("fresnel", Surface::FresnelMirror, Vec3::splat(kd), Vec3::splat(ks)),
                Vec3::new(0.8, 0.0, -0.6),
            ),
        ] {
            let mut tris = crate::box_inward(Vec3::splat(-1.0), Vec3::splat(1.0));
            let z = -0.5;
            let (a, b, c, d) = (
                Vec3::new(-0.5, -0.5, z),
                Vec3::new(0.5, -0.5, z),
                Vec3::new(0.5, 0.5, z),
                Vec3::new(-0.5, 0.5, z),
            );
            tris.extend([[a, b, c], [a, c, d]]);
            let mut ids = vec![0; 12];
            ids.extend([1, 1]);
            let scene = Scene::from_triangles(tris, ids, vec![walls.clone(), m.clone()]).unwrap();
            let tracer = PathTracer::new(&scene, deep());
            let ray = Ray::new(Vec3::new(0.0, 0.0, z) - 0.4 * dir.normalize(), dir);
            let cos = -dir.normalize().z;
            let want = if matches!(m.surface, Surface::Glossy { .. }) {
                (kd + ks) as f64
            } else {
                let x = (1.0 - cos as f64).powi(5);
                ks as f64 + (1.0 - ks as f64) * x + kd as f64 * (1.0 - x) * 20.0 / 21.0
            };
            let (mean, se) = estimate(20_000, |i| tracer.radiance(&ray, &mut Rng::new(4, 0, i)).x);
            assert!(
                (mean - want).abs() < 4.5 * se.max(1e-4),
                "{}: {mean} ± {se} vs {want}",
                m.name
            );
        }
    }

    #[test]
    fn a_textured_emitter_shows_its_texture() {
        use lf_scene::{Mesh, Texture, TextureMap};
        // A 4×2 emission texture on a unit quad facing +z.
        let texels: Vec<[f32; 4]> = (0..8)
            .map(|k| [k as f32 / 7.0, 1.0 - k as f32 / 7.0, 0.5, 1.0])
            .collect();
        let tex = std::sync::Arc::new(Texture::from_linear("t", 4, 2, texels));
        let light = Material {
            kd: Vec3::ZERO,
            ke: Vec3::splat(2.0),
            map_ke: Some(TextureMap::new(tex.clone())),
            ..Material::default()
        };
        let (a, b, c, d) = (Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y);
        let uv = |p: Vec3| glam::Vec2::new(p.x, p.y);
        let mesh = Mesh {
            triangles: vec![[a, b, c], [a, c, d]],
            materials: vec![0, 0],
            objects: vec![0, 0],
            object_names: vec!["quad".into()],
            normals: None,
            uvs: Some(vec![[uv(a), uv(b), uv(c)], [uv(a), uv(c), uv(d)]]),
        };
        let scene = Scene::from_mesh(mesh, vec![light]).unwrap();
        let tracer = PathTracer::new(&scene, TraceParams::default());
        for (x, y) in [(0.125f32, 0.75f32), (0.875, 0.25), (0.4, 0.6), (0.61, 0.13)] {
            let got = tracer.radiance(&Ray::new(Vec3::new(x, y, 1.0), -Vec3::Z), &mut Rng::new(0, 0, 0));
            let want = 2.0 * tex.bilinear(glam::Vec2::new(x, y), false).truncate();
            assert!((got - want).abs().max_element() < 1e-5, "({x}, {y}): {got} vs {want}");
        }
    }

    #[test]
    fn a_textured_diffuse_quad_reflects_its_texture() {
        use lf_scene::{Mesh, Texture, TextureMap};
        // Inside a room of walls that emit Le = 1 and reflect nothing, a
        // diffuse surface reflects exactly its albedo: L = Kd(uv) · 1.
        let texels: Vec<[f32; 4]> = (0..4)
            .map(|k| [0.2 + 0.2 * k as f32, 0.9 - 0.2 * k as f32, 0.3, 1.0])
            .collect();
        let tex = std::sync::Arc::new(Texture::from_linear("t", 2, 2, texels));
        let walls = Material {
            kd: Vec3::ZERO,
            ke: Vec3::ONE,
            ..Material::default()
        };
        let floor = Material {
            kd: Vec3::ONE,
            map_kd: Some(TextureMap::new(tex.clone())),
            ..Material::default()
        };
        let mut tris = crate::box_inward(Vec3::splat(-1.0), Vec3::splat(1.0));
        let z = -0.5;
        let (a, b, c, d) = (
            Vec3::new(-0.5, -0.5, z),
            Vec3::new(0.5, -0.5, z),
            Vec3::new(0.5, 0.5, z),
            Vec3::new(-0.5, 0.5, z),
        );
        tris.extend([[a, b, c], [a, c, d]]);
        let uv = |p: Vec3| glam::Vec2::new(p.x + 0.5, p.y + 0.5);
        let mut uvs = vec![[glam::Vec2::ZERO; 3]; 12];
        uvs.extend([[uv(a), uv(b), uv(c)], [uv(a), uv(c), uv(d)]]);
        let mut materials = vec![0; 12];
        materials.extend([1, 1]);
        let mesh = Mesh {
            triangles: tris,
            objects: materials.clone(),
            materials,
            object_names: vec!["walls".into(), "floor".into()],
            normals: None,
            uvs: Some(uvs),
        };
        let scene = Scene::from_mesh(mesh, vec![walls, floor]).unwrap();
        let tracer = PathTracer::new(&scene, deep());
        for (x, y) in [(-0.25f32, 0.25f32), (0.25, -0.25), (0.1, 0.05)] {
            let ray = Ray::new(Vec3::new(x, y, 0.9), -Vec3::Z);
            let want = tex.bilinear(glam::Vec2::new(x + 0.5, y + 0.5), false).truncate();
            for ch in 0..3 {
                let (mean, se) = estimate(4000, |i| tracer.radiance(&ray, &mut Rng::sobol(8, ch as u64, i))[ch]);
                assert!(
                    (mean - want[ch] as f64).abs() < 4.5 * se.max(1e-4) + 1e-3,
                    "({x}, {y})[{ch}]: {mean} ± {se} vs {}",
                    want[ch]
                );
            }
        }
    }

    /// A UV sphere of radius `r` at the origin (`rings` × `segments`
    /// quads), with its exact normals as vertex normals where `smooth`.
    fn sphere(r: f32, rings: usize, segments: usize, smooth: bool) -> lf_scene::Mesh {
        let p = |i: usize, j: usize| {
            let theta = std::f32::consts::PI * i as f32 / rings as f32;
            let phi = 2.0 * std::f32::consts::PI * j as f32 / segments as f32;
            Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin())
        };
        let (mut tris, mut normals) = (Vec::new(), Vec::new());
        for i in 0..rings {
            for j in 0..segments {
                let (a, b, c, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
                for t in [[a, c, b], [a, d, c]] {
                    tris.push(t.map(|v| v * r));
                    normals.push(t);
                }
            }
        }
        let n = tris.len();
        lf_scene::Mesh {
            triangles: tris,
            materials: vec![0; n],
            objects: vec![0; n],
            object_names: vec!["sphere".into()],
            normals: smooth.then_some(normals),
            uvs: None,
        }
    }

    #[test]
    fn a_smooth_shaded_sphere_has_no_facet_edges() {
        // A coarse sphere lit by a large emitter above; radiance along a
        // line across it (inside the silhouette). Flat shading jumps at
        // every facet edge; vertex normals make it smooth: the largest
        // second difference along the line is far smaller.
        let profile = |smooth: bool| -> Vec<f64> {
            let mut mesh = sphere(1.0, 8, 12, smooth);
            // A small, far light in front and to the right, above the
            // horizon of every point of the line (so that only the normals,
            // not the geometric horizon, shape the shading).
            let l = Vec3::new(1.0, 0.3, 1.0).normalize();
            let (t, b) = lf_core::orthonormal_basis(l);
            let c = 20.0 * l;
            let mut quad = [[c - t - b, c + t - b, c + t + b], [c - t - b, c + t + b, c - t + b]];
            if (quad[0][1] - quad[0][0]).cross(quad[0][2] - quad[0][0]).dot(l) > 0.0 {
                quad = quad.map(|[p, q, r]| [p, r, q]);
            }
            mesh.triangles.extend(quad);
            mesh.materials.extend([1, 1]);
            mesh.objects.extend([1, 1]);
            mesh.object_names.push("light".into());
            if let Some(n) = &mut mesh.normals {
                n.extend([[-l; 3]; 2]);
            }
            let white = Material::new("white", Surface::Diffuse, Vec3::splat(0.8), Vec3::ZERO);
            let light = Material {
                kd: Vec3::ZERO,
                ke: Vec3::splat(100.0),
                ..Material::default()
            };
            let scene = Scene::from_mesh(mesh, vec![white, light]).unwrap();
            let tracer = PathTracer::new(&scene, bounces(1));
            (0..48)
                .map(|k| {
                    let x = -0.3 + 1.2 * k as f32 / 47.0;
                    let ray = Ray::new(Vec3::new(x, 0.25, 3.0), -Vec3::Z);
                    (0..1024)
                        .map(|i| tracer.radiance(&ray, &mut Rng::sobol(2, k, i)).x as f64)
                        .sum::<f64>()
                        / 1024.0
                })
                .collect()
        };
        let second = |v: &[f64]| {
            v.windows(3)
                .map(|w| (w[0] - 2.0 * w[1] + w[2]).abs())
                .fold(0.0, f64::max)
        };
        let (flat, smooth) = (profile(false), profile(true));
        let (df, ds) = (second(&flat), second(&smooth));
        assert!(smooth.iter().all(|&v| v > 0.01), "the line is lit: {smooth:?}");
        assert!(ds < 0.3 * df, "smooth {ds} vs flat {df}");
    }
}
