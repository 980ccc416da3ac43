//! The direction set of docs/METHOD.md §3.1: rings of polar angle on the upper
//! hemisphere, ring u holding 3u azimuths.

use std::f32::consts::{FRAC_PI_2, PI, TAU};

use glam::{Mat3, Vec3};

/// Smallest and largest accepted direction parameter m.
pub const M_RANGE: std::ops::RangeInclusive<u32> = 1..=10;

/// The number of directions D(m) = 1 + 3R(R+1)/2 with R = 2^(m−1).
pub fn direction_count(m: u32) -> u64 {
    let r = 1u64 << (m.max(1) - 1);
    1 + 3 * r * (r + 1) / 2
}

/// The discrete directions for one m: unit vectors on the upper hemisphere
/// with the rotation into each one's subfield frame.
#[derive(Debug, Clone)]
pub struct Directions {
    m: u32,
    r: u32,
    dirs: Vec<Vec3>,
    /// World → subfield frame (the direction becomes +z).
    frames: Vec<Mat3>,
}

impl Directions {
    /// The directions for `m` (1..=10).
    pub fn new(m: u32) -> Directions {
        assert!(M_RANGE.contains(&m), "m = {m} is outside {M_RANGE:?}");
        let r = 1u32 << (m - 1);
        let count = direction_count(m) as usize;
        let mut dirs = Vec::with_capacity(count);
        let mut frames = Vec::with_capacity(count);
        for u in 0..=r {
            let azimuths = if u == 0 { 1 } else { 3 * u };
            for v in 0..azimuths {
                let (phi, theta) = Self::angles_of(r, u, v);
                let (sp, cp) = if u == r { (1.0, 0.0) } else { phi.sin_cos() };
                let (st, ct) = theta.sin_cos();
                dirs.push(if u == 0 {
                    Vec3::Z
                } else {
                    Vec3::new(sp * ct, sp * st, cp)
                });
                // Rz(−θ) then Ry(−φ).
                frames.push(Mat3::from_rotation_y(-phi) * Mat3::from_rotation_z(-theta));
            }
        }
        debug_assert_eq!(dirs.len(), count);
        Directions { m, r, dirs, frames }
    }

    fn angles_of(r: u32, u: u32, v: u32) -> (f32, f32) {
        if u == 0 {
            (0.0, 0.0)
        } else {
            (FRAC_PI_2 * u as f32 / r as f32, TAU * v as f32 / (3 * u) as f32)
        }
    }

    /// The solid angle that one direction of ring `u` stands for, relative to
    /// the mean over all directions (so that the D(m) weights sum to D(m)):
    /// the ring's band of polar angle, φ_u ± π/(4R) (the pole a cap of
    /// radius π/(4R); the equator the half band above it, its lines
    /// appearing at θ and θ + π), shared by its 3u azimuths. Rings near the
    /// pole stand for up to 1.5 times the solid angle of those near the
    /// equator, so an unweighted mean over the directions is not an
    /// integral over the hemisphere (docs/METHOD.md §3.3).
    pub fn ring_weight(&self, u: u32) -> f32 {
        let r = self.r as f64;
        let half = std::f64::consts::PI / (4.0 * r);
        let tau = std::f64::consts::TAU;
        let omega = if u == 0 {
            tau * (1.0 - half.cos())
        } else if u == self.r {
            tau * half.sin() / (3.0 * r)
        } else {
            let phi = u as f64 * 2.0 * half;
            tau * ((phi - half).cos() - (phi + half).cos()) / (3.0 * u as f64)
        };
        (omega * self.dirs.len() as f64 / tau) as f32
    }

    /// The parameter m.
    pub fn m(&self) -> u32 {
        self.m
    }

    /// R = 2^(m−1), the number of rings below the pole.
    pub fn rings(&self) -> u32 {
        self.r
    }

    /// How many directions there are.
    pub fn len(&self) -> usize {
        self.dirs.len()
    }

    /// Always false: there is at least the vertical direction.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The flat index of (u, v).
    #[inline]
    pub fn index(u: u32, v: u32) -> usize {
        if u == 0 {
            0
        } else {
            (1 + 3 * (u - 1) * u / 2 + v) as usize
        }
    }

    /// The (u, v) of a flat index.
    pub fn uv(&self, index: usize) -> (u32, u32) {
        if index == 0 {
            return (0, 0);
        }
        let mut u = 1;
        while Self::index(u + 1, 0) <= index {
            u += 1;
        }
        (u, (index - Self::index(u, 0)) as u32)
    }

    /// The unit direction of an index (upper hemisphere).
    #[inline]
    pub fn dir(&self, index: usize) -> Vec3 {
        self.dirs[index]
    }

    /// The rotation from world coordinates into the frame of a direction's
    /// subfield, in which that direction is +z.
    #[inline]
    pub fn frame(&self, index: usize) -> &Mat3 {
        &self.frames[index]
    }

    /// The nearest discrete direction to the line of `w` (unit, either
    /// orientation), and whether `w` had to be flipped to reach the upper
    /// hemisphere. Rounds φ to the nearest ring, then θ to the nearest
    /// azimuth, as docs/METHOD.md §3.1 fixes.
    #[inline]
    pub fn nearest(&self, w: Vec3) -> (usize, bool) {
        let flip = w.z < 0.0;
        let w = if flip { -w } else { w };
        let phi = w.z.clamp(-1.0, 1.0).acos();
        let u = (phi * self.r as f32 / FRAC_PI_2).round() as u32;
        if u == 0 {
            return (0, flip);
        }
        let u = u.min(self.r);
        let mut theta = w.y.atan2(w.x);
        if theta < 0.0 {
            theta += TAU;
        }
        let ring = 3 * u;
        let v = ((theta * ring as f32 / TAU).round() as u32) % ring;
        (Self::index(u, v), flip)
    }

    /// Up to four directions around the line of `w` with bilinear weights in
    /// (φ, θ): the two nearest azimuths on each of the two rings that
    /// bracket φ (the pole is one direction). Weights sum to 1. `w` is unit,
    /// either orientation (it is flipped like [`Directions::nearest`]).
    pub fn neighbours(&self, w: Vec3) -> [(usize, f32); 4] {
        let w = if w.z < 0.0 { -w } else { w };
        let phi = w.z.clamp(-1.0, 1.0).acos();
        let uf = (phi * self.r as f32 / FRAC_PI_2).min(self.r as f32);
        let u0 = (uf.floor() as u32).min(self.r);
        let fu = if u0 == self.r { 0.0 } else { uf - u0 as f32 };
        let mut theta = w.y.atan2(w.x);
        if theta < 0.0 {
            theta += TAU;
        }
        let ring = |u: u32, weight: f32| -> [(usize, f32); 2] {
            if u == 0 {
                return [(0, weight), (0, 0.0)];
            }
            let count = 3 * u;
            let vf = theta * count as f32 / TAU;
            let v0 = vf.floor();
            let f = vf - v0;
            let v0 = (v0 as u32) % count;
            let v1 = (v0 + 1) % count;
            [
                (Self::index(u, v0), weight * (1.0 - f)),
                (Self::index(u, v1), weight * f),
            ]
        };
        let a = ring(u0, 1.0 - fu);
        let b = if fu > 0.0 { ring(u0 + 1, fu) } else { [(0, 0.0); 2] };
        [a[0], a[1], b[0], b[1]]
    }
}

/// The largest angle between a line and its nearest discrete direction is
/// about half a ring spacing; this is that spacing in radians, π/(2R).
pub fn ring_spacing(m: u32) -> f32 {
    PI / 2.0 / (1u32 << (m - 1)) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ring weights are the solid angles of a partition of the
    /// hemisphere: they sum to D(m), and each ring's share is its band's
    /// area over the hemisphere's 2π, measured here by Monte Carlo.
    #[test]
    fn ring_weights_partition_the_hemisphere() {
        for m in 1..=7 {
            let dirs = Directions::new(m);
            let r = dirs.rings();
            let sum: f64 = (0..=r)
                .map(|u| dirs.ring_weight(u) as f64 * if u == 0 { 1.0 } else { 3.0 * u as f64 })
                .sum();
            assert!((sum / dirs.len() as f64 - 1.0).abs() < 1e-5, "m {m}: {sum}");
        }
        let dirs = Directions::new(4);
        let r = dirs.rings();
        let mut rng = lf_core::Rng::new(11, 0, 0);
        let mut count = vec![0u32; r as usize + 1];
        let samples = 400_000;
        for _ in 0..samples {
            let u = rng.next_2d();
            // Uniform on the upper hemisphere: z uniform in [0, 1].
            let z = u.x;
            let phi = z.acos();
            let ring = ((phi * r as f32 / FRAC_PI_2).round() as usize).min(r as usize);
            count[ring] += 1;
        }
        for u in 0..=r {
            let per = if u == 0 { 1.0 } else { 3.0 * u as f64 };
            let want = dirs.ring_weight(u) as f64 * per / dirs.len() as f64;
            let got = count[u as usize] as f64 / samples as f64;
            assert!(
                (got - want).abs() < 0.004 + 0.03 * want,
                "ring {u}: {got} against {want}"
            );
        }
    }

    #[test]
    fn counts_follow_the_formula() {
        for (m, d) in [(1, 4), (2, 10), (3, 31), (6, 1585), (7, 6241)] {
            assert_eq!(direction_count(m), d, "m {m}");
            let dirs = Directions::new(m);
            assert_eq!(dirs.len() as u64, d);
            // Counted independently: 1 + Σ_{u=1..R} 3u.
            let r = 1u64 << (m - 1);
            assert_eq!(1 + (1..=r).map(|u| 3 * u).sum::<u64>(), d);
        }
    }

    #[test]
    fn index_uv_and_nearest_round_trip() {
        for m in 1..=6 {
            let dirs = Directions::new(m);
            for k in 0..dirs.len() {
                let (u, v) = dirs.uv(k);
                assert_eq!(Directions::index(u, v), k);
                let d = dirs.dir(k);
                assert!((d.length() - 1.0).abs() < 1e-5 && d.z >= -1e-6);
                assert_eq!(dirs.nearest(d).0, k, "m {m} index {k}");
                // The frame takes the direction to +z.
                assert!((*dirs.frame(k) * d - Vec3::Z).length() < 1e-5);
                // Either orientation of the line finds it.
                if d.z > 1e-3 {
                    assert_eq!(dirs.nearest(-d), (k, true));
                }
            }
        }
    }

    #[test]
    fn neighbour_weights_sum_to_one_and_hit_grid_directions_exactly() {
        let dirs = Directions::new(4);
        for k in 0..dirs.len() {
            let nb = dirs.neighbours(dirs.dir(k));
            let sum: f32 = nb.iter().map(|x| x.1).sum();
            assert!((sum - 1.0).abs() < 1e-5);
            let best = nb.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
            assert_eq!(best.0, k);
            assert!(best.1 > 0.999, "{k}: {nb:?}");
        }
    }
}
