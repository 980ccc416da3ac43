//! The `.vlf` file: the project's container ([`lf_core::container`]) with a
//! JSON header (the [`VlfInfo`], the embedded scene's objects and materials,
//! and the sections: ray counts, t, radiance, per-T-intersection objects and
//! the scene's triangles). docs/FORMAT.md describes it byte for byte.

use std::path::Path;

use half::f16;
use lf_core::container::{Codec, Format, Reader, Section, SectionsBuilder};
use lf_core::fsio::{Output, OutputKind};
use serde::{Deserialize, Serialize};

use crate::field::VirtualLightField;
use crate::records::{VlfInfo, VLF_FORMAT, VLF_MAGIC, VLF_VERSION};
use crate::space::{VlfSpace, N_RANGE};
use crate::{direction_count, VlfError, M_RANGE};
use lf_scene::embed::SceneRecord;
use lf_scene::Scene;

/// Values per conversion chunk when streaming sections.
const CHUNK: usize = 1 << 16;

/// The `.vlf` container format.
pub const VLF: Format = Format {
    magic: VLF_MAGIC,
    what: "virtual light field (.vlf)",
};

/// A `.vlf` file as an output: one with the magic may be replaced.
pub const VLF_OUTPUT: OutputKind = OutputKind {
    what: "virtual light field (.vlf)",
    dir: false,
    recognise: |p| lf_core::container::is_format(p, &VLF),
};

/// The sections of a `.vlf` file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Sections {
    /// Per ray, its T-intersection count (u32 LE), zstd.
    counts: Section,
    /// Per T-intersection, t (f32 LE; its sign is the normal side), raw.
    t: Section,
    /// Per T-intersection, RGB radiance (3 × f16 LE), raw.
    radiance: Section,
    /// Per T-intersection, its surface (u32 LE: object modulo 2¹⁶ in the
    /// high half, octahedral triangle normal in the low), zstd (version 3
    /// on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    surfaces: Option<Section>,
    /// Per scene triangle, its corners (9 × f32 LE, scene units), material
    /// and object (u32 LE each): 44 bytes, zstd (version 3 on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    triangles: Option<Section>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    info: VlfInfo,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    scene: Option<SceneRecord>,
    sections: Sections,
}

/// The versions this build reads: 2 (no embedded scene) and 3.
const READ_VERSIONS: std::ops::RangeInclusive<u64> = 2..=3;

fn corrupt(path: &Path, message: impl Into<String>) -> VlfError {
    VlfError::Corrupt {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Feeds a slice of values as little-endian bytes to `sink`, in chunks.
fn for_bytes<T: Copy>(
    values: &[T],
    width: usize,
    enc: impl Fn(T, &mut [u8]),
    mut sink: impl FnMut(&[u8]) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let mut buf = vec![0u8; CHUNK * width];
    for chunk in values.chunks(CHUNK) {
        for (v, b) in chunk.iter().zip(buf.chunks_exact_mut(width)) {
            enc(*v, b);
        }
        sink(&buf[..chunk.len() * width])?;
    }
    Ok(())
}

fn enc_f32(v: f32, b: &mut [u8]) {
    b.copy_from_slice(&v.to_le_bytes());
}

fn enc_rgb(v: [f16; 3], b: &mut [u8]) {
    for (c, o) in v.iter().zip(b.chunks_exact_mut(2)) {
        o.copy_from_slice(&c.to_le_bytes());
    }
}

fn crc_of<T: Copy>(values: &[T], width: usize, enc: impl Fn(T, &mut [u8])) -> u32 {
    let mut h = crc32fast::Hasher::new();
    for_bytes(values, width, enc, |b| {
        h.update(b);
        Ok(())
    })
    .expect("hashing does not fail");
    h.finalize()
}

/// Opens a `.vlf` file and checks its header: format, version, n and m in
/// range, counts consistent with n and m, a finite normalisation, section
/// sizes matching the T-intersection count.
fn open_checked(path: &Path) -> Result<(Reader, Header), VlfError> {
    let r = Reader::open(path, &VLF)?;
    let value: serde_json::Value = r.parse()?;
    if value.pointer("/info/format").and_then(|v| v.as_str()) != Some(VLF_FORMAT) {
        return Err(corrupt(path, "header does not say format \"vlf\""));
    }
    let version = value.pointer("/info/version").and_then(|v| v.as_u64());
    if !version.is_some_and(|v| READ_VERSIONS.contains(&v)) {
        return Err(VlfError::Version {
            path: path.to_path_buf(),
            found: version.map_or("none".into(), |v| v.to_string()),
        });
    }
    let header: Header = r.parse()?;
    let info = &header.info;
    if !N_RANGE.contains(&info.n) || !M_RANGE.contains(&info.m) {
        return Err(corrupt(
            path,
            format!("n = {}, m = {} are out of range", info.n, info.m),
        ));
    }
    let rays = VlfSpace::ray_count_of(info.n, info.m);
    if info.rays != rays || info.directions != direction_count(info.m) {
        return Err(corrupt(path, "ray or direction count does not match n and m"));
    }
    if !(info.scale.is_finite() && info.scale > 0.0) || info.center.iter().any(|c| !c.is_finite()) {
        return Err(corrupt(path, "the normalisation is not finite and positive"));
    }
    let tints = info.t_intersections;
    if tints > u32::MAX as u64 {
        return Err(corrupt(
            path,
            format!("{tints} T-intersections are more than the format holds"),
        ));
    }
    let s = &header.sections;
    if s.counts.raw_bytes != rays * 4 || s.t.raw_bytes != tints * 4 || s.radiance.raw_bytes != tints * 6 {
        return Err(corrupt(
            path,
            "section sizes do not match the ray and T-intersection counts",
        ));
    }
    if info.version >= 3 {
        let Some(scene) = &header.scene else {
            return Err(corrupt(path, "a version-3 file must embed its scene"));
        };
        let (Some(surfaces), Some(triangles)) = (&s.surfaces, &s.triangles) else {
            return Err(corrupt(path, "the surface or triangle section is missing"));
        };
        if surfaces.raw_bytes != tints * 4 || Some(triangles.raw_bytes) != scene.byte_len() {
            return Err(corrupt(
                path,
                "the surface or triangle section does not match its count",
            ));
        }
    } else if header.scene.is_some() || s.surfaces.is_some() || s.triangles.is_some() {
        return Err(corrupt(path, "a version-2 file cannot embed a scene"));
    }
    Ok((r, header))
}

impl VirtualLightField {
    /// Writes the field atomically (a partial file never carries the final
    /// name; an existing `.vlf` is replaced only when the new one is whole).
    /// A header holding a non-finite number is refused before anything is
    /// written. Returns the file's size.
    pub fn save(&self, out: &Output) -> Result<u64, VlfError> {
        let counts: Vec<u8> = self
            .offsets
            .windows(2)
            .flat_map(|w| (w[1] - w[0]).to_le_bytes())
            .collect();
        let mut b = SectionsBuilder::new();
        let sections = Sections {
            counts: b.add(&counts, Codec::Zstd, 3)?,
            t: b.add_streamed(self.t.len() as u64 * 4, crc_of(&self.t, 4, enc_f32), |w| {
                for_bytes(&self.t, 4, enc_f32, |x| w.write_all(x))
            }),
            radiance: b.add_streamed(
                self.radiance.len() as u64 * 6,
                crc_of(&self.radiance, 6, enc_rgb),
                |w| for_bytes(&self.radiance, 6, enc_rgb, |x| w.write_all(x)),
            ),
            surfaces: None,
            triangles: None,
        };
        drop(counts);
        let mut sections = sections;
        let mut info = self.info.clone();
        let scene = match &self.scene {
            Some(scene) => {
                let surfaces: Vec<u8> = self.surface.iter().flat_map(|o| o.to_le_bytes()).collect();
                sections.surfaces = Some(b.add(&surfaces, Codec::Zstd, 3)?);
                drop(surfaces);
                sections.triangles = Some(b.add(&SceneRecord::triangle_bytes(scene), Codec::Zstd, 3)?);
                Some(SceneRecord::of(scene))
            }
            None => {
                // A field read from a version-2 file is written as one.
                info.version = 2;
                None
            }
        };
        if scene.is_some() {
            info.version = VLF_VERSION;
        }
        let header = Header { info, scene, sections };
        Ok(b.write(out, &VLF, &header)?)
    }

    /// Reads only the header of a `.vlf` file (cheap: no ray data), checked
    /// as [`VirtualLightField::load`] checks it.
    pub fn read_info(path: &Path) -> Result<VlfInfo, VlfError> {
        Ok(open_checked(path)?.1.info)
    }

    /// Reads the header and checks every section's bounds and checksum,
    /// streaming them (for `vlf info`: what it reports is checked, at little
    /// memory).
    pub fn verify(path: &Path) -> Result<VlfInfo, VlfError> {
        let (mut r, h) = open_checked(path)?;
        let s = &h.sections;
        r.verify(&s.counts, "ray counts")?;
        r.verify(&s.t, "t section")?;
        r.verify(&s.radiance, "radiance section")?;
        if let Some(o) = &s.surfaces {
            r.verify(o, "surface section")?;
        }
        if let Some(t) = &s.triangles {
            r.verify(t, "triangle section")?;
        }
        Ok(h.info)
    }

    /// Whether `path` is a regular file starting with the `.vlf` magic.
    pub fn is_vlf(path: &Path) -> bool {
        lf_core::container::is_format(path, &VLF)
    }

    /// Loads a `.vlf` file, checking its header, every section's checksum
    /// and decoded size, the consistency of its counts, every t within its
    /// ray and every radiance finite and ≥ 0, before anything is used.
    pub fn load(path: &Path) -> Result<VirtualLightField, VlfError> {
        let (mut r, header) = open_checked(path)?;
        let info = &header.info;
        let (rays, tints) = (info.rays, info.t_intersections);
        let s = &header.sections;
        let need = s.counts.bytes
            + s.t.bytes
            + s.radiance.bytes
            + s.surfaces.as_ref().map_or(0, |o| o.bytes)
            + s.triangles.as_ref().map_or(0, |t| t.bytes);
        if r.data_len() < need {
            return Err(corrupt(
                path,
                format!(
                    "truncated: the sections need {need} bytes, the file has {}",
                    r.data_len()
                ),
            ));
        }
        lf_core::check_memory(
            info.view_memory_bytes() + s.counts.bytes + rays * 4,
            "this virtual light field",
        )?;
        let counts = r.section(&s.counts, rays * 4, "ray counts")?;
        let mut offsets = Vec::with_capacity(rays as usize + 1);
        let mut sum = 0u64;
        offsets.push(0u32);
        for c in counts.chunks_exact(4) {
            sum += u32::from_le_bytes(c.try_into().expect("4 bytes")) as u64;
            if sum > tints {
                return Err(corrupt(path, "ray counts exceed the T-intersection count"));
            }
            offsets.push(sum as u32);
        }
        drop(counts);
        if sum != tints {
            return Err(corrupt(path, "ray counts do not add up to the T-intersection count"));
        }
        let t_bytes = r.section(&s.t, tints * 4, "t section")?;
        let t: Vec<f32> = t_bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes")))
            .collect();
        drop(t_bytes);
        if t.iter().any(|t| t.is_nan() || t.abs() > 1.0) {
            return Err(corrupt(path, "a T-intersection lies outside its ray"));
        }
        let rgb_bytes = r.section(&s.radiance, tints * 6, "radiance section")?;
        let radiance: Vec<[f16; 3]> = rgb_bytes
            .chunks_exact(6)
            .map(|b| [0, 2, 4].map(|o| f16::from_le_bytes([b[o], b[o + 1]])))
            .collect();
        drop(rgb_bytes);
        if let Some(c) = radiance
            .iter()
            .flatten()
            .find(|c| !(c.is_finite() && c.to_f32() >= 0.0))
        {
            return Err(corrupt(
                path,
                format!("the radiance section holds {c}: radiance is finite and ≥ 0"),
            ));
        }
        let (surface, scene) = match (&header.scene, &s.surfaces, &s.triangles) {
            (Some(rec), Some(os), Some(ts)) => {
                let bytes = r.section(os, tints * 4, "surface section")?;
                let surface: Vec<u32> = bytes
                    .chunks_exact(4)
                    .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
                    .collect();
                drop(bytes);
                let scene = read_scene(
                    path,
                    rec,
                    &r.section(ts, rec.byte_len().unwrap_or(u64::MAX), "triangle section")?,
                )?;
                let count = scene.object_names().len();
                if count <= 0xffff {
                    if let Some(o) = surface.iter().map(|s| s >> 16).find(|&o| o as usize >= count) {
                        return Err(corrupt(
                            path,
                            format!("a T-intersection names object {o}, but the scene has {count}"),
                        ));
                    }
                }
                (surface, Some(std::sync::Arc::new(scene)))
            }
            _ => (Vec::new(), None),
        };
        Ok(VirtualLightField {
            space: VlfSpace::new(info.n, info.m),
            norm: lf_scene::Normalization {
                center: glam::Vec3::from_array(info.center),
                scale: info.scale,
            },
            offsets,
            t,
            radiance,
            surface,
            scene,
            exact: crate::ExactOptions::default(),
            cache: std::sync::OnceLock::new(),
            info: header.info,
        })
    }
}

/// The embedded scene from its header record and triangle section.
fn read_scene(path: &Path, rec: &SceneRecord, bytes: &[u8]) -> Result<Scene, VlfError> {
    rec.to_scene(bytes)
        .map_err(|e| corrupt(path, format!("the embedded scene: {e}")))
}
