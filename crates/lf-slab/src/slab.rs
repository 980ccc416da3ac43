use lf_core::{FieldSample, Filter, RadianceField, Ray, RaySpace, Rgb};

use crate::geometry::{GridCoords, SlabGeometry, SlabId};
use crate::SlabParams;

/// One light slab in memory: its geometry and, for every sample (s_i, t_j,
/// u_k, v_l), the radiance along that line (mean of the paths over the
/// sample's 4D footprint) and the depth of the first surface along the
/// node's line, measured from the st plane (infinite where nothing is hit).
#[derive(Debug, Clone, PartialEq)]
pub struct LightSlab {
    /// Placement and resolution.
    pub geometry: SlabGeometry,
    /// Radiance per sample, in [`SlabGeometry::index`] order.
    pub rgb: Vec<[f32; 3]>,
    /// Depth per sample, same order.
    pub depth: Vec<f32>,
}

/// Base index and fraction for linear interpolation at continuous grid
/// coordinate `x` over `n` samples (clamped to the outermost samples).
#[inline(always)]
fn lerp_index(x: f32, n: u32) -> (u32, f32) {
    if n < 2 {
        return (0, 0.0);
    }
    let x = x.clamp(0.0, (n - 1) as f32);
    let i = (x as u32).min(n - 2);
    (i, x - i as f32)
}

#[inline(always)]
fn nearest_index(x: f32, n: u32) -> u32 {
    (x + 0.5).clamp(0.0, (n - 1) as f32) as u32
}

impl LightSlab {
    /// Whether the line with these coordinates lies inside both rectangles.
    #[inline]
    pub fn contains(&self, c: &GridCoords) -> bool {
        let (m, n) = (self.geometry.m as f32 - 0.5, self.geometry.n as f32 - 0.5);
        c.s >= -0.5 && c.s <= m && c.t >= -0.5 && c.t <= m && c.u >= -0.5 && c.u <= n && c.v >= -0.5 && c.v <= n
    }

    /// The stored sample nearest to the coordinates.
    #[inline]
    pub fn nearest(&self, c: &GridCoords) -> (u32, u32, u32, u32) {
        let g = &self.geometry;
        (
            nearest_index(c.s, g.m),
            nearest_index(c.t, g.m),
            nearest_index(c.u, g.n),
            nearest_index(c.v, g.n),
        )
    }

    /// Reconstructed radiance and depth (from the st plane) at the
    /// coordinates: nearest sample, or quadrilinear over the 16 neighbours.
    #[inline]
    pub fn reconstruct(&self, c: &GridCoords, filter: Filter) -> (Rgb, f32) {
        let g = &self.geometry;
        let (i, j, k, l) = self.nearest(c);
        let near = g.index(i, j, k, l);
        let depth = self.depth[near];
        if filter == Filter::Nearest {
            return (Rgb::from_array(self.rgb[near]), depth);
        }
        let (i0, fs) = lerp_index(c.s, g.m);
        let (j0, ft) = lerp_index(c.t, g.m);
        let (k0, fu) = lerp_index(c.u, g.n);
        let (l0, fv) = lerp_index(c.v, g.n);
        let ws = [1.0 - fs, fs];
        let wt = [1.0 - ft, ft];
        let wu = [1.0 - fu, fu];
        let wv = [1.0 - fv, fv];
        let mut sum = Rgb::ZERO;
        for (dj, &wj) in wt.iter().enumerate() {
            for (di, &wi) in ws.iter().enumerate() {
                let w_st = wi * wj;
                if w_st == 0.0 {
                    continue;
                }
                let base = g.index(i0 + di as u32, j0 + dj as u32, k0, l0);
                let n = g.n as usize;
                let p = [base, base + 1, base + n, base + n + 1];
                let w = [wu[0] * wv[0], wu[1] * wv[0], wu[0] * wv[1], wu[1] * wv[1]];
                let mut uv = Rgb::ZERO;
                for q in 0..4 {
                    if w[q] != 0.0 {
                        uv += w[q] * Rgb::from_array(self.rgb[p[q]]);
                    }
                }
                sum += w_st * uv;
            }
        }
        (sum, depth)
    }
}

/// A light field of up to six slabs around one scene: a [`RadianceField`]
/// (radiance along any viewing ray from outside the scene's box, blended
/// across slab borders) and a [`RaySpace`] (its samples are the discrete rays).
#[derive(Debug, Clone, PartialEq)]
pub struct LightField {
    /// How it was built.
    pub params: SlabParams,
    /// The box the slabs are placed around (the scene bounds, padded).
    pub bounds: lf_scene::Bounds,
    /// The slabs present, in [`SlabId::ALL`] order.
    pub slabs: Vec<LightSlab>,
}

/// Index of one discrete ray of a light field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SlabRay {
    /// Position of the slab in [`LightField::slabs`].
    pub slab: usize,
    /// st sample.
    pub i: u32,
    /// st sample.
    pub j: u32,
    /// uv sample.
    pub k: u32,
    /// uv sample.
    pub l: u32,
}

impl LightField {
    /// Whether a camera at `eye` sees valid radiance: a light field holds the
    /// radiance leaving the scene's box, so the eye must be outside it (the
    /// box contains the convex hull of the scene).
    pub fn represents_viewpoint(&self, eye: glam::Vec3) -> bool {
        !self.bounds.contains(eye)
    }

    /// The slab with the given id, if present.
    pub fn slab(&self, id: SlabId) -> Option<&LightSlab> {
        self.slabs.iter().find(|s| s.geometry.id == id)
    }

    /// Bytes of sample data held in memory.
    pub fn memory_bytes(&self) -> u64 {
        self.slabs
            .iter()
            .map(|s| (s.rgb.len() * 12 + s.depth.len() * 4) as u64)
            .sum()
    }
}

impl RadianceField for LightField {
    fn radiance(&self, ray: &Ray, filter: Filter) -> Option<FieldSample> {
        let mut sum = Rgb::ZERO;
        let mut wsum = 0.0;
        let mut best = (0.0f32, f32::INFINITY);
        for slab in &self.slabs {
            let w = slab.geometry.weight(ray.dir);
            if w <= 0.0 {
                continue;
            }
            let Some(c) = slab.geometry.coords(ray) else { continue };
            if !slab.contains(&c) {
                continue;
            }
            let (l, d) = slab.reconstruct(&c, filter);
            sum += w * l;
            wsum += w;
            if w > best.0 {
                best = (w, c.t_st + d);
            }
        }
        (wsum > 0.0).then(|| FieldSample {
            radiance: sum / wsum,
            depth: best.1,
        })
    }

    fn supports(&self, filter: Filter) -> bool {
        matches!(filter, Filter::Nearest | Filter::Linear)
    }
}

impl RaySpace for LightField {
    type Index = SlabRay;

    fn ray_count(&self) -> u64 {
        self.slabs.iter().map(|s| s.geometry.sample_count() as u64).sum()
    }

    fn nearest(&self, ray: &Ray) -> Option<SlabRay> {
        let mut best: Option<(f32, SlabRay)> = None;
        for (n, slab) in self.slabs.iter().enumerate() {
            let w = slab.geometry.weight(ray.dir);
            if w <= 0.0 || best.is_some_and(|(bw, _)| bw >= w) {
                continue;
            }
            let Some(c) = slab.geometry.coords(ray) else { continue };
            if slab.contains(&c) {
                let (i, j, k, l) = slab.nearest(&c);
                best = Some((w, SlabRay { slab: n, i, j, k, l }));
            }
        }
        best.map(|b| b.1)
    }

    fn ray(&self, r: SlabRay) -> Ray {
        self.slabs[r.slab]
            .geometry
            .line(r.i as f32, r.j as f32, r.k as f32, r.l as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::padded_box;
    use glam::Vec3;
    use lf_core::Rng;
    use lf_scene::Bounds;

    /// A slab filled with arbitrary (random) values.
    fn random_slab(id: SlabId) -> LightSlab {
        let b = padded_box(Bounds {
            min: Vec3::splat(-1.0),
            max: Vec3::new(1.0, 0.5, 0.8),
        });
        let g = SlabGeometry::new(id, b, 5, 9);
        let mut rng = Rng::new(4, 4, 4);
        let rgb = (0..g.sample_count())
            .map(|_| [rng.next_f32(), rng.next_f32(), rng.next_f32()])
            .collect();
        let depth = (0..g.sample_count()).map(|_| rng.next_f32() + 1.0).collect();
        LightSlab {
            geometry: g,
            rgb,
            depth,
        }
    }

    #[test]
    fn quadrilinear_is_exact_at_grid_nodes() {
        for id in SlabId::ALL {
            let slab = random_slab(id);
            let g = slab.geometry;
            for (i, j, k, l) in [(0, 0, 0, 0), (4, 4, 8, 8), (2, 3, 5, 1), (1, 4, 0, 7)] {
                let line = g.line(i as f32, j as f32, k as f32, l as f32);
                let c = g.coords(&line).unwrap();
                let stored = Rgb::from_array(slab.rgb[g.index(i, j, k, l)]);
                for filter in [Filter::Linear, Filter::Nearest] {
                    let (got, depth) = slab.reconstruct(&c, filter);
                    assert!(
                        (got - stored).abs().max_element() < 1e-4,
                        "{id:?} {filter:?}: {got} vs {stored}"
                    );
                    assert_eq!(depth, slab.depth[g.index(i, j, k, l)]);
                }
            }
        }
    }

    #[test]
    fn quadrilinear_interpolates_linearly_between_nodes() {
        // A field linear in (s, t, u, v) is reproduced exactly between nodes.
        let mut slab = random_slab(SlabId::ALL[4]);
        let g = slab.geometry;
        let f = |s: f32, t: f32, u: f32, v: f32| 0.1 * s + 0.2 * t + 0.03 * u + 0.05 * v;
        for j in 0..g.m {
            for i in 0..g.m {
                for l in 0..g.n {
                    for k in 0..g.n {
                        slab.rgb[g.index(i, j, k, l)] = [f(i as f32, j as f32, k as f32, l as f32); 3];
                    }
                }
            }
        }
        let (s, t, u, v) = (1.3, 2.7, 4.4, 6.1);
        let c = g.coords(&g.line(s, t, u, v)).unwrap();
        let (got, _) = slab.reconstruct(&c, Filter::Linear);
        assert!((got.x - f(s, t, u, v)).abs() < 1e-3, "{} vs {}", got.x, f(s, t, u, v));
    }

    #[test]
    fn nearest_ray_round_trips_through_the_ray_space() {
        let slab = random_slab(SlabId::ALL[2]);
        let field = LightField {
            params: SlabParams {
                st: 5,
                uv: 9,
                ..SlabParams::default()
            },
            bounds: Bounds {
                min: Vec3::splat(-1.0),
                max: Vec3::splat(1.0),
            },
            slabs: vec![slab],
        };
        let r = SlabRay {
            slab: 0,
            i: 3,
            j: 1,
            k: 7,
            l: 2,
        };
        assert_eq!(field.nearest(&field.ray(r)), Some(r));
        assert_eq!(field.ray_count(), 25 * 81);
    }
}
