//! A solved virtual light field: the T-intersections with their radiance,
//! viewed through the shared radiance-field interface.

use std::sync::Arc;

use glam::Vec3;
use half::f16;
use lf_core::{FieldSample, Filter, RadianceField, Ray, RaySpace, Rgb};
use lf_scene::{Bounds, Normalization, Scene};

use crate::exact::ExactOptions;
use crate::records::{ObjectInfo, VlfInfo};
use crate::scan::{TStore, RIGHT, TRIANGLE};
use crate::space::{VlfRay, VlfSpace};

/// A T-intersection's surface as one word: `object` (modulo 2¹⁶) and the
/// octahedral `normal`.
#[inline]
pub(crate) fn pack_surface(object: u32, normal: Vec3) -> u32 {
    ((object & 0xffff) << 16) | lf_core::oct_encode(normal) as u32
}

pub(crate) fn object_infos(scene: &Scene, store: &TStore) -> Vec<ObjectInfo> {
    let objects = scene.triangle_objects();
    let mut out: Vec<ObjectInfo> = scene
        .object_names()
        .iter()
        .map(|n| ObjectInfo {
            name: n.clone(),
            triangles: 0,
            t_intersections: 0,
        })
        .collect();
    for &o in objects {
        out[o as usize].triangles += 1;
    }
    for &id in &store.id {
        out[objects[(id & TRIANGLE) as usize] as usize].t_intersections += 1;
    }
    out
}

/// A solved virtual light field, ready to view from anywhere.
///
/// Each T-intersection keeps its parameter t along its ray, the side its
/// normal faces (the sign of the stored t: negative for "left"), its
/// radiance leaving on that side (half floats) and its surface (object and
/// triangle normal).
/// The field carries the scene it was solved from (its triangles, objects
/// and materials), for exact-visibility views ([`Filter::Exact`]); a field
/// read from a version-2 file has none and offers the constant-time
/// lookups only. Cameras are given in scene units; the recorded
/// normalisation maps them into the ray space.
#[derive(Debug, Clone)]
pub struct VirtualLightField {
    pub(crate) space: VlfSpace,
    pub(crate) norm: Normalization,
    pub(crate) offsets: Vec<u32>,
    pub(crate) t: Vec<f32>,
    pub(crate) radiance: Vec<[f16; 3]>,
    /// Per T-intersection: its surface, the object (the index into the
    /// scene's objects, modulo 2¹⁶) in the high 16 bits and the triangle's
    /// normal ([`lf_core::oct_encode`]) in the low 16; empty without a scene.
    pub(crate) surface: Vec<u32>,
    /// The scene, in scene units, with its BVH.
    pub(crate) scene: Option<Arc<Scene>>,
    pub(crate) exact: ExactOptions,
    /// The diffuse radiance resampled onto the scene's triangles, built on
    /// the first exact-visibility view.
    pub(crate) cache: std::sync::OnceLock<crate::exact::SurfaceCache>,
    /// What the solve recorded.
    pub info: VlfInfo,
}

impl VirtualLightField {
    /// The field of a solve of `solved` (whose triangle order the store's
    /// ids follow); it keeps `scene`, a copy, for exact-visibility views.
    pub(crate) fn from_parts(
        space: VlfSpace,
        norm: Normalization,
        store: TStore,
        radiance: Vec<[f16; 3]>,
        solved: &Scene,
        scene: Arc<Scene>,
        info: VlfInfo,
    ) -> VirtualLightField {
        let TStore { offsets, mut t, id } = store;
        // In place: the store's t becomes the field's signed t.
        for (t, &id) in t.iter_mut().zip(&id) {
            if id & RIGHT == 0 {
                *t = -*t;
            }
        }
        let objects = solved.triangle_objects();
        let tris = solved.triangles();
        let surface = id
            .iter()
            .map(|&id| {
                let k = (id & TRIANGLE) as usize;
                pack_surface(objects[k], tris[k].normal)
            })
            .collect();
        drop(id);
        VirtualLightField {
            space,
            norm,
            offsets,
            t,
            radiance,
            surface,
            scene: Some(scene),
            exact: ExactOptions::default(),
            cache: std::sync::OnceLock::new(),
            info,
        }
    }

    /// The scene the field was solved from, where the file carried it
    /// (format version 3 on).
    pub fn scene(&self) -> Option<&Scene> {
        self.scene.as_deref()
    }

    /// Drops the embedded scene: the field then offers the constant-time
    /// lookups only, and [`VirtualLightField::save`] writes it in format
    /// version 2 (smaller, and readable by builds before version 3).
    pub fn strip_scene(&mut self) {
        self.scene = None;
        self.surface = Vec::new();
        self.cache = std::sync::OnceLock::new();
        self.info.version = 2;
    }

    /// The settings of exact-visibility views.
    pub fn exact_options(&self) -> ExactOptions {
        self.exact
    }

    /// Sets how exact-visibility views shade (smoothing radius, final
    /// gather, mirror depth); a radius outside 1..=[`crate::MAX_SMOOTH`] and
    /// values beyond [`crate::MAX_GATHER`] and [`crate::MAX_MIRROR_DEPTH`]
    /// are refused. A new radius rebuilds the surface cache on next use.
    pub fn set_exact_options(&mut self, options: ExactOptions) -> Result<(), crate::VlfError> {
        if options.gather > crate::MAX_GATHER {
            return Err(crate::VlfError::Param {
                name: "gather",
                message: format!("{} is outside 0..={}", options.gather, crate::MAX_GATHER),
            });
        }
        if options.mirror_depth > crate::MAX_MIRROR_DEPTH {
            return Err(crate::VlfError::Param {
                name: "mirror-depth",
                message: format!("{} is outside 0..={}", options.mirror_depth, crate::MAX_MIRROR_DEPTH),
            });
        }
        if !(1..=crate::MAX_SMOOTH).contains(&options.radius) {
            return Err(crate::VlfError::Param {
                name: "smooth",
                message: format!("{} is outside 1..={}", options.radius, crate::MAX_SMOOTH),
            });
        }
        if options.radius != self.exact.radius {
            self.cache = std::sync::OnceLock::new();
        }
        self.exact = options;
        Ok(())
    }

    /// The surface cache of exact-visibility views, built on first use.
    pub(crate) fn surface_cache(&self, scene: &Scene) -> &crate::exact::SurfaceCache {
        self.cache
            .get_or_init(|| crate::exact::SurfaceCache::build(self, scene))
    }

    /// Builds what exact-visibility views need beyond the field (the
    /// radiance resampled onto the triangles: once per field, in parallel),
    /// so that the first view is not slower than the others; returns its
    /// bytes, 0 where the field carries no scene.
    pub fn prepare_exact(&self) -> u64 {
        self.scene.as_deref().map_or(0, |s| self.surface_cache(s).bytes())
    }

    /// The ray space.
    pub fn space(&self) -> &VlfSpace {
        &self.space
    }

    /// The scene → unit-ball transform.
    pub fn normalization(&self) -> Normalization {
        self.norm
    }

    /// The scene's bounds, in scene units.
    pub fn bounds(&self) -> Bounds {
        Bounds {
            min: Vec3::from_array(self.info.bounds_min),
            max: Vec3::from_array(self.info.bounds_max),
        }
    }

    /// How many T-intersections there are.
    pub fn t_intersections(&self) -> usize {
        self.t.len()
    }

    /// Bytes the field takes in memory (the scene's triangles counted at
    /// 100 bytes each with their BVH).
    pub fn memory_bytes(&self) -> u64 {
        (self.offsets.len() * 4 + self.t.len() * 4 + self.radiance.len() * 6 + self.surface.len() * 4) as u64
            + self.scene.as_ref().map_or(0, |s| s.triangles().len() as u64 * 100)
    }

    /// The T-intersections of one discrete ray: (t, normal faces right,
    /// radiance leaving on the normal side), sorted by t.
    pub fn intersections(&self, ray: VlfRay) -> impl Iterator<Item = (f32, bool, Rgb)> + '_ {
        let r = self.space.id(ray);
        (self.offsets[r] as usize..self.offsets[r + 1] as usize).map(|k| {
            let t = self.t[k];
            (t.abs(), t.is_sign_positive(), self.rgb(k))
        })
    }

    #[inline]
    pub(crate) fn rgb(&self, k: usize) -> Rgb {
        let c = self.radiance[k];
        Rgb::new(c[0].to_f32(), c[1].to_f32(), c[2].to_f32())
    }

    /// What an eye at parameter `t_eye` on ray `id`, looking right (towards
    /// q) or left, sees: the first T-intersection that way whose normal side
    /// faces the eye, as (radiance, distance in the unit ball).
    #[inline]
    fn first_visible(&self, id: usize, t_eye: f32, right: bool) -> Option<(Rgb, f32)> {
        let (a, b) = (self.offsets[id] as usize, self.offsets[id + 1] as usize);
        let ts = &self.t[a..b];
        if right {
            // Facing the eye: the normal points left (negative stored t).
            ts.iter()
                .position(|&t| t.is_sign_negative() && -t > t_eye)
                .map(|k| (self.rgb(a + k), 2.0 * (-ts[k] - t_eye)))
        } else {
            ts.iter()
                .rposition(|&t| t.is_sign_positive() && t < t_eye)
                .map(|k| (self.rgb(a + k), 2.0 * (t_eye - ts[k])))
        }
    }

    /// Radiance along a ray given in the unit ball: the nearest discrete ray.
    pub fn nearest_radiance(&self, origin: Vec3, dir: Vec3) -> Option<(Rgb, f32)> {
        let l = self.space.locate(origin, dir)?;
        self.first_visible(l.id, l.t, l.right)
    }

    /// Radiance along a ray given in the unit ball, interpolated across the
    /// neighbouring discrete rays: bilinearly over the two rings of
    /// directions around it and the two azimuths on each, and bilinearly
    /// over the four grid rays around its line in each of those subfields
    /// (quadrilinear in (φ, θ, x, y)). Rays that see nothing drop out;
    /// `None` when most of the weight sees nothing.
    pub fn interpolated_radiance(&self, origin: Vec3, dir: Vec3) -> Option<(Rgb, f32)> {
        let n = self.space.n() as i64;
        let mut sum = Rgb::ZERO;
        let mut depth = 0.0;
        let mut hit = 0.0;
        for (d, wd) in self.space.directions().neighbours(dir) {
            if wd <= 0.0 {
                continue;
            }
            let Some((g, t_eye, right)) = self.space.in_subfield(d, origin, dir) else {
                continue;
            };
            let (x0, y0) = (g.x.floor(), g.y.floor());
            let (fx, fy) = (g.x - x0, g.y - y0);
            let (x0, y0) = (x0 as i64, y0 as i64);
            for (dx, dy, w) in [
                (0, 0, (1.0 - fx) * (1.0 - fy)),
                (1, 0, fx * (1.0 - fy)),
                (0, 1, (1.0 - fx) * fy),
                (1, 1, fx * fy),
            ] {
                let (i, j) = (x0 + dx, y0 + dy);
                let w = w * wd;
                if w <= 0.0 || i < 0 || j < 0 || i >= n || j >= n {
                    continue;
                }
                let id = (d * n as usize + j as usize) * n as usize + i as usize;
                if let Some((l, dist)) = self.first_visible(id, t_eye, right) {
                    sum += w * l;
                    depth += w * dist;
                    hit += w;
                }
            }
        }
        (hit >= 0.5).then(|| (sum / hit, depth / hit))
    }
}

impl RaySpace for VirtualLightField {
    type Index = VlfRay;
    fn ray_count(&self) -> u64 {
        self.space.ray_count()
    }
    /// The nearest discrete ray of a ray given in scene units.
    fn nearest(&self, ray: &Ray) -> Option<VlfRay> {
        self.space.locate(self.norm.apply(ray.origin), ray.dir).map(|l| l.ray)
    }
    /// A discrete ray, in scene units.
    fn ray(&self, index: VlfRay) -> Ray {
        let r = self.space.ray(index);
        Ray {
            origin: self.norm.invert(r.origin),
            dir: r.dir,
        }
    }
}

impl RadianceField for VirtualLightField {
    /// Radiance arriving at `ray.origin` (scene units) from `ray.dir`:
    /// `Filter::Exact` traces the ray against the scene and shades the exact
    /// hit from the field (where the field carries its scene);
    /// `Filter::Nearest` reads the nearest discrete ray; any other filter
    /// interpolates across the neighbouring ones. Depth is in scene units.
    fn radiance(&self, ray: &Ray, filter: Filter) -> Option<FieldSample> {
        if let (Filter::Exact, Some(scene)) = (filter, &self.scene) {
            return self
                .exact_radiance(scene, ray)
                .map(|(radiance, depth)| FieldSample { radiance, depth });
        }
        let o = self.norm.apply(ray.origin);
        let found = match filter {
            Filter::Nearest => self.nearest_radiance(o, ray.dir),
            _ => self.interpolated_radiance(o, ray.dir),
        };
        found.map(|(radiance, d)| FieldSample {
            radiance,
            depth: d / self.norm.scale,
        })
    }

    fn supports(&self, filter: Filter) -> bool {
        match filter {
            Filter::Nearest | Filter::Linear => true,
            Filter::DepthCorrected => false,
            Filter::Exact => self.scene.is_some(),
        }
    }
}
