use std::f32::consts::{FRAC_1_PI, PI};

use glam::{Vec2, Vec3};
use lf_core::{Ray, Rgb, Rng};
use lf_scene::Scene;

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

/// Cosine-weighted direction around unit `n`.
#[inline]
fn cosine_hemisphere(n: Vec3, u: Vec2) -> Vec3 {
    let d = lf_core::concentric_disk(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    let (t, b) = lf_core::orthonormal_basis(n);
    (d.x * t + d.y * b + z * n).normalize()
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
    pub fn trace(&self, ray: &Ray, rng: &mut Rng, stats: &mut PathStats) -> (Rgb, f32) {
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
        let mut depth = 0;
        while let Some(h) = hit {
            let m = scene.material_of(&h);
            let wo = -dir;
            let cos_o = h.normal.dot(wo);
            if m.is_emitter() {
                let le = m.emitted(cos_o);
                if le != Rgb::ZERO {
                    if specular {
                        l += beta * le;
                    } else {
                        let pdf_light = scene.emitter_pdf_area(h.triangle) * h.t * h.t / cos_o.abs().max(1e-12);
                        l += beta * le * power_heuristic(pdf_bsdf, pdf_light);
                    }
                }
            }
            if depth >= self.params.max_depth {
                break;
            }
            let (pd, ps) = (m.kd.max_element(), m.ks.max_element());
            if pd + ps <= 0.0 {
                break;
            }
            // The side of the surface the path arrived on.
            let ns = if cos_o >= 0.0 { h.normal } else { -h.normal };
            let p_spec = ps / (pd + ps);
            let origin = h.point + ns * self.eps;
            if rng.next_f32() < p_spec {
                dir = dir - 2.0 * dir.dot(ns) * ns;
                beta *= m.ks / p_spec;
                specular = true;
            } else {
                let beta_d = beta / (1.0 - p_spec);
                // Next-event estimation. The light (emitter and point) and
                // the BSDF direction are one 4D block: stratified across the
                // samples of a pixel where `rng` is a Sobol stream.
                let [a, b, c, d] = rng.next_4d();
                if let Some(s) = scene.sample_emitter_2d(Vec2::new(a, b)) {
                    let to = s.point - origin;
                    let dist2 = to.length_squared();
                    let dist = dist2.sqrt();
                    let wi = to / dist;
                    let cos_x = ns.dot(wi);
                    let cos_l = s.normal.dot(-wi);
                    let le = scene.materials()[scene.triangles()[s.triangle as usize].material as usize].emitted(cos_l);
                    if cos_x > 0.0 && le != Rgb::ZERO && s.pdf_area > 0.0 {
                        stats.rays += 1;
                        if !scene.occluded(origin, wi, dist * (1.0 - 1e-4)) {
                            let pdf_light = s.pdf_area * dist2 / cos_l.abs().max(1e-12);
                            let pdf_b = cos_x * FRAC_1_PI;
                            let w = power_heuristic(pdf_light, pdf_b);
                            l += beta_d * m.kd * FRAC_1_PI * cos_x * le * (w / pdf_light);
                        }
                    }
                }
                dir = cosine_hemisphere(ns, Vec2::new(c, d));
                pdf_bsdf = ns.dot(dir).max(0.0) / PI;
                beta = beta_d * m.kd;
                specular = false;
            }
            depth += 1;
            if depth >= self.params.rr_depth {
                let q = beta.max_element().min(0.95);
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use lf_scene::Material;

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
        let tracer = PathTracer::new(
            &scene,
            TraceParams {
                max_depth: 1,
                rr_depth: 10,
            },
        );
        let ray = Ray::new(Vec3::new(0.0, 1.0, 0.0), -Vec3::Y);
        let (mean, se) = estimate(20_000, |i| tracer.radiance(&ray, &mut Rng::new(3, 0, i)).x);
        let expected = 1.0 / PI as f64 * 10.0 * (2.0 * s as f64).powi(2) / (h as f64 * h as f64);
        assert!(
            (mean - expected).abs() < 4.5 * se + 0.002 * expected,
            "{mean} ± {se} vs {expected}"
        );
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
        let light = Material {
            kd: Vec3::ZERO,
            ke: Vec3::splat(le),
            ..Material::default()
        };
        let floor = Material {
            kd: Vec3::splat(rho),
            ..Material::default()
        };
        let scene = Scene::from_triangles(tris, vec![0, 0, 0, 0, 0, 0, 1, 1], vec![light, floor]).unwrap();
        assert!(scene
            .triangles()
            .iter()
            .all(|t| scene.materials()[t.material as usize].ke == Vec3::ZERO || t.normal.z < 0.0));
        let tracer = PathTracer::new(
            &scene,
            TraceParams {
                max_depth: 1,
                rr_depth: 10,
            },
        );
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
}
