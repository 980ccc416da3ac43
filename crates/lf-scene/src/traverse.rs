//! Closest-hit and any-hit traversal of the scene's CWBVH, with the node
//! test done on all eight children at once where the CPU has AVX2.
//!
//! obvhs tests a node's children four at a time with SSE, in two halves,
//! and gathers the hit children's bits in a loop with a branch per child.
//! Here, on x86-64 CPUs with AVX2 (checked once per call, by the standard
//! library's cached feature test, [`has_avx2`]), the whole traversal loop
//! is compiled for AVX2 (with the bit-scan and bit-count instructions that
//! come with it, for the node masks): the eight children's quantised bounds are widened in one
//! instruction per plane, tested in one pass, and their bits shifted into
//! the hit mask without a branch. The arithmetic is obvhs's, operation for
//! operation (no fused multiply-adds, the same operand order in every
//! minimum and maximum), so the hit masks, the order of traversal and the
//! hits are bit for bit those of obvhs's own traversal, which runs on every
//! other CPU. For the scene's own triangles ([`closest_triangle`],
//! [`misses_triangles`]) the leaves of a node are then tested together,
//! eight triangles at a time from [`TriangleLanes`], with the scalar
//! Möller–Trumbore test's operations in its order; and a fan of rays from
//! one point (a pinhole image's row, [`crate::Scene::intersect_fan`]) is
//! tested against each of its candidate triangles eight rays at a time
//! ([`fan_triangle`]), with the same operations.

use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray, RayHit};

use crate::Triangle;

/// Whether this CPU runs the wide code paths: AVX2, with the BMI1, LZCNT
/// and POPCNT instructions (bit scans and counts of the traversal's masks)
/// that every CPU with AVX2 also has. Detected once; each call after that
/// is one load.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub fn has_avx2() -> bool {
    use std::sync::atomic::{AtomicU8, Ordering};
    // 0: not yet detected, 1: no, 2: yes.
    static WIDE: AtomicU8 = AtomicU8::new(0);
    match WIDE.load(Ordering::Relaxed) {
        0 => {
            use std::arch::is_x86_feature_detected as has;
            let yes = has!("avx2") && has!("bmi1") && has!("lzcnt") && has!("popcnt");
            WIDE.store(1 + u8::from(yes), Ordering::Relaxed);
            yes
        }
        w => w == 2,
    }
}

/// The triangles' first vertices and edges in BVH slot order, one array
/// per coordinate (v0.x, v0.y, v0.z, e1.x, …, e2.z), padded with
/// degenerate triangles so that the 24 slots from any leaf's first can be
/// loaded eight at a time: the layout the AVX2 triangle test reads.
#[derive(Debug, Clone)]
pub(crate) struct TriangleLanes {
    c: [Vec<f32>; 9],
}

/// Slots a CWBVH node's leaves can span (obvhs: offsets 0..24 from the
/// node's first primitive).
const NODE_SLOTS: usize = 24;

impl TriangleLanes {
    /// The lanes of `triangles` (in slot order).
    pub(crate) fn new(triangles: &[Triangle]) -> TriangleLanes {
        let mut c: [Vec<f32>; 9] = Default::default();
        for t in triangles {
            for (k, v) in [t.v0, t.e1, t.e2].into_iter().enumerate() {
                c[3 * k].push(v.x);
                c[3 * k + 1].push(v.y);
                c[3 * k + 2].push(v.z);
            }
        }
        for lane in &mut c {
            lane.resize(triangles.len() + NODE_SLOTS, 0.0);
        }
        TriangleLanes { c }
    }
}

/// [`closest`] with the scene's own triangle test (Möller–Trumbore, as
/// [`Triangle::intersect`], both sides) for a ray from `o` along `d`
/// (`ray` is the same ray in obvhs's form): on CPUs with AVX2 the triangles
/// of all the leaves of a node that the ray enters are tested together,
/// eight at a time, with the same arithmetic, so the hit is bit for bit
/// the one-by-one test's (the first of equals in the order obvhs visits).
#[inline(always)]
pub(crate) fn closest_triangle(
    bvh: &CwBvh,
    triangles: &[Triangle],
    lanes: &TriangleLanes,
    o: glam::Vec3,
    d: glam::Vec3,
    ray: Ray,
    hit: &mut RayHit,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU has the features (`has_avx2`); the lanes hold
        // every slot of the BVH plus the padding the loads need.
        return unsafe { x86::closest_lanes(bvh, lanes, o, d, ray, hit) };
    }
    let _ = lanes;
    bvh.ray_traverse(ray, hit, |r, id| triangles[id].intersect(o, d, r.tmax))
}

/// [`misses`] with the scene's own triangle test, as
/// [`closest_triangle`].
#[inline(always)]
pub(crate) fn misses_triangles(
    bvh: &CwBvh,
    triangles: &[Triangle],
    lanes: &TriangleLanes,
    o: glam::Vec3,
    d: glam::Vec3,
    ray: Ray,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: as in `closest_triangle`.
        return unsafe { x86::misses_lanes(bvh, lanes, o, d, ray) };
    }
    let _ = lanes;
    bvh.ray_traverse_miss(ray, |r, id| triangles[id].intersect(o, d, r.tmax))
}

/// The closest hit along `ray` among the primitives for which `test`
/// (given the ray, whose `tmax` shrinks to each hit, and the primitive's
/// slot) returns a distance below `tmax`; into `hit`. Whether any was hit.
#[inline(always)]
pub(crate) fn closest<F: FnMut(&Ray, usize) -> f32>(bvh: &CwBvh, ray: Ray, hit: &mut RayHit, test: F) -> bool {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU has the features the function enables.
        return unsafe { x86::closest(bvh, ray, hit, test) };
    }
    bvh.ray_traverse(ray, hit, test)
}

/// Whether `test` finds no primitive closer than `ray.tmax` (traversal
/// stops at the first it finds).
#[inline(always)]
pub(crate) fn misses<F: FnMut(&Ray, usize) -> f32>(bvh: &CwBvh, ray: Ray, test: F) -> bool {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: as in `closest`.
        return unsafe { x86::misses(bvh, ray, test) };
    }
    bvh.ray_traverse_miss(ray, test)
}

/// Directions of a fan of rays, one array per coordinate, padded with
/// zeros to a whole number of eight-ray groups (plus one), as
/// [`fan_triangle`] reads them.
pub(crate) struct FanDirections {
    c: [Vec<f32>; 3],
}

impl FanDirections {
    /// The directions of `rays`.
    pub(crate) fn new(rays: &[lf_core::Ray]) -> FanDirections {
        let len = rays.len().next_multiple_of(8) + 8;
        let axis = |a: usize| {
            let mut c = Vec::with_capacity(len);
            c.extend(rays.iter().map(|r| r.dir[a]));
            c.resize(len, 0.0);
            c
        };
        FanDirections {
            c: [axis(0), axis(1), axis(2)],
        }
    }

    #[inline(always)]
    fn get(&self, i: usize) -> glam::Vec3 {
        glam::Vec3::new(self.c[0][i], self.c[1][i], self.c[2][i])
    }
}

/// For rays `lo..hi` of a fan from `o` (directions `dirs`), triangle `id`
/// (`tri`) where it is nearer than each ray's nearest so far (`best_t`,
/// `best_id`, updated): [`Triangle::intersect`] with `best_t` as the
/// bound, ray by ray, or on CPUs with AVX2 eight rays at a time with its
/// operations in its order (so the distances are bit for bit its own).
#[inline(always)]
pub(crate) fn fan_triangle(
    tri: &Triangle,
    id: u32,
    o: glam::Vec3,
    dirs: &FanDirections,
    (lo, hi): (usize, usize),
    best_t: &mut [f32],
    best_id: &mut [u32],
) {
    assert!(hi <= best_t.len() && hi <= best_id.len() && best_t.len() + 8 <= dirs.c[0].len());
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU has the features; the directions are padded past every
        // group of eight the range starts, and `best_t` holds `hi` rays.
        return unsafe { x86::fan_triangle(tri, id, o, dirs, (lo, hi), best_t, best_id) };
    }
    for i in lo..hi {
        let t = tri.intersect(o, dirs.get(i), best_t[i]);
        if t < best_t[i] {
            (best_t[i], best_id[i]) = (t, id);
        }
    }
}

/// obvhs's own traversal, whatever the CPU: what the AVX2 one is tested
/// against.
#[cfg(test)]
pub(crate) fn closest_portable<F: FnMut(&Ray, usize) -> f32>(bvh: &CwBvh, ray: Ray, hit: &mut RayHit, test: F) -> bool {
    bvh.ray_traverse(ray, hit, test)
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::*;
    use glam::UVec2;
    use obvhs::cwbvh::node::CwBvhNode;
    use std::arch::x86_64::*;

    /// obvhs's lower bound on a box's entry distance.
    const EPSILON: f32 = 0.0001;

    /// The eight bytes at `b` as eight floats.
    #[target_feature(enable = "avx2,bmi1,lzcnt,popcnt")]
    #[inline]
    fn widen(b: &[u8; 8]) -> __m256 {
        let v = _mm_cvtsi64_si128(i64::from_le_bytes(*b));
        _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(v))
    }

    /// Byte offsets, within a [`CwBvhNode`], of the children's near and
    /// far planes on each axis for a ray along `d`: the maximum plane is
    /// the near one where the ray runs towards −∞ on that axis, as obvhs
    /// chooses. Found once per ray, so the node test reads its planes
    /// without a branch.
    /// With them, the ray's octant code (one byte of the traversal's
    /// `oct_inv4`, 7 − the octant) in every lane, for the children's
    /// traversal order.
    #[derive(Clone, Copy)]
    pub(super) struct NearFar {
        near: [usize; 3],
        far: [usize; 3],
        oct: __m256i,
    }

    impl NearFar {
        #[target_feature(enable = "avx2,bmi1,lzcnt,popcnt")]
        #[inline]
        pub(super) fn new(d: glam::Vec3A, oct_inv4: u32) -> NearFar {
            use std::mem::offset_of;
            // Each axis's maximum planes follow its minimum ones.
            const X: usize = offset_of!(CwBvhNode, child_min_x);
            const Y: usize = offset_of!(CwBvhNode, child_min_y);
            const Z: usize = offset_of!(CwBvhNode, child_min_z);
            const _: () = assert!(
                offset_of!(CwBvhNode, child_max_x) == X + 8
                    && offset_of!(CwBvhNode, child_max_y) == Y + 8
                    && offset_of!(CwBvhNode, child_max_z) == Z + 8
            );
            let flip = [d.x < 0.0, d.y < 0.0, d.z < 0.0].map(|n| 8 * usize::from(n));
            NearFar {
                near: [X + flip[0], Y + flip[1], Z + flip[2]],
                far: [X + 8 - flip[0], Y + 8 - flip[1], Z + 8 - flip[2]],
                oct: _mm256_set1_epi32((oct_inv4 & 0xff) as i32),
            }
        }
    }

    /// The eight planes at byte `offset` of `node` (one of the six
    /// `child_{min,max}_{x,y,z}` arrays, as [`NearFar`] gives them).
    #[inline(always)]
    fn planes(node: &CwBvhNode, offset: usize) -> &[u8; 8] {
        debug_assert!(offset + 8 <= std::mem::size_of::<CwBvhNode>());
        // SAFETY: `NearFar` offsets are those of the node's `[u8; 8]`
        // plane arrays (checked at compile time), inside the node.
        unsafe { &*std::ptr::from_ref(node).cast::<u8>().add(offset).cast::<[u8; 8]>() }
    }

    /// The hit mask of `node`'s children for `ray` (with its planes'
    /// order and octant `nf`): what obvhs's `CwBvhNode::intersect_ray`
    /// returns.
    #[target_feature(enable = "avx2,bmi1,lzcnt,popcnt")]
    #[inline]
    fn node_hits(node: &CwBvhNode, ray: &Ray, nf: &NearFar) -> u32 {
        let inv = node.compute_extent() * ray.inv_direction;
        let org = (glam::Vec3A::from(node.p) - ray.origin) * ray.inv_direction;
        let axis = |a: usize, inv: f32, org: f32| {
            let (near, far) = (widen(planes(node, nf.near[a])), widen(planes(node, nf.far[a])));
            let (inv, org) = (_mm256_set1_ps(inv), _mm256_set1_ps(org));
            (
                _mm256_add_ps(_mm256_mul_ps(near, inv), org),
                _mm256_add_ps(_mm256_mul_ps(far, inv), org),
            )
        };
        let (tmin_x, tmax_x) = axis(0, inv.x, org.x);
        let (tmin_y, tmax_y) = axis(1, inv.y, org.y);
        let (tmin_z, tmax_z) = axis(2, inv.z, org.z);
        let tmin = _mm256_max_ps(tmin_x, _mm256_max_ps(tmin_y, tmin_z));
        let tmax = _mm256_min_ps(tmax_x, _mm256_min_ps(tmax_y, tmax_z));
        let tmin = _mm256_max_ps(tmin, _mm256_set1_ps(EPSILON));
        let tmax = _mm256_min_ps(tmax, _mm256_set1_ps(ray.tmax));
        let hit = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LE_OQ>(tmin, tmax));
        // Each hit child contributes its bits shifted by its index: obvhs's
        // `get_child_and_index_bits`, one child per lane. An inner child's
        // meta byte is 24 + its slot (bits 3 and 4 both set, which no
        // leaf's offset below 24 has): one bit, shifted to 24 + its slot in
        // the ray's order (slot XOR octant). A leaf's is its triangles in
        // unary (bits 5 to 7) and their first slot's offset: those bits,
        // shifted by the offset. An empty child's meta is zero.
        let i32s = _mm256_set1_epi32;
        let meta = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(i64::from_le_bytes(node.child_meta)));
        let inner = _mm256_cmpeq_epi32(_mm256_and_si256(meta, i32s(0x18)), i32s(0x18));
        let bit_index = _mm256_and_si256(_mm256_xor_si256(meta, _mm256_and_si256(nf.oct, inner)), i32s(0x1f));
        let child_bits = _mm256_and_si256(_mm256_srli_epi32::<5>(meta), i32s(7));
        let bits = _mm256_and_si256(_mm256_sllv_epi32(child_bits, bit_index), hit);
        let x = _mm_or_si128(_mm256_castsi256_si128(bits), _mm256_extracti128_si256::<1>(bits));
        let x = _mm_or_si128(x, _mm_shuffle_epi32::<0b01_00_11_10>(x));
        let x = _mm_or_si128(x, _mm_shuffle_epi32::<0b10_11_00_01>(x));
        _mm_cvtsi128_si32(x) as u32
    }

    /// [`super::closest`] on a CPU with AVX2.
    #[target_feature(enable = "avx2,bmi1,lzcnt,popcnt")]
    pub(super) fn closest<F: FnMut(&Ray, usize) -> f32>(bvh: &CwBvh, ray: Ray, hit: &mut RayHit, mut test: F) -> bool {
        let mut traverse_ray = ray;
        let mut state = bvh.new_traversal(ray.direction);
        let nf = NearFar::new(ray.direction, state.oct_inv4);
        let mut node;
        obvhs::traverse!(bvh, node, state, node_hits(node, &traverse_ray, &nf), {
            let t = test(&traverse_ray, state.primitive_id as usize);
            if t < traverse_ray.tmax {
                hit.primitive_id = state.primitive_id;
                hit.t = t;
                traverse_ray.tmax = t;
            }
        });
        hit.t < ray.tmax
    }

    /// [`super::misses`] on a CPU with AVX2.
    #[target_feature(enable = "avx2,bmi1,lzcnt,popcnt")]
    pub(super) fn misses<F: FnMut(&Ray, usize) -> f32>(bvh: &CwBvh, ray: Ray, mut test: F) -> bool {
        let mut state = bvh.new_traversal(ray.direction);
        let nf = NearFar::new(ray.direction, state.oct_inv4);
        let mut node;
        let mut miss = true;
        'outer: {
            obvhs::traverse!(bvh, node, state, node_hits(node, &ray, &nf), {
                if test(&ray, state.primitive_id as usize) < ray.tmax {
                    miss = false;
                    break 'outer;
                }
            });
        }
        miss
    }

    /// Eight triangles from slot `first` against the ray from `o` along
    /// `d` (splatted): their distances and the mask of those hit within
    /// (0, `tmax`), by [`Triangle::intersect_bary`]'s operations in its
    /// order (so the distances are bit for bit its own).
    ///
    /// # Safety
    /// `first + 8` must not pass the end of the lanes.
    #[target_feature(enable = "avx2,bmi1,lzcnt,popcnt")]
    #[inline]
    unsafe fn triangles8(l: &TriangleLanes, first: usize, o: [__m256; 3], d: [__m256; 3], tmax: f32) -> (__m256, u32) {
        // SAFETY: the caller keeps `first + 8` within every lane.
        let ld = |k: usize| unsafe { _mm256_loadu_ps(l.c[k].as_ptr().add(first)) };
        let (mul, sub, add) = (_mm256_mul_ps, _mm256_sub_ps, _mm256_add_ps);
        let (v0x, v0y, v0z) = (ld(0), ld(1), ld(2));
        let (e1x, e1y, e1z) = (ld(3), ld(4), ld(5));
        let (e2x, e2y, e2z) = (ld(6), ld(7), ld(8));
        let [dx, dy, dz] = d;
        // p = d × e2, det = e1 · p (glam's cross and dot, term by term).
        let px = sub(mul(dy, e2z), mul(e2y, dz));
        let py = sub(mul(dz, e2x), mul(e2z, dx));
        let pz = sub(mul(dx, e2y), mul(e2x, dy));
        let det = add(add(mul(e1x, px), mul(e1y, py)), mul(e1z, pz));
        let inv = _mm256_div_ps(_mm256_set1_ps(1.0), det);
        let (sx, sy, sz) = (sub(o[0], v0x), sub(o[1], v0y), sub(o[2], v0z));
        let u = mul(add(add(mul(sx, px), mul(sy, py)), mul(sz, pz)), inv);
        // q = s × e1.
        let qx = sub(mul(sy, e1z), mul(e1y, sz));
        let qy = sub(mul(sz, e1x), mul(e1z, sx));
        let qz = sub(mul(sx, e1y), mul(e1x, sy));
        let v = mul(add(add(mul(dx, qx), mul(dy, qy)), mul(dz, qz)), inv);
        let t = mul(add(add(mul(e2x, qx), mul(e2y, qy)), mul(e2z, qz)), inv);
        (
            t,
            _mm256_movemask_ps(accepted(det, u, v, t, _mm256_set1_ps(tmax))) as u32,
        )
    }

    /// The lanes the scalar Möller–Trumbore test accepts, NaN included as
    /// it treats NaN: not |det| < 1e-12, u in [0, 1], not v < 0, not
    /// u + v > 1, t in (0, tmax).
    #[target_feature(enable = "avx2,bmi1,lzcnt,popcnt")]
    #[inline]
    fn accepted(det: __m256, u: __m256, v: __m256, t: __m256, tmax: __m256) -> __m256 {
        let abs_det = _mm256_andnot_ps(_mm256_set1_ps(-0.0), det);
        let (zero, one) = (_mm256_setzero_ps(), _mm256_set1_ps(1.0));
        _mm256_and_ps(
            _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_NLT_UQ>(abs_det, _mm256_set1_ps(1e-12)),
                _mm256_and_ps(
                    _mm256_cmp_ps::<_CMP_GE_OQ>(u, zero),
                    _mm256_cmp_ps::<_CMP_LE_OQ>(u, one),
                ),
            ),
            _mm256_and_ps(
                _mm256_and_ps(
                    _mm256_cmp_ps::<_CMP_NLT_UQ>(v, zero),
                    _mm256_cmp_ps::<_CMP_NGT_UQ>(_mm256_add_ps(u, v), one),
                ),
                _mm256_and_ps(
                    _mm256_cmp_ps::<_CMP_GT_OQ>(t, zero),
                    _mm256_cmp_ps::<_CMP_LT_OQ>(t, tmax),
                ),
            ),
        )
    }

    /// [`super::fan_triangle`] on a CPU with AVX2.
    ///
    /// # Safety
    /// `best_t` and `best_id` hold at least `hi` rays, and the directions
    /// are padded for loads of eight from any ray below `hi`.
    #[target_feature(enable = "avx2,bmi1,lzcnt,popcnt")]
    pub(super) unsafe fn fan_triangle(
        tri: &Triangle,
        id: u32,
        o: glam::Vec3,
        dirs: &super::FanDirections,
        (lo, hi): (usize, usize),
        best_t: &mut [f32],
        best_id: &mut [u32],
    ) {
        let (mul, sub, add) = (_mm256_mul_ps, _mm256_sub_ps, _mm256_add_ps);
        let [e1x, e1y, e1z] = splat(tri.e1);
        let [e2x, e2y, e2z] = splat(tri.e2);
        // The ray-independent parts: s = o − v0, q = s × e1, e2 · q.
        let s = o - tri.v0;
        let q = s.cross(tri.e1);
        let e2q = _mm256_set1_ps(tri.e2.dot(q));
        let [sx, sy, sz] = splat(s);
        let [qx, qy, qz] = splat(q);
        let one = _mm256_set1_ps(1.0);
        let mut i = lo;
        while i < hi {
            // SAFETY: the caller pads the directions for eight from `i`.
            let ld = |k: usize| unsafe { _mm256_loadu_ps(dirs.c[k].as_ptr().add(i)) };
            let (dx, dy, dz) = (ld(0), ld(1), ld(2));
            let n = (hi - i).min(8);
            let mut tmax = [f32::INFINITY; 8];
            tmax[..n].copy_from_slice(&best_t[i..i + n]);
            // SAFETY: eight floats.
            let tmax_v = unsafe { _mm256_loadu_ps(tmax.as_ptr()) };
            // p = d × e2, det = e1 · p (glam's cross and dot, term by term).
            let px = sub(mul(dy, e2z), mul(e2y, dz));
            let py = sub(mul(dz, e2x), mul(e2z, dx));
            let pz = sub(mul(dx, e2y), mul(e2x, dy));
            let det = add(add(mul(e1x, px), mul(e1y, py)), mul(e1z, pz));
            let inv = _mm256_div_ps(one, det);
            let u = mul(add(add(mul(sx, px), mul(sy, py)), mul(sz, pz)), inv);
            let v = mul(add(add(mul(dx, qx), mul(dy, qy)), mul(dz, qz)), inv);
            let t = mul(e2q, inv);
            let ok = accepted(det, u, v, t, tmax_v);
            let mut hits = _mm256_movemask_ps(ok) as u32 & ((1u32 << n) - 1);
            if hits != 0 {
                let mut ts = [0.0f32; 8];
                // SAFETY: eight floats.
                unsafe { _mm256_storeu_ps(ts.as_mut_ptr(), t) };
                while hits != 0 {
                    let k = hits.trailing_zeros() as usize;
                    hits &= hits - 1;
                    (best_t[i + k], best_id[i + k]) = (ts[k], id);
                }
            }
            i += 8;
        }
    }

    /// The primitives the traversal hands over at once: the one it names
    /// (`id`, the highest) and the rest of the group (`rest`, offsets from
    /// `base`), as a mask of offsets from `base`.
    #[inline(always)]
    fn group(id: u32, base: u32, rest: u32) -> u32 {
        rest | (1 << (id - base))
    }

    /// Each coordinate of `v` in all eight lanes.
    #[target_feature(enable = "avx2,bmi1,lzcnt,popcnt")]
    #[inline]
    fn splat(v: glam::Vec3) -> [__m256; 3] {
        [_mm256_set1_ps(v.x), _mm256_set1_ps(v.y), _mm256_set1_ps(v.z)]
    }

    /// [`super::closest_triangle`] on a CPU with AVX2.
    ///
    /// # Safety
    /// The lanes must be those of the BVH's triangles (with their padding).
    #[target_feature(enable = "avx2,bmi1,lzcnt,popcnt")]
    pub(super) unsafe fn closest_lanes(
        bvh: &CwBvh,
        lanes: &TriangleLanes,
        o: glam::Vec3,
        d: glam::Vec3,
        ray: Ray,
        hit: &mut RayHit,
    ) -> bool {
        let (o8, d8) = (splat(o), splat(d));
        let mut traverse_ray = ray;
        let mut state = bvh.new_traversal(ray.direction);
        let nf = NearFar::new(ray.direction, state.oct_inv4);
        let mut node;
        obvhs::traverse!(bvh, node, state, node_hits(node, &traverse_ray, &nf), {
            let base = state.primitive_group.x;
            let bits = group(state.primitive_id, base, state.primitive_group.y);
            state.primitive_group.y = 0;
            // Eight slots at a time, from the highest slot to test down,
            // and within each from the highest: the order in which obvhs
            // hands them one by one, so that of equal distances the same
            // one wins. Each test of eight starts seven below the highest
            // slot left (not below the node's first), so the leaves a ray
            // enters, which lie close together, mostly take one test.
            let mut left = bits;
            while left != 0 {
                let top = 31 - left.leading_zeros();
                let start = top.saturating_sub(7);
                let m = (left >> start) & 0xff;
                left &= (1 << start) - 1;
                let first = base + start;
                // SAFETY: `first` ≤ the highest slot tested, so `first` + 8
                // lies within the padding.
                let (t, ok) = unsafe { triangles8(lanes, first as usize, o8, d8, traverse_ray.tmax) };
                let mut found = ok & m;
                if found != 0 {
                    let mut ts = [0.0f32; 8];
                    // SAFETY: eight floats into eight floats.
                    unsafe { _mm256_storeu_ps(ts.as_mut_ptr(), t) };
                    while found != 0 {
                        let b = 31 - found.leading_zeros();
                        found &= !(1 << b);
                        if ts[b as usize] < traverse_ray.tmax {
                            hit.primitive_id = first + b;
                            hit.t = ts[b as usize];
                            traverse_ray.tmax = hit.t;
                        }
                    }
                }
            }
        });
        hit.t < ray.tmax
    }

    /// [`super::misses_triangles`] on a CPU with AVX2.
    ///
    /// # Safety
    /// As [`closest_lanes`].
    #[target_feature(enable = "avx2,bmi1,lzcnt,popcnt")]
    pub(super) unsafe fn misses_lanes(
        bvh: &CwBvh,
        lanes: &TriangleLanes,
        o: glam::Vec3,
        d: glam::Vec3,
        ray: Ray,
    ) -> bool {
        let (o8, d8) = (splat(o), splat(d));
        let mut state = bvh.new_traversal(ray.direction);
        let nf = NearFar::new(ray.direction, state.oct_inv4);
        let mut node;
        let mut miss = true;
        'outer: {
            obvhs::traverse!(bvh, node, state, node_hits(node, &ray, &nf), {
                let base = state.primitive_group.x;
                let bits = group(state.primitive_id, base, state.primitive_group.y);
                state.primitive_group.y = 0;
                // Eight slots at a time from the lowest slot left, as in
                // `closest_lanes` (any hit will do).
                let mut left = bits;
                while left != 0 {
                    let start = left.trailing_zeros();
                    let m = (left >> start) & 0xff;
                    left &= !(0xff << start);
                    // SAFETY: `base + start` is a slot tested, so eight from
                    // it lie within the padding.
                    if unsafe { triangles8(lanes, (base + start) as usize, o8, d8, ray.tmax) }.1 & m != 0 {
                        miss = false;
                        break 'outer;
                    }
                }
            });
        }
        miss
    }

    /// The AVX2 node test gives obvhs's hit mask on every node for random
    /// rays, axis-parallel ones included.
    #[cfg(test)]
    pub(crate) fn node_hits_agree(bvh: &CwBvh, ray: &Ray) -> bool {
        let state = bvh.new_traversal(ray.direction);
        bvh.nodes.iter().all(|n| {
            // SAFETY: called only where the CPU has AVX2.
            let ours = unsafe { node_hits(n, ray, &NearFar::new(ray.direction, state.oct_inv4)) };
            ours == n.intersect_ray(ray, state.oct_inv4)
        })
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
pub(crate) use x86::node_hits_agree;
