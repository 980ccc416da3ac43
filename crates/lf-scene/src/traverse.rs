//! Closest-hit and any-hit traversal of the scene's CWBVH, with the node
//! test done on all eight children at once where the CPU has AVX2.
//!
//! obvhs tests a node's children four at a time with SSE, in two halves,
//! and gathers the hit children's bits in a loop with a branch per child.
//! Here, on x86-64 CPUs with AVX2 (checked once per call, by the standard
//! library's cached feature test), the whole traversal loop is compiled for
//! AVX2: the eight children's quantised bounds are widened in one
//! instruction per plane, tested in one pass, and their bits shifted into
//! the hit mask without a branch. The arithmetic is obvhs's, operation for
//! operation (no fused multiply-adds, the same operand order in every
//! minimum and maximum), so the hit masks, the order of traversal and the
//! hits are bit for bit those of obvhs's own traversal, which runs on every
//! other CPU.

use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray, RayHit};

/// The closest hit along `ray` among the primitives for which `test`
/// (given the ray, whose `tmax` shrinks to each hit, and the primitive's
/// slot) returns a distance below `tmax`; into `hit`. Whether any was hit.
#[inline(always)]
pub(crate) fn closest<F: FnMut(&Ray, usize) -> f32>(bvh: &CwBvh, ray: Ray, hit: &mut RayHit, test: F) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, the only feature the function enables.
        return unsafe { x86::closest(bvh, ray, hit, test) };
    }
    bvh.ray_traverse(ray, hit, test)
}

/// Whether `test` finds no primitive closer than `ray.tmax` (traversal
/// stops at the first it finds).
#[inline(always)]
pub(crate) fn misses<F: FnMut(&Ray, usize) -> f32>(bvh: &CwBvh, ray: Ray, test: F) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: as in `closest`.
        return unsafe { x86::misses(bvh, ray, test) };
    }
    bvh.ray_traverse_miss(ray, test)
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
    #[target_feature(enable = "avx2")]
    #[inline]
    fn widen(b: &[u8; 8]) -> __m256 {
        let v = _mm_cvtsi64_si128(i64::from_le_bytes(*b));
        _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(v))
    }

    /// The hit mask of `node`'s children for `ray`: what obvhs's
    /// `CwBvhNode::intersect_ray` returns.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn node_hits(node: &CwBvhNode, ray: &Ray, oct_inv4: u32) -> u32 {
        let inv = node.compute_extent() * ray.inv_direction;
        let org = (glam::Vec3A::from(node.p) - ray.origin) * ray.inv_direction;
        let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
        let axis = |lo: &[u8; 8], hi: &[u8; 8], negative: bool, inv: f32, org: f32| {
            let (lo, hi) = (widen(lo), widen(hi));
            let (near, far) = if negative { (hi, lo) } else { (lo, hi) };
            let (inv, org) = (_mm256_set1_ps(inv), _mm256_set1_ps(org));
            (
                _mm256_add_ps(_mm256_mul_ps(near, inv), org),
                _mm256_add_ps(_mm256_mul_ps(far, inv), org),
            )
        };
        let d = ray.direction;
        let (tmin_x, tmax_x) = axis(&node.child_min_x, &node.child_max_x, d.x < 0.0, inv.x, org.x);
        let (tmin_y, tmax_y) = axis(&node.child_min_y, &node.child_max_y, d.y < 0.0, inv.y, org.y);
        let (tmin_z, tmax_z) = axis(&node.child_min_z, &node.child_max_z, d.z < 0.0, inv.z, org.z);
        let tmin = _mm256_max_ps(tmin_x, _mm256_max_ps(tmin_y, tmin_z));
        let tmax = _mm256_min_ps(tmax_x, _mm256_min_ps(tmax_y, tmax_z));
        let tmin = _mm256_max_ps(tmin, _mm256_set1_ps(EPSILON));
        let tmax = _mm256_min_ps(tmax, _mm256_set1_ps(ray.tmax));
        let hit = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LE_OQ>(tmin, tmax));
        // Each hit child contributes its bits shifted by its index.
        let bytes = |x: u64| _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(x as i64));
        let bits = _mm256_and_si256(_mm256_sllv_epi32(bytes(child_bits8), bytes(bit_index8)), hit);
        let x = _mm_or_si128(_mm256_castsi256_si128(bits), _mm256_extracti128_si256::<1>(bits));
        let x = _mm_or_si128(x, _mm_shuffle_epi32::<0b01_00_11_10>(x));
        let x = _mm_or_si128(x, _mm_shuffle_epi32::<0b10_11_00_01>(x));
        _mm_cvtsi128_si32(x) as u32
    }

    /// [`super::closest`] on a CPU with AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) fn closest<F: FnMut(&Ray, usize) -> f32>(bvh: &CwBvh, ray: Ray, hit: &mut RayHit, mut test: F) -> bool {
        let mut traverse_ray = ray;
        let mut state = bvh.new_traversal(ray.direction);
        let mut node;
        obvhs::traverse!(bvh, node, state, node_hits(node, &traverse_ray, state.oct_inv4), {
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
    #[target_feature(enable = "avx2")]
    pub(super) fn misses<F: FnMut(&Ray, usize) -> f32>(bvh: &CwBvh, ray: Ray, mut test: F) -> bool {
        let mut state = bvh.new_traversal(ray.direction);
        let mut node;
        let mut miss = true;
        'outer: {
            obvhs::traverse!(bvh, node, state, node_hits(node, &ray, state.oct_inv4), {
                if test(&ray, state.primitive_id as usize) < ray.tmax {
                    miss = false;
                    break 'outer;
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
            let ours = unsafe { node_hits(n, ray, state.oct_inv4) };
            ours == n.intersect_ray(ray, state.oct_inv4)
        })
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
pub(crate) use x86::node_hits_agree;
