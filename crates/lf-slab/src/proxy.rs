//! The geometry proxy of a light field (the Lumigraph's approximate
//! geometry, Gortler et al. 1996): the scene's triangles and materials kept
//! beside the samples. Depth correction finds each viewing ray's surface
//! point by one ray cast against it, and the per-sample depth and surfaces
//! it needs to drop occluded samples are derived from it per st image on
//! first use ([`ProxySurfaces`]) instead of being stored.

use std::sync::{Arc, OnceLock};

use lf_core::Ray;
use lf_scene::Scene;

use crate::build::{unfolded, unfolded_from, unfolded_surface, SampleSurface};
use crate::geometry::SlabGeometry;
use crate::{pack_surface, SlabError};

/// What `build-slabs` keeps as the light field's geometry proxy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ProxyChoice {
    /// None: depth correction needs the stored per-sample depth.
    None,
    /// The scene's own triangles.
    #[default]
    Exact,
    /// The scene simplified to at most this many triangles
    /// ([`Scene::simplified`]).
    Simplified(u32),
}

/// Fewest triangles a simplified proxy may ask for.
pub const MIN_SIMPLIFIED: u32 = 4;

impl ProxyChoice {
    /// Parses `none`, `exact` or `simplified:N`.
    pub fn parse(text: &str) -> Result<ProxyChoice, String> {
        match text {
            "none" => Ok(ProxyChoice::None),
            "exact" => Ok(ProxyChoice::Exact),
            _ => {
                let n = text
                    .strip_prefix("simplified:")
                    .and_then(|n| n.parse::<u32>().ok())
                    .ok_or_else(|| format!("`{text}` is not none, exact or simplified:N (N a whole number)"))?;
                if n < MIN_SIMPLIFIED {
                    return Err(format!("simplified:{n}: at least {MIN_SIMPLIFIED} triangles"));
                }
                Ok(ProxyChoice::Simplified(n))
            }
        }
    }
}

impl std::fmt::Display for ProxyChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ProxyChoice::None => write!(f, "none"),
            ProxyChoice::Exact => write!(f, "exact"),
            ProxyChoice::Simplified(n) => write!(f, "simplified:{n}"),
        }
    }
}

/// A light field's geometry proxy: a scene (triangles, objects, materials,
/// its own BVH) in the light field's units, and how it was made.
pub struct Proxy {
    scene: Scene,
    kind: ProxyChoice,
    /// The triangles as they were read (a scene keeps its triangles in its
    /// BVH's order, which depends on the order they were given in, so a
    /// scene rebuilt from bytes writes them in another order): written back
    /// as they are, so that a proxy read and written again — by a merge of
    /// shards, by `lf decompress` — keeps its bytes. `None` for a proxy
    /// made from a scene, which writes its scene's order.
    written: Option<Vec<u8>>,
    /// Per triangle, its plane ([`plane_ids`]).
    planes: Vec<u32>,
}

/// Per triangle of `scene`, the id (from 1) of its plane: triangles on one
/// plane (unit normals, either way round, within 10⁻⁵ per coordinate, and
/// offsets within 10⁻⁵ of the scene's size) share it, whatever their
/// materials. Two lines that meet triangles of one plane meet the same
/// plane, so reconstruction needs no depth test to know that a sample sees
/// the plane of the viewing ray's point ([`RaySurface::plane`]). A
/// triangle joins the first plane found within the tolerance of its own,
/// so planes closer than that to each other are not told apart: far
/// closer than the depth tolerance of reconstruction. (A plane whose
/// normal has two largest components equal to rounding may get two ids,
/// its triangles facing either way; only the shortcut is lost.)
fn plane_ids(scene: &Scene) -> Vec<u32> {
    let extent = (scene.bounds().max - scene.bounds().min)
        .max_element()
        .max(f32::MIN_POSITIVE);
    const TOL: f32 = 1e-5;
    // Cells of 4·TOL per coordinate: a plane within TOL lies in the same
    // cell or, where a coordinate is within TOL of a cell's border, the
    // neighbour across it; up to 16 cells are looked in.
    let mut planes: std::collections::HashMap<[i64; 4], Vec<(glam::Vec3, f32, u32)>> = Default::default();
    let mut count = 0u32;
    scene
        .triangles()
        .iter()
        .map(|t| {
            // One orientation per plane: its largest normal component > 0.
            let n = t.normal;
            let a = n.abs();
            let big = if a.x >= a.y && a.x >= a.z {
                n.x
            } else if a.y >= a.z {
                n.y
            } else {
                n.z
            };
            let n = if big < 0.0 { -n } else { n };
            let offset = n.dot(t.v0) / extent;
            let x = [n.x, n.y, n.z, offset].map(|x| x / (4.0 * TOL));
            let home = x.map(|x| x.round() as i64);
            let near = |d: usize| {
                let f = x[d] - home[d] as f32;
                if f > 0.25 {
                    1
                } else if f < -0.25 {
                    -1
                } else {
                    0
                }
            };
            let side = [near(0), near(1), near(2), near(3)];
            let matches = |(gn, go, _): &&(glam::Vec3, f32, u32)| {
                (*gn - n).abs().max_element() <= TOL && (go - offset).abs() <= TOL
            };
            for m in 0..16usize {
                if (0..4).any(|d| m >> d & 1 == 1 && side[d] == 0) {
                    continue;
                }
                let key: [i64; 4] = std::array::from_fn(|d| home[d] + if m >> d & 1 == 1 { side[d] } else { 0 });
                if let Some(&(_, _, id)) = planes.get(&key).and_then(|g| g.iter().find(matches)) {
                    return id;
                }
            }
            count += 1;
            planes.entry(home).or_default().push((n, offset, count));
            count
        })
        .collect()
}

/// What a viewing ray meets, as depth correction uses it: the distance to
/// the surface along the ray (through mirrors, to the virtual image), the
/// surface packed ([`pack_surface`]; 0 where unknown), and the plane met
/// (0 where unknown: no proxy, or a line unfolded through a mirror).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RaySurface {
    /// Distance along the ray.
    pub t: f32,
    /// Packed surface.
    pub surface: u32,
    /// Plane of the proxy ([`ProxySurfaces`] records each sample's).
    pub plane: u32,
}

impl RaySurface {
    /// A point at distance `t` on an unknown surface and plane (depth
    /// correction from stored depth).
    #[inline]
    pub fn at(t: f32) -> RaySurface {
        RaySurface {
            t,
            surface: 0,
            plane: 0,
        }
    }
}

impl std::fmt::Debug for Proxy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Proxy")
            .field("kind", &self.kind)
            .field("triangles", &self.scene.triangles().len())
            .finish()
    }
}

impl PartialEq for Proxy {
    /// The same kind, materials, objects and set of triangles (a scene
    /// keeps its triangles in its BVH's order, which depends on the order
    /// they were given in).
    fn eq(&self, other: &Proxy) -> bool {
        use lf_scene::embed::{SceneRecord, TRIANGLE_BYTES};
        let sorted = |s: &Scene| {
            let bytes = SceneRecord::triangle_bytes(s);
            let mut tris: Vec<&[u8]> = bytes.chunks_exact(TRIANGLE_BYTES).collect();
            tris.sort_unstable();
            tris.concat()
        };
        self.kind == other.kind
            && SceneRecord::of(&self.scene) == SceneRecord::of(&other.scene)
            && sorted(&self.scene) == sorted(&other.scene)
    }
}

impl Proxy {
    /// The proxy `choice` asks for, made from `scene`: `None` for
    /// [`ProxyChoice::None`]. A simplified proxy keeps the scene's
    /// materials and objects (each group is simplified on its own).
    pub fn of_scene(scene: &Scene, choice: ProxyChoice) -> Result<Option<Proxy>, SlabError> {
        // Geometry and materials only: no textures (a proxy is for finding
        // surfaces; its materials say which are mirrors), no vertex normals.
        let copy = |s: &Scene| {
            Scene::from_objects(
                s.corners().to_vec(),
                s.triangles().iter().map(|t| t.material).collect(),
                s.triangle_objects().to_vec(),
                s.object_names().to_vec(),
                s.materials().iter().map(lf_scene::Material::without_maps).collect(),
            )
        };
        let scene = match choice {
            ProxyChoice::None => return Ok(None),
            ProxyChoice::Exact => copy(scene),
            ProxyChoice::Simplified(n) => copy(scene).and_then(|s| s.simplified(n as usize)),
        }
        .map_err(|e| SlabError::Param {
            name: "proxy",
            message: e.to_string(),
        })?;
        Ok(Some(Proxy::from_parts(scene, choice)))
    }

    /// A proxy from a scene read back from a file (`kind` as recorded).
    pub fn from_parts(scene: Scene, kind: ProxyChoice) -> Proxy {
        Proxy {
            planes: plane_ids(&scene),
            scene,
            kind,
            written: None,
        }
    }

    /// The triangles as [`Proxy::record`] writes them
    /// ([`lf_scene::embed::SceneRecord::triangle_bytes`], in the order read
    /// where the proxy was read).
    pub fn triangle_bytes(&self) -> Vec<u8> {
        match &self.written {
            Some(b) => b.clone(),
            None => lf_scene::embed::SceneRecord::triangle_bytes(&self.scene),
        }
    }

    /// The proxy of an embedded scene record and its triangle bytes (as
    /// [`Proxy::triangle_bytes`] gives them), of `kind`; the bytes are kept
    /// and written back as they are. Errors say what is wrong, for the
    /// caller to name the file.
    pub fn from_embedded(
        kind: ProxyChoice,
        scene: &lf_scene::embed::SceneRecord,
        bytes: Vec<u8>,
    ) -> Result<Proxy, String> {
        if kind == ProxyChoice::None {
            return Err("a proxy of kind `none`".into());
        }
        if scene.triangles == 0 || scene.triangles > MAX_PROXY_TRIANGLES {
            return Err(format!(
                "{} triangles (accepted: 1 to {MAX_PROXY_TRIANGLES})",
                scene.triangles
            ));
        }
        let scene = scene.to_scene(&bytes)?;
        Ok(Proxy {
            planes: plane_ids(&scene),
            scene,
            kind,
            written: Some(bytes),
        })
    }

    /// Its scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// How it was made.
    pub fn kind(&self) -> ProxyChoice {
        self.kind
    }

    /// What a line sees in the proxy: [`unfolded_surface`] (through
    /// mirrors, to the virtual image), exactly as the slab builder computes
    /// it for each sample's line.
    #[inline]
    pub fn surface(&self, ray: &Ray) -> SampleSurface {
        unfolded_surface(&self.scene, *ray)
    }

    /// The plane of triangle `triangle` (an index into the proxy scene's
    /// [`Scene::triangles`]), from 1: triangles on one plane share it.
    pub fn plane(&self, triangle: u32) -> u32 {
        self.planes[triangle as usize]
    }

    /// What a line sees in the proxy, for reconstruction: as
    /// [`Proxy::surface`] finds it, with the plane met and without the
    /// albedo, and the unit normal there (facing the line; zero for none).
    /// `None` where the line sees nothing.
    #[inline]
    pub fn seen(&self, ray: &Ray) -> (Option<RaySurface>, glam::Vec3) {
        self.seen_from(unfolded(&self.scene, *ray, false))
    }

    #[inline]
    fn seen_from(&self, (s, triangle): (SampleSurface, Option<u32>)) -> (Option<RaySurface>, glam::Vec3) {
        let hit = (s.depth.is_finite() && s.depth > 0.0).then(|| RaySurface {
            t: s.depth,
            surface: pack_surface(s.key, s.normal),
            plane: triangle.map_or(0, |t| self.planes[t as usize]),
        });
        (hit, s.normal)
    }

    /// [`Proxy::seen`] for each of `rays` (without the normals), into
    /// `out`: the same answers, but for ties between triangles met at
    /// exactly the same distance. Rays of one image row of a pinhole
    /// camera are cast together ([`Scene::intersect_fan`]); the lines of
    /// those that meet a mirror go on alone.
    pub fn seen_many(&self, rays: &[Ray], out: &mut [Option<RaySurface>]) {
        let mut first = vec![None; rays.len()];
        self.scene.intersect_fan_nearest(rays, &mut first);
        let triangles = self.scene.triangles();
        // Neighbouring rays mostly meet the same triangle from the same
        // side: where that triangle is not unfolded, what they see differs
        // only in distance.
        let mut last: Option<(u32, bool, RaySurface)> = None;
        for ((r, f), o) in rays.iter().zip(first).zip(out.iter_mut()) {
            let Some((t, triangle)) = f else {
                *o = None;
                continue;
            };
            let front = r.dir.dot(triangles[triangle as usize].normal) < 0.0;
            if let Some((tri, side, s)) = last {
                if tri == triangle && side == front {
                    *o = Some(RaySurface { t, ..s });
                    continue;
                }
            }
            let h = self.scene.hit_at(r, t, triangle);
            let (s, direct) = unfolded_from(&self.scene, *r, Some(h), false);
            *o = self.seen_from((s, direct)).0;
            last = match (*o, direct) {
                (Some(seen), Some(tri)) if tri == h.triangle && seen.t == h.t => Some((tri, front, seen)),
                _ => None,
            };
        }
    }

    /// Checks that the proxy lies inside the light field's box (with a
    /// margin of 1 % of its size): a proxy elsewhere belongs to another
    /// light field.
    pub fn check_inside(&self, bounds: &lf_scene::Bounds) -> Result<(), String> {
        let b = self.scene.bounds();
        let margin = 0.01 * (bounds.max - bounds.min).max_element();
        if b.min.cmplt(bounds.min - margin).any() || b.max.cmpgt(bounds.max + margin).any() {
            return Err(format!(
                "the proxy's triangles span {:?}..{:?}, outside the light field's box {:?}..{:?}",
                b.min.to_array(),
                b.max.to_array(),
                bounds.min.to_array(),
                bounds.max.to_array()
            ));
        }
        Ok(())
    }
}

/// What one sample's line sees, derived from the proxy: depth from the st
/// plane, packed surface ([`pack_surface`]), the proxy's plane
/// ([`RaySurface::plane`]), and whether the sample lies on an edge of its
/// st image; 12 bytes (the edge flag is the depth's sign bit, depth being
/// ≥ 0, and [`SeenSurface::flat_block`] and [`SeenSurface::uniform_block`]
/// the plane's two top bits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeenSurface {
    /// The depth, negated for an edge sample.
    signed_depth: f32,
    surface: u32,
    /// The plane, with [`FLAT_BLOCK`] and [`UNIFORM_BLOCK`] set where the
    /// block at the sample is flat or uniform.
    plane: u32,
}

/// The bit of [`SeenSurface`]'s plane field that says its block is flat
/// (plane ids, at most one per triangle, stay below it and
/// [`UNIFORM_BLOCK`]).
const FLAT_BLOCK: u32 = 1 << 31;

/// The bit of [`SeenSurface`]'s plane field that says its block is
/// uniform.
const UNIFORM_BLOCK: u32 = 1 << 30;

impl SeenSurface {
    /// What a line with this depth (≥ 0, infinite where it meets nothing),
    /// packed surface and plane (0 for unknown) sees; `edge` as
    /// [`SeenSurface::edge`].
    #[inline]
    pub fn new(depth: f32, surface: u32, plane: u32, edge: bool) -> SeenSurface {
        debug_assert!(depth >= 0.0);
        SeenSurface {
            signed_depth: if edge { -depth } else { depth },
            surface,
            plane,
        }
    }

    /// The proxy's plane that the line meets (0 where unknown).
    #[inline(always)]
    pub fn plane(self) -> u32 {
        self.plane & !(FLAT_BLOCK | UNIFORM_BLOCK)
    }

    /// Whether the 2×2 uv block at this sample (it, the next sample along
    /// u, the next along v and the one diagonally beyond:
    /// [`ProxySurfaces::block`]) lies inside its st image (so the four are
    /// distinct, none clamped at the border) and is flat: uniform
    /// ([`SeenSurface::uniform_block`]) on a known plane (not 0), and none
    /// of the four lies on an edge. One read then answers for the block in
    /// depth-corrected reconstruction.
    #[inline(always)]
    pub fn flat_block(self) -> bool {
        self.plane & FLAT_BLOCK != 0
    }

    /// Whether the 2×2 uv block at this sample lies inside its st image
    /// and is uniform: all four see one surface on one known plane (not
    /// 0), or all four see nothing (surface 0, infinite depth). Some of
    /// the four may lie on an edge.
    #[inline(always)]
    pub fn uniform_block(self) -> bool {
        self.plane & UNIFORM_BLOCK != 0
    }

    /// Depth along the sample's line (infinite where it meets nothing).
    #[inline(always)]
    pub fn depth(self) -> f32 {
        self.signed_depth.abs()
    }

    /// Packed surface (0 where unknown).
    #[inline(always)]
    pub fn surface(self) -> u32 {
        self.surface
    }

    /// Whether a neighbouring sample of the same st image (along u or v)
    /// sees another surface ([`crate::surfaces_agree`] fails, one sees
    /// nothing, or its point lies off this sample's plane by more than the
    /// depth tolerance): the sample's radiance, a mean over its uv cell,
    /// may then mix the two (a lamp's light in the ceiling beside it), so
    /// reconstruction prefers the samples that are not on an edge
    /// ([`EDGE_WEIGHT`]).
    #[inline(always)]
    pub fn edge(self) -> bool {
        self.signed_depth.is_sign_negative()
    }
}

/// Weight, relative to samples inside a surface, of the samples on an edge
/// of their st image ([`SeenSurface::edge`]) in depth-corrected
/// reconstruction with a proxy: where a surface's own samples inside it
/// are at hand, those that straddle its border with another surface count
/// little; where there are only edge samples (a feature a cell wide), they
/// count as before.
pub const EDGE_WEIGHT: f32 = 1.0 / 16.0;

/// The per-sample depth and surfaces of one slab, derived from the proxy:
/// each st image's are computed (one cast per sample, exactly as the slab
/// builder computes the stored ones) the first time a view reads it, and
/// kept. A view touches only the st images under its rays, so it pays
/// only for those.
pub struct ProxySurfaces {
    proxy: Arc<Proxy>,
    geometry: SlabGeometry,
    images: Box<[OnceLock<Box<[SeenSurface]>>]>,
}

impl std::fmt::Debug for ProxySurfaces {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ProxySurfaces")
            .field("slab", &self.geometry.kind)
            .field("images_computed", &self.computed())
            .finish()
    }
}

impl PartialEq for ProxySurfaces {
    /// The same proxy over the same slab (what is cached does not matter).
    fn eq(&self, other: &ProxySurfaces) -> bool {
        self.geometry == other.geometry && (Arc::ptr_eq(&self.proxy, &other.proxy) || self.proxy == other.proxy)
    }
}

impl ProxySurfaces {
    /// The derived surfaces of slab `geometry` (nothing computed yet).
    pub fn new(proxy: Arc<Proxy>, geometry: SlabGeometry) -> ProxySurfaces {
        let count = geometry.st_count();
        ProxySurfaces {
            proxy,
            geometry,
            images: (0..count).map(|_| OnceLock::new()).collect(),
        }
    }

    /// What a slab of `geometry` keeps of `proxy` (none without one): the
    /// helper of every light field's `set_proxy`.
    pub fn attach(proxy: Option<&Arc<Proxy>>, geometry: SlabGeometry) -> Option<Arc<ProxySurfaces>> {
        proxy.map(|p| Arc::new(ProxySurfaces::new(p.clone(), geometry)))
    }

    /// The proxy.
    pub fn proxy(&self) -> &Arc<Proxy> {
        &self.proxy
    }

    /// How many st images have been computed so far.
    pub fn computed(&self) -> usize {
        self.images.iter().filter(|i| i.get().is_some()).count()
    }

    /// What every sample of st image (i, j) sees, in (l, k) order.
    #[inline]
    pub fn image(&self, i: u32, j: u32) -> &[SeenSurface] {
        let g = &self.geometry;
        self.images[(j * g.m.x + i) as usize].get_or_init(|| {
            let (n, rows) = (g.n.x as usize, g.n.y as usize);
            let mut out = Vec::with_capacity(g.uv_count());
            // The point each line meets and the normal there, to find
            // edges between surfaces of the same kind (a box's top over the
            // floor beyond it).
            let mut at = Vec::with_capacity(g.uv_count());
            for l in 0..g.n.y {
                for k in 0..g.n.x {
                    let line = g.line(i as f32, j as f32, k as f32, l as f32);
                    let (hit, normal) = self.proxy.seen(&line);
                    let s = hit.map_or(SeenSurface::new(f32::INFINITY, 0, 0, false), |h| {
                        SeenSurface::new(h.t, h.surface, h.plane, false)
                    });
                    at.push((line.origin + line.dir * s.depth(), normal));
                    out.push(s);
                }
            }
            let tau = g.depth_tolerance();
            let differ = |a: usize, b: usize| {
                let (x, y) = (out[a], out[b]);
                if x.depth().is_finite() != y.depth().is_finite() || !crate::surfaces_agree(x.surface(), y.surface()) {
                    return true;
                }
                // Both on one plane. (For lines unfolded through a mirror
                // the point is the virtual image but the normal is the real
                // surface's, so samples seen in a mirror may be flagged as
                // edges; neighbours seen in the same mirror then are too,
                // and count alike.)
                let ((pa, na), (pb, _)) = (at[a], at[b]);
                x.depth().is_finite() && na != glam::Vec3::ZERO && ((pb - pa).dot(na)).abs() > tau
            };
            let edges: Vec<bool> = (0..n * rows)
                .map(|me| {
                    let (k, l) = (me % n, me / n);
                    (k > 0 && differ(me, me - 1))
                        || (k + 1 < n && differ(me, me + 1))
                        || (l > 0 && differ(me, me - n))
                        || (l + 1 < rows && differ(me, me + n))
                })
                .collect();
            for (o, e) in out.iter_mut().zip(edges) {
                *o = SeenSurface::new(o.depth(), o.surface(), o.plane(), e);
            }
            let gn = g.n;
            let flags: Vec<u32> = (0..n * rows)
                .map(|me| {
                    let (k, l) = ((me % n) as u32, (me / n) as u32);
                    if k + 1 >= gn.x || l + 1 >= gn.y {
                        return 0;
                    }
                    let b = crate::slab::gather_block(&out, me, gn, k, l);
                    let first = b[0];
                    let one = b
                        .iter()
                        .all(|x| x.surface() == first.surface() && x.plane() == first.plane());
                    let nothing = || b.iter().all(|x| x.surface() == 0 && x.depth().is_infinite());
                    if !one || (first.plane() == 0 && !nothing()) {
                        0
                    } else if first.plane() != 0 && b.iter().all(|x| !x.edge()) {
                        UNIFORM_BLOCK | FLAT_BLOCK
                    } else {
                        UNIFORM_BLOCK
                    }
                })
                .collect();
            for (o, f) in out.iter_mut().zip(flags) {
                debug_assert!(
                    o.plane & (FLAT_BLOCK | UNIFORM_BLOCK) == 0,
                    "plane ids stay below the flag bits"
                );
                o.plane |= f;
            }
            out.into_boxed_slice()
        })
    }

    /// What sample (i, j, k, l) sees.
    #[inline(always)]
    pub fn at(&self, i: u32, j: u32, k: u32, l: u32) -> SeenSurface {
        self.image(i, j)[(l * self.geometry.n.x + k) as usize]
    }

    /// The image of st image (i, j) and the index in it of sample (k, l):
    /// its block is `block` of the same, without a second lookup.
    #[inline(always)]
    pub(crate) fn image_at(&self, i: u32, j: u32, k: u32, l: u32) -> (&[SeenSurface], usize) {
        (self.image(i, j), (l * self.geometry.n.x + k) as usize)
    }

    /// The clamped 2×2 uv block at (k, l) of st image (i, j), in the order
    /// of [`crate::SlabSamples::rgb_block`].
    #[inline(always)]
    pub fn block(&self, i: u32, j: u32, k: u32, l: u32) -> [SeenSurface; 4] {
        let n = self.geometry.n;
        crate::slab::gather_block(self.image(i, j), (l * n.x + k) as usize, n, k, l)
    }

    /// Bytes held by the st images computed so far.
    pub fn memory_bytes(&self) -> u64 {
        (self.computed() * self.geometry.uv_count() * std::mem::size_of::<SeenSurface>()) as u64
    }
}

/// A proxy as a file header records it: how it was made and its scene's
/// objects and materials; its triangles are a section of the same file
/// ([`lf_scene::embed`]). Used by the light-field directory's `proxy.bin`
/// and by the `.lfz` header.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProxyRecord {
    /// `exact` or `simplified:N`.
    pub kind: String,
    /// Objects and materials.
    pub scene: lf_scene::embed::SceneRecord,
    /// The triangles ([`lf_scene::embed::TRIANGLE_BYTES`] each), zstd.
    pub triangles: lf_core::container::Section,
}

/// Largest proxy accepted from a file, triangles.
pub const MAX_PROXY_TRIANGLES: u64 = 1 << 26;

impl Proxy {
    /// Adds the proxy's triangles to a file being written and returns its
    /// header record.
    pub fn record(&self, b: &mut lf_core::container::SectionsBuilder) -> Result<ProxyRecord, lf_core::CoreError> {
        use lf_scene::embed::SceneRecord;
        Ok(ProxyRecord {
            kind: self.kind.to_string(),
            scene: SceneRecord::of(&self.scene),
            triangles: b.add(&self.triangle_bytes(), lf_core::container::Codec::Zstd, 19)?,
        })
    }

    /// The proxy a header record describes, its triangles read (and
    /// checked) from `r`, and checked to lie inside the light field's box
    /// `bounds` ([`Proxy::check_inside`]). Errors name the file.
    pub fn read(
        rec: &ProxyRecord,
        r: &mut lf_core::container::Reader,
        bounds: &lf_scene::Bounds,
    ) -> Result<Proxy, SlabError> {
        let path = r.path().to_path_buf();
        let bad = |m: String| SlabError::Corrupt {
            path: path.clone(),
            message: format!("geometry proxy: {m}"),
        };
        let kind = match ProxyChoice::parse(&rec.kind) {
            Ok(ProxyChoice::None) | Err(_) => return Err(bad(format!("unknown kind `{}`", rec.kind))),
            Ok(k) => k,
        };
        if rec.scene.triangles == 0 || rec.scene.triangles > MAX_PROXY_TRIANGLES {
            return Err(bad(format!(
                "{} triangles (accepted: 1 to {MAX_PROXY_TRIANGLES})",
                rec.scene.triangles
            )));
        }
        let expect = rec
            .scene
            .byte_len()
            .ok_or_else(|| bad("its size overflows or names an unknown texture encoding".into()))?;
        let bytes = r.section(&rec.triangles, expect, "proxy triangle section")?;
        let proxy = Proxy::from_embedded(kind, &rec.scene, bytes).map_err(bad)?;
        proxy.check_inside(bounds).map_err(bad)?;
        Ok(proxy)
    }
}

impl crate::LightField {
    /// Keeps `scene` (as `choice` asks: exact or simplified) as the light
    /// field's geometry proxy, and drops the stored per-sample depth and
    /// surfaces unless `keep_depth` (with the proxy they are derived from
    /// it). With [`ProxyChoice::None`] the stored depth stays whatever
    /// `keep_depth` says, since nothing else could give it. Returns the
    /// proxy's triangle count (0 for none).
    pub fn keep_proxy_of(&mut self, scene: &Scene, choice: ProxyChoice, keep_depth: bool) -> Result<usize, SlabError> {
        self.keep_proxy(Proxy::of_scene(scene, choice)?, keep_depth)
    }

    /// Keeps `proxy` as [`crate::LightField::keep_proxy_of`] keeps the one it
    /// makes (checked to lie inside the box; the stored depth dropped
    /// unless `keep_depth`). Returns its triangle count (0 for none).
    pub fn keep_proxy(&mut self, proxy: Option<Proxy>, keep_depth: bool) -> Result<usize, SlabError> {
        let triangles = proxy.as_ref().map_or(0, |p| p.scene().triangles().len());
        if let Some(p) = &proxy {
            p.check_inside(&self.bounds)
                .map_err(|message| SlabError::Param { name: "proxy", message })?;
        }
        let has = proxy.is_some();
        self.set_proxy(proxy.map(Arc::new));
        if has && !keep_depth {
            self.drop_stored_depth();
        }
        Ok(triangles)
    }
}
