use std::cell::RefCell;
use std::sync::Arc;

use glam::{Vec2, Vec3};
use lf_core::{disc_pattern, Aperture, FieldSample, Filter, RadianceField, Ray, RaySpace, Rgb, MAX_DISC_POINTS};

use crate::geometry::{GridCoords, SlabGeometry, SlabId};
use crate::proxy::{Proxy, ProxySurfaces, RaySurface, SeenSurface, EDGE_WEIGHT};
use crate::SlabParams;

/// One light slab in memory: its geometry and, for every sample (s_i, t_j,
/// u_k, v_l), the radiance along that line (mean of the paths from the st
/// node over the sample's uv cell) and the depth of the first surface along
/// the node's line, measured from the st plane (infinite where nothing is
/// hit). An empty `depth` means the slab stores none; with a geometry
/// proxy (`proxied`), depth and surfaces not stored are derived from it.
#[derive(Debug, Clone, PartialEq)]
pub struct LightSlab {
    /// Placement and resolution.
    pub geometry: SlabGeometry,
    /// Radiance per sample, in [`SlabGeometry::index`] order.
    pub rgb: Vec<[f32; 3]>,
    /// Depth per sample, same order; empty where the light field has none.
    pub depth: Vec<f32>,
    /// The surface each sample's line sees ([`pack_surface`]), same order;
    /// empty where the light field has none.
    pub surface: Vec<u32>,
    /// Depth and surfaces derived from the light field's geometry proxy
    /// (set by [`LightField::set_proxy`]), used where none are stored.
    pub proxied: Option<Arc<ProxySurfaces>>,
}

/// Largest difference, per octahedral coordinate (of 255 steps over
/// [−1, 1]), between the normals of two samples that see the same surface
/// in [`surfaces_agree`] (about 10° on a face).
pub const SURFACE_NORMAL_STEPS: i32 = 7;

/// The unit normal of a packed surface ([`pack_surface`]), `None` for 0.
#[inline(always)]
pub fn surface_normal(id: u32) -> Option<Vec3> {
    (id != 0).then(|| lf_core::oct_decode(id as u16))
}

/// A sample's surface as one word for reconstruction: 16 bits from its
/// denoising key ([`crate::SampleSurface`]) and its normal in octahedral
/// coordinates, 8 bits each. 0 where nothing is known (a view-dependent
/// surface, or nothing seen).
pub fn pack_surface(key: u32, normal: Vec3) -> u32 {
    if key == 0 || !normal.is_finite() || normal == Vec3::ZERO {
        return 0;
    }
    let k16 = ((key ^ (key >> 16)) & 0xffff).max(1);
    (k16 << 16) | lf_core::oct_encode(normal) as u32
}

/// Whether two packed surfaces ([`pack_surface`]) may be blended: either is
/// unknown, or they have the same key and normals within
/// [`SURFACE_NORMAL_STEPS`].
#[inline(always)]
pub fn surfaces_agree(a: u32, b: u32) -> bool {
    if a == b || a == 0 || b == 0 {
        return true;
    }
    let near = |s: u32| {
        let (x, y) = (((a >> s) & 0xff) as i32, ((b >> s) & 0xff) as i32);
        (x - y).abs() <= SURFACE_NORMAL_STEPS
    };
    (a >> 16) == (b >> 16) && near(8) && near(0)
}

/// Base index and fraction for linear interpolation at continuous grid
/// coordinate `x` over `n` samples (clamped to the outermost samples).
#[inline(always)]
pub(crate) fn lerp_index(x: f32, n: u32) -> (u32, f32) {
    if n < 2 {
        return (0, 0.0);
    }
    let x = x.clamp(0.0, (n - 1) as f32);
    let i = (x as u32).min(n - 2);
    (i, x - i as f32)
}

#[inline(always)]
fn nearest_index(x: f32, n: u32) -> u32 {
    (x + 0.5).clamp(0.0, (n - 1) as f32) as u32
}

/// Fixed-point refinements of each st sample's surface estimate in
/// depth-corrected reconstruction (each re-reads the depth where the
/// sample's line through the current estimate lands). Measured on the
/// Cornell box at 8/64: one refinement instead of two costs 0.8 dB.
const SURFACE_REFINEMENTS: usize = 2;

/// Quadrature points per square st cell of the aperture's footprint in
/// [`LightSlab::through_aperture`] (about 3.5 along each side of a cell, so
/// the bilinear weights of every covered st sample are well resolved).
const APERTURE_POINTS_PER_CELL: f32 = 12.0;

struct ApertureScratch {
    points: Vec<Vec2>,
    weights: Vec<f32>,
}

thread_local! {
    static SCRATCH: RefCell<ApertureScratch> = const { RefCell::new(ApertureScratch { points: Vec::new(), weights: Vec::new() }) };
}

/// A slab's frame for the arithmetic of depth correction: points as
/// (along e1, along e2, height above the uv plane), a viewing ray in those
/// coordinates, and the affine maps between plane positions and grid
/// coordinates. Lines from an st point through a point P then meet the uv
/// plane at st + (P.xy − st)·D/(D − P.z): no normalisation, one division.
pub(crate) struct Local {
    /// st distance D.
    d: f32,
    st_scale: Vec2,
    st_offset: Vec2,
    uv_scale: Vec2,
    uv_offset: Vec2,
    inv_uv_scale: Vec2,
    /// τ ([`SlabGeometry::depth_tolerance`]) and 1 / τ.
    tau: f32,
    inv_tau: f32,
    /// 1 / dir.z.
    inv_dz: f32,
    /// Ray origin and direction.
    pub(crate) o: Vec3,
    pub(crate) dir: Vec3,
}

impl Local {
    #[inline]
    pub(crate) fn new(g: &SlabGeometry, ray: &Ray) -> Local {
        let (m, n) = (g.m.as_vec2(), g.n.as_vec2());
        let rel = ray.origin - g.center;
        Local {
            d: g.st_distance,
            st_scale: 2.0 * g.st_half / m,
            st_offset: (Vec2::ONE / m - 1.0) * g.st_half,
            uv_scale: 2.0 * g.uv_half / n,
            uv_offset: (Vec2::ONE / n - 1.0) * g.uv_half,
            inv_uv_scale: n / (2.0 * g.uv_half),
            tau: g.depth_tolerance(),
            inv_tau: 1.0 / g.depth_tolerance(),
            inv_dz: 1.0 / ray.dir.dot(g.normal),
            o: Vec3::new(rel.dot(g.e1), rel.dot(g.e2), rel.dot(g.normal)),
            dir: Vec3::new(ray.dir.dot(g.e1), ray.dir.dot(g.e2), ray.dir.dot(g.normal)),
        }
    }

    /// Plane position of st sample (i, j).
    #[inline(always)]
    fn st(&self, i: u32, j: u32) -> Vec2 {
        Vec2::new(i as f32, j as f32) * self.st_scale + self.st_offset
    }

    /// Plane position of uv sample (k, l).
    #[inline(always)]
    fn uv_local(&self, k: u32, l: u32) -> Vec2 {
        Vec2::new(k as f32, l as f32) * self.uv_scale + self.uv_offset
    }

    /// The ray parameter and point at height `z`.
    #[inline(always)]
    fn at_height(&self, z: f32) -> (f32, Vec3) {
        let t = (z - self.o.z) * self.inv_dz;
        (t, self.o + self.dir * t)
    }

    /// uv grid coordinates of the line from st position `st` through `p`.
    #[inline(always)]
    fn uv_through(&self, st: Vec2, p: Vec3) -> Option<Vec2> {
        let den = self.d - p.z;
        if den.abs() < 1e-9 {
            return None;
        }
        let x = st + (p.truncate() - st) * (self.d / den);
        Some((x - self.uv_offset) * self.inv_uv_scale)
    }

    /// uv grid coordinates of the line from st position `st` parallel to
    /// the ray (through a point at infinity).
    #[inline(always)]
    fn uv_parallel(&self, st: Vec2) -> Option<Vec2> {
        if self.dir.z.abs() < 1e-12 {
            return None;
        }
        let x = st + self.dir.truncate() * (-self.d * self.inv_dz);
        Some((x - self.uv_offset) * self.inv_uv_scale)
    }
}

/// Read access to the samples of one light slab, and every reconstruction
/// filter built on it. [`LightSlab`] (samples in memory) implements it, and
/// so does a vector-quantised slab (samples decoded from a codebook on
/// demand): both run the same reconstruction code, so their views agree bit
/// for bit wherever their samples do.
pub trait SlabSamples: Sync {
    /// Placement and resolution.
    fn geometry(&self) -> &SlabGeometry;
    /// Whether per-sample depth is present (stored, or derived from a
    /// geometry proxy).
    fn has_depth(&self) -> bool;
    /// Radiance of sample (i, j, k, l).
    fn rgb_at(&self, i: u32, j: u32, k: u32, l: u32) -> Rgb;
    /// Depth of sample (i, j, k, l) from the st plane (infinite where the
    /// line meets nothing or the slab has no depth).
    fn depth_at(&self, i: u32, j: u32, k: u32, l: u32) -> f32;

    /// Radiance of the 2×2 uv block (k, l), (k+1, l), (k, l+1), (k+1, l+1)
    /// of st image (i, j), indices clamped to the grid. Implementations may
    /// override it with a faster gather.
    #[inline(always)]
    fn rgb_block(&self, i: u32, j: u32, k: u32, l: u32) -> [Rgb; 4] {
        let n = self.geometry().n - 1;
        let (k1, l1) = ((k + 1).min(n.x), (l + 1).min(n.y));
        [
            self.rgb_at(i, j, k, l),
            self.rgb_at(i, j, k1, l),
            self.rgb_at(i, j, k, l1),
            self.rgb_at(i, j, k1, l1),
        ]
    }

    /// The radiance of every sample, in [`SlabGeometry::index`] order,
    /// where the slab holds it so; `None` (the default) where it does not,
    /// as in a compressed slab. Depth correction then reads a block's
    /// samples straight from it.
    #[inline(always)]
    fn rgb_samples(&self) -> Option<&[[f32; 3]]> {
        None
    }

    /// Depth of the same 2×2 block as [`SlabSamples::rgb_block`].
    #[inline(always)]
    fn depth_block(&self, i: u32, j: u32, k: u32, l: u32) -> [f32; 4] {
        let n = self.geometry().n - 1;
        let (k1, l1) = ((k + 1).min(n.x), (l + 1).min(n.y));
        [
            self.depth_at(i, j, k, l),
            self.depth_at(i, j, k1, l),
            self.depth_at(i, j, k, l1),
            self.depth_at(i, j, k1, l1),
        ]
    }
    /// Whether per-sample surfaces ([`pack_surface`]) are present.
    fn has_surface(&self) -> bool {
        false
    }

    /// The depth and surfaces derived from the light field's geometry
    /// proxy, where it has one. With them, depth correction finds each
    /// viewing ray's surface point by one cast against the proxy
    /// ([`blend_radiance`]).
    fn proxied(&self) -> Option<&ProxySurfaces> {
        None
    }

    /// Packed surface of sample (i, j, k, l) (0, unknown, where the slab
    /// has none).
    #[inline(always)]
    fn surface_at(&self, _i: u32, _j: u32, _k: u32, _l: u32) -> u32 {
        0
    }

    /// Packed surfaces of the same 2×2 block as [`SlabSamples::rgb_block`].
    #[inline(always)]
    fn surface_block(&self, i: u32, j: u32, k: u32, l: u32) -> [u32; 4] {
        let n = self.geometry().n - 1;
        let (k1, l1) = ((k + 1).min(n.x), (l + 1).min(n.y));
        [
            self.surface_at(i, j, k, l),
            self.surface_at(i, j, k1, l),
            self.surface_at(i, j, k, l1),
            self.surface_at(i, j, k1, l1),
        ]
    }

    /// Whether the line with these coordinates lies inside both rectangles.
    #[inline]
    fn contains(&self, c: &GridCoords) -> bool {
        let g = self.geometry();
        let (m, n) = (g.m.as_vec2() - 0.5, g.n.as_vec2() - 0.5);
        c.s >= -0.5 && c.s <= m.x && c.t >= -0.5 && c.t <= m.y && c.u >= -0.5 && c.u <= n.x && c.v >= -0.5 && c.v <= n.y
    }

    /// The stored sample nearest to the coordinates.
    #[inline]
    fn nearest(&self, c: &GridCoords) -> (u32, u32, u32, u32) {
        let g = self.geometry();
        (
            nearest_index(c.s, g.m.x),
            nearest_index(c.t, g.m.y),
            nearest_index(c.u, g.n.x),
            nearest_index(c.v, g.n.y),
        )
    }

    /// Reconstructed radiance and depth (from the st plane) at the
    /// coordinates: nearest sample, or quadrilinear over the 16 neighbours.
    /// For depth correction, use [`LightSlab::reconstruct_depth_corrected`],
    /// which needs the viewing ray itself; asked for it here, this falls
    /// back to quadrilinear.
    #[inline]
    fn reconstruct(&self, c: &GridCoords, filter: Filter) -> (Rgb, f32) {
        let g = self.geometry();
        let (i, j, k, l) = self.nearest(c);
        let depth = self.depth_at(i, j, k, l);
        if filter == Filter::Nearest {
            return (self.rgb_at(i, j, k, l), depth);
        }
        let (i0, fs) = lerp_index(c.s, g.m.x);
        let (j0, ft) = lerp_index(c.t, g.m.y);
        let uv = Vec2::new(c.u, c.v);
        let mut sum = Rgb::ZERO;
        for (i, j, w_st) in st_corners(i0, j0, fs, ft) {
            if w_st == 0.0 {
                continue;
            }
            sample_uv(self, i, j, uv, false, w_st, &mut sum);
        }
        (sum, depth)
    }

    /// Where `ray` (whose grid coordinates are `c`) first meets a surface,
    /// as the stored depths place it: `Some(t)` along the ray, or `None`
    /// where the samples see nothing (the surface is at infinity) or the
    /// slab has no depth.
    ///
    /// Each of the (up to) four st samples around the ray gives an estimate
    /// (a fixed-point search along its own depth image); the answer is the
    /// nearest estimate that its own sample confirms (its line through the
    /// point meets a surface there), since the viewing ray stops at the
    /// first real surface. Where none is confirmed, the nearest finite
    /// estimate; where every sample sees nothing, infinity. With a geometry
    /// proxy, the proxy's surface along the ray ([`Proxy::surface`]).
    fn surface_on_ray(&self, ray: &Ray, c: &GridCoords) -> Option<f32> {
        if let Some(p) = self.proxied() {
            return p.proxy().seen(ray).0.map(|h| h.t);
        }
        if !self.has_depth() {
            return None;
        }
        surface_local(self, &Local::new(self.geometry(), ray), c)
    }

    /// Depth-corrected reconstruction (the lumigraph of Gortler et al.):
    /// find the surface point P that `ray` meets
    /// ([`LightSlab::surface_on_ray`]); for each of the four st samples
    /// around the ray, take the uv of that sample's line through P (instead
    /// of the viewing ray's uv) and interpolate bilinearly in uv there, with
    /// the st weights of quadrilinear.
    ///
    /// Depth discontinuities: each of the 16 samples is also weighted by how
    /// well its stored depth d agrees with the depth e at which its line
    /// should see P, max(0, 1 − ((d − e)/τ)²) with τ =
    /// [`SlabGeometry::depth_tolerance`] (both infinite counts as
    /// agreement): e is where the sample's line meets the plane through P
    /// with the sample's own stored normal (exact for planes, even at
    /// grazing angles), or, without stored surfaces, the distance from its
    /// st point to P. A sample that sees another surface (an occluder in
    /// front of P, or the background past an object's edge) drops out and
    /// the others are renormalised; where no sample agrees, all 16 are used
    /// with their plain weights. So edges stay sharp, with no mixing of
    /// foreground and background across them.
    ///
    /// Edges that depth cannot see: where the agreeing samples carry more
    /// than one packed surface ([`pack_surface`]; an emitter set into its
    /// ceiling, the two faces of a box's edge), the surface with the most
    /// total weight wins and only the samples that agree with it
    /// ([`surfaces_agree`]) are blended.
    ///
    /// Returns radiance and the distance along the ray to P (infinite for
    /// none). Without stored depth this is quadrilinear.
    fn reconstruct_depth_corrected(&self, ray: &Ray, c: &GridCoords) -> (Rgb, f32) {
        let surface = match self.proxied() {
            Some(p) => p.proxy().seen(ray).0,
            None => self.surface_on_ray(ray, c).map(RaySurface::at),
        };
        self.reconstruct_depth_corrected_at(ray, c, surface)
    }

    /// [`SlabSamples::reconstruct_depth_corrected`] with the ray's surface
    /// point already found, so that slabs that blend the same ray share one
    /// search or proxy cast: `surface` holds the distance along the ray (as
    /// [`SlabSamples::surface_on_ray`] gives it), and the packed surface
    /// ([`pack_surface`]) and proxy plane the ray sees there, 0 where
    /// unknown. A known surface (the proxy's) decides which samples are
    /// blended at edges that depth cannot see, instead of the vote among
    /// the samples; samples that meet the ray's plane need no depth test.
    fn reconstruct_depth_corrected_at(&self, ray: &Ray, c: &GridCoords, surface: Option<RaySurface>) -> (Rgb, f32) {
        let hit = surface;
        if !self.has_depth() {
            let (l, d) = self.reconstruct(c, Filter::Linear);
            return (l, c.t_st + d);
        }
        let loc = Local::new(self.geometry(), ray);
        match (self.proxied(), hit) {
            (Some(px), Some(hit)) if hit.surface != 0 => {
                if let Some(l) =
                    proxied_agreeing(self, px, &loc, c, hit).or_else(|| proxied_depth_corrected(self, px, &loc, c, hit))
                {
                    return (l, hit.t);
                }
            }
            (Some(px), None) => {
                if let Some(l) = proxied_miss(self, px, &loc, c) {
                    return (l, f32::INFINITY);
                }
            }
            _ => {}
        }
        depth_corrected_general(self, &loc, c, hit)
    }

    /// Radiance through a thin lens (the synthetic aperture of Isaksen,
    /// McMillan and Gortler): the mean over the lens disc of the radiance
    /// reconstructed along each lens ray, where for the lens rays the uv of
    /// every st sample is that of the sample's line through the pixel's
    /// focal point (so the focal plane is sharp and everything else blurs
    /// with its distance from it), and the st samples are interpolated
    /// bilinearly. That integral is a weighted sum over the st samples the
    /// aperture's footprint covers: each sample's weight is the mean of its
    /// bilinear weight over the footprint, computed with a quadrature of the
    /// lens disc ([`lf_core::disc_pattern`]) fine enough to resolve the st
    /// grid; each covered sample then costs one uv lookup (bilinear, or
    /// nearest for [`Filter::Nearest`]). Lens rays that leave the slab's st
    /// rectangle are left out. `None` where none is inside.
    fn through_aperture(&self, a: &Aperture, filter: Filter) -> Option<Rgb> {
        let g = self.geometry();
        let st_of = |p: Vec2| {
            let o = a.lens_point(p);
            g.st_coords_of(o, a.focus - o)
        };
        let c0 = st_of(Vec2::ZERO)?;
        let reach = [Vec2::X, Vec2::Y, -Vec2::X, -Vec2::Y]
            .into_iter()
            .filter_map(|p| st_of(p).map(|c| (c - c0).length()))
            .fold(0.0f32, f32::max);
        let count = ((APERTURE_POINTS_PER_CELL * reach * reach).ceil() as usize).clamp(1, MAX_DISC_POINTS);
        let (m, lim) = (g.m, g.m.as_vec2() - 0.5);
        SCRATCH.with_borrow_mut(|scratch| {
            scratch.points.clear();
            let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
            for p in disc_pattern(count) {
                let Some(c) = st_of(p) else { continue };
                if c.x < -0.5 || c.y < -0.5 || c.x > lim.x || c.y > lim.y {
                    continue;
                }
                lo = lo.min(c);
                hi = hi.max(c);
                scratch.points.push(c);
            }
            if scratch.points.is_empty() {
                return None;
            }
            // The st samples whose bilinear support the footprint touches.
            let (i_lo, j_lo) = (lerp_index(lo.x, m.x).0, lerp_index(lo.y, m.y).0);
            let (i_hi, j_hi) = (
                (lerp_index(hi.x, m.x).0 + 1).min(m.x - 1),
                (lerp_index(hi.y, m.y).0 + 1).min(m.y - 1),
            );
            let width = (i_hi - i_lo + 1) as usize;
            scratch.weights.clear();
            scratch.weights.resize(width * (j_hi - j_lo + 1) as usize, 0.0);
            let w_point = 1.0 / scratch.points.len() as f32;
            for c in &scratch.points {
                let (i0, fs) = lerp_index(c.x, m.x);
                let (j0, ft) = lerp_index(c.y, m.y);
                let at = (j0 - j_lo) as usize * width + (i0 - i_lo) as usize;
                // A grid one node wide has no second node (and weight 0
                // for it) along that axis.
                let (di, dj) = (usize::from(m.x > 1), if m.y > 1 { width } else { 0 });
                scratch.weights[at] += w_point * (1.0 - fs) * (1.0 - ft);
                scratch.weights[at + di] += w_point * fs * (1.0 - ft);
                scratch.weights[at + dj] += w_point * (1.0 - fs) * ft;
                scratch.weights[at + dj + di] += w_point * fs * ft;
            }
            let nearest = filter == Filter::Nearest;
            let mut sum = Rgb::ZERO;
            let mut wsum = 0.0;
            for (at, &w) in scratch.weights.iter().enumerate() {
                if w == 0.0 {
                    continue;
                }
                let (i, j) = (i_lo + (at % width) as u32, j_lo + (at / width) as u32);
                let st = g.st_point(i as f32, j as f32);
                let Some(uv) = g.uv_coords_of(st, a.focus - st) else {
                    continue;
                };
                sample_uv(self, i, j, uv, nearest, w, &mut sum);
                wsum += w;
            }
            (wsum > 0.0).then(|| sum / wsum)
        })
    }
}

/// The four st nodes around continuous st coordinates whose base indices
/// and fractions are (i0, fs) and (j0, ft) ([`lerp_index`]), with their
/// bilinear weights, in the order (i0, j0), (i0+1, j0), (i0, j0+1),
/// (i0+1, j0+1). Callers skip the nodes of weight 0 (which may lie past the
/// grid's last node).
#[inline(always)]
fn st_corners(i0: u32, j0: u32, fs: f32, ft: f32) -> [(u32, u32, f32); 4] {
    [
        (i0, j0, (1.0 - fs) * (1.0 - ft)),
        (i0 + 1, j0, fs * (1.0 - ft)),
        (i0, j0 + 1, (1.0 - fs) * ft),
        (i0 + 1, j0 + 1, fs * ft),
    ]
}

/// A packed surface's normal ([`surface_normal`]) in the slab's frame of
/// [`Local`].
#[inline(always)]
pub(crate) fn normal_local(g: &SlabGeometry, id: u32) -> Option<Vec3> {
    surface_normal(id).map(|n| Vec3::new(n.dot(g.e1), n.dot(g.e2), n.dot(g.normal)))
}

/// uv node of sample `q` (in [`SlabSamples::rgb_block`] order) of the
/// clamped block at (k0, l0).
#[inline(always)]
fn block_node(g: &SlabGeometry, k0: u32, l0: u32, q: usize) -> (u32, u32) {
    (
        if q & 1 == 0 { k0 } else { (k0 + 1).min(g.n.x - 1) },
        if q & 2 == 0 { l0 } else { (l0 + 1).min(g.n.y - 1) },
    )
}

/// How well a sample sees the viewing ray's point P, as the weight of
/// [`SlabSamples::reconstruct_depth_corrected`]: max(0, 1 − ((d − e)/τ)²)
/// for its depth `d` against the depth `e` its line (from st position `st`
/// through uv node `node`) would have at P, 1 where both are infinite.
/// Where the sample's surface normal `nl` (in the frame of [`Local`]) is
/// known, e is where its line meets the plane through P with that normal
/// (exact at grazing angles); else the distance from its st point to P.
/// Without P (a ray that sees nothing), e is infinite.
#[inline(always)]
fn sees_point(loc: &Local, p: Option<Vec3>, st: Vec2, node: (u32, u32), d: f32, nl: Option<Vec3>) -> f32 {
    let s3 = st.extend(loc.d);
    let expected = match p {
        None => f32::INFINITY,
        Some(p) => {
            let plane = nl.and_then(|nl| {
                let dir = (loc.uv_local(node.0, node.1).extend(0.0) - s3).normalize();
                let den = dir.dot(nl);
                (den.abs() > 1e-3).then(|| (p - s3).dot(nl) / den)
            });
            plane.unwrap_or_else(|| (p - s3).length())
        }
    };
    if expected.is_finite() {
        let x = (d - expected) * loc.inv_tau;
        (1.0 - x * x).max(0.0)
    } else if d.is_infinite() {
        1.0
    } else {
        0.0
    }
}

/// The samples of depth correction that see the ray's point: weight
/// (st × uv × agreement × edge), radiance and packed surface of each, and
/// whether they carry more than one surface.
struct Candidates<'a> {
    weight: &'a [f32],
    rgb: &'a [Rgb],
    surface: &'a [u32],
    mixed: bool,
}

impl Candidates<'_> {
    /// The blend of the candidates that see the winning surface: the ray's
    /// own (`seen`, where known and some candidate agrees with it), else,
    /// where they carry more than one surface (an emitter in its ceiling,
    /// the two faces of a box's edge, an albedo edge), the one with the
    /// most weight; so such edges neither bleed nor blur. `None` where no
    /// candidate has weight.
    fn blend(&self, seen: u32) -> Option<Rgb> {
        let (cw, cid) = (self.weight, self.surface);
        let winner = if seen != 0 && cid.iter().any(|&a| surfaces_agree(seen, a)) {
            seen
        } else if self.mixed {
            let mut best = (0.0f32, 0u32);
            for &a in cid {
                if a == 0 {
                    continue;
                }
                let support: f32 = cid
                    .iter()
                    .zip(cw)
                    .filter(|(&b, _)| surfaces_agree(a, b))
                    .map(|(_, &w)| w)
                    .sum();
                if support > best.0 {
                    best = (support, a);
                }
            }
            best.1
        } else {
            0
        };
        let (mut agree, mut agree_w) = (Rgb::ZERO, 0.0f32);
        for ((&id, &w), &l) in cid.iter().zip(cw).zip(self.rgb) {
            if surfaces_agree(winner, id) {
                agree += w * l;
                agree_w += w;
            }
        }
        (agree_w > 0.0).then(|| agree / agree_w)
    }
}

/// One st sample around a viewing ray that meets the proxy at P: its node
/// (i, j), st weight (not 0) and plane position, and where its line through
/// P meets the uv grid, as the base node and fractions of its bilinear
/// block.
struct ThroughPoint {
    i: u32,
    j: u32,
    w_st: f32,
    st: Vec2,
    k0: u32,
    fu: f32,
    l0: u32,
    fv: f32,
}

/// P, at distance `t` along the ray, and the st samples around the ray
/// (those of non-zero weight, in [`st_corners`] order) with the uv of
/// their lines through P: st + (P.xy − st)·D/(D − P.z), one division for
/// all four. `None` where P lies in the st plane.
#[inline(always)]
fn through_point(
    g: &SlabGeometry,
    loc: &Local,
    c: &GridCoords,
    t: f32,
) -> Option<(Vec3, impl Iterator<Item = ThroughPoint>)> {
    let p = loc.o + loc.dir * t;
    let den = loc.d - p.z;
    if den.abs() < 1e-9 {
        return None;
    }
    let scale = loc.d / den;
    let pxy = p.truncate();
    let (i0, fs) = lerp_index(c.s, g.m.x);
    let (j0, ft) = lerp_index(c.t, g.m.y);
    let (n, st_scale, st_offset, uv_offset, inv_uv_scale) =
        (g.n, loc.st_scale, loc.st_offset, loc.uv_offset, loc.inv_uv_scale);
    let corners = st_corners(i0, j0, fs, ft)
        .into_iter()
        .filter(|c| c.2 != 0.0)
        .map(move |(i, j, w_st)| {
            let st = Vec2::new(i as f32, j as f32) * st_scale + st_offset;
            let uv = (st + (pxy - st) * scale - uv_offset) * inv_uv_scale;
            let (k0, fu) = lerp_index(uv.x, n.x);
            let (l0, fv) = lerp_index(uv.y, n.y);
            ThroughPoint {
                i,
                j,
                w_st,
                st,
                k0,
                fu,
                l0,
                fv,
            }
        });
    Some((p, corners))
}

/// [`proxied_depth_corrected`] where some sample agrees with the ray's
/// surface (the usual case): its weights and blend, without the
/// bookkeeping for the vote among candidates and the plain mean that only
/// answer where none does, and so in a loop small enough to keep its
/// values in registers. `None` where no sample agrees (and where P lies in
/// the st plane): the full code then answers.
#[inline(always)]
fn proxied_agreeing<S: SlabSamples + ?Sized>(
    s: &S,
    px: &ProxySurfaces,
    loc: &Local,
    c: &GridCoords,
    hit: RaySurface,
) -> Option<Rgb> {
    let g = s.geometry();
    let (p, corners) = through_point(g, loc, c, hit.t)?;
    let mut seen_nl_cache = None;
    let mut seen_nl = || *seen_nl_cache.get_or_insert_with(|| normal_local(g, hit.surface));
    let (mut agree, mut agree_w) = (Rgb::ZERO, 0.0f32);
    for ThroughPoint {
        i,
        j,
        w_st,
        st,
        k0,
        fu,
        l0,
        fv,
    } in corners
    {
        let (image, at) = px.image_at(i, j, k0, l0);
        let first = image[at];
        let rgb = s.rgb_block(i, j, k0, l0);
        let wq = [(1.0 - fu) * (1.0 - fv), fu * (1.0 - fv), (1.0 - fu) * fv, fu * fv];
        if first.flat_block() && first.surface() == hit.surface && first.plane() == hit.plane {
            let block = wq[0] * rgb[0] + wq[1] * rgb[1] + wq[2] * rgb[2] + wq[3] * rgb[3];
            agree += w_st * block;
            agree_w += w_st;
            continue;
        }
        let b = gather_block(image, at, g.n, k0, l0);
        let block = AgreeingBlock {
            st,
            node: (k0, l0),
            w_st,
            wq,
            samples: b,
            rgb,
        };
        block.add_to(g, loc, p, hit, &mut seen_nl, (&mut agree, &mut agree_w));
    }
    (agree_w > 0.0).then(|| agree / agree_w)
}

/// One st sample's uv block in [`proxied_agreeing`] that is not flat on
/// the ray's own surface and plane: its st position and base uv node, st
/// and bilinear weights, and what its four samples see, with their
/// radiance.
pub(crate) struct AgreeingBlock {
    pub(crate) st: Vec2,
    pub(crate) node: (u32, u32),
    pub(crate) w_st: f32,
    pub(crate) wq: [f32; 4],
    pub(crate) samples: [SeenSurface; 4],
    pub(crate) rgb: [Rgb; 4],
}

impl AgreeingBlock {
    /// Adds the block's samples that see the ray's point `p` on its surface
    /// `hit` to the blend (`agree`, of weight `agree_w`), in order:
    /// samples on the ray's surface off an edge lie on one plane, so one
    /// depth test answers for the block (none where all four meet the
    /// ray's plane); others are tested one by one, edge samples weighed by
    /// [`EDGE_WEIGHT`]. `seen_nl` gives the ray's surface normal in the
    /// slab's frame (`Local`).
    #[inline(always)]
    pub(crate) fn add_to(
        &self,
        g: &SlabGeometry,
        loc: &Local,
        p: Vec3,
        hit: RaySurface,
        seen_nl: &mut impl FnMut() -> Option<Vec3>,
        (agree, agree_w): (&mut Rgb, &mut f32),
    ) {
        let (seen, plane) = (hit.surface, hit.plane);
        let (b, rgb, wq, w_st) = (&self.samples, &self.rgb, &self.wq, self.w_st);
        let (k0, l0) = self.node;
        if b.iter().all(|x| x.surface() == seen && !x.edge()) {
            let sees = if plane != 0 && b.iter().all(|x| x.plane() == plane) {
                1.0
            } else {
                sees_point(loc, Some(p), self.st, (k0, l0), b[0].depth(), seen_nl())
            };
            if sees > 0.0 {
                let block = wq[0] * rgb[0] + wq[1] * rgb[1] + wq[2] * rgb[2] + wq[3] * rgb[3];
                *agree += (w_st * sees) * block;
                *agree_w += w_st * sees;
            }
            return;
        }
        for q in 0..4 {
            let w = w_st * wq[q];
            let id = b[q].surface();
            if w == 0.0 || !surfaces_agree(seen, id) {
                continue;
            }
            let sees = if plane != 0 && b[q].plane() == plane {
                1.0
            } else {
                let nl = if id == seen { seen_nl() } else { normal_local(g, id) };
                sees_point(loc, Some(p), self.st, block_node(g, k0, l0, q), b[q].depth(), nl)
            };
            if sees > 0.0 {
                let w = w * sees * if b[q].edge() { EDGE_WEIGHT } else { 1.0 };
                *agree += w * rgb[q];
                *agree_w += w;
            }
        }
    }
}

/// [`SlabSamples::reconstruct_depth_corrected_at`] for a light field with
/// a geometry proxy, where what the ray meets (`hit`, with a known, non-zero
/// surface) is known: the general code's weights and blend, with the work
/// of the common case cut down. The line from every st node through the
/// ray's point P meets the uv plane at st + (P.xy − st)·D/(D − P.z), one
/// division for the four nodes. A sample that meets the proxy plane of P
/// sees P's plane, so its depth test is 1 without arithmetic (where the
/// test of [`sees_point`] gives 1 but for rounding, and for the error of
/// the packed normal at grazing angles, which made it drop some such
/// samples); a uv block whose four samples
/// all see the ray's surface on its plane, none on an edge, joins the
/// blend at once, and one whose four see the ray's surface off an edge
/// lies on one plane, so one depth test answers for it. Only other blocks
/// are weighed sample by sample and kept as candidates, for the vote where
/// no sample agrees with the ray's surface. `None` where P lies in the st
/// plane (the general code then answers).
#[inline(never)]
fn proxied_depth_corrected<S: SlabSamples + ?Sized>(
    s: &S,
    px: &ProxySurfaces,
    loc: &Local,
    c: &GridCoords,
    hit: RaySurface,
) -> Option<Rgb> {
    let g = s.geometry();
    let (seen, plane) = (hit.surface, hit.plane);
    let (p, corners) = through_point(g, loc, c, hit.t)?;
    // The ray's surface normal in the slab's frame, decoded where a depth
    // test needs it (blocks on the ray's plane need none).
    let mut seen_nl_cache = None;
    let mut seen_nl = || *seen_nl_cache.get_or_insert_with(|| normal_local(g, seen));
    let (mut all, mut all_w) = (Rgb::ZERO, 0.0f32);
    let (mut agree, mut agree_w) = (Rgb::ZERO, 0.0f32);
    let mut cw = [0.0f32; 16];
    let mut crgb = [Rgb::ZERO; 16];
    let mut cid = [0u32; 16];
    let (mut count, mut mixed) = (0, false);
    for ThroughPoint {
        i,
        j,
        w_st,
        st,
        k0,
        fu,
        l0,
        fv,
    } in corners
    {
        all_w += w_st;
        let rgb = s.rgb_block(i, j, k0, l0);
        let wq = [(1.0 - fu) * (1.0 - fv), fu * (1.0 - fv), (1.0 - fu) * fv, fu * fv];
        let block = wq[0] * rgb[0] + wq[1] * rgb[1] + wq[2] * rgb[2] + wq[3] * rgb[3];
        all += w_st * block;
        // A flat block on the ray's own surface and plane (the usual case
        // inside a face) needs no more reads and no depth test.
        let (image, at) = px.image_at(i, j, k0, l0);
        let first = image[at];
        if first.flat_block() && first.surface() == seen && first.plane() == plane {
            agree += w_st * block;
            agree_w += w_st;
            continue;
        }
        let b = gather_block(image, at, g.n, k0, l0);
        if b.iter().all(|x| x.surface() == seen && !x.edge()) {
            let sees = if plane != 0 && b.iter().all(|x| x.plane() == plane) {
                1.0
            } else {
                sees_point(loc, Some(p), st, (k0, l0), b[0].depth(), seen_nl())
            };
            if sees > 0.0 {
                agree += (w_st * sees) * block;
                agree_w += w_st * sees;
            }
            continue;
        }
        for q in 0..4 {
            let w = w_st * wq[q];
            if w == 0.0 {
                continue;
            }
            let id = b[q].surface();
            let sees = if plane != 0 && b[q].plane() == plane {
                1.0
            } else {
                let nl = if id == seen { seen_nl() } else { normal_local(g, id) };
                sees_point(loc, Some(p), st, block_node(g, k0, l0, q), b[q].depth(), nl)
            };
            if sees > 0.0 {
                let w = w * sees * if b[q].edge() { EDGE_WEIGHT } else { 1.0 };
                if surfaces_agree(seen, id) {
                    agree += w * rgb[q];
                    agree_w += w;
                }
                (cw[count], crgb[count], cid[count]) = (w, rgb[q], id);
                mixed |= id != cid[0];
                count += 1;
            }
        }
    }
    if agree_w > 0.0 {
        return Some(agree / agree_w);
    }
    let candidates = Candidates {
        weight: &cw[..count],
        rgb: &crgb[..count],
        surface: &cid[..count],
        mixed,
    };
    Some(match candidates.blend(seen) {
        Some(l) => l,
        None if all_w > 0.0 => all / all_w,
        None => s.reconstruct(c, Filter::Linear).0,
    })
}

/// The general code of [`SlabSamples::reconstruct_depth_corrected_at`]
/// (the method's documentation describes it), which the fast paths of a
/// light field with a proxy ([`proxied_agreeing`],
/// [`proxied_depth_corrected`], [`proxied_miss`]) leave the rest to.
fn depth_corrected_general<S: SlabSamples + ?Sized>(
    s: &S,
    loc: &Local,
    c: &GridCoords,
    hit: Option<RaySurface>,
) -> (Rgb, f32) {
    let g = s.geometry();
    let (surface, seen) = match hit {
        Some(h) => (Some(h.t), h.surface),
        None => (None, 0),
    };
    let p = surface.map(|t| loc.o + loc.dir * t);
    let (i0, fs) = lerp_index(c.s, g.m.x);
    let (j0, ft) = lerp_index(c.t, g.m.y);
    let (mut all, mut all_w) = (Rgb::ZERO, 0.0f32);
    // The 16 candidates: weight (st × uv × depth agreement), radiance,
    // surface.
    let mut cw = [0.0f32; 16];
    let mut crgb = [Rgb::ZERO; 16];
    let mut cid = [0u32; 16];
    let mut count = 0;
    let mut mixed = false;
    let surfaces = s.has_surface();
    // With a proxy, its depth, surfaces and edge flags decide (for the
    // exact proxy they are the stored ones, where those are kept).
    let proxied = s.proxied();
    for (i, j, w_st) in st_corners(i0, j0, fs, ft) {
        if w_st == 0.0 {
            continue;
        }
        let st = loc.st(i, j);
        let uv = match p {
            Some(p) => loc.uv_through(st, p),
            None => loc.uv_parallel(st),
        };
        let Some(uv) = uv else { continue };
        // The four bilinear uv weights sum to 1.
        all_w += w_st;
        let (k0, fu) = lerp_index(uv.x, g.n.x);
        let (l0, fv) = lerp_index(uv.y, g.n.y);
        let rgb = s.rgb_block(i, j, k0, l0);
        let (depth, ids, edges) = match proxied {
            Some(p) => {
                let b = p.block(i, j, k0, l0);
                (b.map(|x| x.depth()), b.map(|x| x.surface()), b.map(|x| x.edge()))
            }
            None if surfaces => (s.depth_block(i, j, k0, l0), s.surface_block(i, j, k0, l0), [false; 4]),
            None => (s.depth_block(i, j, k0, l0), [0; 4], [false; 4]),
        };
        // The block's normals, decoded once where they agree (the
        // usual case inside a face).
        let n0 = normal_local(g, ids[0]);
        let wq = [(1.0 - fu) * (1.0 - fv), fu * (1.0 - fv), (1.0 - fu) * fv, fu * fv];
        // How well sample q of the block sees P.
        let sees = |q: usize| {
            let nl = if ids[q] == 0 {
                None
            } else if ids[q] == ids[0] {
                n0
            } else {
                normal_local(g, ids[q])
            };
            sees_point(loc, p, st, block_node(g, k0, l0, q), depth[q], nl)
        };
        // Four samples of the ray's own surface, none on an edge of
        // its st image, lie on one plane (within τ): one test
        // answers for all four.
        let shared = (seen != 0 && ids == [seen; 4] && edges == [false; 4]).then(|| sees(0));
        for q in 0..4 {
            let w = w_st * wq[q];
            if w == 0.0 {
                continue;
            }
            let radiance = rgb[q];
            all += w * radiance;
            let sees_p = shared.unwrap_or_else(|| sees(q));
            if sees_p > 0.0 {
                cw[count] = w * sees_p * if edges[q] { EDGE_WEIGHT } else { 1.0 };
                crgb[count] = radiance;
                cid[count] = ids[q];
                mixed |= cid[count] != cid[0];
                count += 1;
            }
        }
    }
    let depth = surface.unwrap_or(f32::INFINITY);
    let candidates = Candidates {
        weight: &cw[..count],
        rgb: &crgb[..count],
        surface: &cid[..count],
        mixed,
    };
    match candidates.blend(seen) {
        Some(l) => (l, depth),
        None if all_w > 0.0 => (all / all_w, depth),
        None => (s.reconstruct(c, Filter::Linear).0, depth),
    }
}

/// [`SlabSamples::reconstruct_depth_corrected_at`] for a light field with
/// a geometry proxy where the ray meets nothing in the proxy (it leaves
/// the scene through an opening): the general code's answer, without its
/// per-sample depth tests. There every sample whose own line meets
/// something fails the test, and the others (lines parallel to the ray
/// through each st node, which meet nothing either) all pass it and carry
/// no surface, so the answer is their blend, edge samples weighed by
/// [`EDGE_WEIGHT`], in the general code's order. `None` where the general
/// code must answer: no sample sees nothing (it then falls back to all
/// the samples), a line parallel to the planes, or a sample that sees
/// nothing but carries a surface.
fn proxied_miss<S: SlabSamples + ?Sized>(s: &S, px: &ProxySurfaces, loc: &Local, c: &GridCoords) -> Option<Rgb> {
    let g = s.geometry();
    let (i0, fs) = lerp_index(c.s, g.m.x);
    let (j0, ft) = lerp_index(c.t, g.m.y);
    let (mut agree, mut agree_w) = (Rgb::ZERO, 0.0f32);
    for (i, j, w_st) in st_corners(i0, j0, fs, ft) {
        if w_st == 0.0 {
            continue;
        }
        let uv = loc.uv_parallel(loc.st(i, j))?;
        let (k0, fu) = lerp_index(uv.x, g.n.x);
        let (l0, fv) = lerp_index(uv.y, g.n.y);
        if !miss_block(s, px, (i, j, k0, l0), w_st, (fu, fv), &mut agree, &mut agree_w) {
            return None;
        }
    }
    (agree_w > 0.0).then(|| agree / agree_w)
}

/// One st sample's part in [`proxied_miss`]: of the uv block at `node`
/// (i, j, k0, l0) with st weight `w_st` and uv fractions (fu, fv), the
/// samples that see nothing join the blend (`agree`, of weight
/// `agree_w`). False where the general code must answer (a sample that
/// sees nothing but carries a surface).
#[inline(always)]
pub(crate) fn miss_block<S: SlabSamples + ?Sized>(
    s: &S,
    px: &ProxySurfaces,
    (i, j, k0, l0): (u32, u32, u32, u32),
    w_st: f32,
    (fu, fv): (f32, f32),
    agree: &mut Rgb,
    agree_w: &mut f32,
) -> bool {
    let (image, at) = px.image_at(i, j, k0, l0);
    let b = gather_block(image, at, s.geometry().n, k0, l0);
    let wq = [(1.0 - fu) * (1.0 - fv), fu * (1.0 - fv), (1.0 - fu) * fv, fu * fv];
    let mut rgb = None;
    for q in 0..4 {
        let w = w_st * wq[q];
        if w == 0.0 || !b[q].depth().is_infinite() {
            continue;
        }
        if b[q].surface() != 0 {
            return false;
        }
        let rgb = rgb.get_or_insert_with(|| s.rgb_block(i, j, k0, l0));
        let w = w * if b[q].edge() { EDGE_WEIGHT } else { 1.0 };
        *agree += w * rgb[q];
        *agree_w += w;
    }
    true
}

/// Bilinear (or nearest) radiance of st image (i, j) at continuous uv
/// coordinates, accumulated with weight `w`.
#[inline(always)]
fn sample_uv<S: SlabSamples + ?Sized>(s: &S, i: u32, j: u32, uv: Vec2, nearest: bool, w: f32, sum: &mut Rgb) {
    let g = s.geometry();
    if nearest {
        *sum += w * s.rgb_at(i, j, nearest_index(uv.x, g.n.x), nearest_index(uv.y, g.n.y));
        return;
    }
    let (k0, fu) = lerp_index(uv.x, g.n.x);
    let (l0, fv) = lerp_index(uv.y, g.n.y);
    let rgb = s.rgb_block(i, j, k0, l0);
    let wq = [(1.0 - fu) * (1.0 - fv), fu * (1.0 - fv), (1.0 - fu) * fv, fu * fv];
    for q in 0..4 {
        if wq[q] != 0.0 {
            *sum += (w * wq[q]) * rgb[q];
        }
    }
}

/// The surface estimates of the (up to) four st samples around the
/// viewing ray, computed in lockstep so that their dependent chains of
/// loads, square roots and divisions overlap. Each sample starts from
/// its line through the viewing ray's uv, takes the point of the viewing
/// ray at the height (above the uv plane) where that line's stored depth
/// puts the surface, and repeats with its line through that point until
/// the uv sample no longer changes (a fixed point, reached in one or two
/// steps on smooth surfaces). The nearest estimate that its own sample
/// confirms (its line through the point meets a surface there, within
/// τ) wins, since the viewing ray stops at the first real surface; where
/// none is confirmed, the nearest finite estimate; where every sample
/// sees nothing, infinity.
fn surface_local<S: SlabSamples + ?Sized>(s: &S, loc: &Local, c: &GridCoords) -> Option<f32> {
    let g = s.geometry();
    let (i0, fs) = lerp_index(c.s, g.m.x);
    let (j0, ft) = lerp_index(c.t, g.m.y);
    let (k0, l0) = (nearest_index(c.u, g.n.x), nearest_index(c.v, g.n.y));
    const RUNNING: u8 = 0;
    const DONE: u8 = 1;
    let mut state = [DONE; 4];
    let mut st = [Vec2::ZERO; 4];
    let mut node = [(0u32, 0u32); 4];
    let mut kl = [(k0, l0); 4];
    let mut t = [f32::INFINITY; 4];
    let mut sees = [false; 4];
    for (q, (di, dj)) in [(0, 0), (1, 0), (0, 1), (1, 1)].into_iter().enumerate() {
        let w = if di == 0 { 1.0 - fs } else { fs } * if dj == 0 { 1.0 - ft } else { ft };
        if w != 0.0 {
            state[q] = RUNNING;
            node[q] = (i0 + di, j0 + dj);
            st[q] = loc.st(i0 + di, j0 + dj);
        }
    }
    for step in 0..=SURFACE_REFINEMENTS + 1 {
        for q in 0..4 {
            if state[q] != RUNNING {
                continue;
            }
            let (k, l) = kl[q];
            let d = s.depth_at(node[q].0, node[q].1, k, l);
            if step > 0 {
                // Does the sample's line through the estimate see it?
                let p = loc.o + loc.dir * t[q];
                sees[q] = (d - (p - st[q].extend(loc.d)).length()).abs() <= loc.tau;
                if sees[q] || step == SURFACE_REFINEMENTS + 1 {
                    state[q] = DONE;
                    continue;
                }
            }
            if !d.is_finite() {
                state[q] = DONE;
                t[q] = f32::INFINITY;
                continue;
            }
            // Height of the surface point on the sample's line (k, l):
            // z = D·(1 − d/L), L the line's length between the planes.
            let len = ((loc.uv_local(k, l) - st[q]).length_squared() + loc.d * loc.d).sqrt();
            let (tq, p) = loc.at_height(loc.d * (1.0 - d / len));
            t[q] = tq;
            match loc.uv_through(st[q], p) {
                Some(uv) => kl[q] = (nearest_index(uv.x, g.n.x), nearest_index(uv.y, g.n.y)),
                None => state[q] = DONE,
            }
        }
    }
    let (mut confirmed, mut any) = (f32::INFINITY, f32::INFINITY);
    for q in 0..4 {
        if t[q] > 0.0 && t[q].is_finite() {
            any = any.min(t[q]);
            if sees[q] {
                confirmed = confirmed.min(t[q]);
            }
        }
    }
    if confirmed.is_finite() {
        Some(confirmed)
    } else if any.is_finite() {
        Some(any)
    } else {
        None
    }
}

impl LightSlab {
    /// The clamped 2×2 uv block of st image (i, j) at (k, l) in `v`, one of
    /// the per-sample arrays.
    #[inline(always)]
    fn block<T: Copy>(&self, v: &[T], i: u32, j: u32, k: u32, l: u32) -> [T; 4] {
        let g = &self.geometry;
        gather_block(v, g.index(i, j, k, l), g.n, k, l)
    }
}

/// The clamped 2×2 block at (k, l) of a row-major image of `n` samples per
/// row whose sample (k, l) is `v[base]`, in the order of
/// [`SlabSamples::rgb_block`], with one bounds check.
#[inline(always)]
pub(crate) fn gather_block<T: Copy>(v: &[T], base: usize, n: glam::UVec2, k: u32, l: u32) -> [T; 4] {
    let dk = usize::from(k + 1 < n.x);
    let dl = if l + 1 < n.y { n.x as usize } else { 0 };
    let b = &v[base..base + dl + dk + 1];
    [b[0], b[dk], b[dl], b[dl + dk]]
}

impl SlabSamples for LightSlab {
    #[inline(always)]
    fn rgb_samples(&self) -> Option<&[[f32; 3]]> {
        Some(&self.rgb)
    }
    #[inline(always)]
    fn rgb_block(&self, i: u32, j: u32, k: u32, l: u32) -> [Rgb; 4] {
        let [a, b, c, d] = self.block(&self.rgb, i, j, k, l);
        [a, b, c, d].map(Rgb::from_array)
    }
    #[inline(always)]
    fn depth_block(&self, i: u32, j: u32, k: u32, l: u32) -> [f32; 4] {
        if !self.depth.is_empty() {
            return self.block(&self.depth, i, j, k, l);
        }
        match &self.proxied {
            Some(p) => p.block(i, j, k, l).map(|s| s.depth()),
            None => [f32::INFINITY; 4],
        }
    }
    #[inline(always)]
    fn has_surface(&self) -> bool {
        !self.surface.is_empty() || self.proxied.is_some()
    }
    #[inline(always)]
    fn proxied(&self) -> Option<&ProxySurfaces> {
        self.proxied.as_deref()
    }
    #[inline(always)]
    fn surface_at(&self, i: u32, j: u32, k: u32, l: u32) -> u32 {
        if let Some(&x) = self.surface.get(self.geometry.index(i, j, k, l)) {
            return x;
        }
        self.proxied.as_ref().map_or(0, |p| p.at(i, j, k, l).surface())
    }
    #[inline(always)]
    fn surface_block(&self, i: u32, j: u32, k: u32, l: u32) -> [u32; 4] {
        if !self.surface.is_empty() {
            return self.block(&self.surface, i, j, k, l);
        }
        match &self.proxied {
            Some(p) => p.block(i, j, k, l).map(|s| s.surface()),
            None => [0; 4],
        }
    }
    #[inline(always)]
    fn geometry(&self) -> &SlabGeometry {
        &self.geometry
    }
    #[inline(always)]
    fn has_depth(&self) -> bool {
        !self.depth.is_empty() || self.proxied.is_some()
    }
    #[inline(always)]
    fn rgb_at(&self, i: u32, j: u32, k: u32, l: u32) -> Rgb {
        Rgb::from_array(self.rgb[self.geometry.index(i, j, k, l)])
    }
    #[inline(always)]
    fn depth_at(&self, i: u32, j: u32, k: u32, l: u32) -> f32 {
        if let Some(&d) = self.depth.get(self.geometry.index(i, j, k, l)) {
            return d;
        }
        self.proxied
            .as_ref()
            .map_or(f32::INFINITY, |p| p.at(i, j, k, l).depth())
    }
}

/// A light field of up to six slabs around one scene, or of plane slabs
/// (an imported camera rig's): a [`RadianceField`] (radiance along any
/// viewing ray from outside the scene's box, blended across slab borders)
/// and a [`RaySpace`] (its samples are the discrete rays).
#[derive(Debug, Clone, PartialEq)]
pub struct LightField {
    /// How it was built.
    pub params: SlabParams,
    /// The box the slabs are placed around (the scene bounds, padded).
    pub bounds: lf_scene::Bounds,
    /// The slabs present: box slabs in [`SlabId::ALL`] order, then plane
    /// slabs.
    pub slabs: Vec<LightSlab>,
    /// The geometry proxy, where it has one (set with
    /// [`LightField::set_proxy`], which also gives it to every slab).
    pub proxy: Option<Arc<Proxy>>,
    /// Where an imported light field came from ([`crate::import`]); `None`
    /// for one built from a scene.
    pub import: Option<crate::ImportRecord>,
}

/// Index of one discrete ray of a light field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SlabRay {
    /// Position of the slab in [`LightField::slabs`].
    pub slab: usize,
    /// st sample.
    pub i: u32,
    /// st sample.
    pub j: u32,
    /// uv sample.
    pub k: u32,
    /// uv sample.
    pub l: u32,
}

impl LightField {
    /// The slab with the given id, if present.
    pub fn slab(&self, id: SlabId) -> Option<&LightSlab> {
        self.slabs.iter().find(|s| s.geometry.kind == crate::SlabKind::Box(id))
    }

    /// Whether every slab carries per-sample depth (stored, or derived from
    /// the proxy), so that depth-corrected reconstruction is available.
    pub fn has_depth(&self) -> bool {
        !self.slabs.is_empty() && self.slabs.iter().all(LightSlab::has_depth)
    }

    /// Whether every slab stores per-sample depth.
    pub fn stores_depth(&self) -> bool {
        !self.slabs.is_empty() && self.slabs.iter().all(|s| !s.depth.is_empty())
    }

    /// Gives the light field a geometry proxy (or takes it away): depth
    /// correction then casts each viewing ray against it, and every slab
    /// derives from it the depth and surfaces it does not store.
    pub fn set_proxy(&mut self, proxy: Option<Arc<Proxy>>) {
        for slab in &mut self.slabs {
            slab.proxied = ProxySurfaces::attach(proxy.as_ref(), slab.geometry);
        }
        self.proxy = proxy;
    }

    /// Drops the stored per-sample depth and surfaces (with a proxy they
    /// are derived from it; without, depth correction is no longer
    /// available).
    pub fn drop_stored_depth(&mut self) {
        for slab in &mut self.slabs {
            slab.depth = Vec::new();
            slab.surface = Vec::new();
        }
    }

    /// Bytes of sample data held in memory.
    pub fn memory_bytes(&self) -> u64 {
        self.slabs
            .iter()
            .map(|s| (s.rgb.len() * 12 + s.depth.len() * 4 + s.surface.len() * 4) as u64)
            .sum()
    }
}

/// Radiance along `ray` from a set of slabs: each slab that faces the ray and
/// contains its line reconstructs it with `filter`, and the results are
/// blended by the slabs' direction weights. The depth returned is that of the
/// slab with the largest weight. Shared by every light field whatever holds
/// its samples.
///
/// Depth correction with a geometry proxy casts the ray against the proxy
/// once, for every slab that blends it.
pub fn blend_radiance<S: SlabSamples>(slabs: &[S], ray: &Ray, filter: Filter) -> Option<FieldSample> {
    blend_with(slabs, ray, filter, None)
}

/// [`blend_radiance`] for each of `rays`, into `out` (of the same length).
/// Depth correction with a geometry proxy casts all the rays against it
/// first ([`Proxy::seen_many`]: the rays of one image row of a pinhole
/// camera together), then reconstructs them eight at a time where the CPU
/// has AVX2; the answers are those of [`blend_radiance`] (but where the
/// proxy meets two triangles at exactly the same distance).
pub fn blend_radiance_many<S: SlabSamples>(slabs: &[S], rays: &[Ray], filter: Filter, out: &mut [Option<FieldSample>]) {
    let proxy = slabs.first().and_then(|s| s.proxied()).map(|p| p.proxy());
    match proxy {
        Some(p) if filter == Filter::DepthCorrected => {
            let mut hits = vec![None; rays.len()];
            p.seen_many(rays, &mut hits);
            crate::packet::depth_corrected_rows(slabs, rays, &hits, out);
        }
        _ => {
            for (r, o) in rays.iter().zip(out.iter_mut()) {
                *o = blend_with(slabs, r, filter, None);
            }
        }
    }
}

/// [`blend_radiance`], with what the ray meets in the proxy already found
/// where `proxy_surface` is given.
#[inline]
pub(crate) fn blend_with<S: SlabSamples>(
    slabs: &[S],
    ray: &Ray,
    filter: Filter,
    mut proxy_surface: Option<Option<RaySurface>>,
) -> Option<FieldSample> {
    let mut sum = Rgb::ZERO;
    let mut wsum = 0.0;
    let mut best = (0.0f32, f32::INFINITY);
    let proxy = slabs.first().and_then(|s| s.proxied()).map(|p| p.proxy());
    for slab in slabs {
        let g = slab.geometry();
        let w = g.weight(ray.dir);
        if w <= 0.0 {
            continue;
        }
        let Some(c) = g.coords(ray) else { continue };
        if !slab.contains(&c) {
            continue;
        }
        let (l, depth) = if filter == Filter::DepthCorrected {
            let surface = match proxy {
                Some(p) => *proxy_surface.get_or_insert_with(|| p.seen(ray).0),
                None => slab.surface_on_ray(ray, &c).map(RaySurface::at),
            };
            slab.reconstruct_depth_corrected_at(ray, &c, surface)
        } else {
            let (l, d) = slab.reconstruct(&c, filter);
            (l, c.t_st + d)
        };
        sum += w * l;
        wsum += w;
        if w > best.0 {
            best = (w, depth);
        }
    }
    (wsum > 0.0).then(|| FieldSample {
        radiance: sum / wsum,
        depth: best.1,
    })
}

/// The synthetic aperture of [`SlabSamples::through_aperture`] in every slab
/// that the pixel's central ray weights, blended as views are.
pub fn blend_aperture<S: SlabSamples>(slabs: &[S], aperture: &Aperture, filter: Filter) -> Option<FieldSample> {
    let central = aperture.central_ray();
    let mut sum = Rgb::ZERO;
    let mut wsum = 0.0;
    for slab in slabs {
        let w = slab.geometry().weight(central.dir);
        if w <= 0.0 {
            continue;
        }
        if let Some(l) = slab.through_aperture(aperture, filter) {
            sum += w * l;
            wsum += w;
        }
    }
    (wsum > 0.0).then(|| FieldSample {
        radiance: sum / wsum,
        depth: blend_radiance(slabs, &central, Filter::Nearest).map_or(f32::INFINITY, |s| s.depth),
    })
}

impl RadianceField for LightField {
    /// A light field holds the radiance leaving the scene's box, so the eye
    /// must be outside it (the box contains the convex hull of the scene).
    fn represents_viewpoint(&self, eye: glam::Vec3) -> bool {
        !self.bounds.contains(eye)
    }

    fn radiance(&self, ray: &Ray, filter: Filter) -> Option<FieldSample> {
        blend_radiance(&self.slabs, ray, filter)
    }

    fn radiance_many(&self, rays: &[Ray], filter: Filter, out: &mut [Option<FieldSample>]) {
        blend_radiance_many(&self.slabs, rays, filter, out)
    }

    fn supports(&self, filter: Filter) -> bool {
        match filter {
            Filter::Nearest | Filter::Linear => true,
            Filter::DepthCorrected => self.has_depth(),
            Filter::Exact => false,
        }
    }

    /// [`blend_aperture`]: `lens` is not needed (the st samples are summed
    /// exactly) and `background` is not used (lens rays outside a slab are
    /// left out).
    fn radiance_through_aperture(
        &self,
        aperture: &Aperture,
        filter: Filter,
        _lens: &[Vec2],
        _background: Rgb,
    ) -> Option<FieldSample> {
        blend_aperture(&self.slabs, aperture, filter)
    }
}

impl RaySpace for LightField {
    type Index = SlabRay;

    fn ray_count(&self) -> u64 {
        self.slabs.iter().map(|s| s.geometry.sample_count() as u64).sum()
    }

    fn nearest(&self, ray: &Ray) -> Option<SlabRay> {
        let mut best: Option<(f32, SlabRay)> = None;
        for (n, slab) in self.slabs.iter().enumerate() {
            let w = slab.geometry.weight(ray.dir);
            if w <= 0.0 || best.is_some_and(|(bw, _)| bw >= w) {
                continue;
            }
            let Some(c) = slab.geometry.coords(ray) else { continue };
            if slab.contains(&c) {
                let (i, j, k, l) = slab.nearest(&c);
                best = Some((w, SlabRay { slab: n, i, j, k, l }));
            }
        }
        best.map(|b| b.1)
    }

    fn ray(&self, r: SlabRay) -> Ray {
        self.slabs[r.slab]
            .geometry
            .line(r.i as f32, r.j as f32, r.k as f32, r.l as f32)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::geometry::padded_box;
    use glam::Vec3;
    use lf_core::Rng;
    use lf_scene::Bounds;

    /// A slab filled with arbitrary (random) values.
    fn random_slab(id: SlabId) -> LightSlab {
        let b = padded_box(Bounds {
            min: Vec3::splat(-1.0),
            max: Vec3::new(1.0, 0.5, 0.8),
        });
        slab_of(SlabGeometry::new(id, b, 5, 9))
    }

    /// A plane slab with rectangular grids, tilted against every axis.
    fn plane_slab() -> LightSlab {
        let e1 = Vec3::new(1.0, 0.2, -0.1).normalize();
        let e2 = e1.cross(Vec3::new(0.1, -0.3, 1.0)).normalize();
        let g = SlabGeometry::plane(
            Vec3::new(0.3, -0.2, 0.5),
            e1,
            e2,
            2.5,
            glam::Vec2::new(0.4, 0.7),
            glam::Vec2::new(1.2, 0.8),
            glam::UVec2::new(3, 5),
            glam::UVec2::new(7, 4),
        )
        .unwrap();
        slab_of(g)
    }

    fn slab_of(g: SlabGeometry) -> LightSlab {
        let mut rng = Rng::new(4, 4, 4);
        let rgb = (0..g.sample_count())
            .map(|_| [rng.next_f32(), rng.next_f32(), rng.next_f32()])
            .collect();
        let depth = (0..g.sample_count()).map(|_| rng.next_f32() + 1.0).collect();
        LightSlab {
            geometry: g,
            rgb,
            depth,
            surface: Vec::new(),
            proxied: None,
        }
    }

    #[test]
    fn every_filter_is_exact_at_grid_nodes() {
        for id in SlabId::ALL {
            let slab = random_slab(id);
            let g = slab.geometry;
            for (i, j, k, l) in [(0, 0, 0, 0), (4, 4, 8, 8), (2, 3, 5, 1), (1, 4, 0, 7)] {
                let line = g.line(i as f32, j as f32, k as f32, l as f32);
                let c = g.coords(&line).unwrap();
                let stored = Rgb::from_array(slab.rgb[g.index(i, j, k, l)]);
                for filter in [Filter::Linear, Filter::Nearest] {
                    let (got, depth) = slab.reconstruct(&c, filter);
                    assert!(
                        (got - stored).abs().max_element() < 1e-4,
                        "{id:?} {filter:?}: {got} vs {stored}"
                    );
                    assert_eq!(depth, slab.depth[g.index(i, j, k, l)]);
                }
                // Depth correction: the node's own line through its own
                // surface point is the node's sample.
                let (got, t) = slab.reconstruct_depth_corrected(&line, &c);
                assert!(
                    (got - stored).abs().max_element() < 1e-4,
                    "{id:?} depth-corrected: {got} vs {stored}"
                );
                assert!((t - slab.depth[g.index(i, j, k, l)]).abs() < 1e-4, "{id:?}: depth {t}");
            }
        }
    }

    #[test]
    fn packed_surfaces_keep_their_normal_and_key() {
        // Octahedral coordinates of 8 bits each resolve a normal to within
        // about one degree everywhere on the sphere.
        let mut rng = Rng::new(7, 7, 7);
        for _ in 0..10_000 {
            let n = Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, rng.next_f32() - 0.5);
            if n.length() < 0.1 {
                continue;
            }
            let n = n.normalize();
            let id = pack_surface(0xdead_beef, n);
            assert_ne!(id, 0);
            let back = surface_normal(id).unwrap();
            assert!(back.dot(n) > 0.9995, "{n} came back as {back}");
            assert!(surfaces_agree(id, pack_surface(0xdead_beef, n)));
            assert!(!surfaces_agree(id, pack_surface(0x1234_5678, n)), "another key");
            assert!(!surfaces_agree(id, pack_surface(0xdead_beef, -n)), "the other side");
        }
        assert_eq!(pack_surface(0, Vec3::Z), 0, "key 0 is unknown");
        assert!(surfaces_agree(0, pack_surface(5, Vec3::X)));
        assert_eq!(surface_normal(0), None);
    }

    #[test]
    fn quadrilinear_interpolates_linearly_between_nodes() {
        // A field linear in (s, t, u, v) is reproduced exactly between nodes.
        // Also on a plane slab of rectangular grids, whose samples are
        // indexed column-major along e1 within rows along e2.
        for (mut slab, (s, t, u, v)) in [
            (random_slab(SlabId::ALL[4]), (1.3, 2.7, 4.4, 6.1)),
            (plane_slab(), (1.3, 3.6, 5.4, 2.2)),
        ] {
            let g = slab.geometry;
            let f = |s: f32, t: f32, u: f32, v: f32| 0.1 * s + 0.2 * t + 0.03 * u + 0.05 * v;
            for j in 0..g.m.y {
                for i in 0..g.m.x {
                    for l in 0..g.n.y {
                        for k in 0..g.n.x {
                            slab.rgb[g.index(i, j, k, l)] = [f(i as f32, j as f32, k as f32, l as f32); 3];
                        }
                    }
                }
            }
            let c = g.coords(&g.line(s, t, u, v)).unwrap();
            for (a, b) in [(c.s, s), (c.t, t), (c.u, u), (c.v, v)] {
                assert!((a - b).abs() < 1e-3, "{a} vs {b}");
            }
            let (got, _) = slab.reconstruct(&c, Filter::Linear);
            assert!((got.x - f(s, t, u, v)).abs() < 1e-3, "{} vs {}", got.x, f(s, t, u, v));
            // A plane slab takes every ray towards its uv side, none away.
            if g.kind == crate::SlabKind::Plane {
                assert_eq!(g.weight(-g.normal + 0.9 * g.e1), 1.0);
                assert_eq!(g.weight(g.normal), 0.0);
            }
        }
    }

    #[test]
    fn nearest_ray_round_trips_through_the_ray_space() {
        let slab = random_slab(SlabId::ALL[2]);
        let field = LightField {
            params: SlabParams {
                st: 5,
                uv: 9,
                ..SlabParams::default()
            },
            bounds: Bounds {
                min: Vec3::splat(-1.0),
                max: Vec3::splat(1.0),
            },
            slabs: vec![slab],
            proxy: None,
            import: None,
        };
        let r = SlabRay {
            slab: 0,
            i: 3,
            j: 1,
            k: 7,
            l: 2,
        };
        assert_eq!(field.nearest(&field.ray(r)), Some(r));
        assert_eq!(field.ray_count(), 25 * 81);
    }

    /// The Cornell box at st 8, uv 32, in `slabs`, with its exact proxy
    /// and no stored depth.
    pub(crate) fn proxied_cornell_in(slabs: Vec<SlabId>) -> crate::LightField {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data");
        let scene = lf_scene::Scene::load(&root.join("cornell-box.obj")).unwrap();
        let params = crate::SlabParams {
            st: 8,
            uv: 32,
            spp: 1,
            slabs,
            ..crate::SlabParams::default()
        };
        let (mut lf, _) = crate::build_light_field(&scene, &params, &lf_core::NoProgress).unwrap();
        lf.keep_proxy_of(&scene, crate::ProxyChoice::Exact, false).unwrap();
        lf
    }

    /// [`proxied_cornell_in`] its +z and -z slabs.
    fn proxied_cornell() -> crate::LightField {
        proxied_cornell_in(vec![SlabId::parse("+z").unwrap(), SlabId::parse("-z").unwrap()])
    }

    /// Random rays through the box's region, with what each meets in the
    /// proxy, and the slabs whose rectangles hold them.
    fn rays_in_slabs(lf: &crate::LightField, mut each: impl FnMut(&LightSlab, &Ray, Option<RaySurface>, &GridCoords)) {
        let mut rng = Rng::new(3, 0, 0);
        for _ in 0..20_000 {
            let mut r3 = || Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.0 - 1.0;
            let ray = Ray::new(r3() * 0.8, r3());
            for slab in &lf.slabs {
                let hit = slab.proxied().unwrap().proxy().seen(&ray).0;
                let Some(c) = slab.geometry.coords(&ray) else { continue };
                if slab.contains(&c) {
                    each(slab, &ray, hit, &c);
                }
            }
        }
    }

    /// Rays that meet nothing in the proxy (out through the Cornell box's
    /// open front, or past its outside) get from the fast path of
    /// [`proxied_miss`] exactly the general code's answer, bit for bit; and
    /// the fast path answers most of them (it leaves the rest to the
    /// general code).
    #[test]
    fn rays_that_meet_nothing_get_the_general_answer() {
        let lf = proxied_cornell();
        let (mut checked, mut fast) = (0, 0);
        rays_in_slabs(&lf, |slab, ray, hit, c| {
            if hit.is_some() {
                return;
            }
            let loc = Local::new(&slab.geometry, ray);
            let (general, depth) = depth_corrected_general(slab, &loc, c, None);
            assert_eq!(depth, f32::INFINITY);
            checked += 1;
            if let Some(l) = proxied_miss(slab, slab.proxied().unwrap(), &loc, c) {
                fast += 1;
                assert_eq!(
                    l.to_array().map(f32::to_bits),
                    general.to_array().map(f32::to_bits),
                    "{ray:?}"
                );
            }
        });
        assert!(
            checked > 1000 && fast * 5 > checked * 4,
            "{fast} of {checked} by the fast path"
        );
    }

    /// Rays that meet a surface of the proxy where some sample agrees with
    /// it get from the short loop of [`proxied_agreeing`] exactly the
    /// answer of [`proxied_depth_corrected`], bit for bit; both answers
    /// occur.
    #[test]
    fn agreeing_samples_take_the_short_loop_to_the_same_answer() {
        let lf = proxied_cornell();
        let (mut checked, mut fast) = (0, 0);
        rays_in_slabs(&lf, |slab, ray, hit, c| {
            let Some(hit) = hit.filter(|h| h.surface != 0) else {
                return;
            };
            let (px, loc) = (slab.proxied().unwrap(), Local::new(&slab.geometry, ray));
            let Some(full) = proxied_depth_corrected(slab, px, &loc, c, hit) else {
                return;
            };
            checked += 1;
            if let Some(l) = proxied_agreeing(slab, px, &loc, c, hit) {
                fast += 1;
                assert_eq!(
                    l.to_array().map(f32::to_bits),
                    full.to_array().map(f32::to_bits),
                    "{ray:?}"
                );
            }
        });
        assert!(
            checked > 1000 && fast * 2 > checked && fast < checked,
            "{fast} of {checked} by the short loop"
        );
    }
}
