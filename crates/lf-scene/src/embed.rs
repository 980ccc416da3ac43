//! A scene embedded in another file (the `.vlf` file, a light field's
//! geometry proxy): a JSON-serialisable record of its objects, materials
//! and textures, and its triangles (with vertex normals, texture
//! coordinates and texels where it has them) as a little-endian byte
//! array. Both are checked on the way back, every number and index, so a
//! damaged embedding gives an error, never a scene that panics later.
//! Records written before materials had models, normals and textures read
//! as they were meant: `Ks` a mirror.

use std::sync::Arc;

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::texture::{Texels, Texture, TextureMap};
use crate::{Material, Mesh, Scene, Surface};

/// Bytes per embedded triangle: its corners (9 × f32 LE, scene units), its
/// material and its object (u32 LE each).
pub const TRIANGLE_BYTES: usize = 44;
/// Bytes per triangle of vertex normals (9 × f32 LE), where present.
pub const NORMAL_BYTES: usize = 36;
/// Bytes per triangle of texture coordinates (6 × f32 LE), where present.
pub const UV_BYTES: usize = 24;

/// A checksum of a scene's content: CRC-32 (IEEE) of its record's JSON
/// and its bytes. Equal for scenes that trace alike; any change of a
/// corner, material, texture or object name changes it (up to CRC
/// collisions).
pub fn checksum(scene: &Scene) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(&serde_json::to_vec(&SceneRecord::of(scene)).expect("a scene record serialises"));
    h.update(&SceneRecord::triangle_bytes(scene));
    h.finalize()
}

/// A texture as one material statement uses it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapRecord {
    /// Index into [`SceneRecord::textures`].
    pub texture: u32,
    /// Whether coordinates clamp (else repeat).
    pub clamp: bool,
    /// Added to the scaled coordinates.
    pub offset: [f32; 2],
    /// Multiplies the coordinates.
    pub scale: [f32; 2],
}

/// One texture's header; its texels travel in the bytes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TextureRecord {
    /// The file it came from.
    pub name: String,
    /// Width, texels.
    pub width: u32,
    /// Height, texels.
    pub height: u32,
    /// Whether it has an alpha channel.
    pub has_alpha: bool,
    /// `srgb8` (4 bytes per texel) or `linear32` (16).
    pub encoding: String,
}

impl TextureRecord {
    fn texel_bytes(&self) -> Option<u64> {
        let per = match self.encoding.as_str() {
            "srgb8" => 4,
            "linear32" => 16,
            _ => return None,
        };
        (self.width as u64).checked_mul(self.height as u64)?.checked_mul(per)
    }
}

/// One material, as the scene holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialRecord {
    /// Name from the MTL file.
    pub name: String,
    /// Diffuse albedo.
    pub kd: [f32; 3],
    /// Specular reflectance (its meaning is the model's).
    pub ks: [f32; 3],
    /// Emitted radiance.
    pub ke: [f32; 3],
    /// Whether it emits from both sides.
    pub two_sided: bool,
    /// `diffuse`, `glossy`, `mirror`, `fresnel-mirror` or `glass`; absent
    /// in older records, which meant a mirror where `ks` is non-zero.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// Phong exponent of `glossy`, index of refraction of `glass`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parameter: Option<f32>,
    /// Transmission filter of glass.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tf: Option<[f32; 3]>,
    /// Opacity below 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opacity: Option<f32>,
    /// Diffuse texture.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_kd: Option<MapRecord>,
    /// Emission texture.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_ke: Option<MapRecord>,
    /// Opacity texture.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_d: Option<MapRecord>,
}

/// The header part of an embedded scene: its triangle count, object names,
/// materials, textures and which per-triangle attributes follow; the
/// triangles themselves travel as bytes ([`SceneRecord::triangle_bytes`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneRecord {
    /// Number of triangles.
    pub triangles: u64,
    /// Object names, indexed by each triangle's object.
    pub objects: Vec<String>,
    /// Materials, indexed by each triangle's material.
    pub materials: Vec<MaterialRecord>,
    /// Whether vertex normals follow the triangles.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub normals: bool,
    /// Whether texture coordinates follow (after the normals).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub uvs: bool,
    /// Textures, whose texels follow in this order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub textures: Vec<TextureRecord>,
}

fn le_f32s(out: &mut Vec<u8>, xs: impl IntoIterator<Item = f32>) {
    for x in xs {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

impl SceneRecord {
    /// The record of `scene` (its triangles go separately).
    pub fn of(scene: &Scene) -> SceneRecord {
        let mut textures: Vec<Arc<Texture>> = Vec::new();
        let mut map = |m: &Option<TextureMap>| -> Option<MapRecord> {
            let m = m.as_ref()?;
            let k = match textures
                .iter()
                .position(|t| Arc::ptr_eq(t, &m.texture) || **t == *m.texture)
            {
                Some(k) => k,
                None => {
                    textures.push(m.texture.clone());
                    textures.len() - 1
                }
            };
            Some(MapRecord {
                texture: k as u32,
                clamp: m.clamp,
                offset: m.offset.to_array(),
                scale: m.scale.to_array(),
            })
        };
        let materials = scene
            .materials()
            .iter()
            .map(|m| {
                let (model, parameter) = match m.surface {
                    Surface::Diffuse => ("diffuse", None),
                    Surface::Glossy { exponent } => ("glossy", Some(exponent)),
                    Surface::Mirror => ("mirror", None),
                    Surface::FresnelMirror => ("fresnel-mirror", None),
                    Surface::Glass { ior } => ("glass", Some(ior)),
                };
                MaterialRecord {
                    name: m.name.clone(),
                    kd: m.kd.to_array(),
                    ks: m.ks.to_array(),
                    ke: m.ke.to_array(),
                    two_sided: m.two_sided,
                    model: Some(model.into()),
                    parameter,
                    tf: (m.tf != Vec3::ONE).then(|| m.tf.to_array()),
                    opacity: (m.opacity != 1.0).then_some(m.opacity),
                    map_kd: map(&m.map_kd),
                    map_ke: map(&m.map_ke),
                    map_d: map(&m.map_d),
                }
            })
            .collect();
        SceneRecord {
            triangles: scene.triangles().len() as u64,
            objects: scene.object_names().to_vec(),
            materials,
            normals: scene.normals().is_some(),
            uvs: scene.uvs().is_some(),
            textures: textures
                .iter()
                .map(|t| TextureRecord {
                    name: t.name.clone(),
                    width: t.width,
                    height: t.height,
                    has_alpha: t.has_alpha,
                    encoding: match t.texels {
                        Texels::Srgb8(_) => "srgb8",
                        Texels::Linear(_) => "linear32",
                    }
                    .into(),
                })
                .collect(),
        }
    }

    /// The textures in the order [`SceneRecord::of`] numbers them.
    fn textures_of(scene: &Scene) -> Vec<Arc<Texture>> {
        let mut textures: Vec<Arc<Texture>> = Vec::new();
        for m in scene.materials() {
            for t in [&m.map_kd, &m.map_ke, &m.map_d].into_iter().flatten() {
                if !textures.iter().any(|k| Arc::ptr_eq(k, &t.texture) || **k == *t.texture) {
                    textures.push(t.texture.clone());
                }
            }
        }
        textures
    }

    /// How many bytes [`SceneRecord::triangle_bytes`] gives for a scene of
    /// this record, or `None` where that overflows or a texture's encoding
    /// is unknown.
    pub fn byte_len(&self) -> Option<u64> {
        let per = TRIANGLE_BYTES as u64
            + if self.normals { NORMAL_BYTES as u64 } else { 0 }
            + if self.uvs { UV_BYTES as u64 } else { 0 };
        let mut total = self.triangles.checked_mul(per)?;
        for t in &self.textures {
            total = total.checked_add(t.texel_bytes()?)?;
        }
        Some(total)
    }

    /// The scene's bytes: its triangles, [`TRIANGLE_BYTES`] each, as given
    /// (the corners exactly, so that a scene read back intersects bit for
    /// bit as the original); then, where it has them, the vertex normals
    /// ([`NORMAL_BYTES`] per triangle), the texture coordinates
    /// ([`UV_BYTES`] per triangle) and each texture's texels.
    pub fn triangle_bytes(scene: &Scene) -> Vec<u8> {
        let mut out = Vec::with_capacity(scene.triangles().len() * TRIANGLE_BYTES);
        for ((c, t), &o) in scene
            .corners()
            .iter()
            .zip(scene.triangles())
            .zip(scene.triangle_objects())
        {
            le_f32s(&mut out, c.iter().flat_map(|v| v.to_array()));
            out.extend_from_slice(&t.material.to_le_bytes());
            out.extend_from_slice(&o.to_le_bytes());
        }
        if let Some(normals) = scene.normals() {
            le_f32s(&mut out, normals.iter().flatten().flat_map(|v| v.to_array()));
        }
        if let Some(uvs) = scene.uvs() {
            le_f32s(&mut out, uvs.iter().flatten().flat_map(|v| v.to_array()));
        }
        for t in Self::textures_of(scene) {
            match &t.texels {
                Texels::Srgb8(px) => out.extend(px.iter().flatten()),
                Texels::Linear(px) => le_f32s(&mut out, px.iter().flatten().copied()),
            }
        }
        out
    }

    /// The scene back from this record and its bytes. Every index and
    /// number is checked (by [`Scene::from_mesh`] too); the error says
    /// what is wrong, for the caller to name the file.
    pub fn to_scene(&self, bytes: &[u8]) -> Result<Scene, String> {
        let expect = self
            .byte_len()
            .ok_or_else(|| "its size overflows, or a texture has an unknown encoding".to_string())?;
        if bytes.len() as u64 != expect {
            return Err(format!(
                "{} bytes of triangles, normals, texture coordinates and textures, expected {expect}",
                bytes.len(),
            ));
        }
        let word = |b: &[u8], at: usize| -> [u8; 4] { [b[at], b[at + 1], b[at + 2], b[at + 3]] };
        let f = |b: &[u8], at: usize| f32::from_le_bytes(word(b, at));
        let u = |b: &[u8], at: usize| u32::from_le_bytes(word(b, at));
        let count = self.triangles as usize;
        let (tri_bytes, rest) = bytes.split_at(count * TRIANGLE_BYTES);
        let (mut tris, mut mats, mut objs) = (
            Vec::with_capacity(count),
            Vec::with_capacity(count),
            Vec::with_capacity(count),
        );
        for t in tri_bytes.chunks_exact(TRIANGLE_BYTES) {
            let v = |k: usize| Vec3::new(f(t, 12 * k), f(t, 12 * k + 4), f(t, 12 * k + 8));
            tris.push([v(0), v(1), v(2)]);
            mats.push(u(t, 36));
            objs.push(u(t, 40));
        }
        let (normals, rest) = if self.normals {
            let (n, rest) = rest.split_at(count * NORMAL_BYTES);
            let v = |t: &[u8], k: usize| Vec3::new(f(t, 12 * k), f(t, 12 * k + 4), f(t, 12 * k + 8));
            (
                Some(
                    n.chunks_exact(NORMAL_BYTES)
                        .map(|t| [v(t, 0), v(t, 1), v(t, 2)])
                        .collect(),
                ),
                rest,
            )
        } else {
            (None, rest)
        };
        let (uvs, mut rest) = if self.uvs {
            let (n, rest) = rest.split_at(count * UV_BYTES);
            let v = |t: &[u8], k: usize| Vec2::new(f(t, 8 * k), f(t, 8 * k + 4));
            (
                Some(n.chunks_exact(UV_BYTES).map(|t| [v(t, 0), v(t, 1), v(t, 2)]).collect()),
                rest,
            )
        } else {
            (None, rest)
        };
        let mut textures = Vec::with_capacity(self.textures.len());
        for t in &self.textures {
            if t.width == 0 || t.height == 0 {
                return Err(format!("texture `{}` is empty", t.name));
            }
            let n = t.texel_bytes().expect("checked by byte_len") as usize;
            let (px, after) = rest.split_at(n);
            rest = after;
            let texels = if t.encoding == "srgb8" {
                Texels::Srgb8(px.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect())
            } else {
                let v: Vec<[f32; 4]> = px
                    .chunks_exact(16)
                    .map(|c| [f(c, 0), f(c, 4), f(c, 8), f(c, 12)])
                    .collect();
                if v.iter().flatten().any(|x| !x.is_finite()) {
                    return Err(format!("texture `{}` has a non-finite texel", t.name));
                }
                Texels::Linear(v)
            };
            textures.push(Arc::new(Texture {
                name: t.name.clone(),
                width: t.width,
                height: t.height,
                has_alpha: t.has_alpha,
                texels,
            }));
        }
        let map = |m: &Option<MapRecord>, owner: &str| -> Result<Option<TextureMap>, String> {
            let Some(m) = m else { return Ok(None) };
            let texture = textures
                .get(m.texture as usize)
                .ok_or_else(|| format!("material `{owner}` names texture {} of {}", m.texture, textures.len()))?
                .clone();
            let (offset, scale) = (Vec2::from_array(m.offset), Vec2::from_array(m.scale));
            if !(offset.is_finite() && scale.is_finite()) {
                return Err(format!("material `{owner}` has a non-finite texture offset or scale"));
            }
            Ok(Some(TextureMap {
                texture,
                clamp: m.clamp,
                offset,
                scale,
            }))
        };
        let materials = self
            .materials
            .iter()
            .map(|m| {
                let (kd, ks, ke) = (Vec3::from_array(m.kd), Vec3::from_array(m.ks), Vec3::from_array(m.ke));
                let p = m.parameter.unwrap_or(f32::NAN);
                let surface = match m.model.as_deref() {
                    None if ks == Vec3::ZERO => Surface::Diffuse,
                    None | Some("mirror") => Surface::Mirror,
                    Some("diffuse") => Surface::Diffuse,
                    Some("glossy") => Surface::Glossy { exponent: p },
                    Some("fresnel-mirror") => Surface::FresnelMirror,
                    Some("glass") => Surface::Glass { ior: p },
                    Some(other) => return Err(format!("material `{}` has unknown model `{other}`", m.name)),
                };
                let material = Material {
                    name: m.name.clone(),
                    surface,
                    kd,
                    ks,
                    ke,
                    tf: m.tf.map_or(Vec3::ONE, Vec3::from_array),
                    opacity: m.opacity.unwrap_or(1.0),
                    two_sided: m.two_sided,
                    map_kd: map(&m.map_kd, &m.name)?,
                    map_ke: map(&m.map_ke, &m.name)?,
                    map_d: map(&m.map_d, &m.name)?,
                };
                material.validate()?;
                Ok(material)
            })
            .collect::<Result<Vec<_>, String>>()?;
        let scene = Scene::from_mesh(
            Mesh {
                triangles: tris,
                materials: mats,
                objects: objs,
                object_names: self.objects.clone(),
                normals,
                uvs,
            },
            materials,
        )
        .map_err(|e| e.to_string())?;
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
        let mut obj = bytes.clone();
        obj[40..44].copy_from_slice(&9u32.to_le_bytes());
        assert!(rec.to_scene(&obj).unwrap_err().contains("object index 9"));
        let mut neg = rec.clone();
        neg.materials[1].ke[0] = -1.0;
        assert!(neg
            .to_scene(&SceneRecord::triangle_bytes(&s))
            .unwrap_err()
            .contains("glow"));
        let mut model = rec.clone();
        model.materials[0].model = Some("velvet".into());
        assert!(model.to_scene(&bytes).unwrap_err().contains("velvet"));
    }

    #[test]
    fn every_material_model_normals_uvs_and_textures_come_back() {
        use crate::texture::{Texels, Texture, TextureMap};
        let tex = Arc::new(Texture {
            name: "t.png".into(),
            width: 2,
            height: 1,
            has_alpha: true,
            texels: Texels::Srgb8(vec![[1, 2, 3, 4], [250, 251, 252, 253]]),
        });
        let lin = Arc::new(Texture::from_linear(
            "l.png",
            1,
            2,
            vec![[0.5, 0.25, 0.125, 1.0], [2.0, 0.0, 1.0, 0.5]],
        ));
        let mut map = TextureMap::new(tex.clone());
        map.clamp = true;
        map.offset = Vec2::new(0.25, -1.0);
        map.scale = Vec2::new(2.0, 3.0);
        let materials = vec![
            Material {
                name: "tiles".into(),
                map_kd: Some(map),
                map_d: Some(TextureMap::new(lin.clone())),
                opacity: 0.75,
                ..Material::default()
            },
            Material::new(
                "shiny",
                Surface::Glossy { exponent: 80.0 },
                Vec3::splat(0.3),
                Vec3::splat(0.4),
            ),
            Material::mirror("mirror", Vec3::ZERO, Vec3::splat(0.9)),
            Material::new("coat", Surface::FresnelMirror, Vec3::splat(0.5), Vec3::splat(0.04)),
            Material {
                tf: Vec3::new(0.9, 0.8, 0.7),
                map_ke: Some(TextureMap::new(tex)),
                ke: Vec3::ONE,
                ..Material::new("glass", Surface::Glass { ior: 1.33 }, Vec3::ZERO, Vec3::ZERO)
            },
        ];
        let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        let tris: Vec<[Vec3; 3]> = (0..5)
            .map(|k| {
                let z = k as f32;
                [v(0.0, 0.0, z), v(1.0, 0.0, z), v(0.0, 1.0, z)]
            })
            .collect();
        let mesh = Mesh {
            triangles: tris,
            materials: vec![0, 1, 2, 3, 4],
            objects: vec![0; 5],
            object_names: vec!["all".into()],
            normals: Some(
                (0..5)
                    .map(|k| [Vec3::Z, v(0.1 * k as f32, 0.0, 1.0).normalize(), Vec3::Z])
                    .collect(),
            ),
            uvs: Some(
                (0..5)
                    .map(|k| [Vec2::ZERO, Vec2::new(k as f32, 0.5), Vec2::Y])
                    .collect(),
            ),
        };
        let s = Scene::from_mesh(mesh, materials).unwrap();
        let rec = SceneRecord::of(&s);
        // Two textures, each once, though three statements use them.
        assert_eq!(rec.textures.len(), 2);
        let bytes = SceneRecord::triangle_bytes(&s);
        assert_eq!(Some(bytes.len() as u64), rec.byte_len());
        // Through JSON, as a file holds it.
        let rec: SceneRecord = serde_json::from_str(&serde_json::to_string(&rec).unwrap()).unwrap();
        let back = rec.to_scene(&bytes).unwrap();
        assert_eq!(back.materials(), s.materials());
        assert_eq!(back.normals(), s.normals());
        assert_eq!(back.uvs(), s.uvs());
        assert_eq!(back.corners(), s.corners());
        assert_eq!(checksum(&back), checksum(&s));
        // A damaged texture index or a truncated texel array is an error.
        let mut bad = rec.clone();
        bad.materials[0].map_kd.as_mut().unwrap().texture = 5;
        assert!(bad.to_scene(&bytes).unwrap_err().contains("texture 5"));
        assert!(rec.to_scene(&bytes[..bytes.len() - 4]).is_err());
    }

    #[test]
    fn a_record_from_before_material_models_reads_ks_as_a_mirror() {
        let old = r#"{"triangles":1,"objects":["o"],"materials":[{"name":"m","kd":[0,0,0],"ks":[0.9,0.9,0.9],"ke":[0,0,0],"two_sided":false},{"name":"d","kd":[0.5,0.5,0.5],"ks":[0,0,0],"ke":[0,0,0],"two_sided":false}]}"#;
        let rec: SceneRecord = serde_json::from_str(old).unwrap();
        let mut bytes = Vec::new();
        le_f32s(&mut bytes, [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        bytes.extend_from_slice(&0u32.to_le_bytes());
        bytes.extend_from_slice(&0u32.to_le_bytes());
        let s = rec.to_scene(&bytes).unwrap();
        assert_eq!(s.materials()[0].surface, Surface::Mirror);
        assert_eq!(s.materials()[1].surface, Surface::Diffuse);
    }
}
