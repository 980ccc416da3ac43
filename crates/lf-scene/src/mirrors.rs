//! Planar mirrors: coplanar triangles of a perfect or Fresnel mirror, which
//! the path tracer samples light through (docs/METHOD.md §4, "Light by way
//! of a planar mirror"). Light reflected once by a plane comes from the
//! emitters' mirror images, so a point can be connected to an emitter by
//! way of the mirror as directly as to the emitter itself.

use glam::Vec3;

use crate::{Material, Surface, Triangle};

/// Most planar mirrors kept; the largest by area.
pub const MAX_MIRROR_PLANES: usize = 8;
/// Most triangles of one planar mirror (a point is tested against each).
pub const MAX_MIRROR_TRIANGLES: usize = 64;
/// Smallest share of the scene's mirror area a planar mirror must have to
/// be kept: a mirror of many small facets (a tessellated sphere) has no
/// plane worth sampling through.
pub const MIN_MIRROR_SHARE: f32 = 0.02;

/// One planar mirror: the plane n·x = offset and its triangles.
#[derive(Debug, Clone, PartialEq)]
pub struct MirrorPlane {
    /// Unit normal of the plane.
    pub normal: Vec3,
    /// n·x for points x of the plane.
    pub offset: f32,
    /// Total area of its triangles.
    pub area: f32,
    /// Its triangles (indices into [`crate::Scene::triangles`]).
    pub triangles: Vec<u32>,
}

impl MirrorPlane {
    /// Signed distance of `p` from the plane, along its normal.
    #[inline]
    pub fn distance(&self, p: Vec3) -> f32 {
        self.normal.dot(p) - self.offset
    }

    /// `p` reflected in the plane.
    #[inline]
    pub fn reflect_point(&self, p: Vec3) -> Vec3 {
        p - 2.0 * self.distance(p) * self.normal
    }

    /// The triangle of this mirror that point `p` of its plane lies in.
    #[inline]
    pub fn triangle_at(&self, triangles: &[Triangle], p: Vec3) -> Option<u32> {
        self.triangles.iter().copied().find(|&t| {
            let b = triangles[t as usize].barycentric(p);
            b.x >= 0.0 && b.y >= 0.0 && b.x + b.y <= 1.0
        })
    }
}

/// Whether triangles of `m` reflect as a planar mirror: a perfect mirror
/// part (`illum 3`, `5`), with no cut-out.
fn is_mirror(m: &Material) -> bool {
    matches!(m.surface, Surface::Mirror | Surface::FresnelMirror) && !m.has_cutout()
}

/// The planar mirrors of a scene and, per triangle, the index of its
/// mirror (`u32::MAX` for none; empty if there are none). Triangles are
/// grouped by plane (normals within 10⁻³ rad, offsets within 10⁻⁵ of the
/// scene's size `extent`); triangles whose vertex normals bend away from
/// the face (a smooth-shaded mirror reflects about them, not about the
/// plane) are left out.
pub(crate) fn find_mirror_planes(
    triangles: &[Triangle],
    normals: &[[Vec3; 3]],
    materials: &[Material],
    extent: f32,
) -> (Vec<MirrorPlane>, Vec<u32>) {
    let mut planes: Vec<MirrorPlane> = Vec::new();
    let tol = 1e-5 * extent.max(f32::MIN_POSITIVE);
    for (i, t) in triangles.iter().enumerate() {
        if !is_mirror(&materials[t.material as usize]) {
            continue;
        }
        if let Some(ns) = normals.get(i) {
            if ns.iter().any(|n| n.dot(t.normal).abs() < 1.0 - 1e-6) {
                continue;
            }
        }
        // One orientation per plane: its largest component positive.
        let a = t.normal.abs();
        let major = if a.x >= a.y && a.x >= a.z {
            t.normal.x
        } else if a.y >= a.z {
            t.normal.y
        } else {
            t.normal.z
        };
        let n = if major < 0.0 { -t.normal } else { t.normal };
        let d = n.dot(t.v0);
        match planes
            .iter_mut()
            .find(|p| p.normal.dot(n) > 1.0 - 5e-7 && (p.offset - d).abs() <= tol)
        {
            Some(p) => {
                p.area += t.area;
                p.triangles.push(i as u32);
            }
            None => planes.push(MirrorPlane {
                normal: n,
                offset: d,
                area: t.area,
                triangles: vec![i as u32],
            }),
        }
    }
    let total: f32 = planes.iter().map(|p| p.area).sum();
    planes.retain(|p| p.triangles.len() <= MAX_MIRROR_TRIANGLES && p.area >= MIN_MIRROR_SHARE * total);
    // Largest first; ties in the order found (deterministic).
    planes.sort_by(|a, b| b.area.total_cmp(&a.area));
    planes.truncate(MAX_MIRROR_PLANES);
    if planes.is_empty() {
        return (planes, Vec::new());
    }
    let mut of = vec![u32::MAX; triangles.len()];
    for (k, p) in planes.iter().enumerate() {
        for &t in &p.triangles {
            of[t as usize] = k as u32;
        }
    }
    (planes, of)
}
