//! The `.vlf` file: magic bytes, a JSON header (the [`VlfInfo`] and a table
//! of sections) and three sections, each with a CRC-32. docs/FORMAT.md
//! describes it byte for byte.

use std::io::{Read, Write};
use std::path::Path;

use half::f16;
use serde::{Deserialize, Serialize};

use crate::field::{VirtualLightField, VlfInfo};
use crate::space::{VlfSpace, N_RANGE};
use crate::{direction_count, VlfError, M_RANGE};

/// First eight bytes of every `.vlf` file.
pub const VLF_MAGIC: &[u8; 8] = b"VLF\0RS\r\n";
/// The header's `format`.
pub const VLF_FORMAT: &str = "vlf";
/// The version this build writes and reads.
pub const VLF_VERSION: u32 = 1;
const MAX_HEADER: u64 = 64 << 20;
/// Values per conversion chunk when streaming sections.
const CHUNK: usize = 1 << 16;

/// One section of the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SectionInfo {
    /// "counts", "t" or "radiance".
    pub name: String,
    /// Offset from the end of the header.
    pub offset: u64,
    /// Stored bytes.
    pub bytes: u64,
    /// CRC-32 of the stored bytes.
    pub crc32: u32,
    /// "zstd" or "raw".
    pub codec: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    info: VlfInfo,
    sections: Vec<SectionInfo>,
}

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

impl VirtualLightField {
    /// Writes the field to `path` atomically (a partial file never carries
    /// the final name).
    pub fn save(&self, path: &Path) -> Result<u64, VlfError> {
        let counts: Vec<u8> = self
            .offsets
            .windows(2)
            .flat_map(|w| (w[1] - w[0]).to_le_bytes())
            .collect();
        let counts = zstd::bulk::compress(&counts, 3).map_err(|e| VlfError::Write {
            path: path.to_path_buf(),
            message: format!("compressing the ray counts: {e}"),
        })?;
        let t_bytes = self.t.len() as u64 * 4;
        let sections = vec![
            SectionInfo {
                name: "counts".into(),
                offset: 0,
                bytes: counts.len() as u64,
                crc32: crc32fast::hash(&counts),
                codec: "zstd".into(),
            },
            SectionInfo {
                name: "t".into(),
                offset: counts.len() as u64,
                bytes: t_bytes,
                crc32: crc_of(&self.t, 4, enc_f32),
                codec: "raw".into(),
            },
            SectionInfo {
                name: "radiance".into(),
                offset: counts.len() as u64 + t_bytes,
                bytes: self.radiance.len() as u64 * 6,
                crc32: crc_of(&self.radiance, 6, enc_rgb),
                codec: "raw".into(),
            },
        ];
        let header = serde_json::to_vec_pretty(&Header {
            info: self.info.clone(),
            sections: sections.clone(),
        })
        .expect("the header serialises");
        let total = 16 + header.len() as u64 + sections.iter().map(|s| s.bytes).sum::<u64>();
        lf_core::fsio::write_atomic(path, |w| {
            let e = |e: std::io::Error| e.to_string();
            w.write_all(VLF_MAGIC).map_err(e)?;
            w.write_all(&(header.len() as u64).to_le_bytes()).map_err(e)?;
            w.write_all(&header).map_err(e)?;
            w.write_all(&counts).map_err(e)?;
            for_bytes(&self.t, 4, enc_f32, |b| w.write_all(b)).map_err(e)?;
            for_bytes(&self.radiance, 6, enc_rgb, |b| w.write_all(b)).map_err(e)?;
            Ok(())
        })?;
        Ok(total)
    }

    fn read_header(path: &Path, f: &mut impl Read) -> Result<Header, VlfError> {
        let mut magic = [0u8; 8];
        f.read_exact(&mut magic)
            .map_err(|_| corrupt(path, "too short to be a .vlf file"))?;
        if &magic != VLF_MAGIC {
            return Err(corrupt(
                path,
                "not a .vlf file (wrong magic bytes); `vlf solve` writes them",
            ));
        }
        let mut len = [0u8; 8];
        f.read_exact(&mut len)
            .map_err(|_| corrupt(path, "truncated in the header"))?;
        let len = u64::from_le_bytes(len);
        if len > MAX_HEADER {
            return Err(corrupt(path, format!("header length {len} is implausible")));
        }
        let mut header = vec![0u8; len as usize];
        f.read_exact(&mut header)
            .map_err(|_| corrupt(path, "truncated in the header"))?;
        let value: serde_json::Value =
            serde_json::from_slice(&header).map_err(|e| corrupt(path, format!("header is not JSON: {e}")))?;
        let version = value.pointer("/info/version").and_then(|v| v.as_u64());
        if value.pointer("/info/format").and_then(|v| v.as_str()) != Some(VLF_FORMAT) {
            return Err(corrupt(path, "header does not say format \"vlf\""));
        }
        if version != Some(VLF_VERSION as u64) {
            return Err(VlfError::Version {
                path: path.to_path_buf(),
                found: version.map_or("none".into(), |v| v.to_string()),
            });
        }
        serde_json::from_value(value).map_err(|e| corrupt(path, format!("header: {e}")))
    }

    /// Reads only the header of a `.vlf` file (cheap: no ray data).
    pub fn read_info(path: &Path) -> Result<VlfInfo, VlfError> {
        let mut f = std::io::BufReader::new(open(path)?);
        Ok(Self::read_header(path, &mut f)?.info)
    }

    /// Whether `path` starts with the `.vlf` magic bytes.
    pub fn is_vlf(path: &Path) -> bool {
        let mut magic = [0u8; 8];
        std::fs::File::open(path)
            .and_then(|mut f| f.read_exact(&mut magic))
            .is_ok()
            && &magic == VLF_MAGIC
    }

    /// Loads a `.vlf` file, checking its size, every section's checksum and
    /// the consistency of its counts before anything is used.
    pub fn load(path: &Path) -> Result<VirtualLightField, VlfError> {
        let file = open(path)?;
        let file_len = file.metadata().map(|m| m.len()).unwrap_or(0);
        let mut f = std::io::BufReader::with_capacity(1 << 20, file);
        let header = Self::read_header(path, &mut f)?;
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
        let names = ["counts", "t", "radiance"];
        if header.sections.len() != 3 || header.sections.iter().zip(names).any(|(s, n)| s.name != n) {
            return Err(corrupt(path, "sections must be counts, t, radiance"));
        }
        let s = &header.sections;
        if s[1].bytes != tints * 4
            || s[2].bytes != tints * 6
            || s[1].offset != s[0].bytes
            || s[2].offset != s[0].bytes + s[1].bytes
        {
            return Err(corrupt(path, "section sizes do not match the T-intersection count"));
        }
        let need = 16 + s.iter().map(|x| x.bytes).sum::<u64>();
        if file_len < need {
            return Err(corrupt(
                path,
                format!("truncated: the sections need {need} bytes, the file has {file_len} in all"),
            ));
        }
        lf_core::check_memory((rays + 1) * 4 + tints * 10 + s[0].bytes, "this virtual light field")?;
        let read_section =
            |f: &mut std::io::BufReader<std::fs::File>, sec: &SectionInfo| -> Result<Vec<u8>, VlfError> {
                let mut bytes = vec![0u8; sec.bytes as usize];
                f.read_exact(&mut bytes)
                    .map_err(|_| corrupt(path, format!("truncated in section `{}`", sec.name)))?;
                if crc32fast::hash(&bytes) != sec.crc32 {
                    return Err(corrupt(path, format!("section `{}` fails its checksum", sec.name)));
                }
                Ok(bytes)
            };
        let counts = read_section(&mut f, &s[0])?;
        let counts = zstd::bulk::decompress(&counts, (rays * 4) as usize)
            .map_err(|e| corrupt(path, format!("ray counts do not decompress: {e}")))?;
        if counts.len() as u64 != rays * 4 {
            return Err(corrupt(path, "ray counts have the wrong length"));
        }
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
        let t_bytes = read_section(&mut f, &s[1])?;
        let t: Vec<f32> = t_bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes")))
            .collect();
        drop(t_bytes);
        if t.iter().any(|t| t.is_nan() || t.abs() > 1.0) {
            return Err(corrupt(path, "a T-intersection lies outside its ray"));
        }
        let rgb_bytes = read_section(&mut f, &s[2])?;
        let radiance: Vec<[f16; 3]> = rgb_bytes
            .chunks_exact(6)
            .map(|b| [0, 2, 4].map(|o| f16::from_le_bytes([b[o], b[o + 1]])))
            .collect();
        drop(rgb_bytes);
        Ok(VirtualLightField {
            space: VlfSpace::new(info.n, info.m),
            norm: lf_scene::Normalization {
                center: glam::Vec3::from_array(info.center),
                scale: info.scale,
            },
            offsets,
            t,
            radiance,
            info: header.info,
        })
    }
}

fn open(path: &Path) -> Result<std::fs::File, VlfError> {
    std::fs::File::open(path).map_err(|e| VlfError::Read {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}
