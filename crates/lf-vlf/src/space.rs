//! The VLF ray space: n×n parallel rays in each of D(m) directions.

use glam::{Vec2, Vec3};
use lf_core::{Ray, RaySpace};

use crate::directions::{direction_count, Directions, M_RANGE};

/// Smallest and largest accepted grid parameter n.
pub const N_RANGE: std::ops::RangeInclusive<u32> = 2..=4096;

/// One discrete ray [i, j, u, v]: grid cell (i, j) of the subfield of
/// direction `dir` (the flat index of (u, v), see [`Directions::index`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct VlfRay {
    /// Column, 0..n.
    pub i: u32,
    /// Row, 0..n.
    pub j: u32,
    /// Direction index, 0..D(m).
    pub dir: u32,
}

/// Where a real line meets the ray space: its nearest discrete ray, the
/// eye's parameter along it and which way the real ray looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Located {
    /// The nearest discrete ray.
    pub ray: VlfRay,
    /// The flat ray index, (dir·n + j)·n + i.
    pub id: usize,
    /// The parameter t of the query origin projected on the discrete ray
    /// (0 at p, 1 at q; outside [0, 1] for origins outside the cube).
    pub t: f32,
    /// Whether the query ray runs from p towards q ("right").
    pub right: bool,
}

/// The ray space of docs/METHOD.md §3.1 in the cube [−1, 1]³.
#[derive(Debug, Clone)]
pub struct VlfSpace {
    n: u32,
    dirs: Directions,
}

impl VlfSpace {
    /// The space with grid `n` and direction parameter `m`; both must be in
    /// range ([`N_RANGE`], [`M_RANGE`]).
    pub fn new(n: u32, m: u32) -> VlfSpace {
        assert!(N_RANGE.contains(&n), "n = {n} is outside {N_RANGE:?}");
        assert!(M_RANGE.contains(&m), "m = {m} is outside {M_RANGE:?}");
        VlfSpace {
            n,
            dirs: Directions::new(m),
        }
    }

    /// Rays in a space of these parameters: n²·D(m).
    pub fn ray_count_of(n: u32, m: u32) -> u64 {
        (n as u64).pow(2) * direction_count(m)
    }

    /// The grid parameter n.
    pub fn n(&self) -> u32 {
        self.n
    }

    /// The direction parameter m.
    pub fn m(&self) -> u32 {
        self.dirs.m()
    }

    /// The directions.
    pub fn directions(&self) -> &Directions {
        &self.dirs
    }

    /// Rays per subfield, n².
    #[inline]
    pub fn per_subfield(&self) -> usize {
        (self.n as usize).pow(2)
    }

    /// The grid coordinate x_i = (2i+1)/n − 1 (also y_j).
    #[inline]
    pub fn coord(&self, i: u32) -> f32 {
        (2 * i + 1) as f32 / self.n as f32 - 1.0
    }

    /// The flat index of a ray.
    #[inline]
    pub fn id(&self, r: VlfRay) -> usize {
        (r.dir as usize * self.n as usize + r.j as usize) * self.n as usize + r.i as usize
    }

    /// The ray of a flat index.
    #[inline]
    pub fn ray_of(&self, id: usize) -> VlfRay {
        let n = self.n as usize;
        VlfRay {
            i: (id % n) as u32,
            j: ((id / n) % n) as u32,
            dir: (id / (n * n)) as u32,
        }
    }

    /// The world point at parameter t on a discrete ray: p + t(q − p).
    #[inline]
    pub fn point(&self, r: VlfRay, t: f32) -> Vec3 {
        let local = Vec3::new(self.coord(r.i), self.coord(r.j), 2.0 * t - 1.0);
        self.dirs.frame(r.dir as usize).transpose() * local
    }

    /// The continuous grid position of the line (origin, dir) in the
    /// subfield `d`, in cell units (cell (i, j) centred at (i, j)), the
    /// origin's parameter t and whether `dir` runs along +z there; `None`
    /// where the line is (nearly) perpendicular to the subfield's direction.
    #[inline]
    pub fn in_subfield(&self, d: usize, origin: Vec3, dir: Vec3) -> Option<(Vec2, f32, bool)> {
        let f = self.dirs.frame(d);
        let o = *f * origin;
        let w = *f * dir;
        if w.z.abs() < 1e-6 {
            return None;
        }
        let s = -o.z / w.z;
        let x = o.x + s * w.x;
        let y = o.y + s * w.y;
        let half = 0.5 * self.n as f32;
        Some((
            Vec2::new((x + 1.0) * half - 0.5, (y + 1.0) * half - 0.5),
            0.5 * (o.z + 1.0),
            w.z > 0.0,
        ))
    }

    /// The nearest discrete ray to a real ray (docs/METHOD.md §3.1), in constant
    /// time, or `None` where its line passes outside the grid.
    #[inline]
    pub fn locate(&self, origin: Vec3, dir: Vec3) -> Option<Located> {
        let (d, _) = self.dirs.nearest(dir);
        let (g, t, right) = self.in_subfield(d, origin, dir)?;
        let (fi, fj) = (g.x.round(), g.y.round());
        let n = self.n as f32;
        if !(fi >= 0.0 && fi < n && fj >= 0.0 && fj < n) {
            return None;
        }
        let ray = VlfRay {
            i: fi as u32,
            j: fj as u32,
            dir: d as u32,
        };
        Some(Located {
            ray,
            id: self.id(ray),
            t,
            right,
        })
    }
}

impl RaySpace for VlfSpace {
    type Index = VlfRay;

    fn ray_count(&self) -> u64 {
        Self::ray_count_of(self.n, self.m())
    }

    fn nearest(&self, ray: &Ray) -> Option<VlfRay> {
        self.locate(ray.origin, ray.dir).map(|l| l.ray)
    }

    /// The ray from p = (x_i, y_j, −1) towards q = (x_i, y_j, 1) of the
    /// subfield's frame, in world (normalised) coordinates.
    fn ray(&self, r: VlfRay) -> Ray {
        Ray {
            origin: self.point(r, 0.0),
            dir: self.dirs.dir(r.dir as usize),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lf_core::Rng;

    #[test]
    fn index_ray_nearest_round_trip() {
        let space = VlfSpace::new(6, 3);
        assert_eq!(space.ray_count(), 36 * 31);
        for id in 0..space.ray_count() as usize {
            let r = space.ray_of(id);
            assert_eq!(space.id(r), id);
            let ray = space.ray(r);
            assert_eq!(space.nearest(&ray), Some(r), "id {id}");
            // From a point in the middle, looking either way.
            let mid = ray.at(1.0);
            assert_eq!(space.nearest(&Ray::new(mid, ray.dir)), Some(r));
            if ray.dir.z > 1e-3 {
                let back = space.locate(mid, -ray.dir).unwrap();
                assert_eq!((back.ray, back.right), (r, false));
                assert!((back.t - 0.5).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn lines_outside_the_grid_have_no_ray() {
        let space = VlfSpace::new(8, 2);
        assert!(space.nearest(&Ray::new(Vec3::new(5.0, 5.0, 0.0), Vec3::Z)).is_none());
        assert!(space.nearest(&Ray::new(Vec3::new(0.3, -0.2, 9.0), -Vec3::Z)).is_some());
    }

    /// The mean angle between random lines and their nearest discrete ray's
    /// direction falls as m grows (roughly halving per step: the rings
    /// halve their spacing).
    #[test]
    fn angular_error_falls_with_m() {
        let mut rng = Rng::new(7, 0, 0);
        let lines: Vec<Vec3> = (0..4000)
            .map(|_| {
                let u = rng.next_2d();
                let z = 2.0 * u.x - 1.0;
                let r = (1.0 - z * z).max(0.0).sqrt();
                let a = std::f32::consts::TAU * u.y;
                Vec3::new(r * a.cos(), r * a.sin(), z)
            })
            .collect();
        let mut last = f32::INFINITY;
        for m in 1..=7 {
            let dirs = Directions::new(m);
            let mean = lines
                .iter()
                .map(|&w| {
                    let d = dirs.dir(dirs.nearest(w).0);
                    w.dot(d).abs().clamp(0.0, 1.0).acos()
                })
                .sum::<f32>()
                / lines.len() as f32;
            assert!(mean < last * 0.7, "m {m}: mean error {mean} not below {last}");
            assert!(mean < crate::directions::ring_spacing(m), "m {m}: {mean}");
            last = mean;
        }
    }
}
