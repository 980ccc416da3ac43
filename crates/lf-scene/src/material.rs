use lf_core::Rgb;

/// A surface material, with the meaning docs/METHOD.md §1 fixes: `Kd` diffuse
/// (Lambertian) reflectance, `Ks` perfect-mirror reflectance, `Ke` emitted
/// radiance (diffuse, on the side of the normal; an emitter also reflects
/// with its `Kd`).
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    /// Name from the MTL file.
    pub name: String,
    /// Diffuse reflectance.
    pub kd: Rgb,
    /// Mirror reflectance.
    pub ks: Rgb,
    /// Emitted radiance (zero for non-emitters).
    pub ke: Rgb,
    /// Whether emission leaves both sides (MTL key `two_sided 1`); otherwise
    /// only the side the normal faces (counter-clockwise winding) emits.
    pub two_sided: bool,
}

impl Default for Material {
    /// The material given to faces without one: grey diffuse, Kd 0.5.
    fn default() -> Self {
        Material {
            name: "default".into(),
            kd: Rgb::splat(0.5),
            ks: Rgb::ZERO,
            ke: Rgb::ZERO,
            two_sided: false,
        }
    }
}

impl Material {
    /// Whether this material emits light.
    pub fn is_emitter(&self) -> bool {
        self.ke.max_element() > 0.0
    }

    /// Whether this material has a mirror component.
    pub fn is_specular(&self) -> bool {
        self.ks.max_element() > 0.0
    }

    /// Radiance emitted towards a direction making cosine `cos_out` with the
    /// surface normal.
    #[inline]
    pub fn emitted(&self, cos_out: f32) -> Rgb {
        if cos_out > 0.0 || (self.two_sided && cos_out < 0.0) {
            self.ke
        } else {
            Rgb::ZERO
        }
    }

    /// Largest accepted emitted radiance (per channel): beyond it the
    /// emitters' total power leaves f32.
    pub const MAX_KE: f32 = 1e12;

    /// Checks that every coefficient is finite and ≥ 0 (and Ke at most
    /// [`Material::MAX_KE`]); the message names the material and the key.
    pub fn validate(&self) -> Result<(), String> {
        for (key, v) in [("Kd", self.kd), ("Ks", self.ks), ("Ke", self.ke)] {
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
        Ok(())
    }

    /// Scales Kd and Ks down where their sum exceeds 1 in a channel, so that
    /// the material creates no energy. Returns whether anything changed.
    pub fn clamp_energy(&mut self) -> bool {
        let sum = self.kd + self.ks;
        let m = sum.max_element();
        if m > 1.0 {
            self.kd /= m;
            self.ks /= m;
            true
        } else {
            false
        }
    }
}
