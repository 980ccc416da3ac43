//! Scattering at a surface point: evaluation and importance sampling of a
//! [`Material`]'s lobes, for the path tracer and the virtual light field's
//! exact views.
//!
//! A [`Bsdf`] is set up for one outgoing direction `wo` (towards the
//! viewer). Its lobes split into a *delta* part (perfect mirror, glass:
//! one direction each, never hit by light sampling) and a *smooth* part
//! (Lambertian, Phong), which next-event estimation evaluates. A path
//! first picks one of the two with [`Bsdf::delta_probability`], then
//! samples within it; the weights returned include every probability, so
//! `throughput *= weight` is unbiased.
//!
//! Shading normals: the BSDF is evaluated about the shading normal, bent
//! towards `wo` where `wo` lies below it (so no black pixels at grazing
//! angles), and a reflected direction must lie on `wo`'s side of the
//! geometric surface as well as the shading one, a transmitted one on the
//! other side of both (so no light leaks through a smooth-shaded mesh).

use std::f32::consts::{FRAC_1_PI, PI};

use glam::{Vec2, Vec3};
use lf_core::Rgb;

use crate::{Material, Surface};

/// A sampled direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BsdfSample {
    /// The incident direction (away from the surface).
    pub wi: Vec3,
    /// f·|cos θi| / pdf, with the lobe choice's probability included.
    pub weight: Rgb,
    /// Density of `wi` within the smooth part (solid angle), for MIS; zero
    /// for a delta direction.
    pub pdf: f32,
    /// Whether `wi` crosses the surface (refraction).
    pub transmitted: bool,
    /// For a refraction, η of the side `wi` leaves into over η of `wo`'s
    /// side (the weight holds its inverse square, the radiance scale);
    /// 1 otherwise. Russian roulette multiplies it back in, so that paths
    /// inside glass are not cut for a scale that leaving undoes.
    pub eta: f32,
}

/// A material at one surface point, for one outgoing direction.
#[derive(Debug, Clone, Copy)]
pub struct Bsdf<'a> {
    m: &'a Material,
    /// Diffuse reflectance at the point (textured).
    kd: Rgb,
    /// Shading normal on `wo`'s side, bent so that wo · n > 0.
    n: Vec3,
    /// Geometric normal on `wo`'s side.
    ng: Vec3,
    wo: Vec3,
    cos_o: f32,
    /// Whether `wo` is on the front (normal) side of the geometric surface.
    front: bool,
    p_delta: f32,
    /// Within the smooth part: probability of the Phong lobe.
    p_glossy: f32,
}

/// Schlick's 1 − (1 − c)⁵: the fraction a Fresnel coating of normal
/// reflectance F0 transmits, over 1 − F0.
#[inline]
fn schlick_pass(c: f32) -> f32 {
    let x = (1.0 - c).clamp(0.0, 1.0);
    let x2 = x * x;
    1.0 - x2 * x2 * x
}

/// Fresnel reflectance of a smooth dielectric for unpolarised light,
/// `cos_i` ≥ 0 on the incident side, `eta` = η_transmitted / η_incident;
/// with the cosine of the refracted direction (0 under total internal
/// reflection, where the reflectance is 1).
#[inline]
pub fn fresnel_dielectric(cos_i: f32, eta: f32) -> (f32, f32) {
    let sin2_t = (1.0 - cos_i * cos_i).max(0.0) / (eta * eta);
    if sin2_t >= 1.0 {
        return (1.0, 0.0);
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    (0.5 * (rs * rs + rp * rp), cos_t)
}

/// Mirror direction of `w` about unit `n`.
#[inline]
pub fn reflect(w: Vec3, n: Vec3) -> Vec3 {
    2.0 * w.dot(n) * n - w
}

/// Cosine-weighted direction around unit `n` (unit to rounding: the disc
/// point and its height are taken in an orthonormal frame, so no
/// normalisation is needed).
#[inline]
pub fn cosine_hemisphere(n: Vec3, u: Vec2) -> Vec3 {
    let d = lf_core::concentric_disk(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    let (t, b) = lf_core::orthonormal_basis(n);
    d.x * t + d.y * b + z * n
}

impl<'a> Bsdf<'a> {
    /// The BSDF of `m` at a point of geometric normal `ng` (as stored: the
    /// front side is the one it faces), shading normal `ns` (on `ng`'s
    /// side) and diffuse reflectance `kd` (the material's, textured), seen
    /// from unit direction `wo`.
    #[inline(always)]
    pub fn new(m: &'a Material, kd: Rgb, ng: Vec3, ns: Vec3, wo: Vec3) -> Bsdf<'a> {
        let front = ng.dot(wo) >= 0.0;
        let (ng, mut n) = if front { (ng, ns) } else { (-ng, -ns) };
        let c = wo.dot(n);
        const MIN_COS: f32 = 1e-3;
        if c < MIN_COS {
            n = (n + wo * (MIN_COS - c)).normalize();
        }
        let cos_o = wo.dot(n).max(1e-6);
        let (p_delta, p_glossy) = match m.surface {
            Surface::Diffuse => (0.0, 0.0),
            _ => Self::lobe_probabilities(m, kd, cos_o),
        };
        Bsdf {
            m,
            kd,
            n,
            ng,
            wo,
            cos_o,
            front,
            p_delta,
            p_glossy,
        }
    }

    /// (probability of the delta part, probability of the Phong lobe within
    /// the smooth part), in proportion to the lobes' albedos.
    fn lobe_probabilities(m: &Material, kd: Rgb, cos_o: f32) -> (f32, f32) {
        let (pd, ps) = (kd.max_element(), m.ks.max_element());
        match m.surface {
            Surface::Diffuse => (0.0, 0.0),
            Surface::Glossy { .. } => (0.0, if pd + ps > 0.0 { ps / (pd + ps) } else { 0.0 }),
            Surface::Mirror => (if pd + ps > 0.0 { ps / (pd + ps) } else { 0.0 }, 0.0),
            Surface::FresnelMirror => {
                let g = schlick_pass(cos_o);
                let f = 1.0 - (1.0 - ps) * g;
                let d = pd * g;
                (if f + d > 0.0 { f / (f + d) } else { 1.0 }, 0.0)
            }
            Surface::Glass { .. } => (1.0, 0.0),
        }
    }

    /// Probability that a path takes the delta part (0 for materials without
    /// one, 1 for glass).
    #[inline]
    pub fn delta_probability(&self) -> f32 {
        self.p_delta
    }

    /// Whether the smooth part can scatter at all (so that light sampling
    /// is worth a shadow ray).
    #[inline]
    pub fn has_smooth(&self) -> bool {
        self.p_delta < 1.0 && (self.kd.max_element() > 0.0 || (self.p_glossy > 0.0))
    }

    /// The shading normal used, on `wo`'s side.
    #[inline]
    pub fn normal(&self) -> Vec3 {
        self.n
    }

    /// The geometric normal on `wo`'s side.
    #[inline]
    pub fn geometric_normal(&self) -> Vec3 {
        self.ng
    }

    /// The reflectance of the mirror part towards `wo` (Ks, or Schlick's
    /// Fresnel term from Ks for a Fresnel mirror); zero without a mirror
    /// part (glass's reflection is [`Bsdf::glass_reflectance`]).
    #[inline]
    pub fn mirror_reflectance(&self) -> Rgb {
        match self.m.surface {
            Surface::Mirror => self.m.ks,
            Surface::FresnelMirror => Rgb::ONE - (Rgb::ONE - self.m.ks) * schlick_pass(self.cos_o),
            _ => Rgb::ZERO,
        }
    }

    /// For glass: the Fresnel reflectance seen from `wo` (1 under total
    /// internal reflection); 0 for other materials.
    #[inline]
    pub fn glass_reflectance(&self) -> f32 {
        match self.m.surface {
            Surface::Glass { ior } => fresnel_dielectric(self.cos_o, if self.front { ior } else { 1.0 / ior }).0,
            _ => 0.0,
        }
    }

    /// Phong exponent of the glossy lobe, if any.
    #[inline]
    fn exponent(&self) -> Option<f32> {
        match self.m.surface {
            Surface::Glossy { exponent } if self.p_glossy > 0.0 => Some(exponent),
            _ => None,
        }
    }

    /// The smooth part at incident direction `wi`: (f·cos θi, pdf), f and
    /// pdf conditional on the smooth part being chosen (as
    /// [`Bsdf::sample_smooth`] draws). Zero for directions below either
    /// surface.
    #[inline(always)]
    pub fn eval_smooth(&self, wi: Vec3) -> (Rgb, f32) {
        let cos_i = wi.dot(self.n);
        if cos_i <= 0.0 || wi.dot(self.ng) <= 0.0 {
            return (Rgb::ZERO, 0.0);
        }
        let mut f = self.kd * FRAC_1_PI;
        if self.p_glossy == 0.0 && !matches!(self.m.surface, Surface::FresnelMirror) {
            return (f * cos_i, cos_i * FRAC_1_PI);
        }
        let mut pdf = (1.0 - self.p_glossy) * cos_i * FRAC_1_PI;
        match self.m.surface {
            Surface::FresnelMirror => f *= schlick_pass(self.cos_o) * schlick_pass(cos_i),
            Surface::Glossy { .. } => {
                if let Some(e) = self.exponent() {
                    let c = wi.dot(reflect(self.wo, self.n));
                    if c > 0.0 {
                        let lobe = c.powf(e);
                        f += self.m.ks * ((e + 2.0) * 0.5 * FRAC_1_PI * lobe);
                        pdf += self.p_glossy * (e + 1.0) * 0.5 * FRAC_1_PI * lobe;
                    }
                }
            }
            _ => {}
        }
        (f * cos_i, pdf)
    }

    /// Samples the smooth part from `u_lobe` (uniform in [0, 1), picks the
    /// lobe) and `u` (the direction). `None` where the direction falls
    /// below the surface (the path ends: f is zero there). The weight is
    /// f·cos/pdf of the whole smooth part (not divided by the probability
    /// of choosing it).
    #[inline(always)]
    pub fn sample_smooth(&self, u_lobe: f32, u: Vec2) -> Option<BsdfSample> {
        if self.p_glossy == 0.0 && !matches!(self.m.surface, Surface::FresnelMirror) {
            // Lambertian alone: f·cos/pdf is Kd.
            let wi = cosine_hemisphere(self.n, u);
            let cos_i = wi.dot(self.n);
            if cos_i <= 0.0 || wi.dot(self.ng) <= 0.0 || self.kd == Rgb::ZERO {
                return None;
            }
            return Some(BsdfSample {
                wi,
                weight: self.kd,
                pdf: cos_i * FRAC_1_PI,
                transmitted: false,
                eta: 1.0,
            });
        }
        let wi = match self.exponent() {
            Some(e) if u_lobe < self.p_glossy => {
                let r = reflect(self.wo, self.n);
                let cos_a = u.x.powf(1.0 / (e + 1.0));
                let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
                let phi = 2.0 * PI * u.y;
                let (t, b) = lf_core::orthonormal_basis(r);
                (sin_a * phi.cos() * t + sin_a * phi.sin() * b + cos_a * r).normalize()
            }
            _ => cosine_hemisphere(self.n, u),
        };
        let (f_cos, pdf) = self.eval_smooth(wi);
        if pdf <= 0.0 || f_cos == Rgb::ZERO {
            return None;
        }
        Some(BsdfSample {
            wi,
            weight: f_cos / pdf,
            pdf,
            transmitted: false,
            eta: 1.0,
        })
    }

    /// Samples the delta part (mirror reflection, or glass reflection or
    /// refraction chosen by `u` in proportion to the Fresnel terms). The
    /// weight is the lobe's f·cos/pdf divided by
    /// [`Bsdf::delta_probability`]. `None` where the direction would
    /// cross the geometric surface the wrong way.
    #[inline]
    pub fn sample_delta(&self, u: f32) -> Option<BsdfSample> {
        let n = self.n;
        let mut eta_t = 1.0;
        let (wi, weight, transmitted) = match self.m.surface {
            Surface::Mirror | Surface::FresnelMirror => (reflect(self.wo, n), self.mirror_reflectance(), false),
            Surface::Glass { ior } => {
                let eta = if self.front { ior } else { 1.0 / ior };
                let (fr, cos_t) = fresnel_dielectric(self.cos_o, eta);
                if u < fr {
                    // Chosen with probability fr: weight fr / fr.
                    (reflect(self.wo, n), Rgb::ONE, false)
                } else {
                    let wi = -self.wo / eta + (self.cos_o / eta - cos_t) * n;
                    // (1 − fr)/(1 − fr), the radiance scale 1/η² of the
                    // crossing, and √Tf per crossing.
                    let tint = Rgb::new(self.m.tf.x.sqrt(), self.m.tf.y.sqrt(), self.m.tf.z.sqrt());
                    eta_t = eta;
                    (wi.normalize(), tint / (eta * eta), true)
                }
            }
            Surface::Diffuse | Surface::Glossy { .. } => return None,
        };
        let side = wi.dot(self.ng);
        if (transmitted && side >= 0.0) || (!transmitted && side <= 0.0) {
            return None;
        }
        let p = if matches!(self.m.surface, Surface::Glass { .. }) {
            1.0
        } else {
            self.p_delta.max(1e-12)
        };
        Some(BsdfSample {
            wi,
            weight: weight / p,
            pdf: 0.0,
            transmitted,
            eta: eta_t,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lf_core::Rng;

    /// Without a final normalisation the directions are still unit (to a
    /// few ulps) and above the surface, about every normal, those near the
    /// poles where the frame's formula changes sign included; and their
    /// mean cosine is 2/3, as for the cosine distribution.
    #[test]
    fn cosine_directions_are_unit_and_above_the_surface() {
        let mut rng = Rng::new(4, 0, 0);
        let mut normals = vec![Vec3::Z, -Vec3::Z, Vec3::X, Vec3::new(1e-4, 0.0, -1.0).normalize()];
        for _ in 0..200 {
            normals.push((rng.next_2d().extend(rng.next_f32()) * 2.0 - 1.0).normalize());
        }
        for n in normals {
            let mut cos = 0.0f64;
            let count = 2000;
            for _ in 0..count {
                let w = cosine_hemisphere(n, rng.next_2d());
                assert!((w.length() - 1.0).abs() < 1e-5, "n {n}, |w| {}", w.length());
                assert!(w.dot(n) >= -1e-6, "n {n}, w {w}");
                cos += w.dot(n) as f64;
            }
            let mean = cos / count as f64;
            // The cosine's standard deviation under the density is 0.236:
            // 5 standard errors.
            assert!(
                (mean - 2.0 / 3.0).abs() < 5.0 * 0.236 / (count as f64).sqrt(),
                "n {n}, mean cosine {mean}"
            );
        }
    }

    fn frame() -> (Vec3, Vec3) {
        (Vec3::Z, Vec3::Z)
    }

    fn dir(theta: f32, phi: f32) -> Vec3 {
        Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos())
    }

    /// ∫ f cos dωi over the sphere by stratified uniform sampling.
    fn albedo(m: &Material, wo: Vec3) -> Rgb {
        let (ng, ns) = frame();
        let b = Bsdf::new(m, m.kd, ng, ns, wo);
        let n = 400u32;
        let mut sum = Rgb::ZERO;
        for i in 0..n {
            for j in 0..n {
                let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
                let phi = 2.0 * PI * (j as f32 + 0.5) / n as f32;
                let r = (1.0 - z * z).max(0.0).sqrt();
                let wi = Vec3::new(r * phi.cos(), r * phi.sin(), z);
                sum += b.eval_smooth(wi).0;
            }
        }
        sum * (4.0 * PI / (n * n) as f32)
    }

    fn glossy(kd: f32, ks: f32, e: f32) -> Material {
        Material::new("g", Surface::Glossy { exponent: e }, Rgb::splat(kd), Rgb::splat(ks))
    }

    #[test]
    fn lobes_are_normalised_and_conserve_energy() {
        // A white Lambertian surface reflects everything.
        let white = Material::new("w", Surface::Diffuse, Rgb::ONE, Rgb::ZERO);
        let a = albedo(&white, dir(0.3, 0.2));
        assert!((a.x - 1.0).abs() < 2e-3, "{a}");
        // A normalised Phong lobe of albedo 1 reflects all at normal
        // incidence and less elsewhere; with Kd it never passes Kd + Ks.
        for e in [1.0, 10.0, 100.0] {
            let a0 = albedo(&glossy(0.0, 1.0, e), Vec3::Z).x;
            assert!((a0 - 1.0).abs() < 0.02, "exponent {e}: {a0}");
            for theta in [0.5f32, 1.0, 1.4] {
                let a = albedo(&glossy(0.4, 0.6, e), dir(theta, 0.7)).x;
                assert!(a <= 1.0 + 0.01, "exponent {e}, θ {theta}: {a}");
            }
        }
        // The Fresnel mirror's diffuse part plus its mirror stays ≤ 1.
        let fm = Material::new("f", Surface::FresnelMirror, Rgb::splat(0.9), Rgb::splat(0.1));
        for theta in [0.0f32, 0.8, 1.5] {
            let wo = dir(theta, 0.0);
            let b = Bsdf::new(&fm, fm.kd, Vec3::Z, Vec3::Z, wo);
            let mirror = 1.0 - 0.9 * schlick_pass(wo.z);
            let total = albedo(&fm, wo).x + mirror;
            assert!(total <= 1.0 + 0.01 && b.delta_probability() > 0.0, "θ {theta}: {total}");
        }
    }

    #[test]
    fn lobes_are_reciprocal() {
        let mut rng = Rng::new(3, 0, 0);
        for m in [
            glossy(0.3, 0.6, 20.0),
            Material::new("f", Surface::FresnelMirror, Rgb::splat(0.5), Rgb::splat(0.2)),
        ] {
            for _ in 0..200 {
                let a = dir(rng.next_f32() * 1.5, rng.next_f32() * 6.0);
                let b = dir(rng.next_f32() * 1.5, rng.next_f32() * 6.0);
                let fab = Bsdf::new(&m, m.kd, Vec3::Z, Vec3::Z, a).eval_smooth(b).0 / b.z;
                let fba = Bsdf::new(&m, m.kd, Vec3::Z, Vec3::Z, b).eval_smooth(a).0 / a.z;
                assert!(
                    (fab - fba).abs().max_element() < 1e-4 * (1.0 + fab.max_element()),
                    "{fab} {fba}"
                );
            }
        }
    }

    #[test]
    fn sampling_matches_the_evaluated_density() {
        // E[weight] over samples is the albedo computed by quadrature.
        let m = glossy(0.3, 0.6, 30.0);
        let wo = dir(0.6, 1.0);
        let b = Bsdf::new(&m, m.kd, Vec3::Z, Vec3::Z, wo);
        let n = 200_000;
        let mut sum = 0.0f64;
        for k in 0..n {
            let mut rng = Rng::new(9, 0, k);
            let [a, c, d, _] = rng.next_4d();
            if let Some(s) = b.sample_smooth(a, Vec2::new(c, d)) {
                sum += s.weight.x as f64;
                let (f, pdf) = b.eval_smooth(s.wi);
                assert!((pdf - s.pdf).abs() <= 1e-4 * pdf && (f / pdf - s.weight).abs().max_element() < 1e-3);
            }
        }
        let mean = sum / n as f64;
        let expect = albedo(&m, wo).x as f64;
        assert!((mean - expect).abs() < 0.01, "{mean} vs {expect}");
    }

    #[test]
    fn glass_of_index_one_passes_straight_through() {
        let g = Material::new("glass", Surface::Glass { ior: 1.0 }, Rgb::ZERO, Rgb::ZERO);
        let wo = dir(0.7, 0.3);
        let b = Bsdf::new(&g, g.kd, Vec3::Z, Vec3::Z, wo);
        assert_eq!(b.delta_probability(), 1.0);
        let s = b.sample_delta(0.5).unwrap();
        assert!(s.transmitted && (s.wi + wo).length() < 1e-5 && (s.weight - Rgb::ONE).length() < 1e-6);
    }

    #[test]
    fn glass_refracts_by_snell_and_reflects_by_fresnel() {
        let g = Material::new("glass", Surface::Glass { ior: 1.5 }, Rgb::ZERO, Rgb::ZERO);
        // Normal incidence: R = ((1.5 − 1)/(1.5 + 1))² = 0.04.
        assert!((fresnel_dielectric(1.0, 1.5).0 - 0.04).abs() < 1e-6);
        let theta = 0.6f32;
        let wo = dir(theta, 0.0);
        let b = Bsdf::new(&g, g.kd, Vec3::Z, Vec3::Z, wo);
        let (fr, _) = fresnel_dielectric(theta.cos(), 1.5);
        let s = b.sample_delta(0.99).unwrap();
        assert!(s.transmitted);
        // sin θt = sin θi / 1.5, on the far side.
        let sin_t = (s.wi.x * s.wi.x + s.wi.y * s.wi.y).sqrt();
        assert!((sin_t - theta.sin() / 1.5).abs() < 1e-5 && s.wi.z < 0.0);
        assert!((s.weight.x - 1.0 / 2.25).abs() < 1e-5);
        let r = b.sample_delta(0.5 * fr).unwrap();
        assert!(!r.transmitted && (r.wi - dir(theta, std::f32::consts::PI)).length() < 1e-5);
        // From inside beyond the critical angle: total internal reflection.
        let inside = Bsdf::new(&g, g.kd, Vec3::Z, Vec3::Z, -dir(1.0, 0.0));
        let t = inside.sample_delta(0.999).unwrap();
        assert!(!t.transmitted);
    }

    #[test]
    fn shading_normals_leak_no_light_and_leave_no_black_grazing() {
        // Shading normal tilted 60° from the geometric one; wo grazing the
        // geometric surface but below the shading one.
        let ns = dir(1.05, 0.0);
        let wo = dir(1.5, std::f32::consts::PI);
        let m = Material::new("w", Surface::Diffuse, Rgb::ONE, Rgb::ZERO);
        let b = Bsdf::new(&m, m.kd, Vec3::Z, ns, wo);
        assert!(b.normal().dot(wo) > 0.0);
        // Directions under the geometric surface get nothing.
        assert_eq!(b.eval_smooth(dir(2.0, 0.0)).0, Rgb::ZERO);
        // Some sampled directions stay above both: not black.
        let hits = (0..64)
            .filter_map(|k| b.sample_smooth(0.5, Vec2::new((k as f32 + 0.5) / 64.0, 0.37)))
            .count();
        assert!(hits > 0);
    }
}
