//! Propagating light through the ray space to equilibrium (docs/METHOD.md §3.3):
//! emitters first, then cycles over the objects in decreasing order of
//! unshot power, each reflecting what it received diffusely (gather into
//! the normal-ray surface elements, then shoot) and specularly (along the
//! nearest ray of the mirror direction).

use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Instant;

use glam::Vec3;
use lf_core::{luminance, Progress, RaySpace, Rgb};
use lf_scene::{Material, Normalization, Scene, Surface};
use rayon::prelude::*;

use crate::field::VirtualLightField;
use crate::records::{CycleLog, NormalizeMode, VlfInfo};
use crate::scan::{estimate_tints, scan_convert, TStore, FIRST, LAST, RIGHT, TRIANGLE};
use crate::space::{VlfSpace, N_RANGE};
use crate::{direction_count, VlfError, M_RANGE};

/// Parameters of a solve.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveParams {
    /// Grid: n×n rays per direction.
    pub n: u32,
    /// Directions: D(m) = 1 + 3R(R+1)/2, R = 2^(m−1).
    pub m: u32,
    /// Most propagation cycles.
    pub cycles: u32,
    /// Stop when the unshot power left is below this fraction of the
    /// emitted power.
    pub tolerance: f64,
    /// Placement into the unit ball.
    pub normalize: NormalizeMode,
}

impl Default for SolveParams {
    fn default() -> Self {
        SolveParams {
            n: 160,
            m: 6,
            cycles: 100,
            tolerance: 1e-3,
            normalize: NormalizeMode::Fit,
        }
    }
}

/// Largest accepted cycle limit.
pub const MAX_CYCLES: u32 = 100_000;

/// Bytes per T-intersection at the solve's peak, during propagation: t and
/// id (8), the object list (4), radiance and unshot radiance (24), the
/// element index (4) and, in scenes with mirrors, the mirror target (4).
/// While the elements are found, radiance and unshot radiance do not exist
/// yet, so the search's temporaries (the targets found, 8, and their
/// compact numbering, 4) stay below that. The sphereman solve's peak
/// resident memory agrees (1.87 GiB for 41.6 M T-intersections and 40.6 M
/// rays: 44.4 bytes each beyond the ray offsets; 52 before the radiance
/// arrays were allocated after the search).
pub const SOLVE_BYTES_PER_TINT: u64 = 44;

/// Margin left inside the unit ball by [`NormalizeMode::Fit`].
pub const FIT_MARGIN: f32 = 1e-3;

/// Three f32 that threads may read and write. Within one pass of the solver
/// every entry has at most one writer (a receiver has exactly one sender),
/// so relaxed loads and stores suffice; rayon's joins order the passes.
#[derive(Default)]
struct AtomicRgb([AtomicU32; 3]);

impl AtomicRgb {
    #[inline]
    fn load(&self) -> Rgb {
        Rgb::new(
            f32::from_bits(self.0[0].load(Ordering::Relaxed)),
            f32::from_bits(self.0[1].load(Ordering::Relaxed)),
            f32::from_bits(self.0[2].load(Ordering::Relaxed)),
        )
    }
    #[inline]
    fn store(&self, v: Rgb) {
        self.0[0].store(v.x.to_bits(), Ordering::Relaxed);
        self.0[1].store(v.y.to_bits(), Ordering::Relaxed);
        self.0[2].store(v.z.to_bits(), Ordering::Relaxed);
    }
    #[inline]
    fn add(&self, v: Rgb) {
        self.store(self.load() + v);
    }
    #[inline]
    fn take(&self) -> Rgb {
        let v = self.load();
        if v != Rgb::ZERO {
            self.store(Rgb::ZERO);
        }
        v
    }
}

const NONE: u32 = u32::MAX;
/// Items per parallel chunk; fixed, so that sums are the same at any
/// thread count.
const CHUNK: usize = 1 << 16;

/// Power bookkeeping, in luminance × the ray's solid-angle weight (its
/// ring's [`crate::Directions::ring_weight`]; the tube's cross-section, the
/// same for every ray, is left out). A mirror passes radiance from one ray
/// to another of a different weight, so with mirrors the books balance only
/// to the discretisation's accuracy.
#[derive(Debug, Clone, Default)]
struct Ledger {
    emitted: f64,
    absorbed: f64,
    escaped: f64,
    diffuse_gathered: f64,
    diffuse_sent: f64,
    /// Unshot power received, per object.
    unshot: Vec<f64>,
}

impl Ledger {
    fn new(objects: usize) -> Ledger {
        Ledger {
            unshot: vec![0.0; objects],
            ..Default::default()
        }
    }
    fn merge(&mut self, o: &Ledger) {
        self.emitted += o.emitted;
        self.absorbed += o.absorbed;
        self.escaped += o.escaped;
        self.diffuse_gathered += o.diffuse_gathered;
        self.diffuse_sent += o.diffuse_sent;
        for (a, b) in self.unshot.iter_mut().zip(&o.unshot) {
            *a += b;
        }
    }
}

/// What the virtual light field makes of a material: its diffuse
/// reflectance and its mirror reflectance (one direction, as the seed's
/// mirrors), and whether that is an approximation (docs/DECISIONS.md):
/// a glossy lobe becomes a mirror of its albedo; a Fresnel mirror one of
/// its mean reflectance (Schlick's term averaged over the cosine-weighted
/// hemisphere, F0 + (1 − F0)/21) over the diffuse part it passes. Glass
/// has neither part: it reflects and refracts by the exact Fresnel terms
/// along the nearest discrete rays of the two directions
/// ([`GlassMap`]).
pub fn material_parts(m: &Material) -> (Rgb, Rgb, bool) {
    match m.surface {
        Surface::Diffuse => (m.kd, Rgb::ZERO, false),
        Surface::Mirror => (m.kd, m.ks, false),
        Surface::Glossy { .. } => (m.kd, m.ks, m.ks != Rgb::ZERO),
        Surface::FresnelMirror => {
            let f = m.ks + (Rgb::ONE - m.ks) / 21.0;
            let pass = 20.0 / 21.0;
            (m.kd * pass * pass, f, true)
        }
        Surface::Glass { .. } => (Rgb::ZERO, Rgb::ZERO, false),
    }
}

/// Where light that meets a T-intersection of glass goes: for light
/// arriving on the front (the normal side) and on the back, the
/// T-intersections that carry its reflection and its refraction away
/// (NONE where the discrete ray of the direction was not found; a total
/// internal reflection has no refraction), and the Fresnel reflectance.
#[derive(Debug, Clone, Copy)]
struct GlassMap {
    front_reflect: u32,
    front_refract: u32,
    front_fresnel: f32,
    back_reflect: u32,
    back_refract: u32,
    back_fresnel: f32,
}

/// Which side of its surface a T-intersection sends light from.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Side {
    /// The normal side, along its ray away from the surface.
    Front,
    /// The back, into the object.
    Back,
}

/// The diffuse texture of `m` (on triangle `t` of `scene`) averaged around
/// scene point `p`: over the square of half-width `half` in the triangle's
/// plane, 6 × 6 points, weighted by a tent where `tent` (else evenly). It
/// is what an element (or a filter over elements) sees of a texture finer
/// than itself.
pub(crate) fn mean_kd(scene: &Scene, t: u32, m: &Material, p: Vec3, half: f32, tent: bool) -> Rgb {
    const K: usize = 6;
    let tri = &scene.triangles()[t as usize];
    let (a, b) = lf_core::orthonormal_basis(tri.normal);
    let (mut sum, mut wsum) = (Rgb::ZERO, 0.0f32);
    for i in 0..K {
        for j in 0..K {
            let u = 2.0 * (i as f32 + 0.5) / K as f32 - 1.0;
            let v = 2.0 * (j as f32 + 0.5) / K as f32 - 1.0;
            let w = if tent { (1.0 - u.abs()) * (1.0 - v.abs()) } else { 1.0 };
            let q = p + half * (u * a + v * b);
            sum += w * m.kd_at(scene.uv_at(t, tri.barycentric(q)));
            wsum += w;
        }
    }
    sum / wsum
}

/// Per-triangle data the propagation reads.
struct Tri {
    normal: Vec3,
    object: u32,
    kd: Rgb,
    ks: Rgb,
    ke: Rgb,
    /// Glass: its index of refraction and √Tf (passed per crossing).
    glass: Option<(f32, Rgb)>,
}

/// The solver's state: the T-intersections with their radiance and unshot
/// radiance, surface elements and per-object lists.
pub(crate) struct Solver<'a> {
    scene: &'a Scene,
    norm: Normalization,
    space: &'a VlfSpace,
    store: &'a TStore,
    tris: Vec<Tri>,
    radiance: Vec<AtomicRgb>,
    unshot: Vec<AtomicRgb>,
    /// Per T-intersection: its surface element (compact index).
    element: Vec<u32>,
    /// Per element: its diffuse reflectance, where some material is
    /// textured (empty otherwise: the triangle's holds).
    element_kd: Vec<Rgb>,
    /// Per element: the solid-angle weight of the T-intersections it stands
    /// for (the sum of their directions' [`crate::Directions::ring_weight`]).
    members: Vec<f32>,
    /// Per ring of directions: the first T-intersection of its rays (and
    /// the total at the end), and the ring's weight.
    ring_start: Vec<usize>,
    ring_weight: Vec<f32>,
    /// Per element: the reflectance-weighted radiance gathered and the step
    /// that gathered it (older stamps read as zero: no clearing pass).
    acc: Vec<(Rgb, u32)>,
    /// Elements whose normal ray did not meet the object near the point:
    /// they stand for themselves only.
    pub(crate) fallbacks: u64,
    /// Per T-intersection of a mirror: the T-intersection that sends its
    /// reflection on (NONE where none was found); empty without mirrors.
    mirror: Vec<u32>,
    /// The T-intersections of glass, in increasing order (a glass slot is
    /// an index into it); empty without glass.
    glass_items: Vec<u32>,
    /// Per glass slot: where the light it meets goes.
    glass_map: Vec<GlassMap>,
    /// Per glass slot: unshot radiance that arrived on the back (from
    /// inside the glass).
    unshot_back: Vec<AtomicRgb>,
    pub(crate) mirror_lost: u64,
    object_start: Vec<usize>,
    object_items: Vec<u32>,
    ledger: Ledger,
    step: u32,
}

impl<'a> Solver<'a> {
    pub(crate) fn new(
        space: &'a VlfSpace,
        store: &'a TStore,
        scene: &'a Scene,
        norm: Normalization,
        progress: &dyn Progress,
    ) -> Solver<'a> {
        let mats = scene.materials();
        let tris: Vec<Tri> = scene
            .triangles()
            .iter()
            .zip(scene.triangle_objects())
            .map(|(t, &o)| {
                let m = &mats[t.material as usize];
                let (kd, ks, _) = material_parts(m);
                let glass = match m.surface {
                    Surface::Glass { ior } => Some((ior, Rgb::new(m.tf.x.sqrt(), m.tf.y.sqrt(), m.tf.z.sqrt()))),
                    _ => None,
                };
                Tri {
                    normal: t.normal,
                    object: o,
                    kd,
                    ks,
                    ke: m.ke,
                    glass,
                }
            })
            .collect();
        let total = store.len();
        let objects = scene.object_names().len();
        // Per-object lists (a counting sort of the T-intersections).
        let mut object_start = vec![0usize; objects + 1];
        for &id in &store.id {
            object_start[tris[(id & TRIANGLE) as usize].object as usize + 1] += 1;
        }
        for o in 0..objects {
            object_start[o + 1] += object_start[o];
        }
        let mut next = object_start.clone();
        let mut object_items = vec![0u32; total];
        for (k, &id) in store.id.iter().enumerate() {
            let slot = &mut next[tris[(id & TRIANGLE) as usize].object as usize];
            object_items[*slot] = k as u32;
            *slot += 1;
        }
        let mut solver = Solver {
            scene,
            norm,
            element_kd: Vec::new(),
            space,
            store,
            tris,
            radiance: Vec::new(),
            unshot: Vec::new(),
            element: Vec::new(),
            members: Vec::new(),
            ring_start: Vec::new(),
            ring_weight: Vec::new(),
            acc: Vec::new(),
            fallbacks: 0,
            mirror: Vec::new(),
            glass_items: Vec::new(),
            glass_map: Vec::new(),
            unshot_back: Vec::new(),
            mirror_lost: 0,
            object_start,
            object_items,
            ledger: Ledger::new(objects),
            step: 0,
        };
        let dirs = space.directions();
        let per = space.per_subfield();
        solver.ring_start = (0..=dirs.rings())
            .map(|u| store.offsets[crate::Directions::index(u, 0) * per] as usize)
            .chain([total])
            .collect();
        solver.ring_weight = (0..=dirs.rings()).map(|u| dirs.ring_weight(u)).collect();
        solver.find_elements(progress);
        // Only now, with the element search's temporaries gone: the two
        // never coexist, which keeps the solve's peak at propagation.
        solver.radiance = (0..total).map(|_| AtomicRgb::default()).collect();
        solver.unshot = (0..total).map(|_| AtomicRgb::default()).collect();
        solver.find_glass();
        solver
    }

    /// The T-intersection carrying light that leaves point `x` of `object`
    /// in direction `d`, from the surface's `side` (the front: its normal
    /// faces `d`; the back: it faces away).
    fn target(&self, x: Vec3, d: Vec3, side: Side, object: u32) -> u32 {
        self.space
            .locate(x, d)
            .and_then(|l| self.find_on_ray(l.id, l.t, l.right == (side == Side::Front), object))
            .map_or(NONE, |s| s as u32)
    }

    /// The [`GlassMap`] of every T-intersection of glass.
    fn find_glass(&mut self) {
        if !self.tris.iter().any(|t| t.glass.is_some()) {
            return;
        }
        let rays = self.space.ray_count() as usize;
        let this = &*self;
        let maps: Vec<(u32, GlassMap)> = (0..rays)
            .into_par_iter()
            .with_min_len(4096)
            .flat_map_iter(|r| {
                let ray = this.space.ray_of(r);
                let dir = this.space.directions().dir(ray.dir as usize);
                this.store.range(r).filter_map(move |k| {
                    let tri = this.tri(k);
                    let (ior, _) = tri.glass?;
                    let x = this.space.point(ray, this.store.t[k]);
                    let n = tri.normal;
                    let right = this.store.id[k] & RIGHT != 0;
                    // Light arriving on the front travels against the
                    // normal side's direction along the ray; on the back,
                    // with it.
                    let d_front = if right { -dir } else { dir };
                    let go = |d_in: Vec3, inside: bool| -> (u32, u32, f32) {
                        // The normal on the incident side, and η_t/η_i.
                        let (nn, eta) = if inside { (-n, 1.0 / ior) } else { (n, ior) };
                        let cos_i = (-d_in.dot(nn)).clamp(0.0, 1.0);
                        let (fr, cos_t) = lf_scene::bsdf::fresnel_dielectric(cos_i, eta);
                        let reflected = d_in + 2.0 * cos_i * nn;
                        let (same, other) = if inside {
                            (Side::Back, Side::Front)
                        } else {
                            (Side::Front, Side::Back)
                        };
                        let reflect = this.target(x, reflected, same, tri.object);
                        let refract = if fr < 1.0 {
                            let d_t = (d_in / eta + (cos_i / eta - cos_t) * nn).normalize();
                            this.target(x, d_t, other, tri.object)
                        } else {
                            NONE
                        };
                        (reflect, refract, fr)
                    };
                    let (front_reflect, front_refract, front_fresnel) = go(d_front, false);
                    let (back_reflect, back_refract, back_fresnel) = go(-d_front, true);
                    Some((
                        k as u32,
                        GlassMap {
                            front_reflect,
                            front_refract,
                            front_fresnel,
                            back_reflect,
                            back_refract,
                            back_fresnel,
                        },
                    ))
                })
            })
            .collect();
        // Rays in order, and T-intersections in order along each: sorted.
        self.glass_items = maps.iter().map(|&(k, _)| k).collect();
        self.unshot_back = (0..maps.len()).map(|_| AtomicRgb::default()).collect();
        self.glass_map = maps.into_iter().map(|(_, m)| m).collect();
    }

    /// The glass slot of T-intersection `k`, if it is of glass.
    #[inline]
    fn glass_slot(&self, k: usize) -> Option<usize> {
        self.glass_items.binary_search(&(k as u32)).ok()
    }

    /// Passes radiance `l` leaving T-intersection `k` (of solid-angle weight
    /// `w`) from its back, into its object: to the next T-intersection that
    /// way, which receives it on its front if it faces back, on its back if
    /// it is glass, and absorbs it otherwise.
    #[inline]
    fn send_back(&self, k: usize, w: f32, l: Rgb, ledger: &mut Ledger) {
        let id = self.store.id[k];
        let p = (luminance(l) * w) as f64;
        // The back of a RIGHT T-intersection faces −t.
        let q = if id & RIGHT != 0 {
            (id & FIRST == 0).then(|| k - 1)
        } else {
            (id & LAST == 0).then(|| k + 1)
        };
        match q {
            None => ledger.escaped += p,
            Some(q) => self.receive(q, (self.store.id[q] & RIGHT) == (id & RIGHT), l, p, ledger),
        }
    }

    /// T-intersection `q` receives radiance `l` (of power `p`) on its front
    /// (`front`) or its back: unshot on its front; on the back of glass, its
    /// back unshot; absorbed on any other back.
    #[inline]
    fn receive(&self, q: usize, front: bool, l: Rgb, p: f64, ledger: &mut Ledger) {
        let object = self.tris[(self.store.id[q] & TRIANGLE) as usize].object as usize;
        if front {
            self.unshot[q].add(l);
            ledger.unshot[object] += p;
            return;
        }
        match self.glass_slot(q) {
            Some(s) => {
                self.unshot_back[s].add(l);
                ledger.unshot[object] += p;
            }
            // The receiver turns its back: its unlit side absorbs.
            _ => ledger.absorbed += p,
        }
    }

    /// The solid-angle weight of T-intersection `k`'s ray (its ring's).
    #[inline]
    fn weight(&self, k: usize) -> f32 {
        let ring = self.ring_start.partition_point(|&s| s <= k) - 1;
        self.ring_weight[ring.min(self.ring_weight.len() - 1)]
    }

    /// [`Solver::weight`] for T-intersections visited in increasing order:
    /// `ring` is the cursor, advanced as `k` grows (constant time per step).
    #[inline]
    fn weight_from(&self, ring: &mut usize, k: usize) -> f32 {
        if k < self.ring_start[*ring] {
            *ring = self.ring_start.partition_point(|&s| s <= k) - 1;
        }
        while *ring + 1 < self.ring_weight.len() && self.ring_start[*ring + 1] <= k {
            *ring += 1;
        }
        self.ring_weight[*ring]
    }

    #[inline]
    fn tri(&self, k: usize) -> &Tri {
        &self.tris[(self.store.id[k] & TRIANGLE) as usize]
    }

    /// The T-intersection of `object` on ray `ray` nearest to parameter `t`
    /// whose normal faces `right`, within two cells of it.
    fn find_on_ray(&self, ray: usize, t: f32, right: bool, object: u32) -> Option<usize> {
        let reach = 2.0 / self.space.n() as f32;
        self.store
            .range(ray)
            .filter(|&k| {
                let id = self.store.id[k];
                (id & RIGHT != 0) == right && self.tris[(id & TRIANGLE) as usize].object == object
            })
            .map(|k| (k, (self.store.t[k] - t).abs()))
            .filter(|&(_, d)| d <= reach)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(k, _)| k)
    }

    /// Every T-intersection's surface element: the T-intersection of the
    /// same object on the discrete ray nearest to the surface normal at its
    /// hit point (docs/METHOD.md §3.3), numbered compactly; and, for mirrors, the
    /// T-intersection that carries the reflection of light arriving along
    /// its ray.
    fn find_elements(&mut self, progress: &dyn Progress) {
        let rays = self.space.ray_count() as usize;
        let has_mirrors = self.tris.iter().any(|t| t.ks.max_element() > 0.0);
        progress.start("elements", rays as u64);
        let this = &*self;
        let found: Vec<(u32, u32)> = (0..rays)
            .into_par_iter()
            .with_min_len(4096)
            .flat_map_iter(|r| {
                if r % 65536 == 0 {
                    progress.advance(65536.min(rays - r) as u64);
                }
                let ray = this.space.ray_of(r);
                let dir = this.space.directions().dir(ray.dir as usize);
                this.store.range(r).map(move |k| {
                    let tri = this.tri(k);
                    let x = this.space.point(ray, this.store.t[k]);
                    // NONE: the normal ray missed the object near the point.
                    let element = this
                        .space
                        .locate(x, tri.normal)
                        .and_then(|l| this.find_on_ray(l.id, l.t, l.right, tri.object))
                        .map_or(NONE, |e| e as u32);
                    let mut mirror = NONE;
                    if has_mirrors && tri.ks.max_element() > 0.0 {
                        // Light arrives from the normal side, against it.
                        let right = this.store.id[k] & RIGHT != 0;
                        let d_in = if right { -dir } else { dir };
                        let d_out = d_in - 2.0 * d_in.dot(tri.normal) * tri.normal;
                        if let Some(l) = this.space.locate(x, d_out) {
                            mirror = this
                                .find_on_ray(l.id, l.t, l.right, tri.object)
                                .map_or(NONE, |s| s as u32);
                        }
                    }
                    (element, mirror)
                })
            })
            .collect();
        progress.finish();
        let total = found.len();
        // Number the elements compactly.
        let mut compact = vec![NONE; total];
        let mut element = Vec::with_capacity(total);
        let mut members: Vec<f32> = Vec::new();
        let mut fallbacks = 0;
        let mut ring = 0;
        let textured = self.scene.materials().iter().any(|m| m.map_kd.is_some());
        let mut targets: Vec<u32> = Vec::new();
        for (k, &(target, _)) in found.iter().enumerate() {
            // An element not found stands for its own T-intersection alone.
            let target = if target == NONE {
                fallbacks += 1;
                k
            } else {
                target as usize
            };
            let c = &mut compact[target];
            if *c == NONE {
                *c = members.len() as u32;
                members.push(0.0);
                if textured {
                    targets.push(target as u32);
                }
            }
            members[*c as usize] += self.weight_from(&mut ring, k);
            element.push(*c);
        }
        self.fallbacks = fallbacks;
        drop(compact);
        if textured {
            self.element_kd = targets.par_iter().map(|&k| self.textured_kd(k as usize)).collect();
        }
        if has_mirrors {
            self.mirror = found.iter().map(|f| f.1).collect();
            self.mirror_lost = self
                .mirror
                .iter()
                .enumerate()
                .filter(|&(k, &m)| m == NONE && self.tri(k).ks.max_element() > 0.0)
                .count() as u64;
        }
        self.acc = vec![(Rgb::ZERO, 0); members.len()];
        self.element = element;
        self.members = members;
    }

    /// The diffuse reflectance at T-intersection `k`'s point, its texture
    /// read there.
    fn textured_kd(&self, k: usize) -> Rgb {
        let t = (self.store.id[k] & TRIANGLE) as usize;
        let tri = &self.scene.triangles()[t];
        let m = &self.scene.materials()[tri.material as usize];
        if m.map_kd.is_none() {
            return self.tris[t].kd;
        }
        let r = self.store.offsets.partition_point(|&o| o as usize <= k) - 1;
        let x = self.space.point(self.space.ray_of(r), self.store.t[k]);
        let scale = if m.kd == Rgb::ZERO {
            Rgb::ZERO
        } else {
            self.tris[t].kd / m.kd.max(Rgb::splat(1e-30))
        };
        // An element stands for about one grid cell (2/n of the unit ball)
        // of surface: the texture averaged over it.
        let half = 1.0 / (self.space.n() as f32 * self.norm.scale);
        mean_kd(self.scene, t as u32, m, self.norm.invert(x), half, false) * scale
    }

    /// The diffuse reflectance the propagation uses for T-intersection `k`.
    #[inline]
    fn kd(&self, k: usize) -> Rgb {
        match self.element_kd.get(self.element[k] as usize) {
            Some(&kd) => kd,
            None => self.tri(k).kd,
        }
    }

    pub(crate) fn element_count(&self) -> usize {
        self.members.len()
    }

    /// Passes radiance `l` leaving T-intersection `k` (of solid-angle weight
    /// `w`) on its normal side to the receiver: the next T-intersection that
    /// way, if it faces back.
    #[inline]
    fn send(&self, k: usize, w: f32, l: Rgb, ledger: &mut Ledger) {
        let id = self.store.id[k];
        let p = (luminance(l) * w) as f64;
        let q = if id & RIGHT != 0 {
            (id & LAST == 0).then(|| k + 1)
        } else {
            (id & FIRST == 0).then(|| k - 1)
        };
        match q {
            None => ledger.escaped += p,
            Some(q) => self.receive(q, (self.store.id[q] & RIGHT) != (id & RIGHT), l, p, ledger),
        }
    }

    fn chunked<F>(&self, items: &[u32], f: F) -> Ledger
    where
        F: Fn(usize, f32, &mut Ledger) + Sync,
    {
        let objects = self.ledger.unshot.len();
        let parts: Vec<Ledger> = items
            .par_chunks(CHUNK)
            .map(|chunk| {
                let mut l = Ledger::new(objects);
                let mut ring = 0;
                for &k in chunk {
                    let k = k as usize;
                    f(k, self.weight_from(&mut ring, k), &mut l);
                }
                l
            })
            .collect();
        let mut sum = Ledger::new(objects);
        for p in &parts {
            sum.merge(p);
        }
        sum
    }

    /// Emitters: every T-intersection of an emitting surface sends Le along
    /// its ray from its normal side.
    pub(crate) fn emit(&mut self) {
        let items = &self.object_items;
        let l = self.chunked(items, |k, w, ledger| {
            let ke = self.tri(k).ke;
            if ke != Rgb::ZERO {
                self.radiance[k].store(ke);
                ledger.emitted += (luminance(ke) * w) as f64;
                self.send(k, w, ke, ledger);
            }
        });
        self.ledger.merge(&l);
    }

    /// Reflects everything object `o` has received and not yet passed on.
    pub(crate) fn shoot_object(&mut self, o: usize) {
        self.step += 1;
        let step = self.step;
        let items = &self.object_items[self.object_start[o]..self.object_start[o + 1]];
        let mut ledger = Ledger::new(self.ledger.unshot.len());
        let mut mirrored: Vec<(u32, Rgb)> = Vec::new();
        // Light leaving glass: (T-intersection, radiance, side).
        let mut through: Vec<(u32, Rgb, Side)> = Vec::new();
        // Gather, in order (the sums are deterministic).
        let mut ring = 0;
        for &k in items {
            let k = k as usize;
            let tri = &self.tris[(self.store.id[k] & TRIANGLE) as usize];
            if let Some((_, pass)) = tri.glass {
                let w = self.weight_from(&mut ring, k);
                let slot = self.glass_slot(k).expect("a T-intersection of glass has a slot");
                let g = self.glass_map[slot];
                let front = self.unshot[k].take();
                let back = self.unshot_back[slot].take();
                for (u, fr, reflect, refract, same, other) in [
                    (
                        front,
                        g.front_fresnel,
                        g.front_reflect,
                        g.front_refract,
                        Side::Front,
                        Side::Back,
                    ),
                    (
                        back,
                        g.back_fresnel,
                        g.back_reflect,
                        g.back_refract,
                        Side::Back,
                        Side::Front,
                    ),
                ] {
                    if u == Rgb::ZERO {
                        continue;
                    }
                    let (r, t) = (u * fr, u * (1.0 - fr) * pass);
                    ledger.absorbed += (luminance(u * (1.0 - fr) - t) * w) as f64;
                    for (target, l, side) in [(reflect, r, same), (refract, t, other)] {
                        if l == Rgb::ZERO {
                            continue;
                        }
                        if target == NONE {
                            ledger.absorbed += (luminance(l) * w) as f64;
                        } else {
                            through.push((target, l, side));
                        }
                    }
                }
                continue;
            }
            let u = self.unshot[k].take();
            if u == Rgb::ZERO {
                continue;
            }
            let w = self.weight_from(&mut ring, k);
            let kd = self.kd(k);
            ledger.absorbed += (luminance((Rgb::ONE - kd - tri.ks).max(Rgb::ZERO) * u) * w) as f64;
            if kd != Rgb::ZERO {
                let a = &mut self.acc[self.element[k] as usize];
                if a.1 != step {
                    *a = (Rgb::ZERO, step);
                }
                a.0 += w * kd * u;
                ledger.diffuse_gathered += (luminance(kd * u) * w) as f64;
            }
            if tri.ks != Rgb::ZERO {
                mirrored.push((k as u32, tri.ks * u));
            }
        }
        self.ledger.unshot[o] = 0.0;
        // Shoot: every T-intersection of an element that gathered sends its
        // share out along its own ray.
        let this = &*self;
        let shot = this.chunked(items, |k, w, ledger| {
            let e = this.element[k] as usize;
            let (sum, stamp) = this.acc[e];
            if stamp == step {
                let l = sum / this.members[e];
                this.radiance[k].add(l);
                ledger.diffuse_sent += (luminance(l) * w) as f64;
                this.send(k, w, l, ledger);
            }
        });
        ledger.merge(&shot);
        // Mirrors, in order: several incident rays may share one outgoing ray.
        for (k, l) in mirrored {
            match self.mirror[k as usize] {
                NONE => ledger.absorbed += (luminance(l) * self.weight(k as usize)) as f64,
                s => {
                    self.radiance[s as usize].add(l);
                    self.send(s as usize, self.weight(s as usize), l, &mut ledger);
                }
            }
        }
        // Glass, the same way: summing radiance over the incident rays
        // that share an outgoing ray keeps the power, whether refraction
        // narrows the pencil (entering) or widens it (leaving).
        for (s, l, side) in through {
            let s = s as usize;
            let w = self.weight(s);
            match side {
                Side::Front => {
                    self.radiance[s].add(l);
                    self.send(s, w, l, &mut ledger);
                }
                Side::Back => self.send_back(s, w, l, &mut ledger),
            }
        }
        self.ledger.merge(&ledger);
    }

    fn fractions(&self) -> (f64, f64, f64) {
        let e = self.ledger.emitted.max(f64::MIN_POSITIVE);
        let unshot: f64 = self.ledger.unshot.iter().sum();
        (unshot / e, self.ledger.absorbed / e, self.ledger.escaped / e)
    }

    /// Runs cycles until the unshot power is below `tolerance` of the
    /// emitted power or `cycles` have run; returns the log.
    pub(crate) fn propagate(
        &mut self,
        cycles: u32,
        tolerance: f64,
        progress: &dyn Progress,
        on_cycle: &mut dyn FnMut(&CycleLog),
    ) -> Vec<CycleLog> {
        let mut log = Vec::new();
        let (unshot, absorbed, escaped) = self.fractions();
        let zero = CycleLog {
            cycle: 0,
            objects: 0,
            unshot,
            absorbed,
            escaped,
            diffuse_gathered: 0.0,
            diffuse_sent: 0.0,
            seconds: 0.0,
        };
        on_cycle(&zero);
        log.push(zero);
        if self.ledger.emitted <= 0.0 {
            return log;
        }
        progress.start("cycles", cycles as u64);
        for cycle in 1..=cycles {
            if self.fractions().0 <= tolerance {
                break;
            }
            let start = Instant::now();
            let before = (self.ledger.diffuse_gathered, self.ledger.diffuse_sent);
            // Objects holding less than this share of the emitted power wait
            // for a later cycle (it is still counted as unshot).
            let floor = tolerance * 1e-2 * self.ledger.emitted;
            let mut order: Vec<usize> = (0..self.ledger.unshot.len())
                .filter(|&o| self.ledger.unshot[o] > floor)
                .collect();
            order.sort_by(|&a, &b| self.ledger.unshot[b].total_cmp(&self.ledger.unshot[a]).then(a.cmp(&b)));
            for &o in &order {
                if self.ledger.unshot[o] > 0.0 {
                    self.shoot_object(o);
                }
            }
            let (unshot, absorbed, escaped) = self.fractions();
            let e = self.ledger.emitted;
            let entry = CycleLog {
                cycle,
                objects: order.len() as u32,
                unshot,
                absorbed,
                escaped,
                diffuse_gathered: (self.ledger.diffuse_gathered - before.0) / e,
                diffuse_sent: (self.ledger.diffuse_sent - before.1) / e,
                seconds: start.elapsed().as_secs_f64(),
            };
            on_cycle(&entry);
            log.push(entry);
            progress.advance(1);
            if order.is_empty() {
                break;
            }
        }
        progress.finish();
        log
    }

    #[cfg(test)]
    pub(crate) fn radiance_of(&self, k: usize) -> Rgb {
        self.radiance[k].load()
    }

    pub(crate) fn into_radiance(self) -> Vec<Rgb> {
        self.radiance.into_iter().map(|a| a.load()).collect()
    }
}

/// The bytes a solve of this many T-intersections and rays needs at its
/// peak.
pub fn solve_memory(tints: u64, rays: u64) -> u64 {
    tints
        .saturating_mul(SOLVE_BYTES_PER_TINT)
        .saturating_add(rays.saturating_add(1).saturating_mul(4))
}

/// What a solve of a scene will take, estimated before it starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveEstimate {
    /// D(m).
    pub directions: u64,
    /// n²·D(m).
    pub rays: u64,
    /// T-intersections expected, from the scene's area in the unit ball.
    pub tints: u64,
    /// Peak memory of the solve, bytes ([`solve_memory`]).
    pub memory_bytes: u64,
}

/// Estimates a solve of `scene` with `params` (any n and m: out-of-range
/// values are clamped for the estimate, so that an error can say what they
/// would need). The scene's area is measured after the placement into the
/// unit ball that `params.normalize` asks for (scale 1 under `None`).
pub fn estimate(scene: &Scene, params: &SolveParams) -> SolveEstimate {
    let area: f64 = scene.triangles().iter().map(|t| t.area as f64).sum();
    let scale = match params.normalize {
        NormalizeMode::Fit => scene.normalization(FIT_MARGIN).scale as f64,
        NormalizeMode::None => 1.0,
    };
    let (n, m) = (params.n.max(1), params.m.clamp(1, 20));
    let directions = direction_count(m);
    let rays = (n as u64).saturating_pow(2).saturating_mul(directions);
    let tints = estimate_tints(area * scale * scale, n, m);
    SolveEstimate {
        directions,
        rays,
        tints,
        memory_bytes: solve_memory(tints, rays),
    }
}

fn check_params(scene: &Scene, p: &SolveParams) -> Result<(), VlfError> {
    let need = |n: u32, m: u32| estimate(scene, &SolveParams { n, m, ..p.clone() }).memory_bytes;
    if !N_RANGE.contains(&p.n) {
        return Err(VlfError::Param {
            name: "n",
            message: format!(
                "{} is outside {}..={} (n = {} would need about {} for this scene)",
                p.n,
                N_RANGE.start(),
                N_RANGE.end(),
                p.n,
                lf_core::human_bytes(need(p.n, p.m))
            ),
        });
    }
    if !M_RANGE.contains(&p.m) {
        return Err(VlfError::Param {
            name: "m",
            message: format!(
                "{} is outside {}..={} (m = {} would need about {} for this scene at n = {})",
                p.m,
                M_RANGE.start(),
                M_RANGE.end(),
                p.m,
                lf_core::human_bytes(need(p.n, p.m)),
                p.n
            ),
        });
    }
    if p.cycles > MAX_CYCLES {
        return Err(VlfError::Param {
            name: "cycles",
            message: format!("{} is outside 0..={MAX_CYCLES}", p.cycles),
        });
    }
    if !(p.tolerance.is_finite() && p.tolerance > 0.0 && p.tolerance < 1.0) {
        return Err(VlfError::Param {
            name: "tolerance",
            message: format!("{} must lie strictly between 0 and 1", p.tolerance),
        });
    }
    lf_core::check_memory(
        need(p.n, p.m),
        &format!("a virtual light field with n = {}, m = {}", p.n, p.m),
    )?;
    Ok(())
}

/// The normalisation a mode gives: `Fit` maps the scene into the ball of
/// radius 1 − [`FIT_MARGIN`]; `None` is the identity and requires every
/// vertex to lie inside the unit ball already.
pub fn normalization_for(scene: &Scene, mode: NormalizeMode) -> Result<Normalization, VlfError> {
    match mode {
        NormalizeMode::Fit => Ok(scene.normalization(FIT_MARGIN)),
        NormalizeMode::None => {
            let far = scene
                .corners()
                .iter()
                .flatten()
                .map(|v| v.length())
                .fold(0.0f32, f32::max);
            if far > 1.0 {
                Err(VlfError::Param {
                    name: "normalize",
                    message: format!(
                        "the scene reaches radius {far} from the origin, outside the unit ball; use --normalize fit"
                    ),
                })
            } else {
                Ok(Normalization::IDENTITY)
            }
        }
    }
}

/// A copy of `scene` for the solved field to keep: the same triangles (in
/// the same order), objects and materials, with its own BVH.
pub(crate) fn embed_scene(scene: &Scene) -> Result<std::sync::Arc<Scene>, VlfError> {
    Ok(std::sync::Arc::new(scene.clone()))
}

/// Renders `scene` into a ray space of parameters `params.n`, `params.m`
/// and propagates light to equilibrium. `on_cycle` sees each line of the
/// convergence log as it is made. A scene without emitters ends at once
/// (all black), with a warning in the result's `warnings`.
pub fn solve(
    scene: &Scene,
    scene_name: &str,
    params: &SolveParams,
    progress: &dyn Progress,
    on_cycle: &mut dyn FnMut(&CycleLog),
) -> Result<VirtualLightField, VlfError> {
    let start = Instant::now();
    check_params(scene, params)?;
    let norm = normalization_for(scene, params.normalize)?;
    let space = VlfSpace::new(params.n, params.m);
    let mut warnings: Vec<String> = Vec::new();
    let open: Vec<&String> = scene
        .object_names()
        .iter()
        .zip(scene.open_edges())
        .filter(|(_, e)| *e > 0)
        .map(|(n, _)| n)
        .collect();
    if !open.is_empty() {
        let names: Vec<&str> = open.iter().take(4).map(|s| s.as_str()).collect();
        warnings.push(format!(
            "{} of {} objects are open or inconsistently oriented meshes ({}{}): their back faces absorb light and are not seen",
            open.len(),
            scene.object_names().len(),
            names.join(", "),
            if open.len() > 4 { ", …" } else { "" }
        ));
    }
    let approximated: Vec<String> = scene
        .materials()
        .iter()
        .filter(|m| material_parts(m).2)
        .map(|m| {
            let how = match m.surface {
                Surface::Glossy { .. } => "glossy: diffuse plus a mirror of the lobe's albedo",
                _ => "Fresnel mirror: a mirror of its mean reflectance",
            };
            format!("`{}` ({how})", m.name)
        })
        .collect();
    if !approximated.is_empty() {
        warnings.push(format!(
            "the virtual light field approximates materials {}",
            approximated.join(", ")
        ));
    }
    if let Some(m) = scene.materials().iter().find(|m| m.map_ke.is_some()) {
        warnings.push(format!(
            "material `{}` has an emission texture (map_Ke); the virtual light field emits its plain Ke",
            m.name
        ));
    }
    if let Some(m) = scene.materials().iter().find(|m| m.has_cutout()) {
        warnings.push(format!(
            "material `{}` has a cut-out (d < 1 or map_d); the virtual light field treats it as opaque",
            m.name
        ));
    }
    if let Some(m) = scene.materials().iter().find(|m| m.two_sided && m.is_emitter()) {
        warnings.push(format!(
            "material `{}` is a two-sided emitter; the virtual light field keeps one radiance per intersection, on the normal side, so it emits from its front only",
            m.name
        ));
    }
    if !scene.has_emitters() {
        warnings.push(
            "the scene has no emitters (no material with non-zero Ke): nothing to propagate, every view is black"
                .into(),
        );
    }
    let tris: Vec<[Vec3; 3]> = scene.corners().iter().map(|c| c.map(|v| norm.apply(v))).collect();
    let t0 = Instant::now();
    let store = scan_convert(&space, &tris, progress)?;
    let scan_seconds = t0.elapsed().as_secs_f64();
    lf_core::check_memory(
        solve_memory(store.len() as u64, space.ray_count()) - store.len() as u64 * 8,
        "propagating light through this virtual light field",
    )?;
    let t1 = Instant::now();
    let mut solver = Solver::new(&space, &store, scene, norm, progress);
    let element_seconds = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();
    let mut log = Vec::new();
    if scene.has_emitters() {
        solver.emit();
        log = solver.propagate(params.cycles, params.tolerance, progress, on_cycle);
    }
    let propagate_seconds = t2.elapsed().as_secs_f64();
    let converged = log.last().is_some_and(|l| l.unshot <= params.tolerance);
    if scene.has_emitters() && !converged {
        warnings.push(format!(
            "stopped after {} cycles with {:.3} % of the emitted power still unshot (tolerance {:.3} %); raise --cycles to go on",
            log.last().map_or(0, |l| l.cycle),
            100.0 * log.last().map_or(0.0, |l| l.unshot),
            100.0 * params.tolerance
        ));
    }
    let (elements, fallbacks, mirror_lost) = (solver.element_count(), solver.fallbacks, solver.mirror_lost);
    let objects = crate::field::object_infos(scene, &store);
    let radiance = solver.into_radiance();
    let info = VlfInfo {
        format: crate::records::VLF_FORMAT.into(),
        version: crate::records::VLF_VERSION,
        scene: scene_name.into(),
        n: params.n,
        m: params.m,
        directions: direction_count(params.m),
        rays: space.ray_count(),
        t_intersections: store.len() as u64,
        elements: elements as u64,
        element_fallbacks: fallbacks,
        mirror_lost,
        normalize: params.normalize,
        center: norm.center.to_array(),
        scale: norm.scale,
        bounds_min: scene.bounds().min.to_array(),
        bounds_max: scene.bounds().max.to_array(),
        objects,
        cycles_limit: params.cycles,
        tolerance: params.tolerance,
        converged,
        convergence: log,
        scan_seconds,
        element_seconds,
        propagate_seconds,
        total_seconds: start.elapsed().as_secs_f64(),
        solve_memory_bytes: solve_memory(store.len() as u64, space.ray_count()),
        warnings,
    };
    let embedded = embed_scene(scene)?;
    Ok(VirtualLightField::from_parts(
        space, norm, store, &radiance, scene, embedded, info,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use lf_core::NoProgress;
    use lf_scene::Material;

    /// A closed cube room with inward normals, every face of `mat`.
    pub(crate) fn room(h: f32, mat: Material) -> Scene {
        let v = |x: f32, y: f32, z: f32| h * Vec3::new(x, y, z);
        let p = [
            v(-1., -1., -1.),
            v(1., -1., -1.),
            v(1., 1., -1.),
            v(-1., 1., -1.),
            v(-1., -1., 1.),
            v(1., -1., 1.),
            v(1., 1., 1.),
            v(-1., 1., 1.),
        ];
        // Outward quads, reversed for inward normals.
        let quads = [
            [0, 3, 2, 1],
            [4, 5, 6, 7],
            [0, 1, 5, 4],
            [2, 3, 7, 6],
            [1, 2, 6, 5],
            [0, 4, 7, 3],
        ];
        let tris: Vec<[Vec3; 3]> = quads
            .iter()
            .flat_map(|q| [[p[q[0]], p[q[2]], p[q[1]]], [p[q[0]], p[q[3]], p[q[2]]]])
            .collect();
        let n = tris.len();
        // One object per face, so that the cycles order them.
        let objects = (0..n as u32).map(|k| k / 2).collect();
        let names = (0..6).map(|k| format!("face {k}")).collect();
        Scene::from_objects(tris, vec![0; n], objects, names, vec![mat]).unwrap()
    }

    /// `fit` puts any scene strictly inside the unit ball, wherever and
    /// however large it is; `none` refuses one that is not inside.
    #[test]
    fn fitted_scenes_lie_inside_the_unit_ball() {
        for (offset, size) in [
            (Vec3::new(1e4, -3e3, 7.0), 250.0f32),
            (Vec3::ZERO, 1e-3),
            (Vec3::splat(-0.9), 0.5),
        ] {
            let tris: Vec<[Vec3; 3]> = [
                [Vec3::ZERO, Vec3::X, Vec3::Y],
                [Vec3::Z, Vec3::ONE, Vec3::new(0.3, 0.9, -0.4)],
            ]
            .iter()
            .map(|t| t.map(|v| offset + size * v))
            .collect();
            let scene = Scene::from_triangles(tris, vec![0, 0], vec![Material::default()]).unwrap();
            let norm = normalization_for(&scene, NormalizeMode::Fit).unwrap();
            for v in scene.corners().iter().flatten() {
                assert!(
                    norm.apply(*v).length() <= 1.0 - 0.5 * FIT_MARGIN,
                    "{v} -> {}",
                    norm.apply(*v)
                );
            }
            let outside = scene.corners().iter().flatten().any(|v| v.length() > 1.0);
            assert_eq!(normalization_for(&scene, NormalizeMode::None).is_err(), outside);
        }
    }

    /// The furnace: a closed room, emission Le and diffuse reflectance ρ
    /// everywhere, converges to Le/(1 − ρ) on every surface; elements send
    /// out exactly ρ times what they gather; the power balances.
    #[test]
    fn furnace() {
        let (le, rho) = (1.0f32, 0.5f32);
        let mat = Material {
            kd: Rgb::splat(rho),
            ke: Rgb::splat(le),
            ..Material::default()
        };
        let scene = room(0.5, mat);
        let space = VlfSpace::new(24, 4);
        let norm = Normalization::IDENTITY;
        let tris: Vec<[Vec3; 3]> = scene.corners().iter().map(|c| c.map(|v| norm.apply(v))).collect();
        let store = scan_convert(&space, &tris, &NoProgress).unwrap();
        let mut solver = Solver::new(&space, &store, &scene, Normalization::IDENTITY, &NoProgress);
        solver.emit();
        // One step by hand: every element sends out ρ × what it gathered.
        solver.shoot_object(0);
        let step = solver.step;
        let mut sent = vec![0.0f64; solver.members.len()];
        for k in solver.object_items[solver.object_start[0]..solver.object_start[1]].iter() {
            let k = *k as usize;
            let e = solver.element[k] as usize;
            sent[e] += ((solver.radiance_of(k).x - le) * solver.weight(k)) as f64;
        }
        for (e, &(acc, stamp)) in solver.acc.iter().enumerate() {
            if stamp == step {
                assert!(
                    (sent[e] - acc.x as f64).abs() < 1e-4 * acc.x as f64 + 1e-6,
                    "element {e}"
                );
            }
        }
        let log = solver.propagate(200, 1e-6, &NoProgress, &mut |_| {});
        for l in &log[1..] {
            assert!((l.diffuse_sent - l.diffuse_gathered).abs() < 1e-5 * l.diffuse_gathered.max(1e-9));
        }
        let last = log.last().unwrap();
        assert!(last.unshot <= 1e-6, "{last:?}");
        // Closed: nothing escapes; all emitted power ends up absorbed.
        assert!(last.escaped == 0.0);
        assert!((last.absorbed + last.unshot - 1.0).abs() < 1e-4, "{last:?}");
        let want = le / (1.0 - rho);
        for k in 0..store.len() {
            let l = solver.radiance_of(k);
            assert!(
                (l.x / want - 1.0).abs() < 0.01,
                "T-intersection {k}: {l} against {want}"
            );
        }
    }
}
