//! Mesh simplification for geometry proxies (meshoptimizer's quadric edge
//! collapse, through the `meshopt` crate).

use glam::Vec3;

use crate::{Scene, SceneError};

impl Scene {
    /// A copy of the scene with about `target` triangles: each group of
    /// triangles that share an object and a material is welded (exactly
    /// equal corners become one vertex) and simplified on its own, to its
    /// share of `target` in proportion to its size, with the vertices on
    /// its border locked, so that groups still meet where they met and
    /// every triangle keeps its material and object. A group whose border
    /// leaves nothing to collapse (a quad) stays as it is, so the result
    /// can have more than `target` triangles; a scene already at or below
    /// `target` is copied unchanged.
    pub fn simplified(&self, target: usize) -> Result<Scene, SceneError> {
        let total = self.triangles().len();
        let mats: Vec<u32> = self.triangles().iter().map(|t| t.material).collect();
        if total <= target {
            return Scene::from_objects(
                self.corners().to_vec(),
                mats,
                self.triangle_objects().to_vec(),
                self.object_names().to_vec(),
                self.materials().to_vec(),
            );
        }
        let mut groups: std::collections::BTreeMap<(u32, u32), Vec<usize>> = Default::default();
        for (k, (&o, &m)) in self.triangle_objects().iter().zip(&mats).enumerate() {
            groups.entry((o, m)).or_default().push(k);
        }
        let (mut tris, mut out_mats, mut out_objs) = (Vec::new(), Vec::new(), Vec::new());
        for ((object, material), members) in groups {
            let positions: Vec<[f32; 3]> = members
                .iter()
                .flat_map(|&k| self.corners()[k].map(|v| v.to_array()))
                .collect();
            let (count, remap) = meshopt::generate_vertex_remap(&positions, None);
            let vertices = meshopt::remap_vertex_buffer(&positions, count, &remap);
            let indices = meshopt::remap_index_buffer(None, positions.len(), &remap);
            let want = ((members.len() * target) as f64 / total as f64).round().max(1.0) as usize;
            let adapter = meshopt::VertexDataAdapter::new(meshopt::typed_to_bytes(&vertices), 12, 0)
                .map_err(|e| SceneError::Invalid(format!("simplification: {e}")))?;
            let kept = meshopt::simplify(
                &indices,
                &adapter,
                3 * want,
                1.0,
                meshopt::SimplifyOptions::LockBorder,
                None,
            );
            for t in kept.chunks_exact(3) {
                tris.push([0, 1, 2].map(|c| Vec3::from_array(vertices[t[c] as usize])));
                out_mats.push(material);
                out_objs.push(object);
            }
        }
        Scene::from_objects(
            tris,
            out_mats,
            out_objs,
            self.object_names().to_vec(),
            self.materials().to_vec(),
        )
    }
}

#[cfg(test)]
mod tests {
    use crate::{Material, Scene};
    use glam::Vec3;

    /// A flat n×n grid of quads (2n² triangles) at z = 0.
    fn grid(n: usize) -> Scene {
        let p = |i: usize, j: usize| Vec3::new(i as f32 / n as f32, j as f32 / n as f32, 0.0);
        let mut tris = Vec::new();
        for j in 0..n {
            for i in 0..n {
                tris.push([p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
                tris.push([p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
            }
        }
        let ids = vec![0; tris.len()];
        Scene::from_triangles(tris, ids, vec![Material::default()]).unwrap()
    }

    #[test]
    fn a_flat_grid_simplifies_to_few_triangles_of_the_same_area_and_side() {
        let s = grid(16);
        let small = s.simplified(32).unwrap();
        let n = small.triangles().len();
        assert!(n <= 200 && n < s.triangles().len(), "{n} triangles");
        let area = |s: &Scene| {
            s.corners()
                .iter()
                .map(|c| (c[1] - c[0]).cross(c[2] - c[0]).z * 0.5)
                .sum::<f32>()
        };
        // Same area, same orientation (every z-component of the normal
        // positive), on the same plane.
        assert!((area(&small) - 1.0).abs() < 1e-4, "area {}", area(&small));
        assert!(small.corners().iter().all(|c| (c[1] - c[0]).cross(c[2] - c[0]).z > 0.0));
        assert!(small.corners().iter().flatten().all(|v| v.z == 0.0));
    }

    #[test]
    fn a_small_scene_is_kept_as_it_is() {
        let s = grid(2);
        let same = s.simplified(100).unwrap();
        // The scene keeps its own triangle order (its BVH's): compare sets.
        let sorted = |s: &Scene| {
            let mut v: Vec<[u32; 9]> = s
                .corners()
                .iter()
                .map(|c| {
                    let f = c.map(|p| p.to_array()).concat();
                    std::array::from_fn(|k| f[k].to_bits())
                })
                .collect();
            v.sort();
            v
        };
        assert_eq!(sorted(&same), sorted(&s));
    }
}
