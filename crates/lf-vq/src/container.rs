//! The `.lfz` file: the project's container ([`lf_core::container`]) with a
//! JSON header ([`LfzHeader`]) and zstd-compressed, checksummed sections
//! (docs/FORMAT.md).

use std::io::Write;
use std::path::Path;

use lf_core::container::{Codec, Format, Reader, SectionsBuilder};
use lf_core::fsio::{Output, OutputKind};

use lf_scene::Bounds;
use lf_slab::{Denoise, ImportRecord, PlaneRecord, Proxy, ProxyRecord, SlabGeometry, SlabId, SlabKind, SlabParams};
use lf_trace::TraceParams;
use serde::{Deserialize, Serialize};

use crate::field::Quality;
use crate::Transform;
use crate::{
    Codebook, CompressedLightField, CompressedSlab, TileGrid, TileShape, VqError, DEPTH_INFINITY, DEPTH_LEVELS,
    MAX_CODEBOOK,
};

/// The first 8 bytes of every `.lfz` file.
pub const LFZ_MAGIC: &[u8; 8] = b"LFZ\0VQ\r\n";
/// `format` in the header.
pub const LFZ_FORMAT: &str = "lf-vq";
/// Version written: version 4 with plane slabs (a slab's `plane`
/// geometry) and the optional `import` record. Version 4 (with the optional
/// geometry proxy, header field `proxy`, its triangles a section), 3
/// (without it) and 2 (also without the header field `denoise` and the
/// per-slab `surface` sections) are still read; version 1 (no header
/// checksum, no section codecs) is not.
pub const LFZ_VERSION: u32 = 5;
/// zstd level of every section.
pub const ZSTD_LEVEL: i32 = 12;

/// The `.lfz` container format.
pub const LFZ: Format = Format {
    magic: LFZ_MAGIC,
    what: "compressed light field (.lfz)",
};

/// An `.lfz` file as an output: one with the magic may be replaced.
pub const LFZ_OUTPUT: OutputKind = OutputKind {
    what: "compressed light field (.lfz)",
    dir: false,
    recognise: |p| lf_core::container::is_format(p, &LFZ),
};

/// Where a section lies ([`lf_core::container::Section`]).
pub use lf_core::container::Section;

/// One slab's sections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LfzSlab {
    /// `+x` … `-z` for box slabs, `rig`, `rig-2`, … for plane slabs.
    pub id: String,
    /// A plane slab's geometry (version 5 on); absent for a box slab.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plane: Option<PlaneRecord>,
    /// Codeword index per tile, u16 little-endian.
    pub indices: Section,
    /// Depth codes per sample (12-bit), u16 little-endian, each stored as
    /// its wrapping difference from a linear prediction by the two samples
    /// before it along u (absent: no depth).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<Section>,
    /// Depth of the largest code.
    pub depth_max: f32,
    /// Packed surface per sample ([`lf_slab::pack_surface`]), u32
    /// little-endian (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface: Option<Section>,
}

/// The JSON header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LfzHeader {
    /// Always `lf-vq`.
    pub format: String,
    /// [`LFZ_VERSION`].
    pub version: u32,
    /// Program that wrote it.
    pub created_by: String,
    /// Scene it was built from.
    pub scene: String,
    /// st resolution M.
    pub st: u32,
    /// uv resolution N.
    pub uv: u32,
    /// Paths per sample of the raw light field.
    pub spp: u32,
    /// Its seed.
    pub seed: u64,
    /// Its path tracer's depth.
    pub max_depth: u32,
    /// Its first Russian-roulette bounce.
    pub rr_depth: u32,
    /// Padded scene box.
    pub box_min: [f32; 3],
    /// Padded scene box.
    pub box_max: [f32; 3],
    /// Tile shape.
    pub tile: TileShape,
    /// Codewords K.
    pub codebook_size: usize,
    /// The training-space map the codebook lives in.
    pub transform: String,
    /// The codebook: K × D f32 little-endian, training space.
    pub codebook: Section,
    /// Slabs in `+x,-x,+y,-y,+z,-z` order.
    pub slabs: Vec<LfzSlab>,
    /// Distortion and timings of the compression.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality: Option<Quality>,
    /// How the raw light field's samples were denoised (`views:R`,
    /// `image`, `views:R+image`); absent for none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub denoise: Option<String>,
    /// The geometry proxy (version 4 on); absent for none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub proxy: Option<ProxyRecord>,
    /// `true` where the raw light field's samples on edges hold their own
    /// surface's radiance alone (`SlabParams::own_surface`); absent for
    /// cell means.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub own_surface: bool,
    /// Where an imported light field came from (version 5 on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub import: Option<ImportRecord>,
}

/// A serialised compressed light field and the sizes of its parts.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoded {
    /// The whole file.
    pub bytes: Vec<u8>,
    /// Per slab: compressed index, depth and surface bytes.
    pub slab_bytes: Vec<u64>,
    /// Compressed depth and surface bytes, all slabs.
    pub depth_bytes: u64,
    /// Compressed bytes of the geometry proxy's triangles.
    pub proxy_bytes: u64,
}

impl Encoded {
    /// Size of the file.
    pub fn total_bytes(&self) -> u64 {
        self.bytes.len() as u64
    }

    /// Writes the file atomically (beside the destination, renamed into
    /// place; an existing `.lfz` is replaced only when the new one is
    /// complete).
    pub fn save(&self, out: &Output) -> Result<(), VqError> {
        lf_core::fsio::write_atomic(out, |w| w.write_all(&self.bytes).map_err(|e| e.to_string()))?;
        Ok(())
    }
}

/// What `lf info` shows of a `.lfz` file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LfzInfo {
    /// Format version.
    pub version: u32,
    /// Scene.
    pub scene: String,
    /// st resolution.
    pub st: u32,
    /// uv resolution.
    pub uv: u32,
    /// Slabs present.
    pub slabs: Vec<String>,
    /// How the raw light field was denoised (`none`, `views:R`, `image`, `views:R+image`).
    pub denoise: String,
    /// Tile shape, `SxTxUxV`.
    pub tile: String,
    /// Codewords.
    pub codebook_size: usize,
    /// Whether depth is present (stored, or derived from the proxy).
    pub depth: bool,
    /// Whether per-sample depth is stored.
    pub stores_depth: bool,
    /// The geometry proxy (`exact` or `simplified:N`), if any.
    pub proxy: Option<String>,
    /// Triangles in the geometry proxy (0 for none).
    pub proxy_triangles: u64,
    /// File size.
    pub file_bytes: u64,
    /// The radiance as raw 24-bit RGB.
    pub raw_rgb24_bytes: u64,
    /// `raw_rgb24_bytes / file_bytes`.
    pub ratio_rgb24: f64,
    /// Memory once loaded (indices, depth codes, codebook).
    pub memory_bytes: u64,
    /// Distortion and timings recorded by `lf compress`.
    pub quality: Option<Quality>,
    /// Each slab's grids, `[st columns, st rows, uv columns, uv rows]`.
    pub grids: Vec<[u32; 4]>,
    /// Where an imported light field came from.
    pub import: Option<ImportRecord>,
}

fn corrupt(path: &Path, message: impl Into<String>) -> VqError {
    VqError::Corrupt {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// The linear prediction of a depth code from the two before it along u
/// (rows of N samples; the first two of a row are predicted by the one
/// before, or 0). Smooth surfaces leave residuals near zero.
#[inline]
fn prediction(codes: &[u16], x: usize, n: usize) -> u16 {
    match x % n {
        0 => 0,
        1 => codes[x - 1],
        _ => {
            let (a, b) = (codes[x - 1], codes[x - 2]);
            if a == DEPTH_INFINITY || b == DEPTH_INFINITY {
                a
            } else {
                (2 * a as i32 - b as i32).clamp(0, DEPTH_LEVELS as i32) as u16
            }
        }
    }
}

/// Depth codes to residuals against [`prediction`], wrapping.
pub(crate) fn predict_depth(codes: &[u16], n: usize) -> Vec<u16> {
    (0..codes.len())
        .map(|x| codes[x].wrapping_sub(prediction(codes, x, n)))
        .collect()
}

/// Residuals back to depth codes.
pub(crate) fn unpredict_depth(residuals: &[u16], n: usize) -> Vec<u16> {
    let mut out = Vec::with_capacity(residuals.len());
    for (x, &r) in residuals.iter().enumerate() {
        let p = prediction(&out, x, n);
        out.push(r.wrapping_add(p));
    }
    out
}

fn u16_bytes(v: &[u16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

impl CompressedLightField {
    /// Serialises the light field as an `.lfz` file in memory.
    pub fn to_bytes(&self) -> Result<Encoded, VqError> {
        let mut sections = SectionsBuilder::new();
        let mut add = |raw: &[u8]| sections.add(raw, Codec::Zstd, ZSTD_LEVEL);
        let codebook_raw: Vec<u8> = self.codebook.words.iter().flat_map(|x| x.to_le_bytes()).collect();
        let codebook = add(&codebook_raw)?;
        let mut slabs = Vec::new();
        let (mut slab_bytes, mut depth_bytes) = (Vec::new(), 0);
        let mut planes = 0;
        for s in &self.slabs {
            let (id, plane) = match s.geometry.kind {
                SlabKind::Box(id) => (id.name().to_string(), None),
                SlabKind::Plane => {
                    planes += 1;
                    let id = if planes == 1 {
                        "rig".to_string()
                    } else {
                        format!("rig-{planes}")
                    };
                    (id, Some(PlaneRecord::of(&s.geometry)))
                }
            };
            let indices = add(&u16_bytes(&s.indices))?;
            let depth = if s.depth.is_empty() {
                None
            } else {
                let deltas = predict_depth(&s.depth, s.geometry.n.x as usize);
                Some(add(&u16_bytes(&deltas))?)
            };
            let surface = if s.surface.is_empty() {
                None
            } else {
                let raw: Vec<u8> = s.surface.iter().flat_map(|x| x.to_le_bytes()).collect();
                Some(add(&raw)?)
            };
            let db = depth.map_or(0, |d| d.bytes) + surface.map_or(0, |d| d.bytes);
            depth_bytes += db;
            slab_bytes.push(indices.bytes + db);
            slabs.push(LfzSlab {
                id,
                plane,
                indices,
                depth,
                depth_max: s.depth_max,
                surface,
            });
        }
        let proxy = match &self.proxy {
            Some(p) => Some(p.record(&mut sections)?),
            None => None,
        };
        let proxy_bytes = proxy.as_ref().map_or(0, |p| p.triangles.bytes);
        let header = LfzHeader {
            format: LFZ_FORMAT.into(),
            version: LFZ_VERSION,
            created_by: format!("lf-vq {}", env!("CARGO_PKG_VERSION")),
            scene: self.scene.clone(),
            st: self.params.st,
            uv: self.params.uv,
            spp: self.params.spp,
            seed: self.params.seed,
            max_depth: self.params.trace.max_depth,
            rr_depth: self.params.trace.rr_depth,
            box_min: self.bounds.min.to_array(),
            box_max: self.bounds.max.to_array(),
            tile: self.tile,
            codebook_size: self.codebook.len(),
            transform: self.transform.name().into(),
            codebook,
            slabs,
            quality: self.quality.clone(),
            denoise: (self.params.denoise != Denoise::NONE).then(|| self.params.denoise.to_string()),
            proxy,
            own_surface: self.params.own_surface,
            import: self.import.clone(),
        };
        Ok(Encoded {
            bytes: sections.to_bytes(&LFZ, &header)?,
            slab_bytes,
            depth_bytes,
            proxy_bytes,
        })
    }

    /// Writes the `.lfz` file atomically (beside the destination, renamed
    /// into place; an existing `.lfz` is replaced only when the new one is
    /// complete). Returns its size.
    pub fn save(&self, out: &Output) -> Result<u64, VqError> {
        let enc = self.to_bytes()?;
        enc.save(out)?;
        Ok(enc.total_bytes())
    }

    /// The header of the `.lfz` file at `path` (its format, version and
    /// transform checked; the sections are not read).
    pub fn header(path: &Path) -> Result<LfzHeader, VqError> {
        Self::read_header(&Reader::open(path, &LFZ)?)
    }

    /// The header, with its format, version and transform checked.
    fn read_header(r: &Reader) -> Result<LfzHeader, VqError> {
        let path = r.path();
        let value: serde_json::Value = r.parse()?;
        if value.get("format").and_then(|f| f.as_str()) != Some(LFZ_FORMAT) {
            return Err(corrupt(path, format!("header `format` is not \"{LFZ_FORMAT}\"")));
        }
        match value.get("version").and_then(|v| v.as_u64()) {
            Some(v) if (2..=LFZ_VERSION as u64).contains(&v) => {}
            Some(v) => {
                return Err(corrupt(
                    path,
                    format!("version {v}, but this program reads versions 2 to {LFZ_VERSION}"),
                ))
            }
            None => return Err(corrupt(path, "header has no version")),
        }
        let h: LfzHeader = r.parse()?;
        if h.version < 3 && (h.denoise.is_some() || h.slabs.iter().any(|s| s.surface.is_some())) {
            return Err(corrupt(
                path,
                format!(
                    "header fields `denoise` and `surface` are not part of version {}",
                    h.version
                ),
            ));
        }
        if h.version < 5 && (h.import.is_some() || h.slabs.iter().any(|s| s.plane.is_some())) {
            return Err(corrupt(
                path,
                format!(
                    "header fields `import` and `plane` are not part of version {}",
                    h.version
                ),
            ));
        }
        if h.version < 4 && h.proxy.is_some() {
            return Err(corrupt(
                path,
                format!("header field `proxy` is not part of version {}", h.version),
            ));
        }
        if Transform::parse(&h.transform).is_none() {
            let known: Vec<String> = Transform::ALL.iter().map(|t| format!("`{}`", t.name())).collect();
            return Err(corrupt(
                path,
                format!(
                    "header `transform` is `{}`; this program knows {}",
                    h.transform,
                    known.join(" and ")
                ),
            ));
        }
        Ok(h)
    }

    /// Reads and checks an `.lfz` file: magic, version, header, every
    /// section's bounds, checksum and decompressed size, and every codeword
    /// index. Errors name the file and the problem; never a panic.
    pub fn load(path: &Path) -> Result<CompressedLightField, VqError> {
        let mut r = Reader::open(path, &LFZ)?;
        let h = Self::read_header(&r)?;
        let params = SlabParams {
            st: h.st,
            uv: h.uv,
            spp: h.spp,
            seed: h.seed,
            trace: TraceParams {
                max_depth: h.max_depth,
                rr_depth: h.rr_depth,
            },
            slabs: h
                .slabs
                .iter()
                .filter(|s| s.plane.is_none())
                .map(|s| SlabId::parse(&s.id).ok_or_else(|| corrupt(path, format!("unknown slab `{}`", s.id))))
                .collect::<Result<_, _>>()?,
            denoise: match &h.denoise {
                None => Denoise::NONE,
                Some(d) => Denoise::parse(d).map_err(|e| corrupt(path, format!("header `denoise`: {e}")))?,
            },
            own_surface: h.own_surface,
        };
        if !params.slabs.is_empty() || h.slabs.is_empty() {
            // Box slabs are placed by these parameters; plane slabs carry
            // their own grids.
            params.validate().map_err(|e| corrupt(path, e.to_string()))?;
        }
        let (min, max) = (glam::Vec3::from_array(h.box_min), glam::Vec3::from_array(h.box_max));
        if !(min.is_finite() && max.is_finite() && min.cmplt(max).all()) {
            return Err(corrupt(path, "the scene box is empty or not finite"));
        }
        let bounds = Bounds { min, max };
        let geometries: Vec<SlabGeometry> = h
            .slabs
            .iter()
            .map(|s| match &s.plane {
                Some(p) => p.geometry().map_err(|e| corrupt(path, format!("slab {}: {e}", s.id))),
                None => Ok(SlabGeometry::new(
                    SlabId::parse(&s.id).expect("box ids checked above"),
                    bounds,
                    h.st,
                    h.uv,
                )),
            })
            .collect::<Result<_, _>>()?;
        let tile = TileShape::parse(&h.tile.name()).map_err(|e| corrupt(path, format!("tile: {e}")))?;
        if h.codebook_size == 0 || h.codebook_size > MAX_CODEBOOK {
            return Err(corrupt(
                path,
                format!("codebook size {} is out of range", h.codebook_size),
            ));
        }
        let dim = tile.dim();
        // Refuse, before allocating, what the machine cannot hold (a damaged
        // header could claim any grid size).
        let slab_bytes: u64 = geometries
            .iter()
            .map(|g| TileGrid::new(tile, g.m, g.n).len() as u64 * 2 + g.sample_count() as u64 * 2)
            .sum();
        lf_core::check_memory(
            slab_bytes + (h.codebook_size * dim * 12) as u64,
            "this compressed light field",
        )?;
        let cb = r.section(&h.codebook, (h.codebook_size * dim * 4) as u64, "codebook")?;
        let words: Vec<f32> = cb
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes")))
            .collect();
        // Every training space maps radiance in [0, ∞) to [0, 1).
        let transform = Transform::parse(&h.transform)
            .ok_or_else(|| corrupt(path, format!("header `transform` `{}` is not known", h.transform)))?;
        if let Some(w) = words.iter().find(|w| !(**w >= 0.0 && **w < 1.0)) {
            return Err(corrupt(
                path,
                format!(
                    "the codebook holds {w}, outside the training space [0, 1) of `{}`",
                    transform.name()
                ),
            ));
        }
        let codebook = Codebook { dim, words };
        let decoded = Self::decode_codebook(&codebook, transform, tile);
        let mut slabs = Vec::new();
        for (s, &geometry) in h.slabs.iter().zip(&geometries) {
            let grid = TileGrid::new(tile, geometry.m, geometry.n);
            let raw = r.section(&s.indices, grid.len() as u64 * 2, &format!("indices of slab {}", s.id))?;
            let indices: Vec<u16> = raw.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])).collect();
            if let Some(bad) = indices.iter().find(|&&x| x as usize >= h.codebook_size) {
                return Err(corrupt(
                    path,
                    format!(
                        "slab {}: codeword index {bad} ≥ the codebook size {}",
                        s.id, h.codebook_size
                    ),
                ));
            }
            let depth = match &s.depth {
                None => Vec::new(),
                Some(d) => {
                    let raw = r.section(
                        d,
                        geometry.sample_count() as u64 * 2,
                        &format!("depth of slab {}", s.id),
                    )?;
                    let residuals: Vec<u16> = raw.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])).collect();
                    let out = unpredict_depth(&residuals, geometry.n.x as usize);
                    if out.iter().any(|&c| c > DEPTH_INFINITY) {
                        return Err(corrupt(path, format!("slab {}: a depth code is out of range", s.id)));
                    }
                    if !(s.depth_max.is_finite() && s.depth_max > 0.0) {
                        return Err(corrupt(
                            path,
                            format!("slab {}: depth_max {} is not positive", s.id, s.depth_max),
                        ));
                    }
                    out
                }
            };
            let surface = match &s.surface {
                None => Vec::new(),
                Some(sec) => {
                    let raw = r.section(
                        sec,
                        geometry.sample_count() as u64 * 4,
                        &format!("surfaces of slab {}", s.id),
                    )?;
                    raw.chunks_exact(4)
                        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                        .collect()
                }
            };
            slabs.push(CompressedSlab::new(
                geometry,
                grid,
                indices,
                depth,
                s.depth_max,
                surface,
                decoded.clone(),
            ));
        }
        let proxy = match &h.proxy {
            Some(rec) => Some(std::sync::Arc::new(Proxy::read(rec, &mut r, &bounds)?)),
            None => None,
        };
        let mut field = CompressedLightField {
            params,
            bounds,
            tile,
            codebook,
            transform,
            slabs,
            scene: h.scene,
            quality: h.quality,
            proxy: None,
            import: h.import,
        };
        field.set_proxy(proxy);
        Ok(field)
    }

    /// The header and sizes of an `.lfz` file, for `lf info` (the whole file
    /// is checked, as [`CompressedLightField::load`] does).
    pub fn info(path: &Path) -> Result<LfzInfo, VqError> {
        let f = Self::load(path)?;
        let version = Self::read_header(&Reader::open(path, &LFZ)?)?.version;
        let file_bytes = std::fs::metadata(path).map_err(|e| corrupt(path, e.to_string()))?.len();
        let raw: u64 = f.slabs.iter().map(|s| 3 * s.geometry.sample_count() as u64).sum();
        Ok(LfzInfo {
            version,
            scene: f.scene.clone(),
            st: f.params.st,
            uv: f.params.uv,
            slabs: h_slab_names(&f),
            denoise: f.params.denoise.to_string(),
            tile: f.tile.name(),
            codebook_size: f.codebook.len(),
            depth: f.has_depth(),
            stores_depth: f.slabs.iter().all(|s| !s.depth.is_empty()),
            proxy: f.proxy.as_ref().map(|p| p.kind().to_string()),
            proxy_triangles: f.proxy.as_ref().map_or(0, |p| p.scene().triangles().len() as u64),
            file_bytes,
            raw_rgb24_bytes: raw,
            ratio_rgb24: raw as f64 / file_bytes.max(1) as f64,
            memory_bytes: f.memory_bytes(),
            quality: f.quality.clone(),
            grids: f
                .slabs
                .iter()
                .map(|s| [s.geometry.m.x, s.geometry.m.y, s.geometry.n.x, s.geometry.n.y])
                .collect(),
            import: f.import.clone(),
        })
    }

    /// Whether `path` is a regular file starting with the `.lfz` magic.
    pub fn is_lfz(path: &Path) -> bool {
        lf_core::container::is_format(path, &LFZ)
    }
}

/// The ids of a compressed light field's slabs, as its header names them.
fn h_slab_names(f: &CompressedLightField) -> Vec<String> {
    let mut planes = 0;
    f.slabs
        .iter()
        .map(|s| match s.geometry.kind {
            SlabKind::Box(id) => id.name().to_string(),
            SlabKind::Plane => {
                planes += 1;
                if planes == 1 {
                    "rig".to_string()
                } else {
                    format!("rig-{planes}")
                }
            }
        })
        .collect()
}
