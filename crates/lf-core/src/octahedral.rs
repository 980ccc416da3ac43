//! Unit normals in 16 bits: the octahedral mapping (Meyer et al. 2010,
//! "On floating-point normal vectors"), 8 bits per coordinate.

use glam::Vec3;

/// A non-zero, finite normal as 16 bits: its octahedral coordinates (x in
/// the high byte, y in the low byte), each in 255 steps over [−1, 1]; the
/// round trip is within about 1°.
#[inline]
pub fn oct_encode(normal: Vec3) -> u16 {
    let n = normal / normal.abs().element_sum();
    let (mut x, mut y) = (n.x, n.y);
    if n.z < 0.0 {
        (x, y) = ((1.0 - y.abs()) * x.signum(), (1.0 - x.abs()) * y.signum());
    }
    let q = |v: f32| (((v + 1.0) * 127.5).round() as u16).min(255);
    (q(x) << 8) | q(y)
}

/// The unit normal of an [`oct_encode`]d value.
#[inline(always)]
pub fn oct_decode(v: u16) -> Vec3 {
    let d = |v: u16| (v & 0xff) as f32 / 127.5 - 1.0;
    let (x, y) = (d(v >> 8), d(v));
    let z = 1.0 - x.abs() - y.abs();
    let (x, y) = if z < 0.0 {
        ((1.0 - y.abs()) * x.signum(), (1.0 - x.abs()) * y.signum())
    } else {
        (x, y)
    };
    Vec3::new(x, y, z).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Rng;

    /// Random unit normals survive the round trip within 1.2°.
    #[test]
    fn round_trip_within_a_degree() {
        let mut rng = Rng::new(3, 0, 0);
        for _ in 0..20000 {
            let u = rng.next_2d();
            let z = 2.0 * u.x - 1.0;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let a = std::f32::consts::TAU * u.y;
            let n = Vec3::new(r * a.cos(), r * a.sin(), z);
            let back = oct_decode(oct_encode(n));
            assert!(n.dot(back) > 1.2f32.to_radians().cos(), "{n} -> {back}");
        }
        for n in [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z] {
            assert!(oct_decode(oct_encode(n)).dot(n) > 0.9999, "{n}");
        }
    }
}
