//! Propagating light through the ray space to equilibrium (docs/METHOD.md §3.3):
//! emitters first, then cycles over the objects in decreasing order of
//! unshot power, each reflecting what it received diffusely (gather into
//! the normal-ray surface elements, then shoot) and specularly (along the
//! nearest ray of the mirror direction).

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::time::Instant;

use glam::Vec3;
use half::f16;
use lf_core::{luminance, Progress, RaySpace, Rgb};
use lf_scene::{Material, Normalization, Scene, Surface};
use rayon::prelude::*;

use crate::field::VirtualLightField;
use crate::records::{CycleLog, NormalizeMode, VlfInfo};
use crate::scan::{estimate_tints, scan_convert, TStore, BUILD_BYTES_PER_TINT, FIRST, LAST, RIGHT, TRIANGLE};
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

/// Bytes per T-intersection at the solve's peak: t and id (8), the
/// object lists (4) and the surface element (4) while light propagates;
/// t, id and the element (12) with the field's half-float radiance (6)
/// as the result is assembled, the object lists already gone. Diffuse
/// light is received straight into its surface element, and radiance
/// leaving a diffuse T-intersection is its element's, so neither is kept
/// per T-intersection; the element search's temporaries (its targets, 4,
/// and a bit per T-intersection) stay below the peak. Per surface element
/// (about one per hundred T-intersections) and per specular
/// T-intersection ([`SPECULAR_BYTES_PER_TINT`]) come on top.
pub const SOLVE_BYTES_PER_TINT: u64 = 18;

/// Bytes per T-intersection of a specular surface (mirror, glossy,
/// Fresnel or glass), beyond [`SOLVE_BYTES_PER_TINT`]: its slot (4), the
/// T-intersection its reflection goes on to (4), its unshot and its
/// specular radiance (24); glass adds its entry in the list of glass (4),
/// its map (24) and back-side unshot radiance (12), which the estimate
/// counts for every specular surface.
pub const SPECULAR_BYTES_PER_TINT: u64 = 72;

/// Bytes per surface element: what it has received (24), is sending (12)
/// and has sent (12), its weight (4), its albedo where textured (12) and
/// the search's numbering (4).
const ELEMENT_BYTES: u64 = 68;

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

/// A non-negative RGB sum that many threads add to, in fixed point: u64
/// quanta per channel, so that the sum is exact integer addition, the same
/// in any order and so at any thread count.
#[derive(Default)]
struct FixedRgb([AtomicU64; 3]);

impl FixedRgb {
    /// Adds `v` (≥ 0), at `scale` quanta per unit.
    #[inline]
    fn add(&self, v: Rgb, scale: f64) {
        for (a, x) in self.0.iter().zip(v.to_array()) {
            // Rounded to the nearest quantum (x ≥ 0; `as` saturates).
            let q = (x as f64 * scale + 0.5) as u64;
            if q != 0 {
                a.fetch_add(q, Ordering::Relaxed);
            }
        }
    }
    /// The sum so far, in units, and zero from now on.
    #[inline]
    fn take(&self, scale: f64) -> Rgb {
        let [r, g, b] = [0, 1, 2].map(|c| (self.0[c].swap(0, Ordering::Relaxed) as f64 / scale) as f32);
        Rgb::new(r, g, b)
    }
}

/// Quanta per unit of [`FixedRgb`] sums: 2⁴⁰ per unit of the brightest
/// emission. An element's sum is at most its members' weight (a few
/// steradians) times the brightest radiance arriving (the emission, or a
/// few times it where several rays meet in a mirror's): far below the
/// 2²⁴ (1.7·10⁷) times the brightest emission that fits. Rounding is to
/// the nearest quantum, 4.5·10⁻¹³ of the brightest emission at most per
/// addition: light a million times dimmer than the brightest, on a ray of
/// weight 10⁻³, is still added to 0.1 %.
fn fixed_scale(scene: &Scene) -> f64 {
    let brightest = scene
        .materials()
        .iter()
        .map(|m| m.ke.max_element())
        .fold(0.0f32, f32::max);
    if brightest > 0.0 {
        (1u64 << 40) as f64 / brightest as f64
    } else {
        1.0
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
    /// Per object: of the power received diffusely since it last shot, the
    /// part its surfaces absorb and the part its elements gathered (booked
    /// into `absorbed` and `diffuse_gathered` when it shoots).
    pending: Vec<(f64, f64)>,
}

impl Ledger {
    fn new(objects: usize) -> Ledger {
        Ledger {
            unshot: vec![0.0; objects],
            pending: vec![(0.0, 0.0); objects],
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
        for (a, b) in self.pending.iter_mut().zip(&o.pending) {
            a.0 += b.0;
            a.1 += b.1;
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

/// Whether the solve keeps per-T-intersection light for material `m`:
/// it has a mirror part or is glass ([`material_parts`]).
fn is_specular(m: &Material) -> bool {
    material_parts(m).1 != Rgb::ZERO || matches!(m.surface, Surface::Glass { .. })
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

impl Tri {
    /// Whether light leaving it depends on where it came from (a mirror
    /// part or glass): its T-intersections then keep their own unshot and
    /// radiance, in a specular slot.
    fn specular(&self) -> bool {
        self.ks != Rgb::ZERO || self.glass.is_some()
    }
}

/// The solver's state: the surface elements, which receive diffuse light
/// and send it on; the specular slots; per-object lists.
///
/// Radiance leaving a T-intersection is its triangle's emission, plus its
/// element's diffuse radiance, plus, on a specular surface, what its slot
/// reflected or refracted. Diffuse light arriving at a T-intersection goes
/// straight into its element (weighted by the ray's solid angle and the
/// albedo there), so that nothing but the element index is kept per
/// T-intersection ([`SOLVE_BYTES_PER_TINT`]).
pub(crate) struct Solver<'a> {
    scene: &'a Scene,
    norm: Normalization,
    space: &'a VlfSpace,
    store: &'a TStore,
    tris: Vec<Tri>,
    /// Per T-intersection: its surface element. Elements are numbered by
    /// object: those of object o are `element_start[o]..element_start[o + 1]`.
    element: Vec<u32>,
    element_start: Vec<usize>,
    /// Per element: its diffuse reflectance, where some material is
    /// textured (empty otherwise: the triangle's holds).
    element_kd: Vec<Rgb>,
    /// Per element: the solid-angle weight of the T-intersections it stands
    /// for (the sum of their directions' [`crate::Directions::ring_weight`]).
    members: Vec<f32>,
    /// Per element: Σ weight × albedo × radiance received since its object
    /// last shot, at [`Solver::scale`] quanta per unit.
    incoming: Vec<FixedRgb>,
    scale: f64,
    /// Per element: the radiance it is sending in the current shot.
    outgoing: Vec<Rgb>,
    /// Per element: the diffuse radiance it has sent in all (the radiance
    /// leaving each of its T-intersections, beyond emission).
    element_radiance: Vec<Rgb>,
    /// Per ring of directions: the first T-intersection of its rays (and
    /// the total at the end), and the ring's weight.
    ring_start: Vec<usize>,
    ring_weight: Vec<f32>,
    /// Elements whose normal ray did not meet the object near the point:
    /// they stand for themselves only.
    pub(crate) fallbacks: u64,
    /// The T-intersections of specular surfaces, by object and in
    /// increasing order within each (a specular slot is an index into it);
    /// those of object o are `spec_start[o]..spec_start[o + 1]`.
    spec_items: Vec<u32>,
    spec_start: Vec<usize>,
    /// Per specular slot: the T-intersection that sends its mirror
    /// reflection on (NONE where none was found, or without a mirror part).
    spec_mirror: Vec<u32>,
    /// Per specular slot: unshot radiance that arrived on its front.
    spec_unshot: Vec<AtomicRgb>,
    /// Per specular slot: the radiance it has sent by reflection or
    /// refraction.
    spec_radiance: Vec<AtomicRgb>,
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

/// A bit per T-intersection with a rank per 64: which T-intersections are
/// some element's target, and each target's number among them, in order.
struct Ranks {
    bits: Vec<u64>,
    before: Vec<u32>,
}

impl Ranks {
    fn new(total: usize, targets: &[u32]) -> Ranks {
        let mut bits = vec![0u64; total.div_ceil(64)];
        for &t in targets {
            bits[t as usize / 64] |= 1 << (t % 64);
        }
        let mut before = Vec::with_capacity(bits.len());
        let mut sum = 0u32;
        for w in &bits {
            before.push(sum);
            sum += w.count_ones();
        }
        Ranks { bits, before }
    }
    fn count(&self) -> usize {
        self.before.last().map_or(0, |&b| b as usize) + self.bits.last().map_or(0, |w| w.count_ones() as usize)
    }
    /// The number of target `t` among the targets.
    #[inline]
    fn rank(&self, t: u32) -> u32 {
        let (w, b) = (t as usize / 64, t % 64);
        self.before[w] + (self.bits[w] & ((1u64 << b) - 1)).count_ones()
    }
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
        // Specular slots, by object: each object's list is in order.
        let mut spec_start = vec![0usize; objects + 1];
        let mut spec_items = Vec::new();
        for o in 0..objects {
            spec_items.extend(
                object_items[object_start[o]..object_start[o + 1]]
                    .iter()
                    .filter(|&&k| tris[(store.id[k as usize] & TRIANGLE) as usize].specular()),
            );
            spec_start[o + 1] = spec_items.len();
        }
        let specular = spec_items.len();
        let mut solver = Solver {
            scene,
            norm,
            space,
            store,
            tris,
            element: Vec::new(),
            element_start: Vec::new(),
            element_kd: Vec::new(),
            members: Vec::new(),
            incoming: Vec::new(),
            scale: fixed_scale(scene),
            outgoing: Vec::new(),
            element_radiance: Vec::new(),
            ring_start: Vec::new(),
            ring_weight: Vec::new(),
            fallbacks: 0,
            spec_items,
            spec_start,
            spec_mirror: Vec::new(),
            spec_unshot: (0..specular).map(|_| AtomicRgb::default()).collect(),
            spec_radiance: (0..specular).map(|_| AtomicRgb::default()).collect(),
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
        solver.find_mirrors();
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

    /// The ray T-intersection `k` lies on.
    fn ray_of_tint(&self, k: usize) -> usize {
        self.store.offsets.partition_point(|&o| o as usize <= k) - 1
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

    /// The specular slot of T-intersection `k` of `object` (on a specular
    /// surface).
    #[inline]
    fn spec_slot(&self, k: usize, object: usize) -> usize {
        let (a, b) = (self.spec_start[object], self.spec_start[object + 1]);
        a + self.spec_items[a..b]
            .binary_search(&(k as u32))
            .expect("a T-intersection of a specular surface has a slot")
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
            Some(q) => self.receive(q, (self.store.id[q] & RIGHT) == (id & RIGHT), w, l, p, ledger),
        }
    }

    /// T-intersection `q` (on a ray of weight `w`) receives radiance `l`
    /// (of power `p`) on its front (`front`) or its back. On its front: the
    /// diffuse part into its element, what its surface absorbs booked for
    /// when its object shoots, and on a specular surface the whole into its
    /// slot. On the back of glass, its back unshot; on any other back,
    /// absorbed.
    #[inline]
    fn receive(&self, q: usize, front: bool, w: f32, l: Rgb, p: f64, ledger: &mut Ledger) {
        let tri = &self.tris[(self.store.id[q] & TRIANGLE) as usize];
        let object = tri.object as usize;
        if front {
            ledger.unshot[object] += p;
            if tri.specular() {
                self.spec_unshot[self.spec_slot(q, object)].add(l);
            }
            if tri.glass.is_none() {
                let kd = self.kd(q, tri);
                let pending = &mut ledger.pending[object];
                pending.0 += (luminance((Rgb::ONE - kd - tri.ks).max(Rgb::ZERO) * l) * w) as f64;
                if kd != Rgb::ZERO {
                    self.incoming[self.element[q] as usize].add(w * kd * l, self.scale);
                    pending.1 += (luminance(kd * l) * w) as f64;
                }
            }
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
    /// hit point (docs/METHOD.md §3.3), numbered compactly by object.
    fn find_elements(&mut self, progress: &dyn Progress) {
        let rays = self.space.ray_count() as usize;
        progress.start("elements", rays as u64);
        let this = &*self;
        let fallbacks = &AtomicU64::new(0);
        // The target's index; a T-intersection whose normal ray missed the
        // object near the point stands for itself.
        let mut element: Vec<u32> = (0..rays)
            .into_par_iter()
            .with_min_len(4096)
            .flat_map_iter(|r| {
                if r % 65536 == 0 {
                    progress.advance(65536.min(rays - r) as u64);
                }
                let ray = this.space.ray_of(r);
                this.store.range(r).map(move |k| {
                    let tri = this.tri(k);
                    let x = this.space.point(ray, this.store.t[k]);
                    this.space
                        .locate(x, tri.normal)
                        .and_then(|l| this.find_on_ray(l.id, l.t, l.right, tri.object))
                        .map_or_else(
                            || {
                                fallbacks.fetch_add(1, Ordering::Relaxed);
                                k as u32
                            },
                            |e| e as u32,
                        )
                })
            })
            .collect();
        progress.finish();
        self.fallbacks = fallbacks.load(Ordering::Relaxed);
        // Number the targets in order, then group the numbers by object.
        let ranks = Ranks::new(element.len(), &element);
        let count = ranks.count();
        let mut object_of = vec![0u32; count];
        let mut members = vec![0.0f32; count];
        let mut ring = 0;
        for (k, e) in element.iter_mut().enumerate() {
            let r = ranks.rank(*e);
            object_of[r as usize] = self.tris[(self.store.id[*e as usize] & TRIANGLE) as usize].object;
            members[r as usize] += self.weight_from(&mut ring, k);
            *e = r;
        }
        // The target of each number, for textured albedo.
        let textured = self.scene.materials().iter().any(|m| m.map_kd.is_some());
        let mut targets: Vec<u32> = Vec::new();
        if textured {
            targets = vec![0; count];
            for (w, &bits) in ranks.bits.iter().enumerate() {
                let mut b = bits;
                let mut r = ranks.before[w];
                while b != 0 {
                    targets[r as usize] = (w * 64) as u32 + b.trailing_zeros();
                    b &= b - 1;
                    r += 1;
                }
            }
        }
        drop(ranks);
        let objects = self.object_start.len() - 1;
        let mut element_start = vec![0usize; objects + 1];
        for &o in &object_of {
            element_start[o as usize + 1] += 1;
        }
        for o in 0..objects {
            element_start[o + 1] += element_start[o];
        }
        let mut next = element_start.clone();
        let order: Vec<u32> = object_of
            .iter()
            .map(|&o| {
                let slot = &mut next[o as usize];
                *slot += 1;
                (*slot - 1) as u32
            })
            .collect();
        element.par_iter_mut().for_each(|e| *e = order[*e as usize]);
        let mut sorted = vec![0.0f32; count];
        for (r, &m) in members.iter().enumerate() {
            sorted[order[r] as usize] = m;
        }
        if textured {
            let mut by_object = vec![0u32; count];
            for (r, &t) in targets.iter().enumerate() {
                by_object[order[r] as usize] = t;
            }
            self.element_kd = by_object.par_iter().map(|&k| self.textured_kd(k as usize)).collect();
        }
        self.incoming = (0..count).map(|_| FixedRgb::default()).collect();
        self.outgoing = vec![Rgb::ZERO; count];
        self.element_radiance = vec![Rgb::ZERO; count];
        self.element = element;
        self.element_start = element_start;
        self.members = sorted;
    }

    /// For the specular slots with a mirror part, the T-intersection that
    /// carries the reflection of light arriving along their ray.
    fn find_mirrors(&mut self) {
        let this = &*self;
        self.spec_mirror = this
            .spec_items
            .par_iter()
            .with_min_len(1024)
            .map(|&k| {
                let k = k as usize;
                let tri = this.tri(k);
                if tri.ks == Rgb::ZERO {
                    return NONE;
                }
                let ray = this.space.ray_of(this.ray_of_tint(k));
                let dir = this.space.directions().dir(ray.dir as usize);
                let x = this.space.point(ray, this.store.t[k]);
                // Light arrives from the normal side, against it.
                let right = this.store.id[k] & RIGHT != 0;
                let d_in = if right { -dir } else { dir };
                let d_out = d_in - 2.0 * d_in.dot(tri.normal) * tri.normal;
                this.space
                    .locate(x, d_out)
                    .and_then(|l| this.find_on_ray(l.id, l.t, l.right, tri.object))
                    .map_or(NONE, |s| s as u32)
            })
            .collect();
        self.mirror_lost = self
            .spec_mirror
            .iter()
            .zip(&self.spec_items)
            .filter(|&(&m, &k)| m == NONE && self.tri(k as usize).ks != Rgb::ZERO)
            .count() as u64;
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
        let r = self.ray_of_tint(k);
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

    /// The diffuse reflectance the propagation uses for T-intersection `k`
    /// (of triangle `tri`).
    #[inline]
    fn kd(&self, k: usize, tri: &Tri) -> Rgb {
        match self.element_kd.get(self.element[k] as usize) {
            Some(&kd) => kd,
            None => tri.kd,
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
            Some(q) => self.receive(q, (self.store.id[q] & RIGHT) != (id & RIGHT), w, l, p, ledger),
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
                ledger.emitted += (luminance(ke) * w) as f64;
                self.send(k, w, ke, ledger);
            }
        });
        self.ledger.merge(&l);
    }

    /// Reflects everything object `o` has received and not yet passed on.
    pub(crate) fn shoot_object(&mut self, o: usize) {
        self.step += 1;
        let mut ledger = Ledger::new(self.ledger.unshot.len());
        // What the object's surfaces absorbed, and its elements gathered,
        // is booked now.
        let (absorbed, gathered) = std::mem::take(&mut self.ledger.pending[o]);
        ledger.absorbed += absorbed;
        ledger.diffuse_gathered += gathered;
        self.ledger.unshot[o] = 0.0;
        // Gather: each element sends the mean of what its members received.
        let mut any = false;
        for e in self.element_start[o]..self.element_start[o + 1] {
            let l = self.incoming[e].take(self.scale) / self.members[e];
            self.outgoing[e] = l;
            self.element_radiance[e] += l;
            any |= l != Rgb::ZERO;
        }
        let mut mirrored: Vec<(u32, Rgb)> = Vec::new();
        // Light leaving glass: (T-intersection, radiance, side).
        let mut through: Vec<(u32, Rgb, Side)> = Vec::new();
        let mut ring = 0;
        for slot in self.spec_start[o]..self.spec_start[o + 1] {
            let k = self.spec_items[slot] as usize;
            let tri = self.tri(k);
            let front = self.spec_unshot[slot].take();
            if let Some((_, pass)) = tri.glass {
                let w = self.weight_from(&mut ring, k);
                let gs = self.glass_slot(k).expect("a T-intersection of glass has a slot");
                let (g, back) = (self.glass_map[gs], self.unshot_back[gs].take());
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
            } else if front != Rgb::ZERO {
                mirrored.push((slot as u32, tri.ks * front));
            }
        }
        // Shoot: every T-intersection of an element that gathered sends its
        // share out along its own ray.
        if any {
            let this = &*self;
            let items = &self.object_items[self.object_start[o]..self.object_start[o + 1]];
            let shot = this.chunked(items, |k, w, ledger| {
                let l = this.outgoing[this.element[k] as usize];
                if l != Rgb::ZERO {
                    ledger.diffuse_sent += (luminance(l) * w) as f64;
                    this.send(k, w, l, ledger);
                }
            });
            ledger.merge(&shot);
        }
        // Mirrors, in order: several incident rays may share one outgoing ray.
        for (slot, l) in mirrored {
            match self.spec_mirror[slot as usize] {
                NONE => ledger.absorbed += (luminance(l) * self.weight(self.spec_items[slot as usize] as usize)) as f64,
                s => self.send_specular(s as usize, l, &mut ledger),
            }
        }
        // Glass, the same way: summing radiance over the incident rays
        // that share an outgoing ray keeps the power, whether refraction
        // narrows the pencil (entering) or widens it (leaving).
        for (s, l, side) in through {
            let s = s as usize;
            match side {
                Side::Front => self.send_specular(s, l, &mut ledger),
                Side::Back => self.send_back(s, self.weight(s), l, &mut ledger),
            }
        }
        self.ledger.merge(&ledger);
    }

    /// T-intersection `s` (of a specular surface) sends `l` on along its
    /// ray, from its front, and keeps it as radiance it leaves with.
    fn send_specular(&self, s: usize, l: Rgb, ledger: &mut Ledger) {
        let slot = self.spec_slot(s, self.tri(s).object as usize);
        self.spec_radiance[slot].add(l);
        self.send(s, self.weight(s), l, ledger);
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

    /// The radiance leaving T-intersection `k` on its normal side: its
    /// emission, its element's diffuse radiance and, on a specular surface,
    /// what it reflected or refracted.
    #[inline]
    fn radiance_of(&self, k: usize) -> Rgb {
        let tri = self.tri(k);
        let mut l = tri.ke + self.element_radiance[self.element[k] as usize];
        if tri.specular() {
            l += self.spec_radiance[self.spec_slot(k, tri.object as usize)].load();
        }
        l
    }

    /// The radiance of every T-intersection, in half floats (the field's
    /// precision), made after the object lists are dropped so that the
    /// two never coexist.
    pub(crate) fn into_radiance(mut self) -> Vec<[f16; 3]> {
        self.object_items = Vec::new();
        (0..self.store.len())
            .into_par_iter()
            .with_min_len(4096)
            .map(|k| self.radiance_of(k).to_array().map(f16::from_f32))
            .collect()
    }
}

/// The bytes a solve needs at its peak, for this many T-intersections (of
/// which `specular` lie on specular surfaces), rays and directions D(m).
/// Surface elements are counted at 16/D(m) of the T-intersections (at
/// most all of them), which bounds what the bundled scenes have (1 in 110
/// for sphereman at m 6, where 16/D is 1 in 99).
pub fn solve_memory(tints: u64, specular: u64, rays: u64, directions: u64) -> u64 {
    let elements = (tints.saturating_mul(16) / directions.max(1)).min(tints);
    tints
        .saturating_mul(SOLVE_BYTES_PER_TINT)
        .saturating_add(specular.saturating_mul(SPECULAR_BYTES_PER_TINT))
        .saturating_add(elements.saturating_mul(ELEMENT_BYTES))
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
    /// Of those, the T-intersections on specular surfaces (mirror, glossy,
    /// Fresnel, glass), from their area.
    pub specular_tints: u64,
    /// Peak memory of the solve, bytes ([`solve_memory`]).
    pub memory_bytes: u64,
}

/// Estimates a solve of `scene` with `params` (any n and m: out-of-range
/// values are clamped for the estimate, so that an error can say what they
/// would need). The scene's area is measured after the placement into the
/// unit ball that `params.normalize` asks for (scale 1 under `None`).
pub fn estimate(scene: &Scene, params: &SolveParams) -> SolveEstimate {
    let area: f64 = scene.triangles().iter().map(|t| t.area as f64).sum();
    let specular_area: f64 = scene
        .triangles()
        .iter()
        .filter(|t| is_specular(&scene.materials()[t.material as usize]))
        .map(|t| t.area as f64)
        .sum();
    let scale = match params.normalize {
        NormalizeMode::Fit => scene.normalization(FIT_MARGIN).scale as f64,
        NormalizeMode::None => 1.0,
    };
    let (n, m) = (params.n.max(1), params.m.clamp(1, 20));
    let directions = direction_count(m);
    let rays = (n as u64).saturating_pow(2).saturating_mul(directions);
    let tints = estimate_tints(area * scale * scale, n, m);
    let specular_tints = estimate_tints(specular_area * scale * scale, n, m);
    SolveEstimate {
        directions,
        rays,
        tints,
        specular_tints,
        memory_bytes: solve_memory(tints, specular_tints, rays, directions),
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
    let specular = store
        .id
        .par_iter()
        .filter(|&&id| is_specular(&scene.materials()[scene.triangles()[(id & TRIANGLE) as usize].material as usize]))
        .count() as u64;
    let memory = solve_memory(
        store.len() as u64,
        specular,
        space.ray_count(),
        space.directions().len() as u64,
    );
    lf_core::check_memory(
        memory - store.len() as u64 * BUILD_BYTES_PER_TINT,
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
        solve_memory_bytes: memory,
        warnings,
    };
    let embedded = embed_scene(scene)?;
    Ok(VirtualLightField::from_parts(
        space, norm, store, radiance, scene, embedded, info,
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

    /// Diffuse light is summed into elements from many threads at once:
    /// the field must still be bit-identical at any thread count (float
    /// sums in arrival order would not be). A scene with a mirror, so
    /// that the specular slots take part.
    #[test]
    fn the_same_field_at_any_thread_count() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/cornell-box-mirror.obj");
        let scene = Scene::load(&path).unwrap();
        let params = SolveParams {
            n: 96,
            m: 5,
            ..SolveParams::default()
        };
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| solve(&scene, "mirror box", &params, &NoProgress, &mut |_| {}).unwrap())
        };
        let (a, b) = (run(1), run(3));
        assert!(a.info.t_intersections > 4 * CHUNK as u64, "too few to split");
        assert!(a.radiance.iter().any(|l| l[0].to_f32() > 0.0));
        let bits = |f: &VirtualLightField| f.radiance.iter().map(|l| l.map(f16::to_bits)).collect::<Vec<_>>();
        assert!(bits(&a) == bits(&b), "the radiance differs between 1 and 3 threads");
        let log = |f: &VirtualLightField| {
            f.info
                .convergence
                .iter()
                .map(|c| (c.unshot.to_bits(), c.absorbed.to_bits()))
                .collect::<Vec<_>>()
        };
        assert_eq!(log(&a), log(&b));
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
        // One step by hand: in the closed room every T-intersection's front
        // receives exactly Le from the wall across; so each element of the
        // first face gathers ρ·Le over its members and sends it on, and
        // every T-intersection of that face then leaves with Le(1 + ρ),
        // the rest with Le.
        solver.shoot_object(0);
        for k in 0..store.len() {
            let own = solver.tri(k).object == 0;
            let want = if own { le * (1.0 + rho) } else { le };
            let l = solver.radiance_of(k);
            assert!((l.x - want).abs() < 1e-5, "T-intersection {k}: {l} against {want}");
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
