use glam::{UVec2, Vec2, Vec3};
use lf_core::Ray;
use lf_scene::Bounds;

/// How far past the 45° border between two axes a slab's planes reach, as a
/// slope: a slab represents every line through the box whose slope against
/// its axis is at most `BLEND_SLOPE`, so that neighbouring slabs overlap and
/// views blend across the border instead of showing a seam.
pub const BLEND_SLOPE: f32 = 1.1;

/// Distance of the st plane from the uv plane (through the box centre), in
/// units of the box's half-extent along the slab's axis. Points at depth Δ
/// from the uv plane blur over st_spacing·Δ/distance; since the st rectangle
/// grows more slowly than the distance, a farther st plane blurs less
/// (2k(1+3)/(3M)+… ≈ 3.6/M box half-extents per unit depth at 3, against
/// 6.4/M with the st plane on the box face), and it sits near typical camera
/// distances.
pub const ST_DISTANCE: f32 = 3.0;

/// Relative padding of the scene box before slabs are placed around it, so
/// that no surface lies on a slab's st plane.
pub const BOX_PADDING: f32 = 0.01;

/// Depth-corrected reconstruction treats a sample as seeing the surface
/// point it is asked about when its stored depth is within this fraction of
/// the uv rectangle's half-diagonal of the expected distance (see
/// [`SlabGeometry::depth_tolerance`]); samples that see something else (an
/// occluder, or the background past an edge) are left out. Measured on the
/// Cornell box at st/uv 8/64: 0.005–0.01 gives the best views (+3.5 dB over
/// quadrilinear from the front), 0.03 loses 0.7 dB, 0.1 loses 2 dB.
pub const DEPTH_TOLERANCE: f32 = 0.01;

/// Which of the six slabs: the axis (0 = x, 1 = y, 2 = z) and the side of
/// the box its st plane is on. Slab (a, +) holds the light travelling in
/// the +a direction — what a camera on the +a side of the scene sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SlabId {
    /// 0, 1 or 2 for x, y, z.
    pub axis: u8,
    /// Whether the st plane is on the positive side.
    pub positive: bool,
}

impl SlabId {
    /// All six, in file order: +x, −x, +y, −y, +z, −z.
    pub const ALL: [SlabId; 6] = [
        SlabId {
            axis: 0,
            positive: true,
        },
        SlabId {
            axis: 0,
            positive: false,
        },
        SlabId {
            axis: 1,
            positive: true,
        },
        SlabId {
            axis: 1,
            positive: false,
        },
        SlabId {
            axis: 2,
            positive: true,
        },
        SlabId {
            axis: 2,
            positive: false,
        },
    ];

    /// Position in [`SlabId::ALL`].
    pub fn index(self) -> usize {
        self.axis as usize * 2 + usize::from(!self.positive)
    }

    /// Name as on the command line and in files: `+x`, `-z`, …
    pub fn name(self) -> &'static str {
        ["+x", "-x", "+y", "-y", "+z", "-z"][self.index()]
    }

    /// Parses a name written by [`SlabId::name`].
    pub fn parse(s: &str) -> Option<SlabId> {
        SlabId::ALL.into_iter().find(|id| id.name() == s)
    }

    /// Parses a comma-separated list (`all` for every slab).
    pub fn parse_list(s: &str) -> Result<Vec<SlabId>, String> {
        if s.trim() == "all" {
            return Ok(SlabId::ALL.to_vec());
        }
        let mut out = Vec::new();
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let id = SlabId::parse(part).ok_or_else(|| {
                format!("unknown slab `{part}`: use a comma-separated list of +x,-x,+y,-y,+z,-z or `all`")
            })?;
            if !out.contains(&id) {
                out.push(id);
            }
        }
        if out.is_empty() {
            return Err("the slab list is empty".into());
        }
        out.sort_by_key(|id| id.index());
        Ok(out)
    }

    /// Unit normal of the planes, pointing to the st side.
    pub fn normal(self) -> Vec3 {
        let mut n = Vec3::ZERO;
        n[self.axis as usize] = if self.positive { 1.0 } else { -1.0 };
        n
    }

    /// In-plane axes (e1, e2): seen from the st side looking at the scene,
    /// e1 points right and e2 up, so that each st image reads upright.
    /// e1 × e2 = normal.
    pub fn plane_axes(self) -> (Vec3, Vec3) {
        match (self.axis, self.positive) {
            (0, true) => (-Vec3::Z, Vec3::Y),
            (0, false) => (Vec3::Z, Vec3::Y),
            (1, true) => (Vec3::X, -Vec3::Z),
            (1, false) => (Vec3::X, Vec3::Z),
            (2, true) => (Vec3::X, Vec3::Y),
            _ => (-Vec3::X, Vec3::Y),
        }
    }
}

/// What placed a slab's planes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SlabKind {
    /// One of the six slabs around a scene's box ([`SlabGeometry::new`]):
    /// its planes follow from the box and it blends with its neighbours
    /// across the 45° borders.
    Box(SlabId),
    /// Any pair of parallel planes, given explicitly
    /// ([`SlabGeometry::plane`]): a camera rig's, with the camera plane as
    /// st and the plane of zero disparity as uv. It takes every ray that
    /// looks through it towards the uv side, at full weight.
    Plane,
}

impl SlabKind {
    /// The box slab, if this is one.
    pub fn box_id(self) -> Option<SlabId> {
        match self {
            SlabKind::Box(id) => Some(id),
            SlabKind::Plane => None,
        }
    }
}

/// The geometry of one light slab: two parallel planes with a grid of
/// sample positions on each (cell centres), `m.x × m.y` on st and
/// `n.x × n.y` on uv. Box slabs ([`SlabGeometry::new`]) have the uv plane
/// through the box centre, the st plane [`ST_DISTANCE`] half-extents from
/// it on its side, and square grids; plane slabs
/// ([`SlabGeometry::plane`]) are placed as given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlabGeometry {
    /// What placed the planes.
    pub kind: SlabKind,
    /// Centre of the uv rectangle (for a box slab, of the padded scene box);
    /// origin of both planes' coordinates.
    pub center: Vec3,
    /// In-plane axis of s and u.
    pub e1: Vec3,
    /// In-plane axis of t and v.
    pub e2: Vec3,
    /// Plane normal (towards the st side).
    pub normal: Vec3,
    /// Distance from the uv plane (through `center`) to the st plane.
    pub st_distance: f32,
    /// Half-size of the st rectangle along (e1, e2).
    pub st_half: Vec2,
    /// Half-size of the uv rectangle along (e1, e2).
    pub uv_half: Vec2,
    /// st grid resolution (columns along e1, rows along e2).
    pub m: UVec2,
    /// uv grid resolution (columns along e1, rows along e2).
    pub n: UVec2,
}

/// Continuous (s, t, u, v) coordinates of a line in a slab, in grid units:
/// sample i sits at coordinate i.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridCoords {
    /// s, in st cells.
    pub s: f32,
    /// t, in st cells.
    pub t: f32,
    /// u, in uv cells.
    pub u: f32,
    /// v, in uv cells.
    pub v: f32,
    /// Ray parameter at which the query ray meets the st plane.
    pub t_st: f32,
}

/// The box the slabs are placed around: the scene bounds padded by
/// [`BOX_PADDING`] of the largest extent.
pub fn padded_box(bounds: Bounds) -> Bounds {
    let pad = BOX_PADDING * (bounds.max - bounds.min).max_element().max(1e-6);
    Bounds {
        min: bounds.min - Vec3::splat(pad),
        max: bounds.max + Vec3::splat(pad),
    }
}

impl SlabGeometry {
    /// Places slab `id` around the (already padded) box `b` so that it
    /// represents every line through `b` whose slope against the slab's axis
    /// is at most [`BLEND_SLOPE`]. With h the box's half-extent, a such line
    /// meets the plane at offset d from the centre within h_b + k(|d| + h_a)
    /// of the centre along each other axis b; the rectangles are sized so.
    pub fn new(id: SlabId, b: Bounds, m: u32, n: u32) -> SlabGeometry {
        let (e1, e2) = id.plane_axes();
        let h = b.half_extent();
        let a = id.axis as usize;
        let ha = h[a];
        let st_distance = ST_DISTANCE * ha;
        let k = BLEND_SLOPE;
        let h1 = e1.abs().dot(h);
        let h2 = e2.abs().dot(h);
        SlabGeometry {
            kind: SlabKind::Box(id),
            center: b.center(),
            e1,
            e2,
            normal: id.normal(),
            st_distance,
            st_half: Vec2::new(h1 + k * (st_distance + ha), h2 + k * (st_distance + ha)),
            uv_half: Vec2::new(h1 + k * ha, h2 + k * ha),
            m: UVec2::splat(m),
            n: UVec2::splat(n),
        }
    }

    /// A slab of two parallel planes placed as given: the uv rectangle
    /// centred on `center` and spanned by the unit axes `e1`, `e2` (e1 × e2
    /// is the normal, towards the st side), the st rectangle `st_distance`
    /// along the normal, half-sizes `st_half`, `uv_half` along (e1, e2), and
    /// grids of `m` st and `n` uv samples. `None` unless every number is
    /// finite, the axes are orthonormal, the sizes and the distance positive
    /// and the grids non-empty.
    #[allow(clippy::too_many_arguments)]
    pub fn plane(
        center: Vec3,
        e1: Vec3,
        e2: Vec3,
        st_distance: f32,
        st_half: Vec2,
        uv_half: Vec2,
        m: UVec2,
        n: UVec2,
    ) -> Option<SlabGeometry> {
        let unit = |v: Vec3| v.is_finite() && (v.length() - 1.0).abs() < 1e-4;
        let ok = center.is_finite()
            && unit(e1)
            && unit(e2)
            && e1.dot(e2).abs() < 1e-4
            && st_distance.is_finite()
            && st_distance > 0.0
            && st_half.is_finite()
            && uv_half.is_finite()
            && st_half.min_element() > 0.0
            && uv_half.min_element() > 0.0
            && m.min_element() > 0
            && n.min_element() > 0;
        ok.then(|| SlabGeometry {
            kind: SlabKind::Plane,
            center,
            e1,
            e2,
            normal: e1.cross(e2).normalize(),
            st_distance,
            st_half,
            uv_half,
            m,
            n,
        })
    }

    /// Number of st images (grid nodes on st).
    #[inline]
    pub fn st_count(&self) -> usize {
        self.m.x as usize * self.m.y as usize
    }

    /// Number of samples per st image (grid nodes on uv).
    #[inline]
    pub fn uv_count(&self) -> usize {
        self.n.x as usize * self.n.y as usize
    }

    /// Number of samples, st nodes × uv nodes.
    pub fn sample_count(&self) -> usize {
        self.st_count() * self.uv_count()
    }

    /// Flat index of sample (i, j, k, l): st image (i, j), uv pixel (k, l).
    #[inline]
    pub fn index(&self, i: u32, j: u32, k: u32, l: u32) -> usize {
        ((j as usize * self.m.x as usize + i as usize) * self.n.y as usize + l as usize) * self.n.x as usize
            + k as usize
    }

    /// The point of the st plane at continuous grid coordinates (s, t).
    #[inline]
    pub fn st_point(&self, s: f32, t: f32) -> Vec3 {
        let x = ((2.0 * s + 1.0) / self.m.x as f32 - 1.0) * self.st_half.x;
        let y = ((2.0 * t + 1.0) / self.m.y as f32 - 1.0) * self.st_half.y;
        self.center + self.normal * self.st_distance + x * self.e1 + y * self.e2
    }

    /// The point of the uv plane at continuous grid coordinates (u, v).
    #[inline]
    pub fn uv_point(&self, u: f32, v: f32) -> Vec3 {
        let x = ((2.0 * u + 1.0) / self.n.x as f32 - 1.0) * self.uv_half.x;
        let y = ((2.0 * v + 1.0) / self.n.y as f32 - 1.0) * self.uv_half.y;
        self.center + x * self.e1 + y * self.e2
    }

    /// The viewing ray of the line (s, t, u, v): from the st point towards
    /// the uv point. The radiance stored for the line is what arrives at the
    /// st point along it.
    #[inline]
    pub fn line(&self, s: f32, t: f32, u: f32, v: f32) -> Ray {
        let o = self.st_point(s, t);
        Ray::new(o, self.uv_point(u, v) - o)
    }

    /// The continuous grid coordinates of the line of a viewing ray, or
    /// `None` when the ray does not look towards the scene from this slab's
    /// side (its direction must have a negative component along the normal).
    #[inline]
    pub fn coords(&self, ray: &Ray) -> Option<GridCoords> {
        let dn = ray.dir.dot(self.normal);
        if dn >= 0.0 {
            return None;
        }
        let rel = ray.origin - self.center;
        let on = rel.dot(self.normal);
        let t_st = (self.st_distance - on) / dn;
        let t_uv = -on / dn;
        let p_st = rel + ray.dir * t_st;
        let p_uv = rel + ray.dir * t_uv;
        let (m, n) = (self.m.as_vec2(), self.n.as_vec2());
        Some(GridCoords {
            s: (p_st.dot(self.e1) / self.st_half.x + 1.0) * 0.5 * m.x - 0.5,
            t: (p_st.dot(self.e2) / self.st_half.y + 1.0) * 0.5 * m.y - 0.5,
            u: (p_uv.dot(self.e1) / self.uv_half.x + 1.0) * 0.5 * n.x - 0.5,
            v: (p_uv.dot(self.e2) / self.uv_half.y + 1.0) * 0.5 * n.y - 0.5,
            t_st,
        })
    }

    /// Grid coordinates where the line through `origin` along `dir` (any
    /// length, either orientation) meets the plane at height `offset` above
    /// the uv plane, for a rectangle of half-size `half` and resolution `res`;
    /// `None` for a line parallel to the planes.
    #[inline]
    fn plane_coords(&self, origin: Vec3, dir: Vec3, offset: f32, half: Vec2, res: UVec2) -> Option<Vec2> {
        let dn = dir.dot(self.normal);
        if dn.abs() < 1e-12 {
            return None;
        }
        let rel = origin - self.center;
        let p = rel + dir * ((offset - rel.dot(self.normal)) / dn);
        let r = res.as_vec2();
        Some(Vec2::new(
            (p.dot(self.e1) / half.x + 1.0) * 0.5 * r.x - 0.5,
            (p.dot(self.e2) / half.y + 1.0) * 0.5 * r.y - 0.5,
        ))
    }

    /// Continuous (s, t) of the line through `origin` along `dir`.
    #[inline]
    pub fn st_coords_of(&self, origin: Vec3, dir: Vec3) -> Option<Vec2> {
        self.plane_coords(origin, dir, self.st_distance, self.st_half, self.m)
    }

    /// Continuous (u, v) of the line through `origin` along `dir`.
    #[inline]
    pub fn uv_coords_of(&self, origin: Vec3, dir: Vec3) -> Option<Vec2> {
        self.plane_coords(origin, dir, 0.0, self.uv_half, self.n)
    }

    /// Height of a point above the uv plane, along the normal.
    #[inline]
    pub fn height(&self, p: Vec3) -> f32 {
        (p - self.center).dot(self.normal)
    }

    /// Largest difference between a sample's stored depth and the distance
    /// at which depth-corrected reconstruction expects the surface, for the
    /// sample still to count as seeing that surface:
    /// [`DEPTH_TOLERANCE`] of the uv rectangle's half-diagonal.
    #[inline]
    pub fn depth_tolerance(&self) -> f32 {
        DEPTH_TOLERANCE * self.uv_half.length()
    }

    /// Blend weight of this slab for a viewing direction. A box slab: 1
    /// well inside its angular range, 0 outside, a smooth ramp across the
    /// border with the neighbouring slabs; weights of all six sum to 1 or
    /// more. A plane slab: 1 for every direction towards its uv side.
    #[inline]
    pub fn weight(&self, dir: Vec3) -> f32 {
        let id = match self.kind {
            SlabKind::Box(id) => id,
            SlabKind::Plane => return if dir.dot(self.normal) < 0.0 { 1.0 } else { 0.0 },
        };
        let a = id.axis as usize;
        let da = -dir[a] * if id.positive { 1.0 } else { -1.0 };
        if da <= 0.0 {
            return 0.0;
        }
        let other = dir[(a + 1) % 3].abs().max(dir[(a + 2) % 3].abs());
        if other == 0.0 {
            return 1.0;
        }
        let g = da / other;
        let (lo, hi) = (1.0 / BLEND_SLOPE, BLEND_SLOPE);
        let x = ((g - lo) / (hi - lo)).clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lf_core::Rng;

    fn test_box() -> Bounds {
        padded_box(Bounds {
            min: Vec3::new(-1.0, -0.5, -0.7),
            max: Vec3::new(0.8, 0.6, 0.9),
        })
    }

    #[test]
    fn index_line_index_round_trip() {
        let b = test_box();
        let mut rng = Rng::new(1, 2, 3);
        for id in SlabId::ALL {
            let g = SlabGeometry::new(id, b, 8, 32);
            for _ in 0..500 {
                let (s, t) = (rng.next_f32() * 7.0, rng.next_f32() * 7.0);
                let (u, v) = (rng.next_f32() * 31.0, rng.next_f32() * 31.0);
                let line = g.line(s, t, u, v);
                // The same line from another origin along it.
                let shifted = Ray {
                    origin: line.origin - 3.7 * line.dir,
                    dir: line.dir,
                };
                let c = g.coords(&shifted).expect("line looks into the scene");
                for (a, b) in [(c.s, s), (c.t, t), (c.u, u), (c.v, v)] {
                    assert!((a - b).abs() < 2e-3, "{id:?}: {a} vs {b}");
                }
                assert!((c.t_st - 3.7).abs() < 1e-3);
            }
        }
    }

    #[test]
    fn every_line_through_the_box_is_represented() {
        let b = test_box();
        let slabs: Vec<SlabGeometry> = SlabId::ALL.iter().map(|&id| SlabGeometry::new(id, b, 4, 16)).collect();
        let mut rng = Rng::new(9, 9, 9);
        for _ in 0..20_000 {
            // A random point in the box and a uniformly random direction.
            let p = b.min + (b.max - b.min) * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
            let z = 2.0 * rng.next_f32() - 1.0;
            let phi = std::f32::consts::TAU * rng.next_f32();
            let r = (1.0 - z * z).sqrt();
            let d = Vec3::new(r * phi.cos(), r * phi.sin(), z);
            let ray = Ray {
                origin: p - 10.0 * d,
                dir: d,
            };
            let mut covered_weight = 0.0;
            for g in &slabs {
                let w = g.weight(d);
                if w > 0.0 {
                    let c = g.coords(&ray).expect("weighted slab must face the ray");
                    let inside = |x: f32, n: u32| x >= -0.5 && x <= n as f32 - 0.5;
                    assert!(
                        inside(c.s, g.m.x) && inside(c.t, g.m.y) && inside(c.u, g.n.x) && inside(c.v, g.n.y),
                        "slab {:?} has weight {w} but does not contain the line: {c:?}",
                        g.kind
                    );
                    covered_weight += w;
                }
            }
            assert!(covered_weight >= 0.5, "line {d} through {p} is represented by no slab");
        }
    }

    #[test]
    fn plane_axes_are_right_handed_and_slab_lists_parse() {
        for id in SlabId::ALL {
            let (e1, e2) = id.plane_axes();
            assert!((e1.cross(e2) - id.normal()).length() < 1e-6, "{id:?}");
            assert_eq!(SlabId::parse(id.name()), Some(id));
        }
        assert_eq!(
            SlabId::parse_list("-z, +x").unwrap(),
            vec![SlabId::ALL[0], SlabId::ALL[5]]
        );
        assert!(SlabId::parse_list("+w").unwrap_err().contains("+w"));
    }
}
