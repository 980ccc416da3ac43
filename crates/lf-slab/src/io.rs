use std::path::{Path, PathBuf};

use exr::prelude::f16;
use glam::Vec3;
use lf_core::{ExrChannel, ExrChannels};
use lf_scene::Bounds;
use serde::{Deserialize, Serialize};

use crate::geometry::{SlabGeometry, SlabId, SlabKind};
use crate::proxy::{Proxy, ProxyRecord};
use crate::{Denoise, LightField, LightSlab, SlabError, SlabParams, MAX_ST, MAX_UV};
use lf_trace::TraceParams;

/// The `format` field of every manifest.
pub const FORMAT_NAME: &str = "lf-slabs";
/// The version this code writes: version 4 with plane slabs (any pair of
/// parallel planes, `kind`, `st_res`, `uv_res` in a slab's entry) and the
/// optional `import` record. Version 4 (with the optional geometry proxy,
/// `proxy`, the file [`PROXY_FILE`]), 3 (without it), 2 (also without the
/// optional `denoise` field and `S` channel) and 1 (also without `crc32`)
/// are still read.
pub const FORMAT_VERSION: u32 = 5;
/// Name of the geometry proxy's file inside a light-field directory.
pub const PROXY_FILE: &str = "proxy.bin";
/// The container format of [`PROXY_FILE`].
pub const PROXY_FORMAT: lf_core::container::Format = lf_core::container::Format {
    magic: b"LFPROXY1",
    what: "light-field geometry proxy (proxy.bin)",
};
/// Largest accepted proxy file, bytes.
const MAX_PROXY_FILE: u64 = 1 << 32;
/// Name of the manifest inside a light-field directory.
pub const MANIFEST: &str = "manifest.json";
const MAX_MANIFEST_BYTES: u64 = 1 << 20;

/// A light-field directory as an output: one whose manifest says
/// `"format": "lf-slabs"` may be replaced by another.
pub const LIGHT_FIELD: lf_core::fsio::OutputKind = lf_core::fsio::OutputKind {
    what: "light-field directory (manifest.json + slab EXRs)",
    dir: true,
    recognise: |d| {
        lf_core::fsio::read_input(&d.join(MANIFEST), MAX_MANIFEST_BYTES, "manifest")
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .is_some_and(|v| v.get("format").and_then(|f| f.as_str()) == Some(FORMAT_NAME))
    },
};

/// One slab's entry in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlabEntry {
    /// Slab name: `+x`, `-x`, `+y`, `-y`, `+z` or `-z` for box slabs;
    /// `rig`, `rig-2`, `rig-3`, … for plane slabs, in file order.
    pub id: String,
    /// `plane` for a plane slab (version 5 on); absent for a box slab.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<String>,
    /// A plane slab's st grid, columns along e1 and rows along e2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub st_res: Option<[u32; 2]>,
    /// A plane slab's uv grid, columns along e1 and rows along e2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uv_res: Option<[u32; 2]>,
    /// EXR file name, inside the light-field directory.
    pub file: String,
    /// File size in bytes.
    pub bytes: u64,
    /// CRC-32 (IEEE) of the file.
    pub crc32: u32,
    /// Centre of both planes' coordinates (scene units).
    pub center: [f32; 3],
    /// In-plane axis of s and u.
    pub e1: [f32; 3],
    /// In-plane axis of t and v.
    pub e2: [f32; 3],
    /// Plane normal, towards the st plane.
    pub normal: [f32; 3],
    /// Distance from the uv plane to the st plane.
    pub st_distance: f32,
    /// Half-size of the st rectangle.
    pub st_half: [f32; 2],
    /// Half-size of the uv rectangle.
    pub uv_half: [f32; 2],
}

/// The geometry proxy's entry in the manifest (version 4 on).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProxyEntry {
    /// Always [`PROXY_FILE`].
    pub file: String,
    /// File size in bytes.
    pub bytes: u64,
    /// CRC-32 (IEEE) of the file.
    pub crc32: u32,
    /// `exact` or `simplified:N`.
    pub kind: String,
    /// Triangles in the proxy.
    pub triangles: u64,
}

/// Where an imported light field came from (the manifest's `import`,
/// version 5 on): written by `lf import`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportRecord {
    /// The layout read: `hci` or `stanford`.
    pub layout: String,
    /// The directory read, as given.
    pub source: String,
    /// Where the per-sample depth came from: `views` (a map per view),
    /// `centre` (the centre view's map, carried to every view by its
    /// disparity), `focus:D` (the plane of disparity D), or `none`.
    pub depth: String,
    /// What one scene unit is: `m` (the HCI layout is metric) or `gantry`
    /// (the unit of the positions in Stanford file names).
    pub unit: String,
    /// The layout's own description, key by key (for HCI the
    /// `section.key` pairs of `parameters.cfg`; for Stanford the grid and
    /// the fitted spacing), as read.
    pub parameters: std::collections::BTreeMap<String, String>,
    /// The camera of the grid's centre (a camera file's fields: `eye`,
    /// `target`, `up`, `vfov_deg`, `width`, `height`, `focus_distance`).
    pub camera: lf_core::CameraSpec,
}

/// A plane slab's geometry as files record it (the `.lfz` header keeps
/// one per plane slab).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneRecord {
    /// Centre of the uv rectangle.
    pub center: [f32; 3],
    /// In-plane axis of s and u.
    pub e1: [f32; 3],
    /// In-plane axis of t and v.
    pub e2: [f32; 3],
    /// Distance from the uv plane to the st plane, along e1 × e2.
    pub st_distance: f32,
    /// Half-size of the st rectangle.
    pub st_half: [f32; 2],
    /// Half-size of the uv rectangle.
    pub uv_half: [f32; 2],
    /// st grid (columns, rows).
    pub st_res: [u32; 2],
    /// uv grid (columns, rows).
    pub uv_res: [u32; 2],
}

impl PlaneRecord {
    /// The record of a plane slab's geometry.
    pub fn of(g: &SlabGeometry) -> PlaneRecord {
        PlaneRecord {
            center: g.center.to_array(),
            e1: g.e1.to_array(),
            e2: g.e2.to_array(),
            st_distance: g.st_distance,
            st_half: g.st_half.to_array(),
            uv_half: g.uv_half.to_array(),
            st_res: g.m.to_array(),
            uv_res: g.n.to_array(),
        }
    }

    /// The geometry, checked as the manifest's plane slabs are; the error
    /// says what is wrong.
    pub fn geometry(&self) -> Result<SlabGeometry, String> {
        if self.st_res.iter().any(|&x| x == 0 || x > MAX_ST) || self.uv_res.iter().any(|&x| x == 0 || x > MAX_UV) {
            return Err(format!(
                "grids st {}×{}, uv {}×{} are outside 1..={MAX_ST} (st) and 1..={MAX_UV} (uv) a side",
                self.st_res[0], self.st_res[1], self.uv_res[0], self.uv_res[1]
            ));
        }
        SlabGeometry::plane(
            Vec3::from_array(self.center),
            Vec3::from_array(self.e1),
            Vec3::from_array(self.e2),
            self.st_distance,
            glam::Vec2::from_array(self.st_half),
            glam::Vec2::from_array(self.uv_half),
            glam::UVec2::from_array(self.st_res),
            glam::UVec2::from_array(self.uv_res),
        )
        .ok_or_else(|| {
            "the planes are not valid (axes e1, e2 orthonormal, sizes and `st_distance` finite and > 0)".to_string()
        })
    }
}

/// The header of [`PROXY_FILE`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProxyHeader {
    proxy: ProxyRecord,
}

/// The manifest of a light-field directory: every parameter of the build,
/// and every slab's geometry and file checksum. See docs/FORMAT.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Always [`FORMAT_NAME`].
    pub format: String,
    /// Format version ([`FORMAT_VERSION`]).
    pub version: u32,
    /// The program that wrote it.
    pub created_by: String,
    /// The scene file it was built from, as given.
    pub scene: String,
    /// st grid resolution M of the box slabs (with plane slabs only: the
    /// largest side of their st grids).
    pub st: u32,
    /// uv grid resolution N of the box slabs (with plane slabs only: the
    /// largest side of their uv grids).
    pub uv: u32,
    /// Paths per sample (1 for an imported light field: one measured
    /// value per sample).
    pub spp: u32,
    /// Random seed (0 for an imported light field).
    pub seed: u64,
    /// Path tracer's maximum depth (0 for an imported light field).
    pub max_depth: u32,
    /// Path tracer's first Russian-roulette bounce (0 for an imported
    /// light field).
    pub rr_depth: u32,
    /// Padded scene box the slabs are placed around (for plane slabs: a
    /// box around what the samples see): minimum corner.
    pub box_min: [f32; 3],
    /// Maximum corner.
    pub box_max: [f32; 3],
    /// The slabs present.
    pub slabs: Vec<SlabEntry>,
    /// How the samples were denoised after tracing ([`Denoise`] in its
    /// command-line form, `views:R`); absent for none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub denoise: Option<String>,
    /// The geometry proxy (version 4 on); absent for none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub proxy: Option<ProxyEntry>,
    /// `true` where a sample on an edge of its st image holds its own
    /// line's surface's radiance alone ([`SlabParams::own_surface`]);
    /// absent for the mean over its whole uv cell (every light field
    /// written before this field existed).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub own_surface: bool,
    /// Where an imported light field came from (version 5 on); absent for
    /// one built from a scene.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub import: Option<ImportRecord>,
    /// CRC-32 (IEEE) of the manifest's compact JSON with this field set to
    /// 0 (version 2 on; absent in version 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crc32: Option<u32>,
}

impl Manifest {
    /// The checksum [`Manifest::crc32`] must hold.
    pub fn checksum(&self) -> u32 {
        let canonical = Manifest {
            crc32: Some(0),
            ..self.clone()
        };
        crc32fast::hash(&serde_json::to_vec(&canonical).expect("a manifest serialises"))
    }
}

/// A summary of a light field for people and scripts (`lf info`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LightFieldInfo {
    /// Format version.
    pub version: u32,
    /// Scene it was built from.
    pub scene: String,
    /// st resolution M.
    pub st: u32,
    /// uv resolution N.
    pub uv: u32,
    /// Paths per sample.
    pub spp: u32,
    /// Seed.
    pub seed: u64,
    /// Path depth.
    pub max_depth: u32,
    /// How the samples were denoised (`none`, `views:R`, `image`, `views:R+image`).
    pub denoise: String,
    /// Whether samples on edges hold their own surface's radiance alone
    /// ([`SlabParams::own_surface`]).
    pub own_surface: bool,
    /// The geometry proxy (`exact` or `simplified:N`), if any.
    pub proxy: Option<String>,
    /// Triangles in the geometry proxy (0 for none).
    pub proxy_triangles: u64,
    /// Whether the slabs store per-sample depth (`Z`).
    pub stores_depth: bool,
    /// Slabs present.
    pub slabs: Vec<String>,
    /// Samples (discrete rays) in total.
    pub samples: u64,
    /// File bytes per slab, in `slabs` order.
    pub slab_file_bytes: Vec<u64>,
    /// All files together, manifest included.
    pub total_file_bytes: u64,
    /// Bytes held in memory once loaded.
    pub memory_bytes: u64,
    /// The same radiance as raw 24-bit RGB, for compression ratios.
    pub raw_rgb24_bytes: u64,
    /// Padded scene box.
    pub box_min: [f32; 3],
    /// Padded scene box.
    pub box_max: [f32; 3],
    /// Each slab's grids, `[st columns, st rows, uv columns, uv rows]`.
    pub grids: Vec<[u32; 4]>,
    /// Where an imported light field came from.
    pub import: Option<ImportRecord>,
}

fn corrupt(path: &Path, message: impl Into<String>) -> SlabError {
    SlabError::Corrupt {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn file_name(id: SlabId) -> String {
    format!(
        "slab{}{}.exr",
        if id.positive { "+" } else { "-" },
        ["x", "y", "z"][id.axis as usize]
    )
}

/// The manifest id of a plane slab, the `k`-th (from 0) of its light field.
fn plane_name(k: usize) -> String {
    if k == 0 {
        "rig".into()
    } else {
        format!("rig-{}", k + 1)
    }
}

/// The id and file name of each slab, in order: box slabs by their id,
/// plane slabs `rig`, `rig-2`, … in their order.
fn slab_names(slabs: &[LightSlab]) -> Vec<(String, String)> {
    let mut planes = 0;
    slabs
        .iter()
        .map(|s| match s.geometry.kind {
            SlabKind::Box(id) => (id.name().to_string(), file_name(id)),
            SlabKind::Plane => {
                let name = plane_name(planes);
                planes += 1;
                let file = format!("slab-{name}.exr");
                (name, file)
            }
        })
        .collect()
}

/// Rounds to the precision the files keep (half float), so that a light
/// field in memory equals the same light field read back from disk.
#[inline]
pub fn to_half_precision(x: f32) -> f32 {
    f16::from_f32(x).to_f32()
}

impl LightField {
    /// Writes the light field as a directory: `manifest.json` plus one EXR
    /// per slab (R, G, B half float; Z float). The directory is written
    /// beside the destination and renamed into place, so an interrupted
    /// write leaves no light field that looks complete; an existing one (a
    /// light field, unless the output was prepared with `force`) is replaced
    /// only once the new one is whole.
    pub fn save(&self, out: &lf_core::fsio::Output, scene_name: &str) -> Result<(), SlabError> {
        let names = slab_names(&self.slabs);
        lf_core::fsio::write_dir_atomic(out, |dir| {
            let mut entries = Vec::new();
            for (slab, (id, name)) in self.slabs.iter().zip(names) {
                let g = &slab.geometry;
                let (mx, my, nx, ny) = (g.m.x as usize, g.m.y as usize, g.n.x as usize, g.n.y as usize);
                let (width, height) = (mx * nx, my * ny);
                let count = width * height;
                let mut r = vec![f16::ZERO; count];
                let mut gch = vec![f16::ZERO; count];
                let mut b = vec![f16::ZERO; count];
                let mut z = vec![0.0f32; if slab.depth.is_empty() { 0 } else { count }];
                let mut surf = vec![0u32; if slab.surface.is_empty() { 0 } else { count }];
                for j in 0..my {
                    for i in 0..mx {
                        for l in 0..ny {
                            for k in 0..nx {
                                let src = g.index(i as u32, j as u32, k as u32, l as u32);
                                let x = i * nx + k;
                                let y = (my - 1 - j) * ny + (ny - 1 - l);
                                let dst = y * width + x;
                                let c = slab.rgb[src];
                                r[dst] = f16::from_f32(c[0]);
                                gch[dst] = f16::from_f32(c[1]);
                                b[dst] = f16::from_f32(c[2]);
                                if let Some(d) = slab.depth.get(src) {
                                    z[dst] = *d;
                                }
                                if let Some(x) = slab.surface.get(src) {
                                    surf[dst] = *x;
                                }
                            }
                        }
                    }
                }
                let file = dir.join(&name);
                lf_core::write_exr_channels(
                    &lf_core::fsio::Output::new(&file, lf_core::fsio::PART)?,
                    ExrChannels {
                        width,
                        height,
                        channels: [
                            ("R".into(), ExrChannel::F16(r)),
                            ("G".into(), ExrChannel::F16(gch)),
                            ("B".into(), ExrChannel::F16(b)),
                        ]
                        .into_iter()
                        .chain((!z.is_empty()).then(|| ("Z".into(), ExrChannel::F32(z))))
                        .chain((!surf.is_empty()).then(|| ("S".into(), ExrChannel::U32(surf))))
                        .collect(),
                    },
                )?;
                let bytes = std::fs::read(&file).map_err(|e| lf_core::CoreError::Write {
                    path: file.clone(),
                    message: e.to_string(),
                })?;
                let plane = g.kind == SlabKind::Plane;
                entries.push(SlabEntry {
                    id,
                    kind: plane.then(|| "plane".to_string()),
                    st_res: plane.then(|| g.m.to_array()),
                    uv_res: plane.then(|| g.n.to_array()),
                    file: name,
                    bytes: bytes.len() as u64,
                    crc32: crc32fast::hash(&bytes),
                    center: g.center.to_array(),
                    e1: g.e1.to_array(),
                    e2: g.e2.to_array(),
                    normal: g.normal.to_array(),
                    st_distance: g.st_distance,
                    st_half: g.st_half.to_array(),
                    uv_half: g.uv_half.to_array(),
                });
            }
            let proxy = match &self.proxy {
                None => None,
                Some(p) => {
                    let file = dir.join(PROXY_FILE);
                    let mut b = lf_core::container::SectionsBuilder::new();
                    let header = ProxyHeader {
                        proxy: p.record(&mut b)?,
                    };
                    b.write(
                        &lf_core::fsio::Output::new(&file, lf_core::fsio::PART)?,
                        &PROXY_FORMAT,
                        &header,
                    )?;
                    let bytes = std::fs::read(&file).map_err(|e| lf_core::CoreError::Write {
                        path: file.clone(),
                        message: e.to_string(),
                    })?;
                    Some(ProxyEntry {
                        file: PROXY_FILE.into(),
                        bytes: bytes.len() as u64,
                        crc32: crc32fast::hash(&bytes),
                        kind: p.kind().to_string(),
                        triangles: p.scene().triangles().len() as u64,
                    })
                }
            };
            let mut manifest = Manifest {
                format: FORMAT_NAME.into(),
                version: FORMAT_VERSION,
                created_by: format!("lf {}", env!("CARGO_PKG_VERSION")),
                scene: scene_name.into(),
                st: self.params.st,
                uv: self.params.uv,
                spp: self.params.spp,
                seed: self.params.seed,
                max_depth: self.params.trace.max_depth,
                rr_depth: self.params.trace.rr_depth,
                box_min: self.bounds.min.to_array(),
                box_max: self.bounds.max.to_array(),
                slabs: entries,
                denoise: (self.params.denoise != Denoise::NONE).then(|| self.params.denoise.to_string()),
                proxy,
                own_surface: self.params.own_surface,
                import: self.import.clone(),
                crc32: None,
            };
            manifest.crc32 = Some(manifest.checksum());
            if !manifest_is_finite(&manifest) {
                return Err(lf_core::CoreError::Write {
                    path: out.path().to_path_buf(),
                    message: "the scene box is not finite; nothing was written".into(),
                });
            }
            let text = serde_json::to_string_pretty(&manifest).expect("manifest serialises");
            let mpath = dir.join(MANIFEST);
            lf_core::fsio::write_atomic(&lf_core::fsio::Output::new(&mpath, lf_core::fsio::PART)?, |w| {
                std::io::Write::write_all(w, text.as_bytes()).map_err(|e| e.to_string())
            })
        })?;
        Ok(())
    }

    /// Reads and checks a light-field manifest without loading the slabs:
    /// format, version, checksum (version 2), every parameter against its
    /// range, the scene box, and every slab's entry (a known id, a plain file
    /// name, geometry consistent with the box and resolutions). Errors name
    /// the manifest field at fault.
    pub fn read_manifest(path: &Path) -> Result<Manifest, SlabError> {
        let mpath = path.join(MANIFEST);
        if !path.is_dir() {
            return Err(corrupt(
                path,
                "not a light-field directory (build one with `lf build-slabs`)",
            ));
        }
        let bytes = lf_core::fsio::read_input(&mpath, MAX_MANIFEST_BYTES, "manifest")?;
        let de = &mut serde_json::Deserializer::from_slice(&bytes);
        let manifest: Manifest = serde_path_to_error::deserialize(de).map_err(|e| {
            let p = e.path().to_string();
            corrupt(&mpath, format!("invalid manifest at `{p}`: {}", e.into_inner()))
        })?;
        if manifest.format != FORMAT_NAME {
            return Err(corrupt(
                &mpath,
                format!("format is `{}`, expected `{FORMAT_NAME}`", manifest.format),
            ));
        }
        match (manifest.version, manifest.crc32) {
            (1, None) => {}
            (1, Some(_)) => return Err(corrupt(&mpath, "field `crc32`: not part of format version 1")),
            (2..=FORMAT_VERSION, None) => return Err(corrupt(&mpath, "field `crc32` is missing")),
            (2..=FORMAT_VERSION, Some(c)) if c != manifest.checksum() => {
                return Err(corrupt(
                    &mpath,
                    "the manifest fails its checksum (field `crc32`): it was altered or damaged",
                ))
            }
            (2..=FORMAT_VERSION, Some(_)) => {}
            (v, _) => {
                return Err(corrupt(
                    &mpath,
                    format!("format version {v} is not supported (this build reads versions 1 to {FORMAT_VERSION})"),
                ))
            }
        }
        if manifest.version < 3 && manifest.denoise.is_some() {
            return Err(corrupt(
                &mpath,
                format!("field `denoise`: not part of format version {}", manifest.version),
            ));
        }
        if let Some(p) = &manifest.proxy {
            if manifest.version < 4 {
                return Err(corrupt(
                    &mpath,
                    format!("field `proxy`: not part of format version {}", manifest.version),
                ));
            }
            if p.file != PROXY_FILE {
                return Err(corrupt(
                    &mpath,
                    format!("field `proxy.file` is `{}`, expected `{PROXY_FILE}`", p.file),
                ));
            }
            if p.bytes > MAX_PROXY_FILE {
                return Err(corrupt(
                    &mpath,
                    format!("field `proxy.bytes` ({}) is larger than any valid proxy", p.bytes),
                ));
            }
        }
        if manifest.version < 5 {
            if manifest.import.is_some() {
                return Err(corrupt(
                    &mpath,
                    format!("field `import`: not part of format version {}", manifest.version),
                ));
            }
            if let Some(e) = manifest
                .slabs
                .iter()
                .find(|e| e.kind.is_some() || e.st_res.is_some() || e.uv_res.is_some())
            {
                return Err(corrupt(
                    &mpath,
                    format!(
                        "slab {}: fields `kind`, `st_res`, `uv_res` are not part of format version {}",
                        e.id, manifest.version
                    ),
                ));
            }
        }
        let field = |e: SlabError| match e {
            SlabError::Param { name, message } => corrupt(&mpath, format!("field `{name}`: {message}")),
            e => corrupt(&mpath, e.to_string()),
        };
        let params = manifest.params().map_err(|e| corrupt(&mpath, e))?;
        if !params.slabs.is_empty() || manifest.slabs.is_empty() {
            // Box slabs are placed by these parameters; plane slabs carry
            // their own grids.
            params.validate().map_err(field)?;
        }
        let (lo, hi) = (Vec3::from_array(manifest.box_min), Vec3::from_array(manifest.box_max));
        let extent = (hi - lo).max_element();
        if !(lo.is_finite() && hi.is_finite() && hi.cmpgt(lo).all() && extent.is_finite() && extent < 1e15) {
            return Err(corrupt(
                &mpath,
                "fields `box_min`, `box_max`: the scene box is empty, not finite, or too large",
            ));
        }
        let names = {
            let mut planes = 0;
            manifest
                .slabs
                .iter()
                .map(|e| match SlabId::parse(&e.id) {
                    Some(id) if e.kind.is_none() => (e.id.clone(), file_name(id)),
                    _ => {
                        let name = plane_name(planes);
                        planes += 1;
                        let file = format!("slab-{name}.exr");
                        (name, file)
                    }
                })
                .collect::<Vec<_>>()
        };
        for (entry, (id, file)) in manifest.slabs.iter().zip(names) {
            manifest.geometry(entry).map_err(|e| corrupt(&mpath, e))?;
            if entry.id != id {
                return Err(corrupt(
                    &mpath,
                    format!(
                        "slab {}: a plane slab's `id` is `{id}` (plane slabs are rig, rig-2, … in order)",
                        entry.id
                    ),
                ));
            }
            if entry.file != file {
                return Err(corrupt(
                    &mpath,
                    format!("slab {}: field `file` is `{}`, expected `{file}`", entry.id, entry.file),
                ));
            }
            if entry.bytes > MAX_SLAB_FILE {
                return Err(corrupt(
                    &mpath,
                    format!(
                        "slab {}: field `bytes` ({}) is larger than any valid slab file",
                        entry.id, entry.bytes
                    ),
                ));
            }
        }
        Ok(manifest)
    }

    /// Loads a light field written by [`LightField::save`]. Every file is
    /// checked (size, checksum, image dimensions, channels, radiance finite
    /// and ≥ 0, depth ≥ 0) and the memory need is checked before the samples
    /// are allocated; a bad file gives an error that names it, never a panic.
    pub fn load(path: &Path) -> Result<LightField, SlabError> {
        let manifest = Self::read_manifest(path)?;
        let params = manifest.params().map_err(|e| corrupt(path, e))?;
        lf_core::check_memory(manifest.memory_bytes(), "loading this light field")?;
        let bounds = manifest.bounds();
        let proxy = match &manifest.proxy {
            Some(entry) => Some(std::sync::Arc::new(read_proxy(path, entry, &bounds)?)),
            None => None,
        };
        let mut slabs = Vec::new();
        for entry in &manifest.slabs {
            let g = manifest.geometry(entry).map_err(|e| corrupt(path, e))?;
            slabs.push(read_slab(&path.join(&entry.file), entry, g)?);
        }
        let mut field = LightField {
            params,
            bounds,
            slabs,
            proxy: None,
            import: manifest.import.clone(),
        };
        field.set_proxy(proxy);
        Ok(field)
    }

    /// A summary for `lf info`, from the directory at `path`. What it reports
    /// is checked: the manifest as [`LightField::read_manifest`] does, and
    /// every slab file's presence, size and checksum (streamed; the samples
    /// are not decoded).
    pub fn info(path: &Path) -> Result<LightFieldInfo, SlabError> {
        let m = Self::read_manifest(path)?;
        let params = m.params().map_err(|e| corrupt(path, e))?;
        for e in &m.slabs {
            check_file(&path.join(&e.file), e.bytes, e.crc32)?;
        }
        let proxy_bytes = match &m.proxy {
            Some(p) => {
                check_file(&path.join(&p.file), p.bytes, p.crc32)?;
                p.bytes
            }
            None => 0,
        };
        let stores_depth = match m.slabs.first() {
            Some(e) => slab_has_channel(&path.join(&e.file), "Z")?,
            None => false,
        };
        let samples = m.samples();
        let manifest_bytes = std::fs::metadata(path.join(MANIFEST)).map(|x| x.len()).unwrap_or(0);
        let slab_file_bytes: Vec<u64> = m.slabs.iter().map(|e| e.bytes).collect();
        Ok(LightFieldInfo {
            version: m.version,
            scene: m.scene.clone(),
            st: m.st,
            uv: m.uv,
            spp: m.spp,
            seed: m.seed,
            max_depth: m.max_depth,
            denoise: params.denoise.to_string(),
            own_surface: params.own_surface,
            proxy: m.proxy.as_ref().map(|p| p.kind.clone()),
            proxy_triangles: m.proxy.as_ref().map_or(0, |p| p.triangles),
            stores_depth,
            slabs: m.slabs.iter().map(|e| e.id.clone()).collect(),
            samples,
            total_file_bytes: slab_file_bytes.iter().sum::<u64>() + manifest_bytes + proxy_bytes,
            slab_file_bytes,
            memory_bytes: m.memory_bytes(),
            grids: m
                .slabs
                .iter()
                .map(|e| m.geometry(e).map(|g| [g.m.x, g.m.y, g.n.x, g.n.y]))
                .collect::<Result<_, _>>()
                .map_err(|e| corrupt(path, e))?,
            import: m.import.clone(),
            raw_rgb24_bytes: samples * 3,
            box_min: m.box_min,
            box_max: m.box_max,
        })
    }
}

/// Largest accepted slab file, bytes (st 256 × uv 4096 is far below).
const MAX_SLAB_FILE: u64 = 1 << 44;

/// Reads and checks the geometry proxy of the light field at `dir`: the
/// file's size and checksum against the manifest, the container, the
/// triangles (finite, valid indices) and its place inside the box.
fn read_proxy(dir: &Path, entry: &ProxyEntry, bounds: &Bounds) -> Result<Proxy, SlabError> {
    let file = dir.join(&entry.file);
    check_file(&file, entry.bytes, entry.crc32)?;
    let mut r = lf_core::container::Reader::open(&file, &PROXY_FORMAT)?;
    let header: ProxyHeader = r.parse()?;
    let proxy = Proxy::read(&header.proxy, &mut r, bounds)?;
    if proxy.kind().to_string() != entry.kind || proxy.scene().triangles().len() as u64 != entry.triangles {
        return Err(corrupt(
            &file,
            "the proxy's kind or triangle count differs from the manifest's `proxy` field",
        ));
    }
    Ok(proxy)
}

/// Whether a slab image has the channel `name` (reads its header only).
fn slab_has_channel(file: &Path, name: &str) -> Result<bool, SlabError> {
    let meta = exr::meta::MetaData::read_from_file(file, false)
        .map_err(|e| corrupt(file, format!("not a readable EXR image ({e})")))?;
    Ok(meta
        .headers
        .first()
        .is_some_and(|h| h.channels.list.iter().any(|c| c.name.to_string() == name)))
}

/// Checks a file's size and checksum against its manifest entry, reading
/// at most one byte more than the manifest declares (a file swapped for
/// `/dev/zero` or a growing file does not stream forever).
fn check_file(file: &Path, bytes: u64, crc32: u32) -> Result<(), SlabError> {
    use std::io::Read;
    let f = lf_core::fsio::open_input(file, "light-field file")?;
    let mut hasher = crc32fast::Hasher::new();
    let mut len = 0u64;
    let mut buf = vec![0u8; 1 << 20];
    let mut r = f.take(bytes + 1);
    loop {
        let k = r
            .read(&mut buf)
            .map_err(|e| corrupt(file, format!("cannot read ({})", lf_core::fsio::io_text(&e))))?;
        if k == 0 {
            break;
        }
        hasher.update(&buf[..k]);
        len += k as u64;
    }
    if len != bytes {
        let size = if len > bytes {
            "more".to_string()
        } else {
            len.to_string()
        };
        return Err(corrupt(
            file,
            format!("truncated or altered: {size} bytes, the manifest says {bytes}"),
        ));
    }
    if hasher.finalize() != crc32 {
        return Err(corrupt(file, "checksum mismatch: the file is corrupted"));
    }
    Ok(())
}

/// Whether every number a manifest holds is finite (a JSON file cannot
/// hold the rest).
fn manifest_is_finite(m: &Manifest) -> bool {
    m.box_min.iter().chain(&m.box_max).all(|x| x.is_finite())
        && m.slabs.iter().all(|e| {
            e.center
                .iter()
                .chain(&e.e1)
                .chain(&e.e2)
                .chain(&e.normal)
                .chain(&e.st_half)
                .chain(&e.uv_half)
                .chain(std::iter::once(&e.st_distance))
                .all(|x| x.is_finite())
        })
}

/// Reads one slab file: size and checksum first (streamed), then the header
/// (dimensions, channels), then the pixels, decoded block by block straight
/// into the slab's sample arrays, so that loading needs little memory beyond
/// the light field itself.
fn read_slab(file: &Path, entry: &SlabEntry, g: SlabGeometry) -> Result<LightSlab, SlabError> {
    use exr::prelude::{read, ReadChannels, ReadLayers, ReadSpecificChannel};

    let (mx, my, nx, ny) = (g.m.x as usize, g.m.y as usize, g.n.x as usize, g.n.y as usize);
    check_file(file, entry.bytes, entry.crc32)?;
    let meta = exr::meta::MetaData::read_from_file(file, false)
        .map_err(|e| corrupt(file, format!("not a readable EXR image ({e})")))?;
    let header = meta
        .headers
        .first()
        .ok_or_else(|| corrupt(file, "the EXR file has no layer"))?;
    let (w, h) = (header.layer_size.width(), header.layer_size.height());
    if (w, h) != (mx * nx, my * ny) {
        return Err(corrupt(
            file,
            format!(
                "image is {w}×{h}, expected {}×{} (st {mx}×{my}, uv {nx}×{ny})",
                mx * nx,
                my * ny
            ),
        ));
    }
    let has = |name: &str| header.channels.list.iter().any(|c| c.name.to_string() == name);
    for name in ["R", "G", "B"] {
        if !has(name) {
            return Err(corrupt(file, format!("missing channel `{name}`")));
        }
    }
    // Depth is optional: a slab without it supports every filter but depth
    // correction.
    let has_depth = has("Z");
    // So are the packed surfaces (`S`, unsigned integers) that gate the
    // blend at edges.
    let has_surface = has("S");
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .specific_channels()
        .required("R")
        .required("G")
        .required("B")
        .optional("Z", f32::INFINITY)
        .optional("S", 0u32)
        .collect_pixels(
            move |_, _| {
                let count = g.sample_count();
                (
                    vec![[0.0f32; 3]; count],
                    vec![0.0f32; count],
                    vec![0u32; if has_surface { count } else { 0 }],
                )
            },
            move |(rgb, depth, surface): &mut (Vec<[f32; 3]>, Vec<f32>, Vec<u32>),
                  pos,
                  (r, gr, b, z, id): (f32, f32, f32, f32, u32)| {
                // Inverse of the mosaic layout of docs/FORMAT.md.
                let (x, y) = (pos.x(), pos.y());
                let (i, k) = (x / nx, x % nx);
                let (j, l) = (my - 1 - y / ny, ny - 1 - y % ny);
                let dst = g.index(i as u32, j as u32, k as u32, l as u32);
                rgb[dst] = [r, gr, b].map(to_half_precision);
                depth[dst] = z;
                if let Some(x) = surface.get_mut(dst) {
                    *x = id;
                }
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_file(file)
        .map_err(|e| corrupt(file, format!("not a readable EXR image ({e})")))?;
    let (rgb, mut depth, surface) = image.layer_data.channel_data.pixels;
    if let Some(c) = rgb.iter().flatten().find(|c| !(c.is_finite() && **c >= 0.0)) {
        return Err(corrupt(file, format!("holds radiance {c}: radiance is finite and ≥ 0")));
    }
    if !has_depth {
        depth = Vec::new();
    } else if let Some(d) = depth.iter().find(|d| d.is_nan() || **d < 0.0) {
        return Err(corrupt(file, format!("holds depth {d}: depth is ≥ 0 (or infinite)")));
    }
    Ok(LightSlab {
        geometry: g,
        rgb,
        depth,
        surface,
        proxied: None,
    })
}

impl Manifest {
    /// The padded scene box the slabs are placed around.
    pub fn bounds(&self) -> Bounds {
        Bounds {
            min: Vec3::from_array(self.box_min),
            max: Vec3::from_array(self.box_max),
        }
    }

    /// The build parameters recorded in the manifest.
    pub fn params(&self) -> Result<SlabParams, String> {
        let mut slabs = Vec::new();
        for e in &self.slabs {
            match e.kind.as_deref() {
                None => {}
                Some("plane") => continue,
                Some(k) => {
                    return Err(format!(
                        "slab {}: field `kind` is `{k}`, expected `plane` or none",
                        e.id
                    ))
                }
            }
            let id = SlabId::parse(&e.id).ok_or_else(|| format!("field `slabs`: unknown slab id `{}`", e.id))?;
            if slabs.contains(&id) {
                return Err(format!("field `slabs`: slab {} listed twice", e.id));
            }
            slabs.push(id);
        }
        if slabs.windows(2).any(|w| w[0].index() > w[1].index()) {
            return Err("field `slabs`: slabs are not in +x,-x,+y,-y,+z,-z order".into());
        }
        let denoise = match &self.denoise {
            None => Denoise::NONE,
            Some(d) => Denoise::parse(d).map_err(|e| format!("field `denoise`: {e}"))?,
        };
        Ok(SlabParams {
            st: self.st,
            uv: self.uv,
            spp: self.spp,
            seed: self.seed,
            trace: TraceParams {
                max_depth: self.max_depth,
                rr_depth: self.rr_depth,
            },
            slabs,
            denoise,
            own_surface: self.own_surface,
        })
    }
}

impl Manifest {
    /// The geometry of one slab entry, checked: a box slab's against the
    /// box and resolutions (it must be what [`SlabGeometry::new`] places), a
    /// plane slab's for sense (finite, orthonormal axes, the normal e1 × e2,
    /// positive sizes and distance, grids within [`MAX_ST`] and
    /// [`MAX_UV`] a side).
    pub fn geometry(&self, entry: &SlabEntry) -> Result<SlabGeometry, String> {
        let v = Vec3::from_array;
        let bounds = self.bounds();
        let extent = (bounds.max - bounds.min).max_element();
        if entry.kind.as_deref() == Some("plane") {
            let (Some(st), Some(uv)) = (entry.st_res, entry.uv_res) else {
                return Err(format!("slab {}: a plane slab needs `st_res` and `uv_res`", entry.id));
            };
            let g = PlaneRecord {
                center: entry.center,
                e1: entry.e1,
                e2: entry.e2,
                st_distance: entry.st_distance,
                st_half: entry.st_half,
                uv_half: entry.uv_half,
                st_res: st,
                uv_res: uv,
            }
            .geometry()
            .map_err(|e| format!("slab {}: {e}", entry.id))?;
            if (g.normal - v(entry.normal)).length() > 1e-3 {
                return Err(format!("slab {}: field `normal` is not e1 × e2", entry.id));
            }
            return Ok(g);
        }
        if entry.st_res.is_some() || entry.uv_res.is_some() {
            return Err(format!(
                "slab {}: `st_res` and `uv_res` belong to plane slabs (a box slab has `st` × `uv`)",
                entry.id
            ));
        }
        let id = SlabId::parse(&entry.id).ok_or_else(|| format!("field `slabs`: unknown slab id `{}`", entry.id))?;
        let g = SlabGeometry::new(id, bounds, self.st, self.uv);
        let stored = [
            (v(entry.center), g.center),
            (v(entry.e1), g.e1),
            (v(entry.e2), g.e2),
            (v(entry.normal), g.normal),
            (
                Vec3::new(entry.st_distance, entry.st_half[0], entry.st_half[1]),
                Vec3::new(g.st_distance, g.st_half.x, g.st_half.y),
            ),
            (
                Vec3::new(entry.uv_half[0], entry.uv_half[1], 0.0),
                Vec3::new(g.uv_half.x, g.uv_half.y, 0.0),
            ),
        ];
        if stored
            .iter()
            .any(|(a, b)| (*a - *b).abs().max_element().partial_cmp(&(1e-4 * extent)) != Some(std::cmp::Ordering::Less))
        {
            return Err(format!(
                "slab {}: its geometry does not match `box_min`, `box_max`, `st` and `uv`",
                entry.id
            ));
        }
        Ok(g)
    }

    /// Samples in all slabs together.
    pub fn samples(&self) -> u64 {
        self.slabs
            .iter()
            .map(|e| match (e.st_res, e.uv_res) {
                (Some(st), Some(uv)) => st.iter().chain(&uv).map(|&x| x as u64).product(),
                _ => (self.st as u64 * self.uv as u64).pow(2),
            })
            .sum()
    }

    /// Memory the light field needs once loaded, in bytes.
    pub fn memory_bytes(&self) -> u64 {
        self.samples() * crate::BYTES_PER_SAMPLE
    }
}

/// Where a slab file lives (for tests and tools).
pub fn slab_file(path: &Path, id: SlabId) -> PathBuf {
    path.join(file_name(id))
}

#[cfg(test)]
mod tests {
    use super::*;
    use lf_core::NoProgress;
    use lf_scene::{Material, Scene};

    #[test]
    fn save_then_load_gives_the_same_light_field() {
        // A lit quad in front of a grey one: radiance, and finite and
        // infinite depths, all present.
        let q = |z: f32, s: f32| {
            let (a, b, c, d) = (
                Vec3::new(-s, -s, z),
                Vec3::new(s, -s, z),
                Vec3::new(s, s, z),
                Vec3::new(-s, s, z),
            );
            vec![[a, b, c], [a, c, d]]
        };
        let mut tris = q(0.0, 1.0);
        tris.extend(q(0.5, 0.3));
        let light = Material {
            ke: Vec3::new(2.0, 1.0, 0.5),
            ..Material::default()
        };
        let scene = Scene::from_triangles(tris, vec![0, 0, 1, 1], vec![Material::default(), light]).unwrap();
        let params = SlabParams {
            st: 3,
            uv: 5,
            spp: 2,
            slabs: vec![SlabId::ALL[4], SlabId::ALL[5]],
            ..SlabParams::default()
        };
        let (built, _) = crate::build_light_field(&scene, &params, &NoProgress).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("q.lf");
        built
            .save(&lf_core::fsio::Output::new(&path, LIGHT_FIELD).unwrap(), "quads")
            .unwrap();
        let loaded = LightField::load(&path).unwrap();
        assert_eq!(loaded, built);
        assert!(
            built.slabs[0].depth.iter().any(|d| d.is_finite()) && built.slabs[0].depth.iter().any(|d| d.is_infinite())
        );
        assert!(built.slabs[0].rgb.iter().any(|c| c[0] > 0.0));
        assert!(built.slabs[0].surface.iter().any(|&x| x != 0), "surfaces are kept");
        let info = LightField::info(&path).unwrap();
        assert_eq!(info.samples, 2 * 9 * 25);
        assert_eq!(info.scene, "quads");
    }

    #[test]
    fn version_2_manifests_are_read_and_cannot_claim_denoising() {
        let scene = Scene::from_triangles(
            vec![[
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, -1.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
            ]],
            vec![0],
            vec![Material::default()],
        )
        .unwrap();
        let params = SlabParams {
            st: 2,
            uv: 4,
            spp: 1,
            slabs: vec![SlabId::ALL[4]],
            ..SlabParams::default()
        };
        let (built, _) = crate::build_light_field(&scene, &params, &NoProgress).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.lf");
        built
            .save(&lf_core::fsio::Output::new(&path, LIGHT_FIELD).unwrap(), "t")
            .unwrap();
        let rewrite = |edit: &dyn Fn(&mut Manifest)| {
            let mut m: Manifest = serde_json::from_slice(&std::fs::read(path.join(MANIFEST)).unwrap()).unwrap();
            edit(&mut m);
            m.crc32 = Some(m.checksum());
            std::fs::write(path.join(MANIFEST), serde_json::to_string_pretty(&m).unwrap()).unwrap();
        };
        assert_eq!(LightField::read_manifest(&path).unwrap().version, FORMAT_VERSION);
        assert_eq!(LightField::load(&path).unwrap().params.denoise, Denoise::default());
        // A proxy is not part of version 3.
        rewrite(&|m| {
            m.version = 3;
            m.proxy = Some(ProxyEntry {
                file: PROXY_FILE.into(),
                bytes: 10,
                crc32: 0,
                kind: "exact".into(),
                triangles: 1,
            });
        });
        let e = LightField::load(&path).unwrap_err().to_string();
        assert!(e.contains("`proxy`") && e.contains("version 3"), "{e}");
        rewrite(&|m| m.proxy = None);
        assert_eq!(LightField::load(&path).unwrap().params.denoise, Denoise::default());
        rewrite(&|m| m.version = 2);
        let e = LightField::load(&path).unwrap_err().to_string();
        assert!(e.contains("`denoise`") && e.contains("version 2"), "{e}");
        rewrite(&|m| m.denoise = None);
        assert_eq!(LightField::load(&path).unwrap().params.denoise, Denoise::NONE);
        rewrite(&|m| {
            m.version = 3;
            m.denoise = Some("views:99".into());
        });
        let e = LightField::load(&path).unwrap_err().to_string();
        assert!(e.contains("field `denoise`"), "{e}");
        // Plane slabs and the import record are version 5's.
        rewrite(&|m| {
            m.version = 4;
            m.denoise = None;
            m.slabs[0].kind = Some("plane".into());
        });
        let e = LightField::load(&path).unwrap_err().to_string();
        assert!(e.contains("`kind`") && e.contains("version 4"), "{e}");
        // Version 4 as it was written is read.
        rewrite(&|m| m.slabs[0].kind = None);
        assert_eq!(LightField::load(&path).unwrap().slabs, built.slabs);
    }

    /// A hand-written rig: one plane slab of 3×2 cameras and 5×4 pixels,
    /// tilted, saved and loaded back; its manifest's geometry is checked.
    #[test]
    fn plane_slabs_round_trip_and_their_geometry_is_checked() {
        let e1 = Vec3::new(0.6, 0.8, 0.0);
        let e2 = Vec3::new(0.0, 0.0, 1.0);
        let g = SlabGeometry::plane(
            Vec3::new(1.0, 2.0, 3.0),
            e1,
            e2,
            4.0,
            glam::Vec2::new(0.3, 0.2),
            glam::Vec2::new(1.0, 0.8),
            glam::UVec2::new(3, 2),
            glam::UVec2::new(5, 4),
        )
        .unwrap();
        let n = g.sample_count();
        let field = LightField {
            params: SlabParams {
                st: 3,
                uv: 5,
                spp: 1,
                slabs: Vec::new(),
                denoise: Denoise::NONE,
                ..SlabParams::default()
            },
            bounds: Bounds {
                min: Vec3::splat(-1.0),
                max: Vec3::splat(1.0),
            },
            slabs: vec![LightSlab {
                geometry: g,
                rgb: (0..n).map(|i| [i as f32 / 8.0, 0.5, 0.25]).collect(),
                depth: (0..n).map(|i| 1.0 + i as f32 / 64.0).collect(),
                surface: Vec::new(),
                proxied: None,
            }],
            proxy: None,
            import: None,
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rig.lf");
        field
            .save(&lf_core::fsio::Output::new(&path, LIGHT_FIELD).unwrap(), "rig")
            .unwrap();
        assert_eq!(LightField::load(&path).unwrap(), field);
        let info = LightField::info(&path).unwrap();
        assert_eq!(
            (info.slabs.clone(), info.grids.clone()),
            (vec!["rig".to_string()], vec![[3, 2, 5, 4]])
        );
        assert_eq!(info.samples, n as u64);
        let rewrite = |edit: &dyn Fn(&mut Manifest)| {
            let mut m: Manifest = serde_json::from_slice(&std::fs::read(path.join(MANIFEST)).unwrap()).unwrap();
            edit(&mut m);
            m.crc32 = Some(m.checksum());
            std::fs::write(path.join(MANIFEST), serde_json::to_string_pretty(&m).unwrap()).unwrap();
        };
        for (edit, want) in [
            (
                &(|m: &mut Manifest| m.slabs[0].e1 = [1.0, 0.0, 0.5]) as &dyn Fn(&mut Manifest),
                "not valid",
            ),
            (&|m: &mut Manifest| m.slabs[0].normal = [0.0, 0.0, 1.0], "e1 × e2"),
            (
                &|m: &mut Manifest| m.slabs[0].uv_res = None,
                "needs `st_res` and `uv_res`",
            ),
            (&|m: &mut Manifest| m.slabs[0].st_res = Some([0, 2]), "outside"),
            (&|m: &mut Manifest| m.slabs[0].id = "rig-7".into(), "rig, rig-2"),
            (
                &|m: &mut Manifest| m.slabs[0].kind = Some("cylinder".into()),
                "`cylinder`",
            ),
        ] {
            let good = std::fs::read(path.join(MANIFEST)).unwrap();
            rewrite(edit);
            let e = LightField::load(&path).unwrap_err().to_string();
            assert!(e.contains(want) && e.contains("manifest.json"), "wanted {want}: {e}");
            std::fs::write(path.join(MANIFEST), good).unwrap();
        }
        // The image must have the rectangular mosaic's size.
        rewrite(&|m| m.slabs[0].uv_res = Some([4, 5]));
        let e = LightField::load(&path).unwrap_err().to_string();
        assert!(e.contains("expected 12×10"), "{e}");
    }
}
