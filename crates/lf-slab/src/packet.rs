//! Depth-corrected reconstruction with a geometry proxy, eight rays at a
//! time: the usual cases of [`crate::blend_radiance_many`] (neighbouring
//! pixels of a row that one or two slabs weigh, whose rays meet the proxy
//! or leave the scene) with their arithmetic done on eight rays at once,
//! in the lanes of AVX2 registers.
//!
//! The lanes run the scalar code's operations in its order (no fused
//! multiply-adds, the same operands to each addition, the same clamps), so
//! each ray's answer is bit for bit the one [`crate::blend_radiance`] gives
//! it. In the lanes: which of the box's slabs weigh each ray, with their
//! weights and grid coordinates; the proxy point P in the slab's frame;
//! the st samples around each ray and their weights; the uv of each
//! sample's line through P (or, for a ray that meets nothing, parallel to
//! it). The samples are then read and blended lane by lane, the rays whose
//! st sample at a corner lies in one st image together, each block in SSE
//! registers (three channels and the weight at once) straight from the
//! slab's radiance where the scalar code needs no depth test for it: a uv
//! block flat on the ray's own surface and plane (the usual case inside a
//! face) by its bilinear weights, a block whose samples are each kept (on
//! the ray's surface and plane; seeing nothing, for a ray that meets
//! nothing) or dropped (on a surface that does not agree) sample by sample;
//! any other block by the scalar code's tests (`AgreeingBlock`,
//! `miss_block`). Neighbouring rays mostly read the same block: how a block
//! joins the blend, and its radiance, are kept from one ray to the next
//! that reads it for the same surface. A ray two slabs weigh is
//! reconstructed in both and blended as the scalar code blends slabs. A
//! ray the packet cannot answer (three slabs weigh it, or others than the
//! packet's two; its surface is unknown; P lies in the st plane; no sample
//! agrees with its surface) is answered by the scalar code, as are all
//! rays on CPUs without AVX2 (checked once per row, by the standard
//! library's cached feature test).

use lf_core::{FieldSample, Filter, Ray};

use crate::proxy::RaySurface;
use crate::slab::{blend_with, SlabSamples};

/// Rays to a packet.
const LANES: usize = 8;

/// How many rays the packets answered, of those that meet the proxy and
/// of those that meet nothing in it, and how many of them had a block
/// weighed by the scalar code's tests and how many two slabs blend: the
/// rest went to the scalar code.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Answered {
    pub(crate) hits: usize,
    pub(crate) misses: usize,
    pub(crate) tested: usize,
    pub(crate) pairs: usize,
}

/// [`crate::blend_radiance_many`] for depth correction with a proxy, once
/// every ray's proxy hit (`hits`) is known.
pub(crate) fn depth_corrected_rows<S: SlabSamples>(
    slabs: &[S],
    rays: &[Ray],
    hits: &[Option<RaySurface>],
    out: &mut [Option<FieldSample>],
) -> Answered {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, the only feature the function enables.
        return unsafe { x86::rows(slabs, rays, hits, out) };
    }
    scalar(slabs, rays, hits, out);
    Answered::default()
}

/// The scalar code for each of `rays`.
#[inline]
fn scalar<S: SlabSamples>(slabs: &[S], rays: &[Ray], hits: &[Option<RaySurface>], out: &mut [Option<FieldSample>]) {
    for ((r, h), o) in rays.iter().zip(hits).zip(out) {
        *o = blend_with(slabs, r, Filter::DepthCorrected, Some(*h));
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use glam::{Vec2, Vec3};
    use lf_core::{FieldSample, Filter, Ray, Rgb};

    use super::{Answered, LANES};
    use crate::geometry::{SlabKind, BLEND_SLOPE};
    use crate::proxy::{RaySurface, SeenSurface};
    use crate::slab::{blend_with, gather_block, miss_block, normal_local, AgreeingBlock, Local, SlabSamples};

    type Lanes = [f32; LANES];

    #[target_feature(enable = "avx2")]
    #[inline]
    fn load(a: &Lanes) -> __m256 {
        // SAFETY: eight floats, read unaligned.
        unsafe { _mm256_loadu_ps(a.as_ptr()) }
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn store(v: __m256) -> Lanes {
        let mut a = [0.0; LANES];
        // SAFETY: eight floats, written unaligned.
        unsafe { _mm256_storeu_ps(a.as_mut_ptr(), v) };
        a
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn store_i(v: __m256i) -> [u32; LANES] {
        let mut a = [0u32; LANES];
        // SAFETY: eight 32-bit integers, written unaligned.
        unsafe { _mm256_storeu_si256(a.as_mut_ptr().cast(), v) };
        a
    }

    /// The mask of the lanes in `bits` (bit k for lane k).
    #[target_feature(enable = "avx2")]
    #[inline]
    fn lanes_of(bits: u32) -> __m256 {
        let bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
        let on = _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(bits as i32), bit), bit);
        _mm256_castsi256_ps(on)
    }

    /// `f32::clamp(x, lo, hi)`, NaN kept, −0 kept.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn clamp(x: __m256, lo: f32, hi: f32) -> __m256 {
        let (lo, hi) = (_mm256_set1_ps(lo), _mm256_set1_ps(hi));
        let x = _mm256_blendv_ps(x, lo, _mm256_cmp_ps::<_CMP_LT_OQ>(x, lo));
        _mm256_blendv_ps(x, hi, _mm256_cmp_ps::<_CMP_GT_OQ>(x, hi))
    }

    /// `lerp_index` in every lane: base index and fraction at `x` over `n`
    /// samples (`n` ≥ 2; the caller drops lanes where `x` is NaN).
    #[target_feature(enable = "avx2")]
    #[inline]
    fn lerp(x: __m256, n: u32) -> (__m256i, __m256) {
        let x = clamp(x, 0.0, (n - 1) as f32);
        let i = _mm256_min_epi32(_mm256_cvttps_epi32(x), _mm256_set1_epi32(n as i32 - 2));
        (i, _mm256_sub_ps(x, _mm256_cvtepi32_ps(i)))
    }

    /// The scalar dot product `(a.x·b.x + a.y·b.y) + a.z·b.z` of lanes `a`
    /// with the constant `b`.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn dot(a: [__m256; 3], b: Vec3) -> __m256 {
        let (mul, add) = (_mm256_mul_ps, _mm256_add_ps);
        add(
            add(mul(a[0], _mm256_set1_ps(b.x)), mul(a[1], _mm256_set1_ps(b.y))),
            mul(a[2], _mm256_set1_ps(b.z)),
        )
    }

    /// The four samples' radiance of the uv block whose first sample
    /// heads `rgb` (the slab's samples from there on, in
    /// [`crate::SlabGeometry::index`] order, at least `nx + 3` of them, `nx`
    /// the uv images' width), in the order of [`SlabSamples::rgb_block`],
    /// each in the first three lanes of a register (the fourth holds the
    /// next sample's red).
    #[target_feature(enable = "avx2")]
    #[inline]
    fn block_lanes(rgb: &[[f32; 3]], nx: usize) -> [__m128; 4] {
        assert!(rgb.len() >= nx + 3);
        let p = rgb.as_ptr().cast::<f32>();
        // SAFETY: the loads read floats 3q to 3q + 3 for q in {0, 1, nx,
        // nx + 1}, all below 3(nx + 3), the floats `rgb` holds at least.
        unsafe {
            [
                _mm_loadu_ps(p),
                _mm_loadu_ps(p.add(3)),
                _mm_loadu_ps(p.add(3 * nx)),
                _mm_loadu_ps(p.add(3 * nx + 3)),
            ]
        }
    }

    /// The lanes of four registers, lane by lane: element q of entry k is
    /// lane k of `v[q]`.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn transpose(v: [__m256; 4]) -> [[f32; 4]; LANES] {
        let (lo01, hi01) = (_mm256_unpacklo_ps(v[0], v[1]), _mm256_unpackhi_ps(v[0], v[1]));
        let (lo23, hi23) = (_mm256_unpacklo_ps(v[2], v[3]), _mm256_unpackhi_ps(v[2], v[3]));
        // Lanes (0, 4), (1, 5), (2, 6), (3, 7) of the four.
        let r = [
            _mm256_shuffle_ps::<0x44>(lo01, lo23),
            _mm256_shuffle_ps::<0xee>(lo01, lo23),
            _mm256_shuffle_ps::<0x44>(hi01, hi23),
            _mm256_shuffle_ps::<0xee>(hi01, hi23),
        ];
        let mut out = [[0.0; 4]; LANES];
        for (k, r) in r.into_iter().enumerate() {
            // SAFETY: four floats each, written unaligned.
            unsafe {
                _mm_storeu_ps(out[k].as_mut_ptr(), _mm256_castps256_ps128(r));
                _mm_storeu_ps(out[k + 4].as_mut_ptr(), _mm256_extractf128_ps::<1>(r));
            }
        }
        out
    }

    /// `sum` (radiance and weight) plus a flat block at st weight `w` and
    /// bilinear weights `wq`: `w·(wq₀·L₀ + wq₁·L₁ + wq₂·L₂ + wq₃·L₃)` and
    /// `w`, in the scalar code's order.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn add_flat(sum: &mut [f32; 4], w: f32, wq: [f32; 4], rgb: [__m128; 4]) {
        let (mul, add, splat) = (_mm_mul_ps, _mm_add_ps, _mm_set1_ps);
        let b = add(
            add(
                add(mul(splat(wq[0]), rgb[0]), mul(splat(wq[1]), rgb[1])),
                mul(splat(wq[2]), rgb[2]),
            ),
            mul(splat(wq[3]), rgb[3]),
        );
        let b = _mm_blend_ps::<0b1000>(b, splat(1.0));
        // SAFETY: four floats, read and written unaligned.
        unsafe {
            let s = _mm_loadu_ps(sum.as_ptr());
            _mm_storeu_ps(sum.as_mut_ptr(), add(s, mul(splat(w), b)));
        }
    }

    /// What a ray meets in the proxy, as its blocks are matched against
    /// it: the packed surface and plane a sample must see to lie on the
    /// ray's surface and plane (for a ray that meets nothing, plane 0 and
    /// any surface: `surface_mask` 0).
    #[derive(Clone, Copy, PartialEq, Eq)]
    struct Wanted {
        surface: u32,
        plane: u32,
        surface_mask: u32,
    }

    impl Wanted {
        /// What a ray that meets `hit` (`None`: nothing) wants.
        fn of(hit: Option<RaySurface>) -> Wanted {
            match hit {
                Some(h) => Wanted {
                    surface: h.surface,
                    plane: h.plane,
                    surface_mask: !0,
                },
                None => Wanted {
                    surface: 0,
                    plane: 0,
                    surface_mask: 0,
                },
            }
        }

        /// Whether `x` sees the ray's surface and plane (for a ray that
        /// meets nothing: plane 0).
        #[inline(always)]
        fn seen_by(self, x: SeenSurface) -> bool {
            (x.surface() ^ self.surface) & self.surface_mask == 0 && x.plane() == self.plane
        }
    }

    /// Which samples of a uv block (`b`, inside its st image) the scalar
    /// code keeps for a ray that meets `want`'s surface without a test of
    /// its own, as bits (bit q for sample q): `None` where some sample
    /// needs one. For a ray that meets a surface, a sample on that surface
    /// and its (known) plane is kept, one on a surface that does not agree
    /// with it dropped; for a ray that meets nothing, a sample that sees
    /// nothing is kept, one that sees some surface dropped (one of
    /// infinite depth on a known surface leaves the ray to the scalar
    /// code).
    #[inline(always)]
    fn kept(b: [SeenSurface; 4], want: Wanted) -> Option<u32> {
        let (mut keep, mut test) = (0, 0);
        for (q, x) in b.into_iter().enumerate() {
            let (on, tested) = if want.surface_mask != 0 {
                let on = want.plane != 0 && x.surface() == want.surface && x.plane() == want.plane;
                (on, !on && crate::surfaces_agree(want.surface, x.surface()))
            } else {
                let nothing = x.depth().is_infinite();
                (nothing && x.surface() == 0, nothing && x.surface() != 0)
            };
            keep |= (on as u32) << q;
            test |= (tested as u32) << q;
        }
        (test == 0).then_some(keep)
    }

    /// The mask of the lanes in `bits` (bit q for lane q) of an SSE
    /// register.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn lanes4(bits: u32) -> __m128 {
        let bit = _mm_setr_epi32(1, 2, 4, 8);
        _mm_castsi128_ps(_mm_cmpeq_epi32(_mm_and_si128(_mm_set1_epi32(bits as i32), bit), bit))
    }

    /// One lane of `v` in all four (`LANE` its index, four times over in
    /// the shuffle's two-bit fields: 0x00, 0x55, 0xaa, 0xff).
    #[target_feature(enable = "avx2")]
    #[inline]
    fn every<const LANE: i32>(v: __m128) -> __m128 {
        _mm_shuffle_ps::<LANE>(v, v)
    }

    /// `sum` plus the samples `keep` (bits) of a block, one by one, in
    /// order, each at weight `w·wq_q`, times [`crate::EDGE_WEIGHT`] for
    /// those on an edge (`edges`, bits; none of weight 0), as the scalar
    /// code adds the samples of a block that is not flat but whose samples
    /// it keeps or drops without a test: the weights of the four in one
    /// register, each sample's sum kept or not by a mask.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn add_samples(sum: &mut [f32; 4], w: f32, wq: [f32; 4], edges: u32, keep: u32, rgb: [__m128; 4]) {
        let (mul, add, splat) = (_mm_mul_ps, _mm_add_ps, _mm_set1_ps);
        // SAFETY: four floats, read unaligned.
        let wq = mul(splat(w), unsafe { _mm_loadu_ps(wq.as_ptr()) });
        let on = _mm_and_ps(lanes4(keep), _mm_cmp_ps::<_CMP_NEQ_UQ>(wq, _mm_setzero_ps()));
        let wq = mul(wq, _mm_blendv_ps(splat(1.0), splat(crate::EDGE_WEIGHT), lanes4(edges)));
        // Sample q's radiance and weight at its weight (lane q of `wq`,
        // in every lane), added to `s` where lane q of `on` is set.
        let add_if = |s: __m128, wq: __m128, on: __m128, rgb: __m128| {
            _mm_blendv_ps(s, add(s, mul(wq, _mm_blend_ps::<0b1000>(rgb, splat(1.0)))), on)
        };
        // SAFETY: four floats, read unaligned.
        let mut s = unsafe { _mm_loadu_ps(sum.as_ptr()) };
        s = add_if(s, every::<0x00>(wq), every::<0x00>(on), rgb[0]);
        s = add_if(s, every::<0x55>(wq), every::<0x55>(on), rgb[1]);
        s = add_if(s, every::<0xaa>(wq), every::<0xaa>(on), rgb[2]);
        s = add_if(s, every::<0xff>(wq), every::<0xff>(on), rgb[3]);
        // SAFETY: four floats, written unaligned.
        unsafe { _mm_storeu_ps(sum.as_mut_ptr(), s) };
    }

    /// [`super::depth_corrected_rows`] on a CPU with AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) fn rows<S: SlabSamples>(
        slabs: &[S],
        rays: &[Ray],
        hits: &[Option<RaySurface>],
        out: &mut [Option<FieldSample>],
    ) -> Answered {
        let mut counts = Answered::default();
        let whole = rays.len() - rays.len() % LANES;
        for at in (0..whole).step_by(LANES) {
            let r: &[Ray; LANES] = rays[at..at + LANES].try_into().expect("a packet");
            let h: &[Option<RaySurface>; LANES] = hits[at..at + LANES].try_into().expect("a packet");
            let o = &mut out[at..at + LANES];
            let answered = packet(slabs, r, h, o, &mut counts);
            for lane in 0..LANES {
                if answered & (1 << lane) == 0 {
                    o[lane] = blend_with(slabs, &r[lane], Filter::DepthCorrected, Some(h[lane]));
                }
            }
        }
        super::scalar(slabs, &rays[whole..], &hits[whole..], &mut out[whole..]);
        counts
    }

    /// The rays of one packet that take the usual case, answered into
    /// `out`: the bit mask of those answered (the others are left to the
    /// scalar code). A ray takes it where one slab alone weighs it, or two
    /// (the packet's slabs: the one most of its rays share, and the one
    /// most of those two slabs weigh share with it), and, in each, it
    /// either meets a known surface of the proxy, away from the st plane,
    /// that some sample agrees with, or meets nothing in the proxy and some
    /// sample sees nothing either (`slab_lanes`). `counts` gains the rays
    /// answered.
    #[target_feature(enable = "avx2")]
    fn packet<S: SlabSamples>(
        slabs: &[S],
        rays: &[Ray; LANES],
        hits: &[Option<RaySurface>; LANES],
        out: &mut [Option<FieldSample>],
        counts: &mut Answered,
    ) -> u32 {
        let (mul, add, sub, div) = (_mm256_mul_ps, _mm256_add_ps, _mm256_sub_ps, _mm256_div_ps);
        let splat = _mm256_set1_ps;
        let (zero, one) = (_mm256_setzero_ps(), splat(1.0));
        let neg = |x: __m256| _mm256_xor_ps(x, splat(-0.0));
        let abs = |x: __m256| _mm256_andnot_ps(splat(-0.0), x);
        let ordered = |x: __m256| _mm256_cmp_ps::<_CMP_ORD_Q>(x, x);
        let coord = |f: &dyn Fn(&Ray) -> f32| load(&std::array::from_fn(|lane| f(&rays[lane])));
        let origin = [coord(&|r| r.origin.x), coord(&|r| r.origin.y), coord(&|r| r.origin.z)];
        let dir = [coord(&|r| r.dir.x), coord(&|r| r.dir.y), coord(&|r| r.dir.z)];
        let (mut hit, mut miss) = (0u32, 0u32);
        for (lane, h) in hits.iter().enumerate() {
            match h {
                Some(h) if h.surface != 0 => hit |= 1 << lane,
                Some(_) => {}
                None => miss |= 1 << lane,
            }
        }
        let all = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
        let finite = (0..3).fold(all, |m, c| {
            _mm256_and_ps(m, _mm256_and_ps(ordered(origin[c]), ordered(dir[c])))
        });

        // Which slabs weigh each ray, with their weights and grid
        // coordinates (the slab loop of the scalar code, all six slabs of a
        // box in the lanes).
        const MAX_SLABS: usize = 6;
        if slabs.len() > MAX_SLABS {
            return 0;
        }
        let mut weighed = [0u32; MAX_SLABS];
        let mut at_slab = [(zero, zero, zero); MAX_SLABS];
        for (k, slab) in slabs.iter().enumerate() {
            let g = slab.geometry();
            let SlabKind::Box(id) = g.kind else { return 0 };
            // `SlabGeometry::weight`.
            let a = id.axis as usize;
            let da = mul(neg(dir[a]), splat(if id.positive { 1.0 } else { -1.0 }));
            if _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(da, zero)) == 0 {
                // The slab faces away from every ray (rays with NaN
                // coordinates are left to the scalar code below).
                continue;
            }
            let other = _mm256_max_ps(abs(dir[(a + 1) % 3]), abs(dir[(a + 2) % 3]));
            let (lo, hi) = (1.0 / BLEND_SLOPE, BLEND_SLOPE);
            let x = clamp(div(sub(div(da, other), splat(lo)), splat(hi - lo)), 0.0, 1.0);
            let w = mul(mul(x, x), sub(splat(3.0), mul(splat(2.0), x)));
            let w = _mm256_blendv_ps(w, one, _mm256_cmp_ps::<_CMP_EQ_OQ>(other, zero));
            let w = _mm256_blendv_ps(w, zero, _mm256_cmp_ps::<_CMP_LE_OQ>(da, zero));
            let mut ok = _mm256_cmp_ps::<_CMP_NLE_UQ>(w, zero);
            // `SlabGeometry::coords`, and the bounds of the grid, where the
            // slab weighs some ray.
            let dn = dot(dir, g.normal);
            ok = _mm256_and_ps(ok, _mm256_cmp_ps::<_CMP_NGE_UQ>(dn, zero));
            if _mm256_movemask_ps(ok) == 0 {
                continue;
            }
            let rel = [
                sub(origin[0], splat(g.center.x)),
                sub(origin[1], splat(g.center.y)),
                sub(origin[2], splat(g.center.z)),
            ];
            let on = dot(rel, g.normal);
            let t_st = div(sub(splat(g.st_distance), on), dn);
            let t_uv = div(neg(on), dn);
            let p_st: [__m256; 3] = std::array::from_fn(|c| add(rel[c], mul(dir[c], t_st)));
            let p_uv: [__m256; 3] = std::array::from_fn(|c| add(rel[c], mul(dir[c], t_uv)));
            let grid = |p: [__m256; 3], e: Vec3, half: f32, res: u32| {
                sub(
                    mul(
                        mul(add(div(dot(p, e), splat(half)), one), splat(0.5)),
                        splat(res as f32),
                    ),
                    splat(0.5),
                )
            };
            let (m, n) = (g.m, g.n);
            let s = grid(p_st, g.e1, g.st_half.x, m.x);
            let t = grid(p_st, g.e2, g.st_half.y, m.y);
            let u = grid(p_uv, g.e1, g.uv_half.x, n.x);
            let v = grid(p_uv, g.e2, g.uv_half.y, n.y);
            // `SlabSamples::contains`.
            for (x, res) in [(s, m.x), (t, m.y), (u, n.x), (v, n.y)] {
                let inside = _mm256_and_ps(
                    _mm256_cmp_ps::<_CMP_GE_OQ>(x, splat(-0.5)),
                    _mm256_cmp_ps::<_CMP_LE_OQ>(x, splat(res as f32 - 0.5)),
                );
                ok = _mm256_and_ps(ok, inside);
            }
            weighed[k] = _mm256_movemask_ps(ok) as u32;
            at_slab[k] = (w, s, t);
        }
        // Rays that one or two slabs weigh; the slab most of them share
        // (A), and of those two slabs weigh with A, the other slab most of
        // them share (B).
        let (mut once, mut twice, mut thrice) = (0u32, 0u32, 0u32);
        for &b in &weighed[..slabs.len()] {
            thrice |= twice & b;
            twice |= once & b;
            once |= b;
        }
        let fit = (hit | miss) & _mm256_movemask_ps(finite) as u32;
        let (alone, pair) = (once & !twice & fit, twice & !thrice & fit);
        let most = |lanes: u32, not: usize| {
            (0..slabs.len())
                .filter(|&k| k != not)
                .max_by_key(|&k| (weighed[k] & lanes).count_ones())
        };
        let Some(a) = most(alone | pair, usize::MAX) else {
            return 0;
        };
        let b = most(pair & weighed[a], a).unwrap_or(a);
        let in_b = if b == a { 0 } else { pair & weighed[a] & weighed[b] };
        let in_a = weighed[a] & alone | in_b;
        if in_a == 0 {
            return 0;
        }
        let ray_lanes = RayLanes {
            rays,
            hits,
            origin,
            dir,
            hit,
        };
        let (agree_a, mut live, tested) = slab_lanes(&slabs[a], &ray_lanes, at_slab[a], in_a);
        let (agree_b, live_b, tested_b) = if in_b == 0 {
            ([[0.0; 4]; LANES], 0, 0)
        } else {
            slab_lanes(&slabs[b], &ray_lanes, at_slab[b], in_b & live)
        };
        live &= !in_b | live_b;
        let tested = tested | tested_b;

        // Each answered ray's radiance, through the slab blend's arithmetic:
        // sum w·L and w over its slabs in their order, from 0, then divide.
        let (w_a, w_b) = (store(at_slab[a].0), store(at_slab[b].0));
        for lane in 0..LANES {
            if live & (1 << lane) == 0 {
                continue;
            }
            let [red, green, blue, w] = agree_a[lane];
            let l_a = Rgb::new(red, green, blue) / w;
            let (sum, wsum) = if in_b & (1 << lane) == 0 {
                (Rgb::ZERO + w_a[lane] * l_a, 0.0 + w_a[lane])
            } else {
                let [red, green, blue, w] = agree_b[lane];
                let l_b = Rgb::new(red, green, blue) / w;
                let (first, second) = if a < b {
                    ((w_a[lane], l_a), (w_b[lane], l_b))
                } else {
                    ((w_b[lane], l_b), (w_a[lane], l_a))
                };
                (
                    Rgb::ZERO + first.0 * first.1 + second.0 * second.1,
                    0.0 + first.0 + second.0,
                )
            };
            out[lane] = Some(FieldSample {
                radiance: sum / wsum,
                depth: hits[lane].map_or(f32::INFINITY, |h| h.t),
            });
        }
        counts.hits += (live & hit).count_ones() as usize;
        counts.misses += (live & miss).count_ones() as usize;
        counts.tested += (live & tested).count_ones() as usize;
        counts.pairs += (live & in_b).count_ones() as usize;
        live
    }

    /// A packet's rays, with their origins and directions in lanes and the
    /// mask of those that meet a known surface of the proxy.
    struct RayLanes<'a> {
        rays: &'a [Ray; LANES],
        hits: &'a [Option<RaySurface>; LANES],
        origin: [__m256; 3],
        dir: [__m256; 3],
        hit: u32,
    }

    /// Depth correction in one slab for the rays `live` of a packet, whose
    /// weights and grid coordinates in it are `(w, s, t)`: each ray's
    /// blend (radiance sums and weight, before the division), the mask of
    /// the rays answered (those not answered are left to the scalar code:
    /// P in the st plane, NaN, no sample that agrees with the ray's
    /// surface or sees nothing with it, a sample that sees nothing but
    /// carries a surface), and of those with a block weighed sample by
    /// sample.
    #[target_feature(enable = "avx2")]
    fn slab_lanes<S: SlabSamples>(
        slab: &S,
        rays: &RayLanes,
        (_, s, t): (__m256, __m256, __m256),
        mut live: u32,
    ) -> ([[f32; 4]; LANES], u32, u32) {
        let (mul, add, sub, div) = (_mm256_mul_ps, _mm256_add_ps, _mm256_sub_ps, _mm256_div_ps);
        let splat = _mm256_set1_ps;
        let (zero, one) = (_mm256_setzero_ps(), splat(1.0));
        let neg = |x: __m256| _mm256_xor_ps(x, splat(-0.0));
        let abs = |x: __m256| _mm256_andnot_ps(splat(-0.0), x);
        let ordered = |x: __m256| _mm256_cmp_ps::<_CMP_ORD_Q>(x, x);
        let RayLanes {
            rays,
            hits,
            origin,
            dir,
            hit,
        } = *rays;
        let (Some(px), true) = (slab.proxied(), slab.has_depth()) else {
            return ([[0.0; 4]; LANES], 0, 0);
        };
        let g = slab.geometry();
        if g.m.x < 2 || g.m.y < 2 || g.n.x < 2 || g.n.y < 2 {
            return ([[0.0; 4]; LANES], 0, 0);
        }

        // The slab's frame, as `Local` holds it, and the rays in it.
        let (m, n) = (g.m.as_vec2(), g.n.as_vec2());
        let d = g.st_distance;
        let st_scale = 2.0 * g.st_half / m;
        let st_offset = (Vec2::ONE / m - 1.0) * g.st_half;
        let uv_offset = (Vec2::ONE / n - 1.0) * g.uv_half;
        let inv_uv_scale = n / (2.0 * g.uv_half);
        let rel = [
            sub(origin[0], splat(g.center.x)),
            sub(origin[1], splat(g.center.y)),
            sub(origin[2], splat(g.center.z)),
        ];
        let o = [dot(rel, g.e1), dot(rel, g.e2), dot(rel, g.normal)];
        let dl = [dot(dir, g.e1), dot(dir, g.e2), dot(dir, g.normal)];
        let hit_t: Lanes = std::array::from_fn(|lane| hits[lane].map_or(0.0, |h| h.t));
        let is_hit = lanes_of(hit);
        // P, for rays that meet the proxy: the lines through it from st
        // position x meet the uv plane at x + (P.xy − x)·scale.
        let th = load(&hit_t);
        let p: [__m256; 3] = std::array::from_fn(|c| add(o[c], mul(dl[c], th)));
        let den = sub(splat(d), p[2]);
        let scale = div(splat(d), den);
        let mut keep = _mm256_or_ps(
            _mm256_andnot_ps(is_hit, _mm256_cmp_ps::<_CMP_NLT_UQ>(abs(dl[2]), splat(1e-12))),
            _mm256_and_ps(is_hit, _mm256_cmp_ps::<_CMP_NLT_UQ>(abs(den), splat(1e-9))),
        );
        // For rays that meet nothing, the lines parallel to the ray: from
        // st position x, x + dir.xy·(−D / dir.z).
        let along = mul(neg(splat(d)), div(one, dot(dir, g.normal)));
        // The st samples around each ray.
        keep = _mm256_and_ps(keep, _mm256_and_ps(ordered(s), ordered(t)));
        let (i0, fs) = lerp(s, g.m.x);
        let (j0, ft) = lerp(t, g.m.y);
        let (gs, gt) = (sub(one, fs), sub(one, ft));
        let corners = [
            (0, 0, mul(gs, gt)),
            (1, 0, mul(fs, gt)),
            (0, 1, mul(gs, ft)),
            (1, 1, mul(fs, ft)),
        ];
        // The uv of each sample's line, for all four samples before any
        // is read (lanes with NaN there go to the scalar code).
        let mut through = [(_mm256_setzero_si256(), _mm256_setzero_si256(), one, one, one, one); 4];
        for (c, &(di, dj, _)) in corners.iter().enumerate() {
            let i = _mm256_add_epi32(i0, _mm256_set1_epi32(di));
            let j = _mm256_add_epi32(j0, _mm256_set1_epi32(dj));
            let st_x = add(mul(_mm256_cvtepi32_ps(i), splat(st_scale.x)), splat(st_offset.x));
            let st_y = add(mul(_mm256_cvtepi32_ps(j), splat(st_scale.y)), splat(st_offset.y));
            let x = _mm256_blendv_ps(
                add(st_x, mul(dl[0], along)),
                add(st_x, mul(sub(p[0], st_x), scale)),
                is_hit,
            );
            let y = _mm256_blendv_ps(
                add(st_y, mul(dl[1], along)),
                add(st_y, mul(sub(p[1], st_y), scale)),
                is_hit,
            );
            let u = mul(sub(x, splat(uv_offset.x)), splat(inv_uv_scale.x));
            let v = mul(sub(y, splat(uv_offset.y)), splat(inv_uv_scale.y));
            keep = _mm256_and_ps(keep, _mm256_and_ps(ordered(u), ordered(v)));
            let (k0, fu) = lerp(u, g.n.x);
            let (l0, fv) = lerp(v, g.n.y);
            through[c] = (k0, l0, fu, fv, st_x, st_y);
        }
        live &= _mm256_movemask_ps(keep) as u32;
        let (i0_a, j0_a) = (store_i(i0), store_i(j0));

        // Each ray's blend: radiance sums and weight, (r, g, b, w).
        let mut sums = [[0.0f32; 4]; LANES];
        // Each ray's frame and surface normal for the scalar code's tests,
        // made the first time one of its blocks needs them.
        let mut seen_nl: [Option<Option<Vec3>>; LANES] = [None; LANES];
        let mut frames: [Option<(Local, Vec3)>; LANES] = std::array::from_fn(|_| None);
        let mut tested = 0u32;
        let uv = g.uv_count();
        // The slab's radiance, where it holds it as an array whose sample
        // indices fit 32-bit lanes: the blocks that need no depth test are
        // then read from it whole (`blocks_read_whole`).
        let rgb_samples = slab.rgb_samples().filter(|rgb| rgb.len() <= i32::MAX as usize);
        let wanted = hits.map(Wanted::of);
        let set = _mm256_set1_epi32;
        for (c, &(di, dj, w_st)) in corners.iter().enumerate() {
            let (k0, l0, fu, fv, st_x, st_y) = through[c];
            // The bilinear weights of each ray's uv block, as the scalar
            // code computes them.
            let (gu, gv) = (sub(one, fu), sub(one, fv));
            let wq = [mul(gu, gv), mul(fu, gv), mul(gu, fv), mul(fu, fv)];
            // Each ray's st image (j·m.x + i), the index in it of its
            // block's first sample (l·n.x + k), and that sample's index in
            // the slab (image·uv + block).
            let image_at = _mm256_add_epi32(
                _mm256_mullo_epi32(_mm256_add_epi32(j0, set(dj)), set(g.m.x as i32)),
                _mm256_add_epi32(i0, set(di)),
            );
            let block_at = _mm256_add_epi32(_mm256_mullo_epi32(l0, set(g.n.x as i32)), k0);
            let sample_at = _mm256_add_epi32(_mm256_mullo_epi32(image_at, set(uv as i32)), block_at);
            let corner = CornerLanes {
                block_at,
                sample_at,
                block: store_i(block_at),
                sample: store_i(sample_at),
                w: store(w_st),
                wq: transpose(wq),
            };
            let image_at_a = store_i(image_at);
            let (k0, l0) = (store_i(k0), store_i(l0));
            let (fu_a, fv_a, st_xa, st_ya) = (store(fu), store(fv), store(st_x), store(st_y));
            // The rays' blocks, the rays whose st samples lie in one st
            // image together (neighbouring rays mostly share them): read
            // whole where the slab holds its radiance as an array, then
            // those the scalar code's tests need, lane by lane.
            let mut todo = live & _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_NEQ_UQ>(w_st, zero)) as u32;
            while todo != 0 {
                let first_lane = todo.trailing_zeros() as usize;
                let id = image_at_a[first_lane];
                let group =
                    todo & _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(image_at, set(id as i32)))) as u32;
                todo &= !group;
                let (i, j) = (i0_a[first_lane] + di as u32, j0_a[first_lane] + dj as u32);
                let image = px.image(i, j);
                let mut by_tests = match rgb_samples {
                    Some(rgb) => blocks_read_whole(image, rgb, g.n.x as usize, &corner, &wanted, group, &mut sums),
                    None => group,
                };
                while by_tests != 0 {
                    let lane = by_tests.trailing_zeros() as usize;
                    by_tests &= by_tests - 1;
                    let (k, l, w, wq) = (k0[lane], l0[lane], corner.w[lane], corner.wq[lane]);
                    let at = corner.block[lane] as usize;
                    let first = image[at];
                    let [r, gr, b, sw] = sums[lane];
                    let (mut sum, mut sum_w) = (Rgb::new(r, gr, b), sw);
                    match hits[lane] {
                        None => {
                            let (fu, fv) = (fu_a[lane], fv_a[lane]);
                            if !miss_block(slab, px, (i, j, k, l), w, (fu, fv), &mut sum, &mut sum_w) {
                                live &= !(1 << lane);
                            }
                        }
                        Some(h) => {
                            let block = slab.rgb_block(i, j, k, l);
                            if first.flat_block() && first.surface() == h.surface && first.plane() == h.plane {
                                let b = wq[0] * block[0] + wq[1] * block[1] + wq[2] * block[2] + wq[3] * block[3];
                                sum += w * b;
                                sum_w += w;
                            } else {
                                tested |= 1 << lane;
                                let (loc, p) = frames[lane].get_or_insert_with(|| {
                                    let loc = Local::new(g, &rays[lane]);
                                    let p = loc.o + loc.dir * h.t;
                                    (loc, p)
                                });
                                let (loc, p) = (&*loc, *p);
                                let sample = AgreeingBlock {
                                    st: Vec2::new(st_xa[lane], st_ya[lane]),
                                    node: (k, l),
                                    w_st: w,
                                    wq,
                                    samples: gather_block(image, at, g.n, k, l),
                                    rgb: block,
                                };
                                let nl = &mut seen_nl[lane];
                                sample.add_to(
                                    g,
                                    loc,
                                    p,
                                    h,
                                    &mut || *nl.get_or_insert_with(|| normal_local(g, h.surface)),
                                    (&mut sum, &mut sum_w),
                                );
                            }
                        }
                    }
                    sums[lane] = [sum.x, sum.y, sum.z, sum_w];
                }
            }
        }
        // A blend of no weight (or NaN) is the scalar code's to answer.
        for (lane, a) in sums.iter().enumerate() {
            if a[3].partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
                live &= !(1 << lane);
            }
        }
        (sums, live, tested & live)
    }

    /// One corner's st samples of a packet's rays: the index of each ray's
    /// uv block (its first sample) in its st image and in the slab, in
    /// lanes and lane by lane; the st weight and the block's bilinear
    /// weights, lane by lane.
    struct CornerLanes {
        block_at: __m256i,
        sample_at: __m256i,
        block: [u32; LANES],
        sample: [u32; LANES],
        w: Lanes,
        wq: [[f32; 4]; LANES],
    }

    /// How a uv block joins a ray's blend (`blocks_read_whole`): flat, by
    /// its bilinear weights; sample by sample, those `keep` (bits, bit q
    /// for sample q), those on an edge (`edges`) weighed less; or by the
    /// scalar code's tests.
    #[derive(Clone, Copy)]
    enum Read {
        Flat,
        Samples { edges: u32, keep: u32 },
        Tests,
    }

    impl Read {
        /// How the block at sample `at` of st image `image` (uv images `nx`
        /// samples wide; the block inside the image) joins the blend of a
        /// ray that meets `want`: flat where it is uniform and flat on the
        /// ray's surface and plane; all four samples where it is uniform
        /// on them (or sees nothing, for a ray that meets nothing); else
        /// those the scalar code keeps without a test (`kept`), or the
        /// tests.
        ///
        /// # Safety
        ///
        /// `at + nx + 1 < image.len()`.
        #[inline(always)]
        unsafe fn of(image: &[SeenSurface], at: usize, nx: usize, want: Wanted) -> Read {
            // SAFETY: the caller's.
            let sample = |q: usize| unsafe { *image.get_unchecked(q) };
            let first = sample(at);
            let uniform = first.uniform_block() && want.seen_by(first);
            if uniform && first.flat_block() {
                return Read::Flat;
            }
            let b = [first, sample(at + 1), sample(at + nx), sample(at + nx + 1)];
            let edges = (0..4).fold(0, |e, q| e | (b[q].edge() as u32) << q);
            if uniform {
                return Read::Samples { edges, keep: 0b1111 };
            }
            match kept(b, want) {
                Some(keep) => Read::Samples { edges, keep },
                None => Read::Tests,
            }
        }
    }

    /// The blocks of the rays `lanes`, whose st samples at one corner lie
    /// in st image `image` of a slab whose radiance is `rgb` (uv images
    /// `nx` samples wide), read straight from `rgb` and joined to their
    /// rays' blends (`sums`) where the scalar code needs no depth test for
    /// them: a block uniform on the ray's surface and plane (or seeing
    /// nothing, for a ray that meets nothing), flat by its bilinear
    /// weights, else sample by sample, edge samples weighed less; a block
    /// whose samples are each kept or dropped without a test (`kept`),
    /// sample by sample. How a block joins, and its radiance, are kept
    /// from one ray to the next that reads the same block for the same
    /// surface. Returns the lanes left to the scalar code's tests
    /// (`AgreeingBlock`, `miss_block`): all of `lanes` where a block would
    /// reach past `image` or `rgb`.
    #[target_feature(enable = "avx2")]
    fn blocks_read_whole(
        image: &[SeenSurface],
        rgb: &[[f32; 3]],
        nx: usize,
        corner: &CornerLanes,
        wanted: &[Wanted; LANES],
        lanes: u32,
        sums: &mut [[f32; 4]; LANES],
    ) -> u32 {
        // Every lane's block inside `image`, its last sample nx + 1 past
        // its first, and inside `rgb` with one float more (the block's
        // reads take four floats a sample): unsigned comparisons in the
        // lanes. The block's first sample is then at most uv − nx − 2 in
        // its image (a block never lies past its image's last row or
        // column: `lerp` keeps k, l ≤ n − 2).
        if image.len() < nx + 2 || rgb.len() < nx + 3 {
            return lanes;
        }
        let within = |at: __m256i, last: usize| {
            let last = _mm256_set1_epi32(last as i32);
            _mm256_cmpeq_epi32(_mm256_max_epu32(at, last), last)
        };
        let fits = _mm256_and_si256(
            within(corner.block_at, image.len() - nx - 2),
            within(corner.sample_at, rgb.len() - nx - 3),
        );
        if lanes & !(_mm256_movemask_ps(_mm256_castsi256_ps(fits)) as u32) != 0 {
            return lanes;
        }
        let mut by_tests = 0;
        let mut todo = lanes;
        // Neighbouring rays mostly read the same block: the last block
        // read, for the ray's surface it was matched against, with how it
        // joins the blend and its radiance.
        let mut last: Option<(u32, Wanted, Read, [__m128; 4])> = None;
        while todo != 0 {
            let lane = todo.trailing_zeros() as usize;
            todo &= todo - 1;
            let (sample, want) = (corner.sample[lane], wanted[lane]);
            let (read, block) = match last {
                Some((at, seen, read, block)) if at == sample && seen == want => (read, block),
                _ => {
                    let at = corner.block[lane] as usize;
                    // SAFETY: `at + nx + 1 < image.len()`, and the block's
                    // radiance, nx + 3 samples from `sample`, inside `rgb`
                    // (checked above).
                    let (read, head) = unsafe { (Read::of(image, at, nx, want), rgb.get_unchecked(sample as usize..)) };
                    let block = block_lanes(head, nx);
                    last = Some((sample, want, read, block));
                    (read, block)
                }
            };
            let (w, wq, sum) = (corner.w[lane], corner.wq[lane], &mut sums[lane]);
            match read {
                Read::Flat => add_flat(sum, w, wq, block),
                Read::Samples { edges, keep } => add_samples(sum, w, wq, edges, keep, block),
                Read::Tests => by_tests |= 1 << lane,
            }
        }
        by_tests
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use lf_core::{Camera, CameraSpec, Rng};

    /// A slab that reads as `LightSlab` does but does not hold its
    /// radiance as an array (`SlabSamples::rgb_samples` is `None`), as a
    /// compressed slab: the packets then read blocks one by one.
    struct NoImages<'a>(&'a crate::LightSlab);

    impl SlabSamples for NoImages<'_> {
        fn geometry(&self) -> &crate::SlabGeometry {
            self.0.geometry()
        }
        fn has_depth(&self) -> bool {
            self.0.has_depth()
        }
        fn rgb_at(&self, i: u32, j: u32, k: u32, l: u32) -> lf_core::Rgb {
            self.0.rgb_at(i, j, k, l)
        }
        fn depth_at(&self, i: u32, j: u32, k: u32, l: u32) -> f32 {
            self.0.depth_at(i, j, k, l)
        }
        fn has_surface(&self) -> bool {
            self.0.has_surface()
        }
        fn proxied(&self) -> Option<&crate::ProxySurfaces> {
            self.0.proxied()
        }
        fn surface_at(&self, i: u32, j: u32, k: u32, l: u32) -> u32 {
            self.0.surface_at(i, j, k, l)
        }
    }

    fn bits(s: &Option<FieldSample>) -> Option<[u32; 4]> {
        s.map(|s| [s.radiance.x, s.radiance.y, s.radiance.z, s.depth].map(f32::to_bits))
    }

    /// Over the Cornell box's light field at st 8, uv 32, in all six slabs:
    /// rows of pinhole cameras around, inside and at the open side of the
    /// box (whose rays cross slab borders and leave the box through the
    /// opening), and rows of rays of scattered origins and directions: each
    /// ray's answer from the packets is bit for bit the scalar code's, and
    /// the packets answer most of them: rays that meet the proxy, rays that
    /// meet nothing, rays with a block weighed sample by sample and rays
    /// two slabs blend alike.
    #[test]
    fn packets_answer_bit_for_bit_as_the_scalar_code() {
        let lf = crate::slab::tests::proxied_cornell_in(crate::SlabId::ALL.to_vec());
        let proxy = lf.slabs[0].proxied().unwrap().proxy().clone();
        let no_images: Vec<NoImages> = lf.slabs.iter().map(NoImages).collect();
        let (mut answered, mut rays_in) = (Answered::default(), 0);
        let mut check = |rays: &[Ray], answered: &mut Answered| {
            let mut hits = vec![None; rays.len()];
            proxy.seen_many(rays, &mut hits);
            let mut out = vec![None; rays.len()];
            let a = depth_corrected_rows(&lf.slabs, rays, &hits, &mut out);
            answered.hits += a.hits;
            answered.misses += a.misses;
            answered.tested += a.tested;
            answered.pairs += a.pairs;
            rays_in += rays.len();
            for ((r, h), o) in rays.iter().zip(&hits).zip(&out) {
                let want = blend_with(&lf.slabs, r, Filter::DepthCorrected, Some(*h));
                assert_eq!(bits(o), bits(&want), "ray {r:?}, proxy {h:?}");
            }
            // The same without the radiance array, block by block.
            let mut out = vec![None; rays.len()];
            let b = depth_corrected_rows(&no_images, rays, &hits, &mut out);
            // (Uniform blocks with edge samples count as tested there.)
            assert_eq!(
                (a.hits, a.misses, a.pairs),
                (b.hits, b.misses, b.pairs),
                "the same rays answered with and without the radiance array"
            );
            for ((r, h), o) in rays.iter().zip(&hits).zip(&out) {
                let want = blend_with(&no_images, r, Filter::DepthCorrected, Some(*h));
                assert_eq!(bits(o), bits(&want), "ray {r:?}, proxy {h:?}, no radiance array");
            }
        };
        let cameras = [
            ([0.0, 0.0, 2.4], [0.0, 0.0, 0.0]),
            ([1.3, 0.6, 1.6], [0.0, -0.1, 0.0]),
            ([0.1, 0.05, 0.2], [-0.4, -0.3, -0.5]),
            ([0.0, 0.2, 0.9], [0.3, -0.2, -1.0]),
            ([-2.0, -1.5, -0.3], [0.0, 0.0, 0.0]),
        ];
        for (eye, target) in cameras {
            let spec = CameraSpec {
                eye: Some(eye),
                target: Some(target),
                width: Some(61),
                height: Some(40),
                vfov_deg: Some(60.0),
                ..CameraSpec::default()
            };
            let camera = Camera::new(&spec.resolve().unwrap());
            for y in 0..camera.height {
                let rays: Vec<Ray> = (0..camera.width)
                    .map(|x| camera.ray(x as f32 + 0.5, y as f32 + 0.5, glam::Vec2::ZERO))
                    .collect();
                check(&rays, &mut answered);
            }
        }
        let mut scattered = Answered::default();
        let mut rng = Rng::new(5, 0, 0);
        for _ in 0..200 {
            let mut r3 = || Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.0 - 1.0;
            let rays: Vec<Ray> = (0..24).map(|_| Ray::new(r3() * 0.8, r3())).collect();
            check(&rays, &mut scattered);
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // Most of the cameras' rays (those two slabs blend too; the
            // last 5 of each row of 61 go to the scalar code); few of the
            // scattered ones, which rarely share a slab.
            let camera_rays = 5 * 61 * 40;
            let share = (answered.hits + answered.misses) as f64 / camera_rays as f64;
            assert!(share > 0.6, "packets answered {answered:?} of {camera_rays} rays");
            eprintln!("packets answered {answered:?} of {camera_rays} rays, {scattered:?} of the scattered");
            assert!(
                answered.misses > 100 && answered.tested > 100 && answered.pairs > 100,
                "{answered:?}"
            );
            assert!(scattered.hits > 0, "{scattered:?}");
        }
    }
}
