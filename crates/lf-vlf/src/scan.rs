//! Rendering triangles into the ray space: each triangle is rotated into
//! every subfield's frame and scan-converted over the n×n grid, keeping
//! every intersection (docs/METHOD.md §3.2).

use glam::{Vec2, Vec3};
use lf_core::{Progress, RaySpace};
use rayon::prelude::*;

use crate::space::VlfSpace;
use crate::VlfError;

/// Bit of a T-intersection's id: its surface normal faces "right" (makes an
/// acute angle with q − p).
pub const RIGHT: u32 = 1 << 31;
/// Bit of a T-intersection's id: it is the first on its ray.
pub const FIRST: u32 = 1 << 30;
/// Bit of a T-intersection's id: it is the last on its ray.
pub const LAST: u32 = 1 << 29;
/// The triangle index bits of a T-intersection's id.
pub const TRIANGLE: u32 = LAST - 1;

/// The T-intersections of every ray, in compact storage: ray `r` owns the
/// entries `offsets[r]..offsets[r + 1]`, sorted by t.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TStore {
    /// Per ray, the index of its first T-intersection; one extra entry at
    /// the end holds the total.
    pub offsets: Vec<u32>,
    /// Parameter along the ray, 0 at p and 1 at q.
    pub t: Vec<f32>,
    /// Triangle index | [`RIGHT`] | [`FIRST`] | [`LAST`].
    pub id: Vec<u32>,
}

impl TStore {
    /// How many T-intersections there are.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The T-intersections of ray `r`, as a range of indices.
    #[inline]
    pub fn range(&self, r: usize) -> std::ops::Range<usize> {
        self.offsets[r] as usize..self.offsets[r + 1] as usize
    }
}

/// The orientation of `p` against the directed edge a → b: twice the
/// signed area of (a, b, p). Computed in f64 from f32 inputs, the
/// differences and products are exact, so the sign is exact too (zero only
/// for collinear points) and the three edges of a triangle agree on its
/// orientation. It is evaluated from the lexicographically smaller
/// endpoint, so that the edge b → a of a neighbouring triangle gets exactly
/// the negated value: the basis of a watertight fill.
#[inline(always)]
fn edge(a: Vec2, b: Vec2, p: Vec2) -> f64 {
    let cross = |a: Vec2, b: Vec2, p: Vec2| {
        let (ux, uy) = (b.x as f64 - a.x as f64, b.y as f64 - a.y as f64);
        let (vx, vy) = (p.x as f64 - a.x as f64, p.y as f64 - a.y as f64);
        ux * vy - uy * vx
    };
    if (a.x, a.y) < (b.x, b.y) {
        cross(a, b, p)
    } else {
        -cross(b, a, p)
    }
}

/// Whether a point exactly on the edge a → b of a counter-clockwise
/// triangle belongs to it: the top-left rule (an edge running left along
/// the top, or down the left side, owns its points).
#[inline(always)]
fn owns(a: Vec2, b: Vec2) -> bool {
    (a.y == b.y && b.x < a.x) || b.y < a.y
}

#[inline(always)]
fn inside(e: f64, top_left: bool) -> bool {
    e > 0.0 || (e == 0.0 && top_left)
}

/// Scan-converts one triangle, given in the subfield's frame, over the
/// n×n grid; calls `hit(cell, t, right)` for every ray it meets.
#[inline]
pub fn scan_triangle(space: &VlfSpace, v: [Vec3; 3], mut hit: impl FnMut(usize, f32, bool)) {
    let (mut a, mut b, c) = (v[0], v[1], v[2]);
    let area = edge(a.truncate(), b.truncate(), c.truncate());
    if area == 0.0 || !area.is_finite() {
        // Seen edge-on: no ray of this subfield crosses its interior.
        return;
    }
    let right = area > 0.0;
    if !right {
        std::mem::swap(&mut a, &mut b);
    }
    let (a2, b2, c2) = (a.truncate(), b.truncate(), c.truncate());
    let (ab, bc, ca) = (owns(a2, b2), owns(b2, c2), owns(c2, a2));
    let n = space.n();
    let half = 0.5 * n as f32;
    let lo = a2.min(b2).min(c2);
    let hi = a2.max(b2).max(c2);
    // Cells whose centre can lie inside; one extra cell of slack each side,
    // the exact test decides.
    let range = |l: f32, h: f32| {
        let i0 = (((l + 1.0) * half - 0.5).floor() as i64).max(0);
        let i1 = (((h + 1.0) * half - 0.5).ceil() as i64).min(n as i64 - 1);
        i0..=i1
    };
    for j in range(lo.y, hi.y) {
        let y = space.coord(j as u32);
        for i in range(lo.x, hi.x) {
            let p = Vec2::new(space.coord(i as u32), y);
            let (ea, eb, ec) = (edge(b2, c2, p), edge(c2, a2, p), edge(a2, b2, p));
            if inside(ea, bc) && inside(eb, ca) && inside(ec, ab) {
                let sum = ea + eb + ec;
                let z = if sum > 0.0 {
                    ((ea * a.z as f64 + eb * b.z as f64 + ec * c.z as f64) / sum) as f32
                } else {
                    a.z
                };
                hit(
                    j as usize * n as usize + i as usize,
                    (0.5 * (z + 1.0)).clamp(0.0, 1.0),
                    right,
                );
            }
        }
    }
}

/// Bytes of one T-intersection while building (t, id).
pub const BUILD_BYTES_PER_TINT: u64 = 8;

/// The T-intersections of triangles (given in the unit ball) against every
/// ray of `space`. Subfields are built in parallel; `progress` counts them
/// twice (a counting pass, then the fill).
pub fn scan_convert(space: &VlfSpace, tris: &[[Vec3; 3]], progress: &dyn Progress) -> Result<TStore, VlfError> {
    if tris.len() as u64 > TRIANGLE as u64 {
        return Err(VlfError::TooLarge(format!(
            "{} triangles; the ray space holds at most {} ",
            tris.len(),
            TRIANGLE
        )));
    }
    let dirs = space.directions();
    let count = dirs.len();
    let per = space.per_subfield();
    let rotate = |d: usize, t: &[Vec3; 3]| {
        let f = dirs.frame(d);
        [*f * t[0], *f * t[1], *f * t[2]]
    };
    progress.start("count", count as u64);
    let totals: Vec<u64> = (0..count)
        .into_par_iter()
        .map(|d| {
            let mut k = 0u64;
            for t in tris {
                scan_triangle(space, rotate(d, t), |_, _, _| k += 1);
            }
            progress.advance(1);
            k
        })
        .collect();
    progress.finish();
    let total: u64 = totals.iter().sum();
    if total >= u32::MAX as u64 {
        return Err(VlfError::TooLarge(format!(
            "{total} T-intersections; this format indexes at most {} — lower n or m",
            u32::MAX - 1
        )));
    }
    lf_core::check_memory(
        total * BUILD_BYTES_PER_TINT + (space.ray_count() + 1) * 4,
        "the T-intersections",
    )?;
    let mut store = TStore {
        offsets: vec![0; count * per + 1],
        t: vec![0.0; total as usize],
        id: vec![0; total as usize],
    };
    *store.offsets.last_mut().expect("not empty") = total as u32;
    // Split the arrays into one disjoint piece per subfield.
    let mut pieces = Vec::with_capacity(count);
    {
        let (mut offs, mut ts, mut ids) = (&mut store.offsets[..count * per], &mut store.t[..], &mut store.id[..]);
        let mut base = 0u32;
        for &k in &totals {
            let (o, orest) = offs.split_at_mut(per);
            let (t, trest) = ts.split_at_mut(k as usize);
            let (i, irest) = ids.split_at_mut(k as usize);
            pieces.push((base, o, t, i));
            base += k as u32;
            (offs, ts, ids) = (orest, trest, irest);
        }
    }
    progress.start("scan", count as u64);
    pieces
        .into_par_iter()
        .enumerate()
        .for_each(|(d, (base, offs, ts, ids))| {
            // Collect, then counting-sort by cell, then sort each ray by t.
            let mut hits: Vec<(u32, f32, u32)> = Vec::with_capacity(ts.len());
            for (k, t) in tris.iter().enumerate() {
                scan_triangle(space, rotate(d, t), |cell, tt, right| {
                    hits.push((cell as u32, tt, k as u32 | if right { RIGHT } else { 0 }));
                });
            }
            let mut counts = vec![0u32; per + 1];
            for h in &hits {
                counts[h.0 as usize + 1] += 1;
            }
            for c in 1..=per {
                counts[c] += counts[c - 1];
            }
            for (o, &c) in offs.iter_mut().zip(&counts) {
                *o = base + c;
            }
            let mut next = counts.clone();
            let mut sorted = vec![(0.0f32, 0u32); hits.len()];
            for h in &hits {
                let slot = &mut next[h.0 as usize];
                sorted[*slot as usize] = (h.1, h.2);
                *slot += 1;
            }
            for c in 0..per {
                let run = &mut sorted[counts[c] as usize..counts[c + 1] as usize];
                if run.len() > 1 {
                    run.sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
                }
                let last = run.len().saturating_sub(1);
                for (k, e) in run.iter_mut().enumerate() {
                    if k == 0 {
                        e.1 |= FIRST;
                    }
                    if k == last {
                        e.1 |= LAST;
                    }
                }
            }
            for (k, (t, id)) in sorted.into_iter().enumerate() {
                ts[k] = t;
                ids[k] = id;
            }
            progress.advance(1);
        });
    progress.finish();
    Ok(store)
}

/// An estimate of the T-intersections a scene will make, before building:
/// a polygon of area A meets about (A/4)·n²·Σ_d |cos θ_d| rays
/// (docs/METHOD.md §3.5), with Σ_d |cos θ_d| ≈ D/2 for a direction set that
/// covers the hemisphere evenly.
pub fn estimate_tints(total_area: f64, n: u32, m: u32) -> u64 {
    (total_area / 4.0 * (n as f64).powi(2) * crate::directions::direction_count(m) as f64 / 2.0).ceil() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use lf_core::NoProgress;

    fn cube(h: f32, c: Vec3) -> Vec<[Vec3; 3]> {
        // Twelve triangles, outward normals, shared vertices exact.
        let v = |x: f32, y: f32, z: f32| c + h * Vec3::new(x, y, z);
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
        let quads = [
            [0, 3, 2, 1],
            [4, 5, 6, 7],
            [0, 1, 5, 4],
            [2, 3, 7, 6],
            [1, 2, 6, 5],
            [0, 4, 7, 3],
        ];
        quads
            .iter()
            .flat_map(|q| [[p[q[0]], p[q[1]], p[q[2]]], [p[q[0]], p[q[2]], p[q[3]]]])
            .collect()
    }

    /// An octahedron subdivided once, projected to a sphere: many shared
    /// edges at every orientation.
    fn ball(r: f32) -> Vec<[Vec3; 3]> {
        let o = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
        let faces = [
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        let mut out = Vec::new();
        for f in faces {
            let (a, b, c) = (o[f[0]], o[f[1]], o[f[2]]);
            let (ab, bc, ca) = ((a + b).normalize(), (b + c).normalize(), (c + a).normalize());
            for t in [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]] {
                out.push(t.map(|p| p * r));
            }
        }
        out
    }

    fn check_closed(space: &VlfSpace, tris: &[[Vec3; 3]]) -> u64 {
        let store = scan_convert(space, tris, &NoProgress).unwrap();
        let mut met = 0;
        for r in 0..space.ray_count() as usize {
            let k = store.range(r);
            assert_eq!(
                k.len() % 2,
                0,
                "ray {:?} meets the closed mesh {} times",
                space.ray_of(r),
                k.len()
            );
            // Entering and leaving alternate: normals face left, then right.
            for (x, e) in k.clone().enumerate() {
                assert_eq!(store.id[e] & RIGHT != 0, x % 2 == 1, "ray {r}");
                assert!(x == 0 || store.t[e] >= store.t[e - 1]);
            }
            met += (!k.is_empty()) as u64;
        }
        met
    }

    #[test]
    fn closed_meshes_stay_closed() {
        // A cube whose faces lie on grid centres (n = 8: centres at odd
        // multiples of 1/8; the cube spans ±3/8), so that rays of the
        // vertical subfield run exactly along its side faces, through the
        // edges of its top and bottom faces and along their diagonals.
        let space = VlfSpace::new(8, 3);
        let tris = cube(3.0 / 8.0, Vec3::ZERO);
        assert!(check_closed(&space, &tris) > 0);
        // Vertically, the top-left rule gives the boundary column x = −3/8
        // and row y = +3/8 to the cube and not the opposite ones: 3 × 3 rays.
        let store = scan_convert(&space, &tris, &NoProgress).unwrap();
        let vertical: Vec<usize> = (0..64).map(|c| store.range(c).len()).filter(|&k| k > 0).collect();
        assert_eq!(vertical, vec![2; 9]);
        let space = VlfSpace::new(24, 4);
        check_closed(&space, &ball(0.7));
        let edge_on = cube(0.25, Vec3::new(space.coord(13), space.coord(9), 0.1));
        check_closed(&space, &edge_on);
    }

    #[test]
    fn rays_through_shared_edges_are_counted_once() {
        // Two triangles of a square split along its diagonal, whose
        // diagonal passes exactly through grid points of the vertical
        // subfield: every covered ray meets exactly one of them.
        let space = VlfSpace::new(8, 1);
        let (lo, hi) = (space.coord(1), space.coord(6));
        let q = [
            Vec3::new(lo, lo, 0.0),
            Vec3::new(hi, lo, 0.0),
            Vec3::new(hi, hi, 0.0),
            Vec3::new(lo, hi, 0.0),
        ];
        for tris in [
            vec![[q[0], q[1], q[2]], [q[0], q[2], q[3]]],
            vec![[q[1], q[2], q[3]], [q[1], q[3], q[0]]],
        ] {
            let store = scan_convert(&space, &tris, &NoProgress).unwrap();
            let mut covered = 0;
            for c in 0..64 {
                let k = store.range(c).len();
                assert!(k <= 1, "cell {c} met {k} times");
                covered += k;
            }
            // 6 × 6 centres lie on the closed square; the top-left rule
            // keeps the left column and the top row of its boundary and
            // gives the others away: 5 × 5.
            assert_eq!(covered, 25);
        }
    }

    /// (A/4)·n²·Σ_d |cos θ_d| rays meet a polygon of area A (docs/METHOD.md §3.5).
    #[test]
    fn rays_meeting_a_polygon_match_its_projected_area() {
        let space = VlfSpace::new(64, 4);
        let dirs = space.directions();
        let mut rng = lf_core::Rng::new(3, 0, 0);
        for _ in 0..5 {
            let u = rng.next_2d();
            let normal = Vec3::new(u.x - 0.5, u.y - 0.5, rng.next_f32() - 0.5).normalize();
            let a = normal.any_orthonormal_vector();
            let b = normal.cross(a);
            let s = 0.5;
            let q = [(-s, -s), (s, -s), (s, s), (-s, s)].map(|(x, y)| x * a + y * b);
            let tris = vec![[q[0], q[1], q[2]], [q[0], q[2], q[3]]];
            let store = scan_convert(&space, &tris, &NoProgress).unwrap();
            let area = (2.0 * s) * (2.0 * s);
            let sum_cos: f32 = (0..dirs.len()).map(|d| dirs.dir(d).dot(normal).abs()).sum();
            let expected = area / 4.0 * 64.0 * 64.0 * sum_cos;
            let got = store.len() as f32;
            assert!((got / expected - 1.0).abs() < 0.03, "{got} rays against {expected}");
        }
    }
}
