use std::time::Duration;

use glam::{Vec2, Vec3, Vec3A};
use lf_core::{luminance, Ray};
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::cwbvh::CwBvh;
use obvhs::BvhBuildParams;

use crate::{LoadReport, Material, SceneError};

/// Largest accepted magnitude of a vertex coordinate, in scene units:
/// beyond it squared distances leave f32.
pub const MAX_COORD: f32 = 1e15;

/// A triangle ready for intersection: a vertex, two edges, the unit geometric
/// normal (counter-clockwise winding seen from the front) and its material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangle {
    /// First vertex.
    pub v0: Vec3,
    /// v1 − v0.
    pub e1: Vec3,
    /// v2 − v0.
    pub e2: Vec3,
    /// Unit geometric normal, (e1 × e2) normalised.
    pub normal: Vec3,
    /// Area.
    pub area: f32,
    /// Index into the scene's materials.
    pub material: u32,
}

impl Triangle {
    /// The triangle (a, b, c) with material `material`; `None` if degenerate.
    pub fn new(a: Vec3, b: Vec3, c: Vec3, material: u32) -> Option<Triangle> {
        let e1 = b - a;
        let e2 = c - a;
        // In double precision, so that valid triangles far larger or
        // smaller than 1 (whose squared edges leave f32) are not called
        // degenerate: degenerate means the normal is lost to rounding.
        let (d1, d2) = (e1.as_dvec3(), e2.as_dvec3());
        let n = d1.cross(d2);
        let len = n.length();
        let scale = d1.length_squared().max(d2.length_squared());
        if !(len.is_finite() && len > 1e-7 * scale) || len == 0.0 {
            return None;
        }
        let normal = (n / len).as_vec3();
        let area = (0.5 * len) as f32;
        if !(area.is_finite() && area > 0.0 && e1.is_finite() && e2.is_finite()) {
            return None;
        }
        Some(Triangle {
            v0: a,
            e1,
            e2,
            normal,
            area,
            material,
        })
    }

    /// The vertices.
    pub fn vertices(&self) -> [Vec3; 3] {
        [self.v0, self.v0 + self.e1, self.v0 + self.e2]
    }

    /// Möller–Trumbore intersection: the distance t ∈ (0, tmax) along the
    /// ray, or infinity for a miss. Both sides are hit.
    #[inline(always)]
    pub fn intersect(&self, origin: Vec3, dir: Vec3, tmax: f32) -> f32 {
        self.intersect_bary(origin, dir, tmax).0
    }

    /// [`Triangle::intersect`] with the hit's barycentric coordinates
    /// (u, v): the weights of the second and third vertices.
    #[inline(always)]
    pub fn intersect_bary(&self, origin: Vec3, dir: Vec3, tmax: f32) -> (f32, Vec2) {
        const MISS: (f32, Vec2) = (f32::INFINITY, Vec2::ZERO);
        let p = dir.cross(self.e2);
        let det = self.e1.dot(p);
        if det.abs() < 1e-12 {
            return MISS;
        }
        let inv = 1.0 / det;
        let s = origin - self.v0;
        let u = s.dot(p) * inv;
        if !(0.0..=1.0).contains(&u) {
            return MISS;
        }
        let q = s.cross(self.e1);
        let v = dir.dot(q) * inv;
        if v < 0.0 || u + v > 1.0 {
            return MISS;
        }
        let t = self.e2.dot(q) * inv;
        if t > 0.0 && t < tmax {
            (t, Vec2::new(u, v))
        } else {
            MISS
        }
    }

    /// A uniformly distributed point for `u` in [0,1)².
    #[inline]
    pub fn sample_point(&self, u: Vec2) -> Vec3 {
        let b = Self::sample_bary(u);
        self.v0 + b.x * self.e1 + b.y * self.e2
    }

    /// The barycentric coordinates (u, v) of point `p` (in the triangle's
    /// plane, or projected onto it): the weights of the second and third
    /// vertices.
    #[inline]
    pub fn barycentric(&self, p: Vec3) -> Vec2 {
        let d = p - self.v0;
        let (d11, d12, d22) = (self.e1.dot(self.e1), self.e1.dot(self.e2), self.e2.dot(self.e2));
        let (d1, d2) = (d.dot(self.e1), d.dot(self.e2));
        let det = d11 * d22 - d12 * d12;
        Vec2::new((d22 * d1 - d12 * d2) / det, (d11 * d2 - d12 * d1) / det)
    }

    /// The barycentric coordinates of [`Triangle::sample_point`]'s point.
    #[inline]
    pub fn sample_bary(u: Vec2) -> Vec2 {
        let su = u.x.sqrt();
        Vec2::new(1.0 - su, u.y * su)
    }
}

/// The nearest intersection of a ray with the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray.
    pub t: f32,
    /// Hit point.
    pub point: Vec3,
    /// Index of the triangle hit.
    pub triangle: u32,
    /// Unit geometric normal of that triangle (not flipped towards the ray).
    pub normal: Vec3,
    /// Material index.
    pub material: u32,
    /// Barycentric coordinates (u, v) of the hit in its triangle (the
    /// weights of its second and third vertices); zero where the scene has
    /// neither shading normals nor texture coordinates, which need them.
    pub bary: Vec2,
}

/// The shading frame of a surface point: what the BSDF needs beyond the
/// geometric normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// Unit shading normal (interpolated from the vertex normals, else the
    /// geometric normal), on the geometric normal's side.
    pub normal: Vec3,
    /// Texture coordinates (zero without `vt`).
    pub uv: Vec2,
}

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Minimum corner.
    pub min: Vec3,
    /// Maximum corner.
    pub max: Vec3,
}

impl Bounds {
    /// The empty box.
    pub const EMPTY: Bounds = Bounds {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    /// Grows the box to contain `p`.
    pub fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    /// Centre.
    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }

    /// Half the extent along each axis.
    pub fn half_extent(&self) -> Vec3 {
        0.5 * (self.max - self.min)
    }

    /// Whether `p` lies inside (boundary included).
    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// The parametric interval of a ray inside the box (slab test), if any.
    pub fn ray_interval(&self, origin: Vec3, dir: Vec3) -> Option<(f32, f32)> {
        let inv = dir.recip();
        let t0 = (self.min - origin) * inv;
        let t1 = (self.max - origin) * inv;
        let tmin = t0.min(t1);
        let tmax = t0.max(t1);
        // NaN (0 · ∞ on a face) is dropped by max/min of f32.
        let lo = tmin.x.max(tmin.y).max(tmin.z).max(0.0);
        let hi = tmax.x.min(tmax.y).min(tmax.z);
        (lo <= hi).then_some((lo, hi))
    }
}

/// The similarity transform p ↦ (p − center)·scale that fits a scene into
/// the unit ball (the space of the virtual light field), recorded so that
/// cameras can still be given in scene units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normalization {
    /// Point mapped to the origin.
    pub center: Vec3,
    /// Uniform scale.
    pub scale: f32,
}

impl Normalization {
    /// The identity.
    pub const IDENTITY: Normalization = Normalization {
        center: Vec3::ZERO,
        scale: 1.0,
    };

    /// Scene point → normalised point.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        (p - self.center) * self.scale
    }

    /// Normalised point → scene point.
    pub fn invert(&self, p: Vec3) -> Vec3 {
        p / self.scale + self.center
    }
}

/// The range of fan coordinates (tan of the angle from `eb` in the plane
/// through `o` with normal `pn`, along `ea`) covered by the part of the
/// triangle `v` within distance `slab` of the plane: `None` where none of
/// it is; infinite bounds where some of that part lies at or behind the
/// fan's origin (every ray must be tested).
fn fan_span(v: [Vec3; 3], o: Vec3, pn: Vec3, ea: Vec3, eb: Vec3, slab: f32) -> Option<(f32, f32)> {
    // Clip the triangle to the slab |(x − o)·pn| ≤ slab (Sutherland–Hodgman
    // against both faces), in coordinates relative to o. Each edge adds at
    // most two vertices, so the polygon never outgrows 2·2·3 of them.
    const MAX: usize = 12;
    let (mut poly, mut len) = ([Vec3::ZERO; MAX], 3);
    for (p, &v) in poly.iter_mut().zip(&v) {
        *p = v - o;
    }
    for side in [1.0f32, -1.0] {
        let dist = |p: Vec3| side * p.dot(pn) - slab;
        let (mut next, mut n) = ([Vec3::ZERO; MAX], 0);
        for k in 0..len {
            let (a, b) = (poly[k], poly[(k + 1) % len]);
            let (da, db) = (dist(a), dist(b));
            if da <= 0.0 {
                next[n] = a;
                n += 1;
            }
            if (da <= 0.0) != (db <= 0.0) {
                next[n] = a + (b - a) * (da / (da - db));
                n += 1;
            }
        }
        (poly, len) = (next, n);
        if len == 0 {
            return None;
        }
    }
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for &p in &poly[..len] {
        let y = p.dot(eb);
        if y.is_nan() || y <= 1e-6 * p.length() {
            return Some((f32::NEG_INFINITY, f32::INFINITY));
        }
        let a = p.dot(ea) / y;
        lo = lo.min(a);
        hi = hi.max(a);
    }
    Some((lo, hi))
}

/// The obvhs ray for (origin, dir, tmax). Negative zeros in the direction
/// are made positive: obvhs picks the traversal octant with `d < 0` but
/// inverts −0 to −∞, and the mismatch loses axis-aligned rays.
///
/// The inverse direction is obvhs's `safe_inverse` (1/x, or sign(x)/ε where
/// |x| ≤ ε) on all three lanes at once, with no branch: the same values.
#[inline(always)]
fn obvhs_ray(origin: Vec3, dir: Vec3, tmax: f32) -> obvhs::ray::Ray {
    let d = Vec3A::from(dir + Vec3::ZERO);
    let small = d.abs().cmple(Vec3A::splat(f32::EPSILON));
    obvhs::ray::Ray {
        origin: Vec3A::from(origin),
        direction: d,
        inv_direction: Vec3A::select(small, d.signum() / f32::EPSILON, Vec3A::ONE / d),
        tmin: 0.0,
        tmax,
    }
}

/// Unit vertex normals from `n` (normalised where they are not unit
/// already), a zero-length one replaced by the geometric normal `ng`;
/// `None` if any is not finite.
fn unit_normals(n: [Vec3; 3], ng: Vec3) -> Option<[Vec3; 3]> {
    if n.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some(n.map(|v| {
        // Unit vectors are kept bit for bit (normalising again could move
        // their last bits, and a scene read back must equal the original).
        if (v.length_squared() - 1.0).abs() < 1e-6 {
            return v;
        }
        let u = v.normalize_or_zero();
        if u == Vec3::ZERO {
            ng
        } else {
            u
        }
    }))
}

/// A number in [0, 1) from a ray and a triangle (cut-out decisions).
#[inline]
fn cutout_hash(o: Vec3, d: Vec3, triangle: u32) -> f32 {
    let mut h: u64 = 0x9E37_79B9_7F4A_7C15 ^ triangle as u64;
    for x in [o.x, o.y, o.z, d.x, d.y, d.z] {
        h = (h ^ x.to_bits() as u64).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h ^= h >> 31;
    }
    h = h.wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^= h >> 29;
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// One emitter sample: a point on an emitting triangle with its pdf.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmitterSample {
    /// The point.
    pub point: Vec3,
    /// The emitter's unit normal.
    pub normal: Vec3,
    /// The triangle.
    pub triangle: u32,
    /// The point's barycentric coordinates in the triangle.
    pub bary: Vec2,
    /// Probability density with respect to area.
    pub pdf_area: f32,
}

/// Triangles with their exact corners and objects, before the BVH is built.
pub(crate) struct Geometry {
    pub triangles: Vec<Triangle>,
    pub corners: Vec<[Vec3; 3]>,
    pub objects: Vec<u32>,
    pub object_names: Vec<String>,
    /// Per triangle, unit vertex normals, or empty for none.
    pub normals: Vec<[Vec3; 3]>,
    /// Per triangle, vertex texture coordinates, or empty for none.
    pub uvs: Vec<[Vec2; 3]>,
}

/// A scene's content before its BVH is built: triangles as vertex
/// triples, each with a material and an object, and optionally vertex
/// normals and texture coordinates per triangle (all in the same order).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// The triangles' vertices (counter-clockwise seen from the front).
    pub triangles: Vec<[Vec3; 3]>,
    /// Per triangle, an index into the scene's materials.
    pub materials: Vec<u32>,
    /// Per triangle, an index into `object_names`.
    pub objects: Vec<u32>,
    /// The objects' names.
    pub object_names: Vec<String>,
    /// Per triangle, its vertex normals (for smooth shading), if any.
    pub normals: Option<Vec<[Vec3; 3]>>,
    /// Per triangle, its vertex texture coordinates, if any.
    pub uvs: Option<Vec<[Vec2; 3]>>,
}

/// A triangle scene with materials, a BVH and an emitter table.
#[derive(Clone)]
pub struct Scene {
    triangles: Vec<Triangle>,
    /// The vertices exactly as given (v0 + e1 may differ from them by
    /// rounding), for consumers that need shared vertices to stay shared.
    corners: Vec<[Vec3; 3]>,
    /// Per triangle: the object (OBJ `o`/`g` group) it belongs to.
    objects: Vec<u32>,
    object_names: Vec<String>,
    /// Per triangle (BVH order): unit vertex normals; empty for none.
    normals: Vec<[Vec3; 3]>,
    /// Per triangle (BVH order): vertex texture coordinates; empty for none.
    uvs: Vec<[Vec2; 3]>,
    /// Whether some material has a cut-out (`d` < 1 or `map_d`).
    cutouts: bool,
    materials: Vec<Material>,
    bvh: CwBvh,
    /// The triangles again, laid out for the eight-wide triangle test.
    lanes: crate::traverse::TriangleLanes,
    bounds: Bounds,
    /// Emissive triangle indices and their cumulative power distribution.
    emitters: Vec<u32>,
    emitter_cdf: Vec<f32>,
    /// Per triangle: the area density with which emitter sampling picks
    /// its points (its probability of being chosen over its area; zero
    /// for non-emitters), divided out once at load.
    emitter_pdf: Vec<f32>,
    /// The planar mirrors, and per triangle the index of its (empty for
    /// none).
    mirror_planes: Vec<crate::MirrorPlane>,
    mirror_plane_of: Vec<u32>,
    /// Warnings and counts from loading.
    pub report: LoadReport,
}

impl std::fmt::Debug for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene")
            .field("triangles", &self.triangles.len())
            .field("materials", &self.materials.len())
            .field("emitters", &self.emitters.len())
            .field("bounds", &self.bounds)
            .finish()
    }
}

impl Scene {
    /// A scene from triangles (as vertex triples), each with an index into
    /// `materials`. Degenerate triangles are skipped and counted in the report.
    /// Each material's triangles form one object, named after the material.
    pub fn from_triangles(
        tris: Vec<[Vec3; 3]>,
        material_ids: Vec<u32>,
        materials: Vec<Material>,
    ) -> Result<Scene, SceneError> {
        let names = materials.iter().map(|m| m.name.clone()).collect();
        let objects = material_ids.clone();
        Self::from_objects(tris, material_ids, objects, names, materials)
    }

    /// A scene from triangles grouped into named objects: `object_ids[k]`
    /// indexes `object_names` as `material_ids[k]` indexes `materials`.
    pub fn from_objects(
        tris: Vec<[Vec3; 3]>,
        material_ids: Vec<u32>,
        object_ids: Vec<u32>,
        object_names: Vec<String>,
        materials: Vec<Material>,
    ) -> Result<Scene, SceneError> {
        Self::from_mesh(
            Mesh {
                triangles: tris,
                materials: material_ids,
                objects: object_ids,
                object_names,
                normals: None,
                uvs: None,
            },
            materials,
        )
    }

    /// A scene from a [`Mesh`] and the materials its triangles index.
    /// Degenerate triangles are skipped (with their normals and texture
    /// coordinates) and counted in the report; an index out of range or a
    /// non-finite number is an error.
    pub fn from_mesh(mesh: Mesh, materials: Vec<Material>) -> Result<Scene, SceneError> {
        let Mesh {
            triangles: tris,
            materials: material_ids,
            objects: object_ids,
            object_names,
            normals: in_normals,
            uvs: in_uvs,
        } = mesh;
        let count = tris.len();
        if material_ids.len() != count || object_ids.len() != count {
            return Err(SceneError::Invalid(format!(
                "{count} triangles but {} material and {} object indices",
                material_ids.len(),
                object_ids.len()
            )));
        }
        for (what, len) in [
            ("vertex normals", in_normals.as_ref().map(Vec::len)),
            ("texture coordinates", in_uvs.as_ref().map(Vec::len)),
        ] {
            if let Some(len) = len.filter(|&l| l != count) {
                return Err(SceneError::Invalid(format!(
                    "{count} triangles but {len} triangles' {what}"
                )));
            }
        }
        let mut report = LoadReport::default();
        let mut triangles = Vec::with_capacity(count);
        let mut corners = Vec::with_capacity(count);
        let mut objects = Vec::with_capacity(count);
        let mut normals = Vec::new();
        let mut uvs = Vec::new();
        for (k, ((t, &m), &o)) in tris.iter().zip(&material_ids).zip(&object_ids).enumerate() {
            if o as usize >= object_names.len() {
                return Err(SceneError::Invalid(format!(
                    "object index {o} out of range ({} objects)",
                    object_names.len()
                )));
            }
            if t.iter().any(|v| !v.is_finite()) {
                return Err(SceneError::Invalid(
                    "a triangle has a NaN or infinite coordinate".into(),
                ));
            }
            if m as usize >= materials.len() {
                return Err(SceneError::Invalid(format!(
                    "material index {m} out of range ({} materials)",
                    materials.len()
                )));
            }
            match Triangle::new(t[0], t[1], t[2], m) {
                Some(tri) => {
                    if let Some(n) = &in_normals {
                        normals.push(unit_normals(n[k], tri.normal).ok_or_else(|| {
                            SceneError::Invalid("a vertex normal has a NaN or infinite coordinate".into())
                        })?);
                    }
                    if let Some(uv) = &in_uvs {
                        if uv[k].iter().any(|c| !c.is_finite()) {
                            return Err(SceneError::Invalid("a texture coordinate is NaN or infinite".into()));
                        }
                        uvs.push(uv[k]);
                    }
                    triangles.push(tri);
                    corners.push(*t);
                    objects.push(o);
                }
                None => report.degenerate_skipped += 1,
            }
        }
        Self::build(
            Geometry {
                triangles,
                corners,
                objects,
                object_names,
                normals,
                uvs,
            },
            materials,
            report,
        )
    }

    /// The scene's content as a [`Mesh`] (BVH order), for copies.
    pub fn to_mesh(&self) -> Mesh {
        Mesh {
            triangles: self.corners.clone(),
            materials: self.triangles.iter().map(|t| t.material).collect(),
            objects: self.objects.clone(),
            object_names: self.object_names.clone(),
            normals: (!self.normals.is_empty()).then(|| self.normals.clone()),
            uvs: (!self.uvs.is_empty()).then(|| self.uvs.clone()),
        }
    }

    pub(crate) fn build(
        geometry: Geometry,
        mut materials: Vec<Material>,
        mut report: LoadReport,
    ) -> Result<Scene, SceneError> {
        let Geometry {
            triangles,
            corners,
            objects,
            object_names,
            normals,
            uvs,
        } = geometry;
        if triangles.is_empty() {
            return Err(SceneError::Invalid(
                "the scene has no (non-degenerate) triangles".into(),
            ));
        }
        if let Some(v) = corners.iter().flatten().find(|v| v.abs().max_element() > MAX_COORD) {
            return Err(SceneError::Invalid(format!(
                "vertex [{}, {}, {}] is beyond ±{MAX_COORD:e}, where single-precision ray arithmetic overflows; scale the scene down",
                lf_core::human_number(v.x),
                lf_core::human_number(v.y),
                lf_core::human_number(v.z)
            )));
        }
        for m in &materials {
            m.validate().map_err(SceneError::Invalid)?;
        }
        for m in &mut materials {
            if m.clamp_energy() {
                report.warnings.push(format!(
                    "material `{}`: Kd + Ks exceeds 1 in a channel; both scaled down so that it creates no energy",
                    m.name
                ));
            }
        }
        let obvhs_tris: Vec<obvhs::triangle::Triangle> = corners
            .iter()
            .map(|&[a, b, c]| obvhs::triangle::Triangle {
                v0: Vec3A::from(a),
                v1: Vec3A::from(b),
                v2: Vec3A::from(c),
            })
            .collect();
        let bvh = build_cwbvh_from_tris(&obvhs_tris, BvhBuildParams::medium_build(), &mut Duration::default());
        // Reorder the triangles into BVH slot order, so that the id handed to
        // traversal closures indexes them directly.
        debug_assert_eq!(bvh.primitive_indices.len(), triangles.len());
        let triangles: Vec<Triangle> = bvh.primitive_indices.iter().map(|&i| triangles[i as usize]).collect();
        let corners: Vec<[Vec3; 3]> = bvh.primitive_indices.iter().map(|&i| corners[i as usize]).collect();
        let objects: Vec<u32> = bvh.primitive_indices.iter().map(|&i| objects[i as usize]).collect();
        let normals: Vec<[Vec3; 3]> = if normals.is_empty() {
            normals
        } else {
            bvh.primitive_indices.iter().map(|&i| normals[i as usize]).collect()
        };
        let uvs: Vec<[Vec2; 3]> = if uvs.is_empty() {
            uvs
        } else {
            bvh.primitive_indices.iter().map(|&i| uvs[i as usize]).collect()
        };
        let cutouts = materials.iter().any(Material::has_cutout);
        let mut bounds = Bounds::EMPTY;
        for c in &corners {
            for &v in c {
                bounds.grow(v);
            }
        }
        let mut emitters = Vec::new();
        let mut emitter_cdf = Vec::new();
        let mut total = 0.0f32;
        for (i, t) in triangles.iter().enumerate() {
            let m = &materials[t.material as usize];
            if m.is_emitter() {
                let sides = if m.two_sided { 2.0 } else { 1.0 };
                total += t.area * luminance(m.ke).max(1e-6) * sides;
                emitters.push(i as u32);
                emitter_cdf.push(total);
            }
        }
        let mut emitter_pdf = vec![0.0; triangles.len()];
        let mut prev = 0.0;
        for (k, &i) in emitters.iter().enumerate() {
            emitter_cdf[k] /= total;
            emitter_pdf[i as usize] = (emitter_cdf[k] - prev) / triangles[i as usize].area;
            prev = emitter_cdf[k];
        }
        if let Some(last) = emitter_cdf.last_mut() {
            *last = 1.0;
        }
        if emitters.is_empty() {
            report
                .warnings
                .push("the scene has no emitters (no material with non-zero Ke): every image will be black".into());
        }
        report.triangles = triangles.len();
        let (mirror_planes, mirror_plane_of) = crate::mirrors::find_mirror_planes(
            &triangles,
            &normals,
            &materials,
            (bounds.max - bounds.min).max_element(),
        );
        let lanes = crate::traverse::TriangleLanes::new(&triangles);
        Ok(Scene {
            lanes,
            triangles,
            corners,
            objects,
            object_names,
            normals,
            uvs,
            cutouts,
            materials,
            bvh,
            bounds,
            emitters,
            emitter_cdf,
            emitter_pdf,
            mirror_planes,
            mirror_plane_of,
            report,
        })
    }

    /// The planar mirrors ([`crate::mirrors`]), largest first.
    #[inline]
    pub fn mirror_planes(&self) -> &[crate::MirrorPlane] {
        &self.mirror_planes
    }

    /// The index into [`Scene::mirror_planes`] of the planar mirror that
    /// triangle `t` belongs to, if any.
    #[inline]
    pub fn mirror_plane_of(&self, t: u32) -> Option<u32> {
        self.mirror_plane_of.get(t as usize).copied().filter(|&p| p != u32::MAX)
    }

    /// The triangles, in BVH order (indices in [`Hit::triangle`] refer to this).
    pub fn triangles(&self) -> &[Triangle] {
        &self.triangles
    }

    /// The vertices of each triangle exactly as given, in the order of
    /// [`Scene::triangles`]: a vertex shared by two triangles is the same
    /// value in both (which `v0 + e1` is not always).
    pub fn corners(&self) -> &[[Vec3; 3]] {
        &self.corners
    }

    /// Per triangle, in the order of [`Scene::triangles`]: its object, an
    /// index into [`Scene::object_names`].
    pub fn triangle_objects(&self) -> &[u32] {
        &self.objects
    }

    /// The objects' names (OBJ `o`/`g` names; material names for scenes made
    /// by [`Scene::from_triangles`]).
    pub fn object_names(&self) -> &[String] {
        &self.object_names
    }

    /// Per object: how many of its edges are not shared by exactly two of
    /// its triangles with opposite orientations (0 for a closed, consistently
    /// oriented manifold mesh). Vertices are matched by exact position.
    pub fn open_edges(&self) -> Vec<usize> {
        use std::collections::HashMap;
        let key = |v: Vec3| v.to_array().map(f32::to_bits);
        // Directed edge count minus reverse-edge count per undirected edge.
        type Edge = ([u32; 3], [u32; 3]);
        let mut edges: Vec<HashMap<Edge, i32>> = vec![HashMap::new(); self.object_names.len()];
        for (c, &o) in self.corners.iter().zip(&self.objects) {
            for k in 0..3 {
                let (a, b) = (key(c[k]), key(c[(k + 1) % 3]));
                let (lo, hi, s) = if a < b { (a, b, 1) } else { (b, a, -1) };
                *edges[o as usize].entry((lo, hi)).or_default() += s;
            }
        }
        edges.iter().map(|m| m.values().filter(|&&v| v != 0).count()).collect()
    }

    /// The materials.
    pub fn materials(&self) -> &[Material] {
        &self.materials
    }

    /// The material of a hit.
    #[inline]
    pub fn material_of(&self, hit: &Hit) -> &Material {
        &self.materials[hit.material as usize]
    }

    /// The axis-aligned bounds of all triangles.
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// A length that is small against the scene, used to offset secondary
    /// rays from the surfaces they leave.
    pub fn epsilon(&self) -> f32 {
        1e-5 * (self.bounds.max - self.bounds.min).max_element().max(1e-12)
            + 1e-7 * self.bounds.min.abs().max(self.bounds.max.abs()).max_element()
    }

    /// The transform that fits the scene into the unit ball: centred on the
    /// box centre, scaled so that the farthest vertex lies at radius
    /// `1 − margin`.
    pub fn normalization(&self, margin: f32) -> Normalization {
        let center = self.bounds.center();
        let r = self
            .corners
            .iter()
            .flatten()
            .map(|&v| (v - center).length())
            .fold(0.0f32, f32::max)
            .max(1e-12);
        Normalization {
            center,
            scale: (1.0 - margin) / r,
        }
    }

    /// Whether any triangle emits.
    pub fn has_emitters(&self) -> bool {
        !self.emitters.is_empty()
    }

    /// The nearest intersection with t in (0, tmax). Cut-out surfaces
    /// (`d` < 1, `map_d`) are passed with probability 1 − opacity, decided
    /// by a hash of the ray and the triangle, so that the same ray always
    /// meets the same surfaces.
    #[inline]
    pub fn intersect(&self, ray: &Ray, tmax: f32) -> Option<Hit> {
        if self.cutouts {
            return self.intersect_cutouts(ray, tmax);
        }
        let r = obvhs_ray(ray.origin, ray.dir, tmax);
        let mut hit = obvhs::ray::RayHit::none();
        let (o, d) = (ray.origin, ray.dir);
        if !crate::traverse::closest_triangle(&self.bvh, &self.triangles, &self.lanes, o, d, r, &mut hit) {
            return None;
        }
        Some(self.hit_of(ray, &hit))
    }

    /// Closest hits of a fan of rays: rays that share one origin and lie in
    /// one plane, in order of angle within it (the pixel centres of one
    /// image row of a pinhole camera), into `out` (same length). Each is
    /// what [`Scene::intersect`] gives for its ray with no bound on t,
    /// except that where two triangles are met at exactly the same
    /// distance (on a shared edge) either may be named.
    ///
    /// One traversal of the BVH collects the triangles that the fan's wedge
    /// may meet (nodes are tested against the plane and the two rays at its
    /// ends); for each, the range of angles in which it crosses the plane
    /// (conservatively: the part of it within the largest distance of any
    /// of the rays from the plane, with a margin) picks out the rays to
    /// test against it, found by binary search. So a ray costs a few
    /// triangle tests instead of a traversal. Rays that do not form such a
    /// fan (fewer than 8, different origins, off the plane, not in order,
    /// spanning 180° or more) and scenes with cut-outs are intersected
    /// one by one.
    pub fn intersect_fan(&self, rays: &[Ray], out: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), out.len(), "one hit per ray");
        let mut nearest = vec![None; rays.len()];
        self.intersect_fan_nearest(rays, &mut nearest);
        for ((r, o), n) in rays.iter().zip(out.iter_mut()).zip(nearest) {
            *o = n.map(|(t, triangle)| self.hit_at(r, t, triangle));
        }
    }

    /// [`Scene::intersect_fan`], giving each ray's distance and triangle
    /// only, for callers that need the whole hit ([`Scene::hit_at`]) of
    /// few of them.
    pub fn intersect_fan_nearest(&self, rays: &[Ray], out: &mut [Option<(f32, u32)>]) {
        assert_eq!(rays.len(), out.len(), "one hit per ray");
        if self.cutouts || !self.fan_hits(rays, out) {
            for (r, o) in rays.iter().zip(out.iter_mut()) {
                *o = self.intersect(r, f32::INFINITY).map(|h| (h.t, h.triangle));
            }
        }
    }

    /// The hit of `ray` on `triangle` at distance `t`, as
    /// [`Scene::intersect`] gives it where that is the nearest.
    pub fn hit_at(&self, ray: &Ray, t: f32, triangle: u32) -> Hit {
        self.hit_of(
            ray,
            &obvhs::ray::RayHit {
                primitive_id: triangle,
                geometry_id: 0,
                instance_id: 0,
                t,
            },
        )
    }

    /// [`Scene::intersect_fan_nearest`] for a true fan; `false` (with
    /// `out` in any state) where the rays are not one.
    fn fan_hits(&self, rays: &[Ray], out: &mut [Option<(f32, u32)>]) -> bool {
        const MIN_FAN: usize = 8;
        let n = rays.len();
        if n < MIN_FAN || self.triangles.is_empty() {
            return false;
        }
        let o = rays[0].origin;
        let (first, last) = (rays[0].dir, rays[n - 1].dir);
        let pn = first.cross(last);
        if pn.is_nan() || pn.length_squared() <= 1e-12 {
            return false;
        }
        let pn = pn.normalize();
        // In-plane axes: eb bisects the fan, ea runs along it; a ray's
        // coordinate is tan of its angle from eb, increasing along the fan.
        let eb = (first + last).normalize_or_zero();
        let ea = eb.cross(pn);
        let ea = if last.dot(ea) < first.dot(ea) { -ea } else { ea };
        if eb == Vec3::ZERO || first.dot(eb) <= 1e-3 {
            return false;
        }
        let mut off_plane = 0.0f32;
        let mut coords = vec![0.0f32; n];
        let mut before = f32::NEG_INFINITY;
        for (r, c) in rays.iter().zip(&mut coords) {
            if r.origin != o {
                return false;
            }
            let (x, y) = (r.dir.dot(ea), r.dir.dot(eb));
            off_plane = off_plane.max(r.dir.dot(pn).abs());
            if y.is_nan() || y <= 1e-3 {
                return false;
            }
            let a = x / y;
            if a.is_nan() || a < before {
                return false;
            }
            (*c, before) = (a, a);
        }
        if off_plane > 1e-4 {
            return false;
        }
        // Distances within the scene, for the slab around the plane that
        // the rays may stray into.
        let reach = (self.bounds.center() - o).length() + self.bounds.half_extent().length();
        let slab = off_plane * reach + 1e-6 * reach;
        // Side planes through the end rays, facing into the fan.
        let m1 = pn.cross(first);
        let m1 = if m1.dot(last) < 0.0 { -m1 } else { m1 };
        let m2 = pn.cross(last);
        let m2 = if m2.dot(first) < 0.0 { -m2 } else { m2 };
        let margin = 1e-6 * reach;
        let (oa, pna, m1a, m2a) = (Vec3A::from(o), Vec3A::from(pn), Vec3A::from(m1), Vec3A::from(m2));
        let box_meets = |b: &obvhs::aabb::Aabb| {
            let c = (b.min + b.max) * 0.5 - oa;
            let h = (b.max - b.min) * 0.5;
            c.dot(pna).abs() <= h.dot(pna.abs()) + slab + margin
                && c.dot(m1a) + h.dot(m1a.abs()) >= -slab - margin
                && c.dot(m2a) + h.dot(m2a.abs()) >= -slab - margin
        };
        let mut candidates: Vec<u32> = Vec::new();
        {
            use glam::UVec2;
            let bvh = &self.bvh;
            if bvh.nodes.is_empty() {
                return false;
            }
            let mut state = bvh.new_traversal(Vec3A::from(eb));
            let mut node;
            obvhs::traverse!(
                bvh,
                node,
                state,
                {
                    let (child_bits8, bit_index8) = node.get_child_and_index_bits(state.oct_inv4);
                    let mut mask = 0u32;
                    for child in 0..8 {
                        let bits = obvhs::cwbvh::node::extract_byte64(child_bits8, child);
                        if bits != 0 && box_meets(&node.child_aabb(child)) {
                            mask |= bits << obvhs::cwbvh::node::extract_byte64(bit_index8, child);
                        }
                    }
                    mask
                },
                {
                    candidates.push(state.primitive_id);
                }
            );
        }
        let (mut best_t, mut best_id) = (vec![f32::INFINITY; n], vec![u32::MAX; n]);
        let dirs = crate::traverse::FanDirections::new(rays);
        for &id in &candidates {
            let tri = &self.triangles[id as usize];
            let Some((lo, hi)) = fan_span(tri.vertices(), o, pn, ea, eb, slab) else {
                continue;
            };
            let (lo, hi) = if lo.is_finite() && hi.is_finite() {
                let pad = 1e-4 * (1.0 + lo.abs().max(hi.abs()));
                (
                    coords.partition_point(|&a| a < lo - pad),
                    coords.partition_point(|&a| a <= hi + pad),
                )
            } else {
                (0, n)
            };
            crate::traverse::fan_triangle(tri, id, o, &dirs, (lo, hi), &mut best_t, &mut best_id);
        }
        for (o, (t, id)) in out.iter_mut().zip(best_t.into_iter().zip(best_id)) {
            *o = (id != u32::MAX).then_some((t, id));
        }
        true
    }

    /// [`Scene::intersect`] in a scene with cut-outs (kept out of line, so
    /// that scenes without stay as fast as they were).
    #[inline(never)]
    fn intersect_cutouts(&self, ray: &Ray, tmax: f32) -> Option<Hit> {
        let r = obvhs_ray(ray.origin, ray.dir, tmax);
        let mut hit = obvhs::ray::RayHit::none();
        let (o, d) = (ray.origin, ray.dir);
        if !crate::traverse::closest(&self.bvh, r, &mut hit, |r, id| self.cutout_test(o, d, r.tmax, id)) {
            return None;
        }
        Some(self.hit_of(ray, &hit))
    }

    #[inline]
    fn hit_of(&self, ray: &Ray, hit: &obvhs::ray::RayHit) -> Hit {
        let tri = &self.triangles[hit.primitive_id as usize];
        let bary = if self.normals.is_empty() && self.uvs.is_empty() {
            Vec2::ZERO
        } else {
            tri.intersect_bary(ray.origin, ray.dir, f32::INFINITY).1
        };
        Hit {
            t: hit.t,
            point: ray.at(hit.t),
            triangle: hit.primitive_id,
            normal: tri.normal,
            material: tri.material,
            bary,
        }
    }

    /// The distance to triangle `id` along the ray, or infinity where the
    /// ray misses it or passes its cut-out.
    #[inline]
    fn cutout_test(&self, o: Vec3, d: Vec3, tmax: f32, id: usize) -> f32 {
        let tri = &self.triangles[id];
        let (t, bary) = tri.intersect_bary(o, d, tmax);
        if t.is_finite() {
            let m = &self.materials[tri.material as usize];
            if m.has_cutout() {
                let alpha = m.opacity_at(self.uv_at(id as u32, bary));
                if alpha < 1.0 && (alpha <= 0.0 || cutout_hash(o, d, id as u32) >= alpha) {
                    return f32::INFINITY;
                }
            }
        }
        t
    }

    /// Whether anything lies on the open segment from `origin` along unit
    /// `dir` up to distance `dist` (cut-outs passed as
    /// [`Scene::intersect`] passes them).
    #[inline(always)]
    pub fn occluded(&self, origin: Vec3, dir: Vec3, dist: f32) -> bool {
        if self.cutouts {
            return self.occluded_cutouts(origin, dir, dist);
        }
        let r = obvhs_ray(origin, dir, dist);
        !crate::traverse::misses_triangles(&self.bvh, &self.triangles, &self.lanes, origin, dir, r)
    }

    #[inline(never)]
    fn occluded_cutouts(&self, origin: Vec3, dir: Vec3, dist: f32) -> bool {
        let r = obvhs_ray(origin, dir, dist);
        !crate::traverse::misses(&self.bvh, r, |r, id| self.cutout_test(origin, dir, r.tmax, id))
    }

    /// Per triangle (in the order of [`Scene::triangles`]): its unit vertex
    /// normals, where the scene has any.
    pub fn normals(&self) -> Option<&[[Vec3; 3]]> {
        (!self.normals.is_empty()).then_some(&self.normals[..])
    }

    /// Per triangle: its vertex texture coordinates, where the scene has any.
    pub fn uvs(&self) -> Option<&[[Vec2; 3]]> {
        (!self.uvs.is_empty()).then_some(&self.uvs[..])
    }

    /// Whether some triangle has vertex normals for smooth shading.
    pub fn has_shading_normals(&self) -> bool {
        !self.normals.is_empty()
    }

    /// The texture coordinates at barycentric `bary` of triangle `triangle`
    /// (zero without `vt`).
    #[inline]
    pub fn uv_at(&self, triangle: u32, bary: Vec2) -> Vec2 {
        match self.uvs.get(triangle as usize) {
            Some([a, b, c]) => *a * (1.0 - bary.x - bary.y) + *b * bary.x + *c * bary.y,
            None => Vec2::ZERO,
        }
    }

    /// The shading normal and texture coordinates at a hit. The shading
    /// normal is the vertex normals interpolated and normalised, turned to
    /// the geometric normal's side (the winding decides which side is the
    /// front); without vertex normals it is the geometric normal.
    #[inline]
    pub fn surface(&self, hit: &Hit) -> SurfacePoint {
        let uv = self.uv_at(hit.triangle, hit.bary);
        let normal = match self.normals.get(hit.triangle as usize) {
            Some([a, b, c]) => {
                let n = *a * (1.0 - hit.bary.x - hit.bary.y) + *b * hit.bary.x + *c * hit.bary.y;
                let n = n.normalize_or_zero();
                let d = n.dot(hit.normal);
                if d > 0.0 {
                    n
                } else if d < 0.0 {
                    -n
                } else {
                    hit.normal
                }
            }
            None => hit.normal,
        };
        SurfacePoint { normal, uv }
    }

    /// Samples a point on the emitters, proportionally to emitted power.
    /// `None` where the scene has no emitters.
    #[inline]
    pub fn sample_emitter(&self, u_pick: f32, u_point: Vec2) -> Option<EmitterSample> {
        if self.emitters.is_empty() {
            return None;
        }
        let k = self
            .emitter_cdf
            .partition_point(|&c| c <= u_pick)
            .min(self.emitters.len() - 1);
        let i = self.emitters[k];
        let tri = &self.triangles[i as usize];
        let bary = Triangle::sample_bary(u_point);
        Some(EmitterSample {
            point: tri.v0 + bary.x * tri.e1 + bary.y * tri.e2,
            normal: tri.normal,
            triangle: i,
            bary,
            pdf_area: self.emitter_pdf[i as usize],
        })
    }

    /// [`Scene::sample_emitter`] from two numbers: `u.x` picks the emitter
    /// and, rescaled to [0, 1) within the emitter's share of the CDF, becomes
    /// the first coordinate of the point, `u.y` the second. A stratified `u`
    /// (a Sobol pair) so stays stratified over the emitters' whole area. The
    /// density is the same as [`Scene::sample_emitter`]'s.
    #[inline(always)]
    pub fn sample_emitter_2d(&self, u: Vec2) -> Option<EmitterSample> {
        if self.emitters.is_empty() {
            return None;
        }
        let k = self
            .emitter_cdf
            .partition_point(|&c| c <= u.x)
            .min(self.emitters.len() - 1);
        // Both read, then one chosen: k is random, so a branch on it would
        // be mispredicted half the time.
        let prev = self.emitter_cdf[k.saturating_sub(1)];
        let lo = lf_core::select(k == 0, 0.0, prev);
        let width = self.emitter_cdf[k] - lo;
        let x = if width > 0.0 {
            ((u.x - lo) / width).clamp(0.0, 1.0 - f32::EPSILON)
        } else {
            0.5
        };
        let i = self.emitters[k];
        let tri = &self.triangles[i as usize];
        let bary = Triangle::sample_bary(Vec2::new(x, u.y));
        Some(EmitterSample {
            point: tri.v0 + bary.x * tri.e1 + bary.y * tri.e2,
            normal: tri.normal,
            triangle: i,
            bary,
            pdf_area: self.emitter_pdf[i as usize],
        })
    }

    /// The area density with which [`Scene::sample_emitter`] picks points on
    /// triangle `triangle` (zero for non-emitters).
    #[inline]
    pub fn emitter_pdf_area(&self, triangle: u32) -> f32 {
        self.emitter_pdf[triangle as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad(z: f32) -> Vec<[Vec3; 3]> {
        let (a, b, c, d) = (
            Vec3::new(-1.0, -1.0, z),
            Vec3::new(1.0, -1.0, z),
            Vec3::new(1.0, 1.0, z),
            Vec3::new(-1.0, 1.0, z),
        );
        vec![[a, b, c], [a, c, d]]
    }

    /// The branch-free ray set-up gives obvhs's own inverse directions,
    /// bit for bit, small and zero components included.
    #[test]
    fn ray_setup_is_obvhs_ray_new() {
        let parts = [
            0.0f32,
            -0.0,
            1e-9,
            -1e-9,
            f32::EPSILON,
            -f32::EPSILON,
            1.5e-7,
            0.3,
            -0.7,
            1.0,
            5e3,
        ];
        for &x in &parts {
            for &y in &parts {
                for &z in &parts {
                    let d = Vec3::new(x, y, z);
                    let ours = obvhs_ray(Vec3::ONE, d, 2.0);
                    let theirs = obvhs::ray::Ray::new(Vec3A::ONE, Vec3A::from(d + Vec3::ZERO), 0.0, 2.0);
                    let bits = |v: Vec3A| v.to_array().map(f32::to_bits);
                    assert_eq!(bits(ours.inv_direction), bits(theirs.inv_direction), "{d}");
                    assert_eq!(bits(ours.direction), bits(theirs.direction), "{d}");
                    assert_eq!((ours.tmin, ours.tmax), (theirs.tmin, theirs.tmax));
                }
            }
        }
    }

    /// The traversal that tests a node's eight children at once (on CPUs
    /// with AVX2) gives every node obvhs's own hit mask, so the same hits
    /// bit for bit: over a soup of random triangles of all sizes, for rays
    /// in random directions, along the axes (where obvhs clamps the
    /// inverse direction) and with finite and infinite ends.
    #[test]
    fn eight_wide_traversal_is_obvhs_traversal() {
        let mut rng = lf_core::Rng::new(12, 0, 0);
        let mut r3 = |s: f32| (Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.0 - 1.0) * s;
        let mut tris = Vec::new();
        for k in 0..3000 {
            let c = r3(10.0);
            let size = if k % 10 == 0 { 4.0 } else { 0.3 };
            tris.push([c + r3(size), c + r3(size), c + r3(size)]);
        }
        // Clusters of small triangles that no split separates, so that
        // leaves hold several and nodes' leaves reach high slot offsets
        // (obvhs's builder puts at most 16 triangles under one node, so
        // offsets stay below 16).
        for _ in 0..400 {
            let c = r3(10.0);
            for _ in 0..4 {
                tris.push([c + r3(0.05), c + r3(0.05), c + r3(0.05)]);
            }
        }
        let n = tris.len();
        let scene = Scene::from_triangles(tris, vec![0; n], vec![Material::default()]).unwrap();
        // A leaf's meta byte: its triangles in unary above its first
        // slot's offset; an inner child's has bits 3 and 4 set.
        let leaves = || {
            scene
                .bvh
                .nodes
                .iter()
                .flat_map(|n| n.child_meta)
                .filter(|&m| m != 0 && m & 0x18 != 0x18)
        };
        assert!(leaves().any(|m| m & 0x1f >= 8), "no leaf at a slot offset of 8 or more");
        assert!(leaves().any(|m| m >> 5 == 0b111), "no leaf of three triangles");
        let axes = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
        let mut hits = 0;
        for i in 0..4000 {
            let o = r3(12.0);
            let d = if i % 8 == 0 {
                axes[i / 8 % 6]
            } else {
                r3(1.0).normalize_or(Vec3::X)
            };
            let tmax = if i % 3 == 0 { 5.0 } else { f32::INFINITY };
            let ray = obvhs_ray(o, d, tmax);
            #[cfg(target_arch = "x86_64")]
            if crate::traverse::has_avx2() {
                assert!(crate::traverse::node_hits_agree(&scene.bvh, &ray), "ray {i}");
            }
            let test = |r: &obvhs::ray::Ray, id: usize| scene.triangles[id].intersect(o, d, r.tmax);
            let (mut a, mut b) = (obvhs::ray::RayHit::none(), obvhs::ray::RayHit::none());
            let hit_a = crate::traverse::closest(&scene.bvh, ray, &mut a, test);
            let hit_b = crate::traverse::closest_portable(&scene.bvh, ray, &mut b, test);
            assert_eq!(hit_a, hit_b, "ray {i}");
            if hit_a {
                hits += 1;
                assert_eq!(
                    (a.t.to_bits(), a.primitive_id),
                    (b.t.to_bits(), b.primitive_id),
                    "ray {i}"
                );
            }
            assert_eq!(
                crate::traverse::misses(&scene.bvh, ray, test),
                scene.bvh.ray_traverse_miss(ray, test),
                "ray {i}"
            );
            // The scene's own queries, whose triangles are tested eight at
            // a time: the same hit, bit for bit, and the same occlusion.
            let lf_ray = Ray { origin: o, dir: d };
            let own = scene.intersect(&lf_ray, tmax);
            assert_eq!(own.is_some(), hit_b, "ray {i}");
            if let Some(h) = own {
                assert_eq!((h.t.to_bits(), h.triangle), (b.t.to_bits(), b.primitive_id), "ray {i}");
            }
            assert_eq!(
                scene.occluded(o, d, tmax),
                !scene.bvh.ray_traverse_miss(ray, test),
                "ray {i}"
            );
        }
        assert!(
            hits > 1000 && hits < 3900,
            "{hits} of 4000 rays hit: the soup should catch some and miss some"
        );
    }

    /// Every ray of every row of pinhole images, intersected as a fan,
    /// meets what it meets alone: the same distance (bit for bit) and, but
    /// for ties on a shared edge, the same triangle. Over a box room seen
    /// from outside and from inside (triangles behind the eye), at grazing
    /// angles along its floor, and over a soup of small random triangles
    /// (many BVH leaves, many misses).
    #[test]
    fn fan_hits_are_the_single_ray_hits() {
        let mut rng = lf_core::Rng::new(5, 0, 0);
        let mut r3 = |s: f32| (Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.0 - 1.0) * s;
        let mut room = Vec::new();
        for axis in 0..3 {
            for side in [-1.0f32, 1.0] {
                let q = |a: f32, b: f32| {
                    let mut v = [a, b, a];
                    v[axis] = side;
                    v[(axis + 1) % 3] = a;
                    v[(axis + 2) % 3] = b;
                    Vec3::from_array(v)
                };
                room.push([q(-1.0, -1.0), q(1.0, -1.0), q(1.0, 1.0)]);
                room.push([q(-1.0, -1.0), q(1.0, 1.0), q(-1.0, 1.0)]);
            }
        }
        // A box standing on the floor.
        for t in quad(0.0) {
            room.push(t.map(|v| Vec3::new(0.3 * v.x, -0.4, 0.3 * v.y)));
        }
        let mut soup = Vec::new();
        for _ in 0..600 {
            let c = r3(1.0);
            soup.push([c, c + r3(0.08), c + r3(0.08)]);
        }
        let mut eyes = vec![
            (Vec3::new(0.1, 0.05, 3.5), Vec3::ZERO),
            (Vec3::new(0.2, -0.3, 0.4), Vec3::new(-1.0, 0.2, -0.7)),
            (Vec3::new(0.0, -0.999, 0.9), Vec3::new(0.0, -0.999, -1.0)),
            (Vec3::new(2.5, 1.5, -2.0), Vec3::new(0.0, -0.5, 0.0)),
        ];
        for _ in 0..4 {
            eyes.push((r3(0.9), r3(0.9)));
        }
        for tris in [room, soup] {
            let count = tris.len();
            let scene = Scene::from_triangles(tris, vec![0; count], vec![Material::default()]).unwrap();
            let (mut rows, mut misses, mut ties) = (0, 0, 0);
            for &(eye, target) in &eyes {
                let cam = lf_core::Camera::new(&lf_core::ResolvedCamera {
                    eye,
                    target,
                    up: Vec3::Y,
                    vfov_deg: 70.0,
                    width: 96,
                    height: 64,
                    aperture: 0.0,
                    focus_distance: 1.0,
                    shift: Vec2::ZERO,
                });
                for y in 0..64 {
                    let rays: Vec<Ray> = (0..96)
                        .map(|x| cam.ray(x as f32 + 0.5, y as f32 + 0.5, Vec2::ZERO))
                        .collect();
                    let mut nearest = vec![None; rays.len()];
                    rows += usize::from(scene.fan_hits(&rays, &mut nearest));
                    let mut fan = vec![None; rays.len()];
                    scene.intersect_fan(&rays, &mut fan);
                    for (r, f) in rays.iter().zip(&fan) {
                        let alone = scene.intersect(r, f32::INFINITY);
                        match (alone, f) {
                            (None, None) => misses += 1,
                            (Some(a), Some(b)) => {
                                assert_eq!(a.t.to_bits(), b.t.to_bits(), "{r:?}: {a:?} against {b:?}");
                                ties += usize::from(a.triangle != b.triangle);
                            }
                            _ => panic!("{r:?}: {alone:?} alone, {f:?} in the fan"),
                        }
                    }
                }
            }
            // The fan path ran (it is not the fallback being tested), and
            // the scenes have both hits and misses.
            assert!(rows > 400, "{rows} rows as fans");
            assert!(misses > 0 && ties < 50, "{misses} misses, {ties} ties");
        }
    }

    #[test]
    fn nearest_hit_and_occlusion() {
        let mut tris = quad(0.0);
        tris.extend(quad(-2.0));
        let scene = Scene::from_triangles(
            tris,
            vec![0, 0, 1, 1],
            vec![
                Material::default(),
                Material {
                    ke: Vec3::ONE,
                    ..Material::default()
                },
            ],
        )
        .unwrap();
        let h = scene
            .intersect(&Ray::new(Vec3::new(0.3, 0.2, 3.0), -Vec3::Z), f32::INFINITY)
            .unwrap();
        assert!((h.t - 3.0).abs() < 1e-5 && h.material == 0);
        assert!(scene.occluded(Vec3::new(0.3, 0.2, 3.0), -Vec3::Z, 4.0));
        assert!(!scene.occluded(Vec3::new(0.3, 0.2, 3.0), -Vec3::Z, 2.9));
        assert!(scene
            .intersect(&Ray::new(Vec3::new(3.0, 0.0, 3.0), -Vec3::Z), f32::INFINITY)
            .is_none());
    }

    #[test]
    fn emitter_sampling_covers_emitters_with_correct_density() {
        let mut tris = quad(0.0);
        tris.extend(quad(-2.0));
        let light = Material {
            ke: Vec3::splat(2.0),
            ..Material::default()
        };
        let scene = Scene::from_triangles(tris, vec![0, 0, 1, 1], vec![Material::default(), light]).unwrap();
        // Two triangles of area 2 emit: area density 1/4 everywhere on them.
        for i in 0..16 {
            let s = scene.sample_emitter(i as f32 / 16.0, Vec2::new(0.3, 0.7)).unwrap();
            assert!((s.point.z + 2.0).abs() < 1e-6);
            assert!((s.pdf_area - 0.25).abs() < 1e-6, "{}", s.pdf_area);
        }
    }

    #[test]
    fn degenerate_triangles_are_skipped_and_counted() {
        let mut tris = quad(0.0);
        tris.push([Vec3::ZERO, Vec3::X, Vec3::X * 2.0]);
        let scene = Scene::from_triangles(tris, vec![0; 3], vec![Material::default()]).unwrap();
        assert_eq!(scene.report.degenerate_skipped, 1);
        assert_eq!(scene.triangles().len(), 2);
        assert!(scene.report.warnings.iter().any(|w| w.contains("no emitters")));
    }

    #[test]
    fn open_edges_tell_closed_meshes_from_open_ones() {
        let v = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z];
        // A tetrahedron, consistently oriented (outward normals)...
        let tet = vec![
            [v[0], v[2], v[1]],
            [v[0], v[1], v[3]],
            [v[0], v[3], v[2]],
            [v[1], v[2], v[3]],
        ];
        let shifted: Vec<[Vec3; 3]> = tet.iter().map(|t| t.map(|p| p + Vec3::splat(3.0))).collect();
        // ... as object 0; object 1 is the same tetrahedron without one face;
        // object 2 a tetrahedron with one face flipped.
        let mut tris = tet.clone();
        tris.extend_from_slice(&shifted[..3]);
        let mut flipped: Vec<[Vec3; 3]> = tet.iter().map(|t| t.map(|p| p - Vec3::splat(3.0))).collect();
        flipped[0].swap(1, 2);
        tris.extend(flipped);
        let objects = vec![0, 0, 0, 0, 1, 1, 1, 2, 2, 2, 2];
        let names = vec!["closed".into(), "open".into(), "flipped".into()];
        let s = Scene::from_objects(tris, vec![0; 11], objects, names, vec![Material::default()]).unwrap();
        assert_eq!(s.open_edges(), vec![0, 3, 3]);
        assert_eq!(s.object_names()[1], "open");
        assert_eq!(s.triangle_objects().iter().filter(|&&o| o == 2).count(), 4);
    }

    #[test]
    fn normalization_fits_the_unit_ball() {
        let tris: Vec<[Vec3; 3]> = quad(5.0)
            .into_iter()
            .map(|t| t.map(|v| v * 10.0 + Vec3::new(3.0, -7.0, 0.0)))
            .collect();
        let scene = Scene::from_triangles(tris, vec![0, 0], vec![Material::default()]).unwrap();
        let n = scene.normalization(0.01);
        for t in scene.triangles() {
            for v in t.vertices() {
                assert!(n.apply(v).length() <= 0.99 + 1e-5);
                assert!((n.invert(n.apply(v)) - v).length() < 1e-3);
            }
        }
    }
}
