use glam::Vec2;
use lf_core::Rgb;

use crate::texture::TextureMap;

/// How a surface scatters light: the MTL illumination models, as
/// docs/FORMAT.md maps them. Every model has the diffuse part `Kd`
/// (Lambertian) except [`Surface::Glass`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Surface {
    /// `illum 0`, `1`: Lambertian `Kd` only (`Ks` ignored).
    Diffuse,
    /// `illum 2`: `Kd` plus a glossy lobe of albedo `Ks`, the normalised
    /// (energy-conserving, reciprocal) Phong lobe of exponent `Ns`:
    /// f = Ks·(n + 2)/(2π)·cos^n α, α the angle between the incident
    /// direction and the mirror direction of the outgoing one.
    Glossy {
        /// The Phong exponent (MTL `Ns`, ≥ 0).
        exponent: f32,
    },
    /// `illum 3`, `8`: `Kd` plus a perfect mirror of reflectance `Ks`.
    Mirror,
    /// `illum 5`: `Kd` under a perfect mirror whose reflectance rises with
    /// the angle by Schlick's Fresnel approximation from `Ks` at normal
    /// incidence to 1 at grazing; the diffuse part gets what the coating
    /// transmits, on the way in and out (so it stays reciprocal).
    FresnelMirror,
    /// `illum 4`, `6`, `7`, `9`: a smooth dielectric (glass) of index of
    /// refraction `Ni`: reflection and refraction weighted by the exact
    /// Fresnel equations; each crossing of the surface passes √`Tf`, so a
    /// closed object passes `Tf`.
    Glass {
        /// Index of refraction inside (MTL `Ni`); outside is 1.
        ior: f32,
    },
}

/// A surface material, with the meaning docs/METHOD.md §1 and
/// docs/FORMAT.md fix: a scattering model ([`Surface`]) with its colours,
/// optional textures, emission (`Ke`, diffuse, on the side of the normal;
/// an emitter also scatters as its model says) and opacity (`d`, `map_d`:
/// cut-outs).
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    /// Name from the MTL file.
    pub name: String,
    /// The scattering model.
    pub surface: Surface,
    /// Diffuse reflectance (multiplied by `map_kd` where given).
    pub kd: Rgb,
    /// Specular reflectance: the glossy lobe's albedo, the mirror's
    /// reflectance, or the Fresnel mirror's reflectance at normal incidence.
    pub ks: Rgb,
    /// Emitted radiance, zero for non-emitters (multiplied by `map_ke`).
    pub ke: Rgb,
    /// Transmission filter of glass (MTL `Tf`).
    pub tf: Rgb,
    /// Opacity (MTL `d`, multiplied by `map_d`): where below 1 a ray passes
    /// the surface with probability 1 − opacity. Not used by glass.
    pub opacity: f32,
    /// Whether emission leaves both sides (MTL key `two_sided 1`); otherwise
    /// only the side the normal faces (counter-clockwise winding) emits.
    pub two_sided: bool,
    /// `map_Kd`: diffuse colour texture.
    pub map_kd: Option<TextureMap>,
    /// `map_Ke`: emission texture.
    pub map_ke: Option<TextureMap>,
    /// `map_d`: opacity texture (alpha, or luminance without alpha).
    pub map_d: Option<TextureMap>,
}

impl Default for Material {
    /// The material given to faces without one: grey diffuse, Kd 0.5.
    fn default() -> Self {
        Material {
            name: "default".into(),
            surface: Surface::Diffuse,
            kd: Rgb::splat(0.5),
            ks: Rgb::ZERO,
            ke: Rgb::ZERO,
            tf: Rgb::ONE,
            opacity: 1.0,
            two_sided: false,
            map_kd: None,
            map_ke: None,
            map_d: None,
        }
    }
}

impl Material {
    /// A material of `surface` with diffuse `kd` and specular `ks` (no
    /// emission, no textures).
    pub fn new(name: &str, surface: Surface, kd: Rgb, ks: Rgb) -> Material {
        Material {
            name: name.into(),
            surface,
            kd,
            ks,
            ..Material::default()
        }
    }

    /// A perfect mirror of reflectance `ks` over diffuse `kd`.
    pub fn mirror(name: &str, kd: Rgb, ks: Rgb) -> Material {
        Material::new(name, Surface::Mirror, kd, ks)
    }

    /// Whether this material emits light.
    pub fn is_emitter(&self) -> bool {
        self.ke.max_element() > 0.0
    }

    /// Whether some of the light it scatters leaves in one direction only
    /// (a mirror or glass): such surfaces look different from every view.
    pub fn has_delta(&self) -> bool {
        match self.surface {
            Surface::Mirror => self.ks.max_element() > 0.0,
            Surface::FresnelMirror | Surface::Glass { .. } => true,
            Surface::Diffuse | Surface::Glossy { .. } => false,
        }
    }

    /// Whether its reflection depends on the direction it is seen from:
    /// any mirror, glass or glossy part.
    pub fn view_dependent(&self) -> bool {
        match self.surface {
            Surface::Diffuse => false,
            Surface::Glossy { .. } | Surface::Mirror => self.ks.max_element() > 0.0,
            Surface::FresnelMirror | Surface::Glass { .. } => true,
        }
    }

    /// Whether it is Lambertian only, untextured and opaque: the case the
    /// path tracer's fast path takes.
    pub fn is_plain_diffuse(&self) -> bool {
        !self.view_dependent() && self.map_kd.is_none() && !self.has_cutout()
    }

    /// Whether rays may pass it (`d` < 1 or `map_d`; never for glass).
    pub fn has_cutout(&self) -> bool {
        !matches!(self.surface, Surface::Glass { .. }) && (self.opacity < 1.0 || self.map_d.is_some())
    }

    /// The diffuse reflectance at texture coordinates `uv`.
    #[inline]
    pub fn kd_at(&self, uv: Vec2) -> Rgb {
        match &self.map_kd {
            Some(m) => self.kd * m.lookup(uv).truncate(),
            None => self.kd,
        }
    }

    /// The emitted radiance (front side) at texture coordinates `uv`.
    #[inline]
    pub fn ke_at(&self, uv: Vec2) -> Rgb {
        match &self.map_ke {
            Some(m) => self.ke * m.lookup(uv).truncate(),
            None => self.ke,
        }
    }

    /// The opacity at texture coordinates `uv`, in [0, 1].
    #[inline]
    pub fn opacity_at(&self, uv: Vec2) -> f32 {
        let d = match &self.map_d {
            Some(m) => self.opacity * m.scalar(uv),
            None => self.opacity,
        };
        d.clamp(0.0, 1.0)
    }

    /// Whether emission leaves towards a direction making cosine `cos_out`
    /// with the surface normal.
    #[inline]
    pub fn emits_towards(&self, cos_out: f32) -> bool {
        cos_out > 0.0 || (self.two_sided && cos_out < 0.0)
    }

    /// Radiance emitted towards a direction making cosine `cos_out` with the
    /// surface normal (untextured: `Ke` itself).
    #[inline]
    pub fn emitted(&self, cos_out: f32) -> Rgb {
        if self.emits_towards(cos_out) {
            self.ke
        } else {
            Rgb::ZERO
        }
    }

    /// The material without its textures (for a geometry proxy).
    pub fn without_maps(&self) -> Material {
        Material {
            map_kd: None,
            map_ke: None,
            map_d: None,
            ..self.clone()
        }
    }

    /// Largest accepted emitted radiance (per channel): beyond it the
    /// emitters' total power leaves f32.
    pub const MAX_KE: f32 = 1e12;
    /// Largest accepted Phong exponent (MTL `Ns`); sharper lobes are
    /// mirrors in all but name.
    pub const MAX_EXPONENT: f32 = 1e5;
    /// Accepted range of the index of refraction (MTL `Ni`), as the MTL
    /// specification gives it.
    pub const IOR_RANGE: (f32, f32) = (0.001, 10.0);

    /// Checks that every coefficient is finite and in range (colours ≥ 0,
    /// Ke at most [`Material::MAX_KE`], opacity in [0, 1], exponent and
    /// index of refraction in their ranges); the message names the
    /// material and the key.
    pub fn validate(&self) -> Result<(), String> {
        for (key, v) in [("Kd", self.kd), ("Ks", self.ks), ("Ke", self.ke), ("Tf", self.tf)] {
            if !(v.is_finite() && v.min_element() >= 0.0) {
                return Err(format!(
                    "material `{}`: {key} {} {} {} must be finite and ≥ 0",
                    self.name, v.x, v.y, v.z
                ));
            }
        }
        if self.ke.max_element() > Self::MAX_KE {
            return Err(format!(
                "material `{}`: Ke {} {} {} exceeds {:e}",
                self.name,
                self.ke.x,
                self.ke.y,
                self.ke.z,
                Self::MAX_KE
            ));
        }
        if !(0.0..=1.0).contains(&self.opacity) {
            return Err(format!(
                "material `{}`: d {} must lie in [0, 1]",
                self.name, self.opacity
            ));
        }
        match self.surface {
            Surface::Glossy { exponent } if !(0.0..=Self::MAX_EXPONENT).contains(&exponent) => Err(format!(
                "material `{}`: Ns {exponent} must lie in [0, {:e}]",
                self.name,
                Self::MAX_EXPONENT
            )),
            Surface::Glass { ior } if !(Self::IOR_RANGE.0..=Self::IOR_RANGE.1).contains(&ior) => Err(format!(
                "material `{}`: Ni {ior} must lie in [{}, {}]",
                self.name,
                Self::IOR_RANGE.0,
                Self::IOR_RANGE.1
            )),
            _ => Ok(()),
        }
    }

    /// Scales the reflectances down where they would create energy: Kd + Ks
    /// above 1 in a channel (for the models that have both), Tf above 1 for
    /// glass. Textures multiply Kd by at most 1, so they keep the bound.
    /// Returns whether anything changed.
    pub fn clamp_energy(&mut self) -> bool {
        let mut changed = false;
        let ks_counts = !matches!(self.surface, Surface::Diffuse | Surface::Glass { .. });
        let sum = if ks_counts { self.kd + self.ks } else { self.kd };
        let m = sum.max_element();
        if m > 1.0 {
            self.kd /= m;
            if ks_counts {
                self.ks /= m;
            }
            changed = true;
        }
        if let Surface::Glass { .. } = self.surface {
            let t = self.tf.max_element();
            if t > 1.0 {
                self.tf /= t;
                changed = true;
            }
        }
        changed
    }
}
