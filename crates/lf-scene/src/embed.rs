//! A scene embedded in another file (the `.vlf` file, a light field's
//! geometry proxy): a JSON-serialisable record of its objects and
//! materials, and its triangles as a little-endian byte array. Both are
//! checked on the way back, every number and index, so a damaged embedding
//! gives an error, never a scene that panics later.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::{Material, Scene};

/// Bytes per embedded triangle: its corners (9 × f32 LE, scene units), its
/// material and its object (u32 LE each).
pub const TRIANGLE_BYTES: usize = 44;

/// A checksum of a scene's content: CRC-32 (IEEE) of its record's JSON
/// and its triangle bytes. Equal for scenes that trace alike; any change
/// of a corner, material or object name changes it (up to CRC collisions).
pub fn checksum(scene: &Scene) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(&serde_json::to_vec(&SceneRecord::of(scene)).expect("a scene record serialises"));
    h.update(&SceneRecord::triangle_bytes(scene));
    h.finalize()
}

/// One material, as the scene holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialRecord {
    /// Name from the MTL file.
    pub name: String,
    /// Diffuse albedo.
    pub kd: [f32; 3],
    /// Mirror reflectance.
    pub ks: [f32; 3],
    /// Emitted radiance.
    pub ke: [f32; 3],
    /// Whether it emits from both sides.
    pub two_sided: bool,
}

/// The header part of an embedded scene: its triangle count, object names
/// and materials; the triangles themselves travel as bytes
/// ([`SceneRecord::triangle_bytes`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneRecord {
    /// Number of triangles.
    pub triangles: u64,
    /// Object names, indexed by each triangle's object.
    pub objects: Vec<String>,
    /// Materials, indexed by each triangle's material.
    pub materials: Vec<MaterialRecord>,
}

impl SceneRecord {
    /// The record of `scene` (its triangles go separately).
    pub fn of(scene: &Scene) -> SceneRecord {
        SceneRecord {
            triangles: scene.triangles().len() as u64,
            objects: scene.object_names().to_vec(),
            materials: scene
                .materials()
                .iter()
                .map(|m| MaterialRecord {
                    name: m.name.clone(),
                    kd: m.kd.to_array(),
                    ks: m.ks.to_array(),
                    ke: m.ke.to_array(),
                    two_sided: m.two_sided,
                })
                .collect(),
        }
    }

    /// The triangles of `scene`, [`TRIANGLE_BYTES`] each, as given (the
    /// corners exactly, so that a scene read back intersects bit for bit as
    /// the original).
    pub fn triangle_bytes(scene: &Scene) -> Vec<u8> {
        let mut out = Vec::with_capacity(scene.triangles().len() * TRIANGLE_BYTES);
        for ((c, t), &o) in scene
            .corners()
            .iter()
            .zip(scene.triangles())
            .zip(scene.triangle_objects())
        {
            for v in c {
                for x in v.to_array() {
                    out.extend_from_slice(&x.to_le_bytes());
                }
            }
            out.extend_from_slice(&t.material.to_le_bytes());
            out.extend_from_slice(&o.to_le_bytes());
        }
        out
    }

    /// The scene back from this record and its triangle bytes. Every index
    /// and number is checked (by [`Scene::from_objects`] too); the error
    /// says what is wrong, for the caller to name the file.
    pub fn to_scene(&self, bytes: &[u8]) -> Result<Scene, String> {
        if Some(bytes.len() as u64) != self.triangles.checked_mul(TRIANGLE_BYTES as u64) {
            return Err(format!(
                "{} bytes of triangles, expected {} × {TRIANGLE_BYTES}",
                bytes.len(),
                self.triangles
            ));
        }
        let word = |b: &[u8], at: usize| -> [u8; 4] { [b[at], b[at + 1], b[at + 2], b[at + 3]] };
        let f = |b: &[u8], at: usize| f32::from_le_bytes(word(b, at));
        let u = |b: &[u8], at: usize| u32::from_le_bytes(word(b, at));
        let count = bytes.len() / TRIANGLE_BYTES;
        let (mut tris, mut mats, mut objs) = (
            Vec::with_capacity(count),
            Vec::with_capacity(count),
            Vec::with_capacity(count),
        );
        for t in bytes.chunks_exact(TRIANGLE_BYTES) {
            let v = |k: usize| Vec3::new(f(t, 12 * k), f(t, 12 * k + 4), f(t, 12 * k + 8));
            tris.push([v(0), v(1), v(2)]);
            mats.push(u(t, 36));
            objs.push(u(t, 40));
        }
        let materials = self
            .materials
            .iter()
            .map(|m| {
                let (kd, ks, ke) = (Vec3::from_array(m.kd), Vec3::from_array(m.ks), Vec3::from_array(m.ke));
                if !(kd.is_finite() && ks.is_finite() && ke.is_finite())
                    || kd.min_element() < 0.0
                    || ks.min_element() < 0.0
                    || ke.min_element() < 0.0
                {
                    return Err(format!("material `{}` has a negative or non-finite colour", m.name));
                }
                Ok(Material {
                    name: m.name.clone(),
                    kd,
                    ks,
                    ke,
                    two_sided: m.two_sided,
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        let scene =
            Scene::from_objects(tris, mats, objs, self.objects.clone(), materials).map_err(|e| e.to_string())?;
        if scene.triangles().len() as u64 != self.triangles {
            return Err("it has degenerate triangles".into());
        }
        Ok(scene)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_triangles() -> Scene {
        let (a, b, c, d) = (
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.1),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(-1.0, 1.0, 0.3),
        );
        let m = vec![
            Material::default(),
            Material {
                name: "glow".into(),
                ke: Vec3::new(1.0, 2.0, 3.0),
                ..Material::default()
            },
        ];
        Scene::from_objects(
            vec![[a, b, c], [a, c, d]],
            vec![0, 1],
            vec![1, 0],
            vec!["p".into(), "q".into()],
            m,
        )
        .unwrap()
    }

    #[test]
    fn an_embedded_scene_comes_back_bit_for_bit() {
        let s = two_triangles();
        let rec = SceneRecord::of(&s);
        let bytes = SceneRecord::triangle_bytes(&s);
        assert_eq!(bytes.len(), 2 * TRIANGLE_BYTES);
        let back = rec.to_scene(&bytes).unwrap();
        assert_eq!(back.corners(), s.corners());
        assert_eq!(back.triangle_objects(), s.triangle_objects());
        assert_eq!(back.object_names(), s.object_names());
        assert_eq!(back.materials(), s.materials());
        assert_eq!(SceneRecord::of(&back), rec);
    }

    #[test]
    fn a_damaged_embedding_is_an_error() {
        let s = two_triangles();
        let rec = SceneRecord::of(&s);
        let bytes = SceneRecord::triangle_bytes(&s);
        assert!(rec.to_scene(&bytes[..40]).unwrap_err().contains("bytes of triangles"));
        let mut nan = bytes.clone();
        nan[0..4].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(rec.to_scene(&nan).unwrap_err().contains("NaN"));
        let mut bad = bytes.clone();
        bad[36..40].copy_from_slice(&7u32.to_le_bytes());
        assert!(rec.to_scene(&bad).unwrap_err().contains("material index 7"));
        let mut obj = bytes;
        obj[40..44].copy_from_slice(&9u32.to_le_bytes());
        assert!(rec.to_scene(&obj).unwrap_err().contains("object index 9"));
        let mut neg = rec.clone();
        neg.materials[1].ke[0] = -1.0;
        assert!(neg
            .to_scene(&SceneRecord::triangle_bytes(&s))
            .unwrap_err()
            .contains("glow"));
    }
}
