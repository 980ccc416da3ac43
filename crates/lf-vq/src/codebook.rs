//! Codebook training (linfa-clustering's k-means, initialised by distinct
//! random tiles) and the blocked nearest-codeword search.

use linfa::traits::Fit;
use linfa::DatasetBase;
use linfa_clustering::{KMeans, KMeansInit};
use ndarray::{Array2, ArrayView2, Axis};
use rand_xoshiro::rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256Plus;
use rayon::prelude::*;

use crate::VqError;

/// Rows of tiles searched together against the whole codebook: one matrix
/// product of (BLOCK × D) by (D × K) per block.
pub const SEARCH_BLOCK: usize = 256;

/// K codewords of dimension D, row-major, in the training space.
#[derive(Debug, Clone, PartialEq)]
pub struct Codebook {
    /// Vector dimension D.
    pub dim: usize,
    /// K × D values.
    pub words: Vec<f32>,
}

impl Codebook {
    /// Number of codewords K.
    pub fn len(&self) -> usize {
        self.words.len() / self.dim
    }

    /// Whether there are no codewords.
    pub fn is_empty(&self) -> bool {
        self.words.is_empty()
    }

    /// Codeword `c`.
    pub fn word(&self, c: usize) -> &[f32] {
        &self.words[c * self.dim..(c + 1) * self.dim]
    }

    /// The nearest codeword (squared Euclidean distance; ties to the lower
    /// index) of every row of `vectors` (n × D, row-major), and the squared
    /// distance to it. Computed as ‖c‖² − 2 x·c over blocks of
    /// [`SEARCH_BLOCK`] rows, each one matrix product (ndarray's, backed by
    /// matrixmultiply), in parallel over blocks.
    pub fn nearest(&self, vectors: &[f32]) -> (Vec<u32>, Vec<f32>) {
        let d = self.dim;
        let k = self.len();
        let words = ArrayView2::from_shape((k, d), &self.words).expect("codebook shape");
        let words_t = words.t();
        let norms: Vec<f32> = (0..k).map(|c| self.word(c).iter().map(|v| v * v).sum()).collect();
        let blocks: Vec<(Vec<u32>, Vec<f32>)> = vectors
            .par_chunks(SEARCH_BLOCK * d)
            .map(|block| {
                let n = block.len() / d;
                let x = ArrayView2::from_shape((n, d), block).expect("block shape");
                let dots = x.dot(&words_t);
                let mut best = Vec::with_capacity(n);
                let mut dist = Vec::with_capacity(n);
                for (r, row) in dots.axis_iter(Axis(0)).enumerate() {
                    let (mut bi, mut bv) = (0usize, f32::INFINITY);
                    for (c, &dot) in row.iter().enumerate() {
                        let v = norms[c] - 2.0 * dot;
                        if v < bv {
                            (bi, bv) = (c, v);
                        }
                    }
                    let xx: f32 = x.row(r).iter().map(|v| v * v).sum();
                    best.push(bi as u32);
                    dist.push((xx + bv).max(0.0));
                }
                (best, dist)
            })
            .collect();
        let mut best = Vec::with_capacity(vectors.len() / d);
        let mut dist = Vec::with_capacity(vectors.len() / d);
        for (b, s) in blocks {
            best.extend(b);
            dist.extend(s);
        }
        (best, dist)
    }
}

/// What training did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainStats {
    /// Training vectors used.
    pub vectors: usize,
    /// Mean squared distance of a training vector to its codeword, per
    /// vector (linfa's inertia).
    pub inertia: f32,
}

/// Trains a codebook of `k` words on `train` (n × `dim`, row-major) with
/// linfa-clustering's k-means: Lloyd iterations, one linfa call each (so
/// that `progress` advances per iteration, with an ETA), at most
/// `max_iterations`, stopping once codewords move less than `tolerance`
/// (RMS per coordinate). Initialisation: the first `k` distinct vectors of
/// the training set, which is itself a seeded random draw — k-means++ costs
/// O(n·k²·d), hours at k = 4096, and distinct starting words keep every
/// cluster populated (a set with exactly `k` distinct vectors is its own
/// codebook after one iteration). Fails when there are fewer than `k`
/// distinct vectors.
pub fn train(
    train: &[f32],
    dim: usize,
    k: usize,
    max_iterations: u64,
    tolerance: f32,
    seed: u64,
    progress: &dyn lf_core::Progress,
) -> Result<(Codebook, TrainStats), VqError> {
    let n = train.len() / dim;
    let mut init: Vec<f32> = Vec::with_capacity(k * dim);
    let mut seen = std::collections::HashSet::new();
    for row in train.chunks_exact(dim) {
        let key: Vec<u32> = row.iter().map(|v| v.to_bits()).collect();
        if seen.insert(key) {
            init.extend_from_slice(row);
            if init.len() == k * dim {
                break;
            }
        }
    }
    if init.len() < k * dim {
        return Err(VqError::Param {
            name: "codebook",
            message: format!(
                "{k} codewords but the training set has only {} distinct tiles; use a smaller --codebook (or a larger --train)",
                init.len() / dim
            ),
        });
    }
    // Trained in f64: a centroid of identical tiles then rounds back to
    // exactly that tile in f32, so tiles that are codewords stay lossless.
    let records = Array2::from_shape_vec((n, dim), train.iter().map(|&v| v as f64).collect()).expect("training shape");
    let mut centroids =
        Array2::from_shape_vec((k, dim), init.into_iter().map(|v| v as f64).collect()).expect("init shape");
    let dataset = DatasetBase::from(records);
    let iterations = max_iterations.max(1);
    // RMS movement per coordinate below `tolerance`, as linfa's Frobenius norm.
    let stop = tolerance.max(1e-12) as f64 * ((k * dim) as f64).sqrt();
    progress.start("train", iterations);
    let mut inertia = 0.0;
    for _ in 0..iterations {
        let model = KMeans::params_with_rng(k, Xoshiro256Plus::seed_from_u64(seed))
            .n_runs(1)
            .max_n_iterations(1)
            .tolerance(f64::MAX)
            .init_method(KMeansInit::Precomputed(centroids.clone()))
            .fit(&dataset)
            .map_err(|e| VqError::Train(e.to_string()))?;
        let moved = (model.centroids() - &centroids).mapv(|d| d * d).sum().sqrt();
        centroids = model.centroids().clone();
        inertia = model.inertia();
        progress.advance(1);
        if moved < stop {
            break;
        }
    }
    progress.finish();
    let words = centroids.iter().map(|&v| v as f32).collect();
    Ok((
        Codebook { dim, words },
        TrainStats {
            vectors: n,
            inertia: inertia as f32,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use lf_core::Rng;

    #[test]
    fn blocked_search_agrees_with_brute_force() {
        let (d, k, n) = (48, 300, 2000);
        let mut rng = Rng::new(5, 6, 7);
        let words: Vec<f32> = (0..k * d).map(|_| rng.next_f32()).collect();
        let xs: Vec<f32> = (0..n * d).map(|_| rng.next_f32()).collect();
        let cb = Codebook { dim: d, words };
        let (best, dist) = cb.nearest(&xs);
        for (r, x) in xs.chunks_exact(d).enumerate() {
            let dists: Vec<f32> = (0..k)
                .map(|c| cb.word(c).iter().zip(x).map(|(a, b)| (a - b) * (a - b)).sum())
                .collect();
            let min = dists.iter().copied().fold(f32::INFINITY, f32::min);
            // The blocked form may pick a different word only within rounding.
            assert!(dists[best[r] as usize] <= min * (1.0 + 1e-4) + 1e-5, "row {r}");
            assert!(
                (dist[r] - min).abs() < 1e-3 * (1.0 + min),
                "row {r}: {} vs {min}",
                dist[r]
            );
        }
    }

    #[test]
    fn distinct_tiles_train_to_themselves() {
        let (d, k) = (6, 5);
        let mut rng = Rng::new(1, 1, 1);
        let words: Vec<f32> = (0..k * d).map(|_| rng.next_f32()).collect();
        // 200 copies of the 5 words in some order.
        let set: Vec<f32> = (0..200)
            .flat_map(|i| words[(i * 3 % k) * d..(i * 3 % k + 1) * d].to_vec())
            .collect();
        let (cb, stats) = train(&set, d, k, 10, 1e-6, 0, &lf_core::NoProgress).unwrap();
        assert!(stats.inertia < 1e-10);
        let (best, dist) = cb.nearest(&set);
        for (r, x) in set.chunks_exact(d).enumerate() {
            assert_eq!(cb.word(best[r] as usize), x);
            assert!(dist[r] < 1e-5);
        }
        let e = train(&set, d, k + 1, 10, 1e-6, 0, &lf_core::NoProgress)
            .unwrap_err()
            .to_string();
        assert!(e.contains("distinct"), "{e}");
    }
}
