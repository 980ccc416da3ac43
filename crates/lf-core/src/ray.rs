use glam::Vec3;

/// A ray: an origin and a unit direction. Radiance "along" a ray, as a
/// [`crate::RadianceField`] answers it, is the radiance arriving at the
/// origin from the direction `dir` (what a camera at the origin sees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Origin.
    pub origin: Vec3,
    /// Unit direction.
    pub dir: Vec3,
}

impl Ray {
    /// A ray from `origin` along `dir`, which is normalised here.
    #[inline]
    pub fn new(origin: Vec3, dir: Vec3) -> Ray {
        Ray {
            origin,
            dir: dir.normalize(),
        }
    }

    /// The point at parameter `t` (a distance, since `dir` is unit).
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + t * self.dir
    }
}
