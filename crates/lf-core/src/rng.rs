use glam::Vec2;

/// A small, fast, deterministic random number generator (PCG32, XSH-RR), seeded
/// from a tuple of integers so that every random number in a render derives
/// from (seed, pixel or ray, sample) and the output does not depend on how work
/// is split between threads.
///
/// A generator made by [`Rng::sobol`] also draws [`Rng::next_4d`] from a
/// shuffled, Owen-scrambled 4D Sobol sequence (Burley, *Practical Hash-based
/// Owen Scrambling*, JCGT 2020): the samples of one stream (one pixel, one
/// light-field sample) then stratify their 4D blocks against each other,
/// while every point stays uniformly distributed, so estimates stay unbiased
/// with less variance than independent samples.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
    inc: u64,
    /// Sobol index (the sample's number within its stream), the stream's
    /// scrambling seed and the next 4D block; `None`: independent.
    qmc: Option<(u32, u32, u32)>,
}

/// Direction numbers of the first four Sobol dimensions: van der Corput,
/// then the primitive polynomials x + 1, x² + x + 1 and x³ + x + 1 with the
/// initial numbers (1), (1, 3), (1, 3, 1) of Joe and Kuo's table.
const fn sobol_directions() -> [[u32; 32]; 4] {
    let mut v = [[0u32; 32]; 4];
    let mut k = 0;
    while k < 32 {
        v[0][k] = 1 << (31 - k);
        k += 1;
    }
    // (degree s, coefficients a, initial m) per dimension.
    let polys: [(usize, u32, [u32; 3]); 3] = [(1, 0, [1, 0, 0]), (2, 1, [1, 3, 0]), (3, 1, [1, 3, 1])];
    let mut d = 0;
    while d < 3 {
        let (s, a, m) = polys[d];
        let mut k = 0;
        while k < 32 {
            v[d + 1][k] = if k < s {
                m[k] << (31 - k)
            } else {
                let mut x = v[d + 1][k - s] ^ (v[d + 1][k - s] >> s);
                let mut j = 1;
                while j < s {
                    if (a >> (s - 1 - j)) & 1 == 1 {
                        x ^= v[d + 1][k - j];
                    }
                    j += 1;
                }
                x
            };
            k += 1;
        }
        d += 1;
    }
    v
}

/// The four Sobol dimensions' points for every byte of an index, bit-
/// reversed: entry `[j][b]` is the XOR of the direction numbers of the set
/// bits of `b << 8j`, so that a 16-bit index's point is two lookups and one
/// XOR, without a loop whose length depends on the index. The points come
/// out bit-reversed, the order in which the Owen scramble ([`owen`])
/// works on them. 8 KiB.
#[repr(C, align(16))]
struct ByteTables([[[u32; 4]; 256]; 2]);

const fn sobol_byte_tables() -> ByteTables {
    let v = sobol_directions();
    let mut t = [[[0u32; 4]; 256]; 2];
    let mut j = 0;
    while j < 2 {
        let mut b = 0;
        while b < 256 {
            let mut d = 0;
            while d < 4 {
                let mut x = 0u32;
                let mut k = 0;
                while k < 8 {
                    if (b >> k) & 1 == 1 {
                        x ^= v[d][8 * j + k];
                    }
                    k += 1;
                }
                t[j][b][d] = x.reverse_bits();
                d += 1;
            }
            b += 1;
        }
        j += 1;
    }
    ByteTables(t)
}

static SOBOL: ByteTables = sobol_byte_tables();

/// Point `index` (below 2^16) of the four Sobol dimensions, each
/// bit-reversed.
#[inline]
fn sobol4_reversed(index: u32) -> [u32; 4] {
    debug_assert!(index <= INDEX_MASK);
    let (lo, hi) = (
        &SOBOL.0[0][(index & 0xff) as usize],
        &SOBOL.0[1][((index >> 8) & 0xff) as usize],
    );
    [lo[0] ^ hi[0], lo[1] ^ hi[1], lo[2] ^ hi[2], lo[3] ^ hi[3]]
}

/// Bits of the shuffled Sobol index that are used: the first 2^k samples of
/// a stream (k ≤ 16) land in one aligned block of 2^k consecutive indices
/// (the shuffle is a nested scramble, which permutes the low bits and fixes
/// the rest), so they stay stratified, and each point stays uniform for any
/// count.
const INDEX_MASK: u32 = 0xffff;

/// 4D blocks drawn from the Sobol sequence before a stream falls back to
/// independent numbers: the camera's (pixel and lens) and the first two
/// bounces', where stratification pays; deeper bounces carry little of the
/// image and their stratification in so many dimensions little of the
/// variance, so they do not pay for the scrambling (measured:
/// docs/DECISIONS.md).
pub const QMC_BLOCKS: u32 = 3;

/// Laine and Karras' permutation: every output bit depends only on the
/// input bits below it, so applied to bit-reversed values it is a nested
/// uniform (Owen) scramble.
#[inline]
fn laine_karras(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

#[inline]
fn owen(x: u32, seed: u32) -> u32 {
    laine_karras(x.reverse_bits(), seed).reverse_bits()
}

#[inline]
fn unit(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / 16_777_216.0)
}

#[inline]
fn mix64(mut z: u64) -> u64 {
    // SplitMix64 finaliser: a bijective avalanche hash.
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator for the stream identified by `(seed, a, b)`, for example
    /// (render seed, pixel index, sample index).
    #[inline]
    pub fn new(seed: u64, a: u64, b: u64) -> Rng {
        let h = mix64(seed ^ mix64(a.wrapping_add(0x9e37_79b9_7f4a_7c15) ^ mix64(b)));
        let mut rng = Rng {
            state: 0,
            inc: (mix64(h ^ 0xda3e_39cb_94b9_5bdb) << 1) | 1,
            qmc: None,
        };
        rng.next_u32();
        rng.state = rng.state.wrapping_add(h);
        rng.next_u32();
        rng
    }

    /// A generator for sample `index` of the stream `(seed, stream)` whose
    /// [`Rng::next_4d`] blocks are stratified across the samples of that
    /// stream (a shuffled, Owen-scrambled Sobol sequence indexed by `index`);
    /// everything else is the independent stream `(seed, stream, index)`.
    #[inline]
    pub fn sobol(seed: u64, stream: u64, index: u64) -> Rng {
        let mut rng = Rng::new(seed, stream, index);
        let scramble = mix64(seed ^ mix64(stream ^ 0x5851_f42d_4c95_7f2d)) as u32;
        rng.qmc = Some((index as u32, scramble, 0));
        rng
    }

    /// Four numbers in [0, 1): the next 4D block of the Sobol sequence for a
    /// generator made by [`Rng::sobol`] (block b of every sample uses its own
    /// shuffle and scramble, so blocks are independent of each other; after
    /// [`QMC_BLOCKS`] blocks, independent numbers), and four independent
    /// numbers otherwise.
    #[inline(always)]
    pub fn next_4d(&mut self) -> [f32; 4] {
        match &mut self.qmc {
            Some((index, scramble, block)) if *block < QMC_BLOCKS => {
                let seed = mix64(((*scramble as u64) << 32) | *block as u64) as u32;
                *block += 1;
                // Each dimension Owen-scrambled by its own seed: the points
                // come bit-reversed, as the scramble takes them, and are
                // reversed back once.
                let x = sobol4_reversed(owen(*index, seed) & INDEX_MASK);
                let mut y = [0u32; 4];
                for (d, (y, x)) in y.iter_mut().zip(x).enumerate() {
                    *y = laine_karras(x, seed ^ 0x9e37_79b9u32.wrapping_mul(d as u32 + 1)).reverse_bits();
                }
                y.map(unit)
            }
            _ => [self.next_f32(), self.next_f32(), self.next_f32(), self.next_f32()],
        }
    }

    /// The next 32 random bits.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// A uniform float in [0, 1).
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        // 24 random bits: every value is exactly representable and < 1.
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// A uniform point in [0, 1)².
    #[inline]
    pub fn next_2d(&mut self) -> Vec2 {
        Vec2::new(self.next_f32(), self.next_f32())
    }
}

/// Shirley–Chiu concentric map of the unit square onto the unit disc
/// (area-preserving, low distortion).
#[inline]
pub fn concentric_disk(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return Vec2::ZERO;
    }
    // The angle is a or π/2 − a for a = π/4 · (other / r) in [−π/4, π/4],
    // by the wedge, whose sine and cosine then swap. The wedge is random,
    // so the operands are chosen by `select`, not in two branches.
    let wide = o.x.abs() > o.y.abs();
    let (r, other) = (crate::select(wide, o.x, o.y), crate::select(wide, o.y, o.x));
    let (sin, cos) = sin_cos_quarter(std::f32::consts::FRAC_PI_4 * (other / r));
    r * Vec2::new(crate::select(wide, cos, sin), crate::select(wide, sin, cos))
}

/// Sine and cosine of `a` in [−π/4, π/4], by the minimax polynomials of
/// Cephes' single-precision `sinf` and `cosf` for that interval (Moshier,
/// *Methods and Programs for Mathematical Functions*, 1989): within
/// 2·10⁻⁷ of the exact values (tested), without the library call and its
/// range reduction.
#[inline(always)]
fn sin_cos_quarter(a: f32) -> (f32, f32) {
    let z = a * a;
    let sin = a + a * z * ((-1.951_529_6e-4 * z + 8.332_161e-3) * z - 1.666_665_5e-1);
    let cos = 1.0 - 0.5 * z + z * z * ((2.443_315_7e-5 * z - 1.388_731_6e-3) * z + 4.166_664_6e-2);
    (sin, cos)
}

#[cfg(test)]
mod tests {
    #[test]
    fn quarter_sine_and_cosine_match_the_library() {
        let mut worst = 0.0f64;
        for k in 0..=100_000 {
            let a = (k as f32 / 100_000.0 * 2.0 - 1.0) * std::f32::consts::FRAC_PI_4;
            let (s, c) = super::sin_cos_quarter(a);
            let (es, ec) = (a as f64).sin_cos();
            worst = worst.max((s as f64 - es).abs()).max((c as f64 - ec).abs());
        }
        assert!(worst < 2e-7, "worst error {worst}");
    }

    use super::*;

    #[test]
    fn uniform_mean_and_range() {
        let mut rng = Rng::new(7, 1, 2);
        let n = 200_000;
        let mut sum = 0.0f64;
        for _ in 0..n {
            let x = rng.next_f32();
            assert!((0.0..1.0).contains(&x));
            sum += x as f64;
        }
        // Standard error of the mean of U(0,1) is 1/sqrt(12 n) ≈ 6.5e-4; allow 5σ.
        assert!((sum / n as f64 - 0.5).abs() < 5.0 * (1.0 / (12.0 * n as f64)).sqrt());
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u32> = (0..4)
            .map({
                let mut r = Rng::new(1, 2, 3);
                move |_| r.next_u32()
            })
            .collect();
        let b: Vec<u32> = (0..4)
            .map({
                let mut r = Rng::new(1, 2, 3);
                move |_| r.next_u32()
            })
            .collect();
        let c: Vec<u32> = (0..4)
            .map({
                let mut r = Rng::new(1, 2, 4);
                move |_| r.next_u32()
            })
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn sobol_points_stratify_and_stay_uniform() {
        let sobol4 = |i: u32| sobol4_reversed(i).map(u32::reverse_bits);
        // The first dimension is the van der Corput sequence.
        assert_eq!([0u32, 1, 2, 3].map(|i| sobol4(i)[0]), [0, 1 << 31, 1 << 30, 3 << 30]);
        // Unscrambled, 2^k points put one point in every 1/2^k interval of
        // each dimension (a (0, k, 1)-net per dimension).
        for d in 0..4 {
            let mut cells: Vec<u32> = (0..64).map(|i| sobol4(i)[d] >> 26).collect();
            cells.sort();
            assert_eq!(cells, (0..64).collect::<Vec<_>>(), "dimension {d}");
        }
        // Scrambled points of one stream keep that stratification in every
        // dimension and every block.
        for block in 0..3 {
            let pts: Vec<[f32; 4]> = (0..64)
                .map(|i| {
                    let mut r = Rng::sobol(9, 77, i);
                    for _ in 0..block {
                        r.next_4d();
                    }
                    r.next_4d()
                })
                .collect();
            for d in 0..4 {
                let mut cells: Vec<u32> = pts.iter().map(|p| (p[d] * 64.0) as u32).collect();
                cells.sort();
                assert_eq!(cells, (0..64).collect::<Vec<_>>(), "block {block}, dimension {d}");
            }
        }
        // Over many streams each coordinate is uniform: the mean of 4096
        // streams' first points is 1/2 within 5 standard errors.
        let n = 4096;
        let mean: f64 = (0..n).map(|s| Rng::sobol(1, s, 0).next_4d()[2] as f64).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 5.0 * (1.0 / (12.0 * n as f64)).sqrt(), "{mean}");
    }

    #[test]
    fn disk_stays_in_disk() {
        let mut rng = Rng::new(0, 0, 0);
        for _ in 0..10_000 {
            assert!(concentric_disk(rng.next_2d()).length() <= 1.0 + 1e-6);
        }
    }
}
