//! Light fields from view grids on disk: the layout of the HCI 4D Light
//! Field Benchmark (Honauer et al. 2016) and the Stanford (New) Light
//! Field Archive's camera-array grids, read into one plane slab (the camera
//! plane as st, the plane of zero disparity as uv; see
//! [`crate::SlabGeometry::plane`]). docs/FORMAT.md gives the conventions
//! followed, with their sources.
//!
//! A grid of N_x × N_y views of W × H pixels becomes a slab of st N_x × N_y
//! and uv W × H: sample (s, t, u, v) is pixel (u, H − 1 − v) of the view in
//! column s and row N_y − 1 − t, so that s runs to the cameras' right and t
//! up, as in every slab. Per-sample depth comes from the layout's depth or
//! disparity maps where there are any, or from a plane of given disparity,
//! so that depth-corrected views work on imported data.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::{DVec3, UVec2, Vec2, Vec3};
use lf_core::{CameraSpec, Progress};
use lf_scene::Bounds;
use rayon::prelude::*;

use crate::io::to_half_precision;
use crate::{Denoise, ImportRecord, LightField, LightSlab, SlabError, SlabGeometry, SlabParams, MAX_ST, MAX_UV};

/// The rig's description file of the HCI layout.
pub const HCI_CONFIG: &str = "parameters.cfg";
/// Largest accepted depth or disparity file, bytes: a header and
/// [`MAX_UV`]² floats.
const MAX_PFM_BYTES: u64 = 4 * (MAX_UV as u64) * (MAX_UV as u64) + 1024;
/// Largest accepted `parameters.cfg`, bytes.
const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// The keys of `parameters.cfg` a light field cannot be placed without.
pub const HCI_REQUIRED: [&str; 15] = [
    "intrinsics.focal_length_mm",
    "intrinsics.image_resolution_x_px",
    "intrinsics.image_resolution_y_px",
    "intrinsics.sensor_size_mm",
    "intrinsics.fstop",
    "extrinsics.num_cams_x",
    "extrinsics.num_cams_y",
    "extrinsics.baseline_mm",
    "extrinsics.focus_distance_m",
    "extrinsics.center_cam_x_m",
    "extrinsics.center_cam_y_m",
    "extrinsics.center_cam_z_m",
    "extrinsics.center_cam_rx_rad",
    "extrinsics.center_cam_ry_rad",
    "extrinsics.center_cam_rz_rad",
];

/// Which layout a directory holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// `input_CamNNN.png|exr`, `parameters.cfg`, optional depth or
    /// disparity PFM.
    Hci,
    /// `out_RR_CC_Y_X.png`.
    Stanford,
}

impl Layout {
    /// Name as on the command line and in the manifest.
    pub fn name(self) -> &'static str {
        match self {
            Layout::Hci => "hci",
            Layout::Stanford => "stanford",
        }
    }

    /// Parses `hci` or `stanford`.
    pub fn parse(s: &str) -> Result<Layout, String> {
        match s {
            "hci" => Ok(Layout::Hci),
            "stanford" => Ok(Layout::Stanford),
            _ => Err(format!("unknown layout `{s}`: use hci or stanford")),
        }
    }

    /// The layout of the views in `dir`: HCI where it has `parameters.cfg`,
    /// Stanford where it has `out_*.png` files.
    pub fn detect(dir: &Path) -> Option<Layout> {
        if dir.join(HCI_CONFIG).exists() {
            return Some(Layout::Hci);
        }
        let names = std::fs::read_dir(dir).ok()?;
        names
            .filter_map(|e| e.ok())
            .any(|e| {
                e.file_name()
                    .to_str()
                    .is_some_and(|n| n.starts_with("out_") && n.ends_with(".png"))
            })
            .then_some(Layout::Stanford)
    }
}

/// How [`import_views`] reads a grid.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportOptions {
    /// The layout; `None` detects it ([`Layout::detect`]).
    pub layout: Option<Layout>,
    /// Whether to read the layout's depth or disparity maps (HCI).
    pub depth: bool,
    /// Disparity, in pixels per view step, of a plane to use as every
    /// sample's depth where the layout gives none (Stanford always; HCI
    /// without maps or with `depth` off). 0 is the plane of zero
    /// disparity.
    pub focus: Option<f32>,
    /// Stanford: the views' horizontal field of view, degrees (the archive
    /// does not record it).
    pub fov_deg: f32,
    /// Stanford: distance from the camera plane to the plane of zero
    /// disparity, in the unit of the positions in the file names; `None`
    /// for [`DEFAULT_PLANE_DISTANCE`] times the rig's larger extent.
    pub plane_distance: Option<f32>,
}

/// The Stanford plane of zero disparity's default distance, in rig
/// extents (docs/DECISIONS.md).
pub const DEFAULT_PLANE_DISTANCE: f32 = 3.0;
/// The Stanford views' default horizontal field of view, degrees.
pub const DEFAULT_FOV_DEG: f32 = 40.0;

impl Default for ImportOptions {
    fn default() -> ImportOptions {
        ImportOptions {
            layout: None,
            depth: true,
            focus: None,
            fov_deg: DEFAULT_FOV_DEG,
            plane_distance: None,
        }
    }
}

/// What [`import_views`] read.
#[derive(Debug, Clone)]
pub struct Imported {
    /// The light field: one plane slab.
    pub field: LightField,
    /// Things the user should know (an irregular grid, a depth file
    /// ignored), one sentence each.
    pub warnings: Vec<String>,
}

fn bad(path: &Path, message: impl Into<String>) -> SlabError {
    SlabError::Input {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// A camera rig on a plane: every camera looks along `forward`, shifted so
/// that the plane at `focus` ahead is common to all (zero disparity).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Rig {
    /// The rig's centre (between the cameras for even grids).
    eye: Vec3,
    right: Vec3,
    up: Vec3,
    forward: Vec3,
    /// Focal length in pixels.
    f_px: f32,
    /// Distance to the plane of zero disparity.
    focus: f32,
    /// Distance between neighbouring cameras along (right, up).
    baseline: Vec2,
    /// Cameras (columns, rows).
    cams: UVec2,
    /// Pixels (width, height).
    size: UVec2,
}

impl Rig {
    fn geometry(&self) -> Option<SlabGeometry> {
        let pitch = self.focus / self.f_px;
        SlabGeometry::plane(
            self.eye + self.forward * self.focus,
            self.right,
            self.up,
            self.focus,
            0.5 * self.cams.as_vec2() * self.baseline,
            0.5 * self.size.as_vec2() * pitch,
            self.cams,
            self.size,
        )
    }

    /// The centre camera, in the camera file's fields.
    fn camera(&self) -> CameraSpec {
        let h = self.size.y as f32;
        CameraSpec {
            eye: Some(self.eye.to_array()),
            target: Some((self.eye + self.forward * self.focus).to_array()),
            up: Some(self.up.to_array()),
            vfov_deg: Some(2.0 * (0.5 * h / self.f_px).atan().to_degrees()),
            width: Some(self.size.x),
            height: Some(self.size.y),
            focus_distance: Some(self.focus),
            ..CameraSpec::default()
        }
    }

    /// Depth along the optical axis of disparity `d` (pixels per step of
    /// the horizontal baseline): 1/(d/(b·f) + 1/F); ∞ where that is not a
    /// positive distance (and for a `d` that is not finite: none known).
    fn depth_of_disparity(&self, d: f32) -> f32 {
        let inv = d as f64 / (self.baseline.x as f64 * self.f_px as f64) + 1.0 / self.focus as f64;
        if inv > 0.0 && inv.is_finite() {
            (1.0 / inv) as f32
        } else {
            f32::INFINITY
        }
    }

    /// The box of what a depth range in front of the rig can hold: every
    /// line from the st rectangle through the uv rectangle, between axial
    /// depths `near` and `far`.
    fn bounds(&self, g: &SlabGeometry, near: f32, far: f32) -> Bounds {
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for (a, b) in [(-1.0f32, -1.0f32), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
            let st = g.center + g.normal * g.st_distance + a * g.st_half.x * g.e1 + b * g.st_half.y * g.e2;
            for (c, d) in [(-1.0f32, -1.0f32), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
                let uv = g.center + c * g.uv_half.x * g.e1 + d * g.uv_half.y * g.e2;
                for z in [near, far] {
                    let p = st + (uv - st) * (z / g.st_distance);
                    lo = lo.min(p);
                    hi = hi.max(p);
                }
            }
        }
        let pad = 1e-3 * (hi - lo).max_element().max(near);
        Bounds {
            min: lo - Vec3::splat(pad),
            max: hi + Vec3::splat(pad),
        }
    }
}

/// One view's pixels, linear RGB row by row from the top.
struct View {
    size: UVec2,
    rgb: Vec<[f32; 3]>,
}

/// Reads a PNG (sRGB, decoded to linear) or EXR (linear `R`, `G`, `B`)
/// view; the error names the file.
fn read_view(path: &Path) -> Result<View, SlabError> {
    let exr = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    if exr {
        let mut ch = lf_core::read_exr_channels(path)?;
        let size = UVec2::new(ch.width as u32, ch.height as u32);
        let mut take = |n: &str| -> Result<Vec<f32>, SlabError> {
            Ok(match ch.take(n, path)? {
                lf_core::ExrChannel::F16(v) => v.iter().map(|x| x.to_f32()).collect(),
                lf_core::ExrChannel::F32(v) => v,
                lf_core::ExrChannel::U32(_) => return Err(bad(path, format!("channel `{n}` holds integers"))),
            })
        };
        let (r, g, b) = (take("R")?, take("G")?, take("B")?);
        let rgb: Vec<[f32; 3]> = (0..r.len()).map(|i| [r[i], g[i], b[i]]).collect();
        if let Some(c) = rgb.iter().flatten().find(|c| !(c.is_finite() && **c >= 0.0)) {
            return Err(bad(path, format!("holds radiance {c}: views hold finite values ≥ 0")));
        }
        return Ok(View { size, rgb });
    }
    let t = lf_scene::Texture::load(path).map_err(|e| bad(path, e))?;
    let size = UVec2::new(t.width, t.height);
    let rgb = (0..t.height)
        .flat_map(|y| (0..t.width).map(move |x| (x, y)))
        .map(|(x, y)| t.texel(x, y).truncate().to_array())
        .collect();
    Ok(View { size, rgb })
}

/// Reads a single-channel PFM (`Pf`, width and height, scale whose sign
/// gives the byte order, rows from the bottom) as values row by row from
/// the top. Errors name the file and what is wrong.
pub fn read_pfm(path: &Path) -> Result<(UVec2, Vec<f32>), SlabError> {
    let bytes = lf_core::fsio::read_input(path, MAX_PFM_BYTES, "PFM file")?;
    // Three whitespace-separated header fields after the magic, then one
    // whitespace byte.
    let mut at = 0;
    let mut field = || -> Option<&[u8]> {
        while at < bytes.len() && bytes[at].is_ascii_whitespace() {
            at += 1;
        }
        let start = at;
        while at < bytes.len() && !bytes[at].is_ascii_whitespace() {
            at += 1;
        }
        (at > start && at - start < 32).then(|| &bytes[start..at])
    };
    let magic = field().unwrap_or(b"");
    if magic != b"Pf" {
        let m = String::from_utf8_lossy(magic);
        return Err(bad(
            path,
            format!("the PFM header starts `{m}`, expected `Pf` (one channel)"),
        ));
    }
    let mut number = |what: &str| -> Result<f64, SlabError> {
        field()
            .and_then(|f| std::str::from_utf8(f).ok())
            .and_then(|s| s.parse::<f64>().ok())
            .filter(|x| x.is_finite())
            .ok_or_else(|| bad(path, format!("the PFM header's {what} is missing or not a number")))
    };
    let (w, h, scale) = (number("width")?, number("height")?, number("scale")?);
    if w < 1.0 || h < 1.0 || w.fract() != 0.0 || h.fract() != 0.0 || w > MAX_UV as f64 || h > MAX_UV as f64 {
        return Err(bad(
            path,
            format!("the PFM size {w}×{h} is not 1 to {MAX_UV} pixels a side"),
        ));
    }
    if scale == 0.0 {
        return Err(bad(path, "the PFM scale is 0 (its sign gives the byte order)"));
    }
    let (w, h) = (w as usize, h as usize);
    let data = &bytes[(at + 1).min(bytes.len())..];
    if data.len() != w * h * 4 {
        return Err(bad(
            path,
            format!("holds {} bytes of samples; {w}×{h} needs {}", data.len(), w * h * 4),
        ));
    }
    let little = scale < 0.0;
    let mut out = vec![0.0f32; w * h];
    for (k, c) in data.chunks_exact(4).enumerate() {
        let b: [u8; 4] = c.try_into().expect("4 bytes");
        let v = if little {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        };
        let (x, y_up) = (k % w, k / w);
        out[(h - 1 - y_up) * w + x] = v;
    }
    Ok((UVec2::new(w as u32, h as u32), out))
}

/// `parameters.cfg` as read: `section.key` → value, and the line of each.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HciConfig {
    /// Every key with its value, as written.
    pub values: BTreeMap<String, String>,
    lines: BTreeMap<String, usize>,
}

impl HciConfig {
    /// Parses the INI text of `parameters.cfg`: `[section]` headers,
    /// `key = value` (or `key: value`) lines, `#` and `;` comments. `path`
    /// names the file in errors, with the line.
    pub fn parse(text: &str, path: &Path) -> Result<HciConfig, SlabError> {
        let mut cfg = HciConfig::default();
        let mut section: Option<String> = None;
        for (n, raw) in text.lines().enumerate() {
            let line = raw.trim();
            let n = n + 1;
            if line.is_empty() || line.starts_with('#') || line.starts_with(';') {
                continue;
            }
            if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                section = Some(name.trim().to_string());
                continue;
            }
            let Some((k, v)) = line.split_once(['=', ':']) else {
                return Err(bad(
                    path,
                    format!("line {n}: `{line}` is neither `[section]` nor `key = value`"),
                ));
            };
            let Some(s) = &section else {
                return Err(bad(
                    path,
                    format!("line {n}: key `{}` comes before any [section]", k.trim()),
                ));
            };
            let key = format!("{s}.{}", k.trim());
            cfg.lines.insert(key.clone(), n);
            cfg.values.insert(key, v.trim().to_string());
        }
        Ok(cfg)
    }

    /// The number at `key` (`section.key`); errors name the key, the file
    /// and the line.
    pub fn number(&self, key: &str, path: &Path) -> Result<f64, SlabError> {
        let v = self
            .values
            .get(key)
            .ok_or_else(|| bad(path, format!("key `{key}` is missing (the HCI layout needs it)")))?;
        v.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
            bad(
                path,
                format!(
                    "line {}: `{key}` is `{v}`, not a number",
                    self.lines.get(key).copied().unwrap_or(0)
                ),
            )
        })
    }

    /// A whole number at `key` within `lo..=hi`.
    fn count(&self, key: &str, path: &Path, lo: u32, hi: u32) -> Result<u32, SlabError> {
        let x = self.number(key, path)?;
        if x.fract() != 0.0 || x < lo as f64 || x > hi as f64 {
            return Err(bad(
                path,
                format!(
                    "line {}: `{key}` is {x}, expected a whole number {lo} to {hi}",
                    self.lines.get(key).copied().unwrap_or(0)
                ),
            ));
        }
        Ok(x as u32)
    }

    /// A positive number at `key`.
    fn positive(&self, key: &str, path: &Path) -> Result<f64, SlabError> {
        let x = self.number(key, path)?;
        if x <= 0.0 {
            return Err(bad(
                path,
                format!(
                    "line {}: `{key}` is {x}, expected a number > 0",
                    self.lines.get(key).copied().unwrap_or(0)
                ),
            ));
        }
        Ok(x)
    }
}

/// The rig of an HCI `parameters.cfg`: metres as scene units, the centre
/// camera at `center_cam_*_m` turned by the XYZ Euler angles
/// `center_cam_r*_rad` (R = Rz·Ry·Rx, looking down its −z with +y up),
/// f = focal_length_mm · max(W, H) / sensor_size_mm pixels.
fn hci_rig(cfg: &HciConfig, path: &Path) -> Result<Rig, SlabError> {
    for key in HCI_REQUIRED {
        cfg.number(key, path)?;
    }
    let w = cfg.count("intrinsics.image_resolution_x_px", path, 1, MAX_UV)?;
    let h = cfg.count("intrinsics.image_resolution_y_px", path, 1, MAX_UV)?;
    let nx = cfg.count("extrinsics.num_cams_x", path, 1, MAX_ST)?;
    let ny = cfg.count("extrinsics.num_cams_y", path, 1, MAX_ST)?;
    let focal = cfg.positive("intrinsics.focal_length_mm", path)?;
    let sensor = cfg.positive("intrinsics.sensor_size_mm", path)?;
    let b = cfg.positive("extrinsics.baseline_mm", path)? / 1000.0;
    let focus = cfg.number("extrinsics.focus_distance_m", path)?;
    if focus <= 0.0 {
        return Err(bad(
            path,
            format!(
                "`extrinsics.focus_distance_m` is {focus}: views focused at infinity (unshifted cameras) share no plane of zero disparity, which a two-plane light field needs"
            ),
        ));
    }
    let get = |k: &str| cfg.number(k, path);
    let eye = DVec3::new(
        get("extrinsics.center_cam_x_m")?,
        get("extrinsics.center_cam_y_m")?,
        get("extrinsics.center_cam_z_m")?,
    );
    let (rx, ry, rz) = (
        get("extrinsics.center_cam_rx_rad")?,
        get("extrinsics.center_cam_ry_rad")?,
        get("extrinsics.center_cam_rz_rad")?,
    );
    let r = glam::DMat3::from_rotation_z(rz) * glam::DMat3::from_rotation_y(ry) * glam::DMat3::from_rotation_x(rx);
    let f_px = focal * w.max(h) as f64 / sensor;
    Ok(Rig {
        eye: eye.as_vec3(),
        right: (r * DVec3::X).as_vec3(),
        up: (r * DVec3::Y).as_vec3(),
        forward: (-(r * DVec3::Z)).as_vec3(),
        f_px: f_px as f32,
        focus: focus as f32,
        baseline: Vec2::splat(b as f32),
        cams: UVec2::new(nx, ny),
        size: UVec2::new(w, h),
    })
}

/// One parsed Stanford file name: `out_RR_CC_Y_X.png` (a trailing `_`
/// before the extension allowed).
fn parse_stanford_name(name: &str) -> Option<(u32, u32, f64, f64)> {
    let stem = name.strip_prefix("out_")?.strip_suffix(".png")?;
    let stem = stem.strip_suffix('_').unwrap_or(stem);
    let parts: Vec<&str> = stem.split('_').collect();
    let [r, c, y, x] = parts[..] else { return None };
    let whole = |s: &str| (!s.is_empty() && s.bytes().all(|b| b.is_ascii_digit())).then(|| s.parse::<u32>().ok())?;
    let real = |s: &str| s.parse::<f64>().ok().filter(|v| v.is_finite());
    Some((whole(r)?, whole(c)?, real(y)?, real(x)?))
}

/// Least-squares slope of `y` against `x`.
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (mx, my) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
    let (sxy, sxx) = points.iter().fold((0.0, 0.0), |(a, b), p| {
        (a + (p.0 - mx) * (p.1 - my), b + (p.0 - mx).powi(2))
    });
    if sxx == 0.0 {
        0.0
    } else {
        sxy / sxx
    }
}

/// A layout's own description, key by key ([`ImportRecord::parameters`]).
type Parameters = BTreeMap<String, String>;

fn stanford_grid(
    dir: &Path,
    opts: &ImportOptions,
    warnings: &mut Vec<String>,
) -> Result<(Vec<PathBuf>, Rig, Parameters), SlabError> {
    let entries =
        std::fs::read_dir(dir).map_err(|e| bad(dir, format!("cannot list ({})", lf_core::fsio::io_text(&e))))?;
    let mut views: BTreeMap<(u32, u32), (PathBuf, f64, f64)> = BTreeMap::new();
    for e in entries {
        let e = e.map_err(|e| bad(dir, format!("cannot list ({})", lf_core::fsio::io_text(&e))))?;
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        if !name.starts_with("out_") {
            continue;
        }
        let path = dir.join(name);
        let (r, c, y, x) = parse_stanford_name(name).ok_or_else(|| {
            bad(
                &path,
                "the name does not parse as out_RR_CC_Y_X.png (row, column, then the camera's y and x)",
            )
        })?;
        if r >= MAX_ST || c >= MAX_ST {
            return Err(bad(
                &path,
                format!("row {r}, column {c}: grids are at most {MAX_ST} views a side"),
            ));
        }
        if let Some((other, _, _)) = views.insert((r, c), (path.clone(), y, x)) {
            return Err(bad(&path, format!("row {r}, column {c} is also {}", other.display())));
        }
    }
    if views.is_empty() {
        return Err(bad(dir, "holds no out_RR_CC_Y_X.png views (Stanford layout)"));
    }
    let rows = views.keys().map(|k| k.0).max().unwrap_or(0) + 1;
    let cols = views.keys().map(|k| k.1).max().unwrap_or(0) + 1;
    let mut files = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            let (p, _, _) = views
                .get(&(r, c))
                .ok_or_else(|| bad(dir, format!("the view of row {r}, column {c} (out_{r:02}_{c:02}_*.png) is missing from the {cols}×{rows} grid")))?;
            files.push(p.clone());
        }
    }
    // Spacing from the positions in the names: x along the columns, y
    // along the rows, each the least-squares step per index.
    let bx = slope(&views.iter().map(|(k, v)| (k.1 as f64, v.2)).collect::<Vec<_>>()).abs();
    let by = slope(&views.iter().map(|(k, v)| (k.0 as f64, v.1)).collect::<Vec<_>>()).abs();
    let (bx, by) = match (cols > 1, rows > 1) {
        (true, true) => (bx, by),
        (true, false) => (bx, bx),
        (false, true) => (by, by),
        (false, false) => {
            return Err(bad(
                dir,
                "one view is not a light field: the grid needs at least 2 views",
            ))
        }
    };
    if !(bx > 0.0 && by > 0.0) {
        return Err(bad(
            dir,
            "the positions in the file names do not change across the grid, so its spacing is unknown",
        ));
    }
    // How far the cameras lie from the fitted regular grid (x stepping
    // with the column and y with the row, each in its own direction).
    let along = |col: bool| {
        let pts: Vec<(f64, f64)> = views
            .iter()
            .map(|(k, v)| if col { (k.1 as f64, v.2) } else { (k.0 as f64, v.1) })
            .collect();
        slope(&pts).signum()
    };
    let (dx, dy) = (along(true) * bx, along(false) * by);
    let n = views.len() as f64;
    let (x0, y0) = views.iter().fold((0.0, 0.0), |(a, b), (k, v)| {
        (a + (v.2 - dx * k.1 as f64) / n, b + (v.1 - dy * k.0 as f64) / n)
    });
    let off = views
        .iter()
        .map(|(k, v)| {
            let ex = v.2 - (x0 + dx * k.1 as f64);
            let ey = v.1 - (y0 + dy * k.0 as f64);
            (ex / bx).abs().max((ey / by).abs())
        })
        .fold(0.0f64, f64::max);
    if off > 0.1 {
        warnings.push(format!(
            "the cameras lie up to {:.0} % of a step off a regular grid; the light field places them on it",
            off * 100.0
        ));
    }
    let size = read_view(&files[0])?.size;
    if !(opts.fov_deg.is_finite() && opts.fov_deg > 0.0 && opts.fov_deg < 179.0) {
        return Err(SlabError::Param {
            name: "fov",
            message: format!("{} must be between 0 and 179 degrees", opts.fov_deg),
        });
    }
    let f_px = size.x as f32 / (2.0 * (0.5 * opts.fov_deg.to_radians()).tan());
    let extent = ((cols - 1) as f64 * bx).max((rows - 1) as f64 * by) as f32;
    let focus = opts.plane_distance.unwrap_or(DEFAULT_PLANE_DISTANCE * extent);
    if !(focus.is_finite() && focus > 0.0) {
        return Err(SlabError::Param {
            name: "plane-distance",
            message: format!("{focus} must be finite and > 0"),
        });
    }
    let rig = Rig {
        eye: Vec3::ZERO,
        right: Vec3::X,
        up: Vec3::Y,
        forward: -Vec3::Z,
        f_px,
        focus,
        baseline: Vec2::new(bx as f32, by as f32),
        cams: UVec2::new(cols, rows),
        size,
    };
    let mut parameters = BTreeMap::new();
    parameters.insert("grid".into(), format!("{cols}x{rows}"));
    parameters.insert("spacing_x".into(), format!("{bx}"));
    parameters.insert("spacing_y".into(), format!("{by}"));
    parameters.insert("fov_deg".into(), format!("{}", opts.fov_deg));
    parameters.insert("plane_distance".into(), format!("{focus}"));
    Ok((files, rig, parameters))
}

/// The file of HCI view `k`: `input_CamNNN.png`, else `.exr`.
fn hci_view(dir: &Path, k: u32) -> Result<PathBuf, SlabError> {
    let png = dir.join(format!("input_Cam{k:03}.png"));
    let exr = dir.join(format!("input_Cam{k:03}.exr"));
    if png.exists() {
        Ok(png)
    } else if exr.exists() {
        Ok(exr)
    } else {
        Err(bad(&png, "view missing (nor is there an .exr of it)"))
    }
}

/// Where the HCI depth comes from, with its files.
enum DepthFiles {
    /// One map per view; `true` for disparity, else depth.
    Views(Vec<PathBuf>, bool),
    /// The centre view's map.
    Centre(PathBuf, bool),
}

fn hci_depth_files(dir: &Path, views: u32) -> Result<Option<DepthFiles>, SlabError> {
    for (stem, disparity) in [("gt_depth_lowres", false), ("gt_disp_lowres", true)] {
        let per_view: Vec<PathBuf> = (0..views).map(|k| dir.join(format!("{stem}_Cam{k:03}.pfm"))).collect();
        let present = per_view.iter().filter(|p| p.exists()).count();
        if present == per_view.len() {
            return Ok(Some(DepthFiles::Views(per_view, disparity)));
        }
        if present > 0 {
            let missing = per_view.iter().find(|p| !p.exists()).expect("some are missing");
            return Err(bad(
                missing,
                format!("missing, while {present} other views have their {stem} map (give one per view, or none)"),
            ));
        }
    }
    for (name, disparity) in [("gt_depth_lowres.pfm", false), ("gt_disp_lowres.pfm", true)] {
        let p = dir.join(name);
        if p.exists() {
            return Ok(Some(DepthFiles::Centre(p, disparity)));
        }
    }
    Ok(None)
}

/// Axial depth per pixel of the centre view carried to every view of the
/// grid by its disparity: a point at (x, y) of the centre view with
/// disparity d is at (x − d·(j − c_x), y − d·(i − c_y)) in view (row i,
/// column j), written to the four pixels around that position; where
/// several land on one pixel the nearest wins, and pixels that none reaches
/// (seen by this view only) take the farther of the nearest known pixels
/// on either side along the direction the points moved.
fn warp_centre_depth(rig: &Rig, centre: UVec2, disparity: &[f32]) -> Vec<Vec<f32>> {
    let (w, h) = (rig.size.x as usize, rig.size.y as usize);
    let ratio = rig.baseline.y / rig.baseline.x;
    (0..rig.cams.x * rig.cams.y)
        .into_par_iter()
        .map(|k| {
            let (i, j) = ((k / rig.cams.x) as f32, (k % rig.cams.x) as f32);
            let (dj, di) = (j - centre.x as f32, i - centre.y as f32);
            let mut best = vec![f32::NEG_INFINITY; w * h];
            for y in 0..h {
                for x in 0..w {
                    let d = disparity[y * w + x];
                    if !d.is_finite() {
                        continue;
                    }
                    // The four pixels around where the point lands, so that
                    // a surface stretched by the change of view keeps no
                    // cracks.
                    let (tx, ty) = (x as f32 - d * dj, y as f32 - d * ratio * di);
                    let (x0, y0) = (tx.floor(), ty.floor());
                    for (px, py) in [(x0, y0), (x0 + 1.0, y0), (x0, y0 + 1.0), (x0 + 1.0, y0 + 1.0)] {
                        if px < 0.0 || py < 0.0 || px >= w as f32 || py >= h as f32 {
                            continue;
                        }
                        let at = py as usize * w + px as usize;
                        best[at] = best[at].max(d);
                    }
                }
            }
            // Holes are what this view sees behind a nearer surface of the
            // centre view: along the direction the points moved (the
            // epipolar line), the nearest known pixels on either side are
            // the occluder and what it hid; the hole takes the farther.
            let step = Vec2::new(dj, ratio * di);
            let step = if step.length() > 0.0 { step.normalize() } else { Vec2::X };
            let known = best.clone();
            let find = |x: usize, y: usize, dir: Vec2| -> Option<f32> {
                let mut p = Vec2::new(x as f32, y as f32);
                for _ in 0..w.max(h) {
                    p += dir;
                    let (qx, qy) = (p.x.round(), p.y.round());
                    if qx < 0.0 || qy < 0.0 || qx >= w as f32 || qy >= h as f32 {
                        return None;
                    }
                    let d = known[qy as usize * w + qx as usize];
                    if d.is_finite() {
                        return Some(d);
                    }
                }
                None
            };
            for y in 0..h {
                for x in 0..w {
                    if known[y * w + x].is_finite() {
                        continue;
                    }
                    best[y * w + x] = match (find(x, y, step), find(x, y, -step)) {
                        (Some(a), Some(b)) => a.min(b),
                        (Some(a), None) | (None, Some(a)) => a,
                        (None, None) => f32::NEG_INFINITY,
                    };
                }
            }
            best.into_iter().map(|d| rig.depth_of_disparity(d)).collect()
        })
        .collect()
}

/// Reads the view grid in `dir` as a light field of one plane slab.
///
/// HCI layout: `parameters.cfg` (every key of [`HCI_REQUIRED`]; the rest
/// are kept in the record), `input_CamNNN.png` or `.exr` for N =
/// 0..num_cams_x·num_cams_y row by row from the top left, and optionally
/// depth (metres along the optical axis) or disparity (pixels per view
/// step) maps as PFM — `gt_depth_lowres_CamNNN.pfm` or
/// `gt_disp_lowres_CamNNN.pfm` for every view, else `gt_depth_lowres.pfm`
/// or `gt_disp_lowres.pfm` for the centre view, carried to the others by
/// its disparity.
///
/// Stanford layout: `out_RR_CC_Y_X.png` for every row RR and column CC of
/// the grid; the spacing comes from the positions Y, X in the names; the
/// views' field of view and the distance of their common plane are
/// [`ImportOptions::fov_deg`] and [`ImportOptions::plane_distance`]; depth
/// only from [`ImportOptions::focus`].
///
/// Every error names the file at fault: a missing view, a view of another
/// size, an unreadable image, a configuration without a key it needs, a
/// PFM with a wrong header or size, a file name that does not parse.
///
/// ```no_run
/// use lf_core::{render_field, Camera, Filter, NoProgress, ViewOptions};
/// use lf_slab::import::{import_views, ImportOptions};
///
/// let imported = import_views(std::path::Path::new("boxes"), &ImportOptions::default(), &NoProgress).unwrap();
/// let field = imported.field;
/// // The grid centre's camera, as the import recorded it.
/// let centre = field.import.as_ref().unwrap().camera.resolve().unwrap();
/// let opts = ViewOptions { filter: Filter::DepthCorrected, ..ViewOptions::default() };
/// let view = render_field(&field, &Camera::new(&centre), &opts);
/// # let _ = view;
/// ```
pub fn import_views(dir: &Path, opts: &ImportOptions, progress: &dyn Progress) -> Result<Imported, SlabError> {
    if !dir.is_dir() {
        return Err(bad(dir, "not a directory of views"));
    }
    let layout = match opts.layout {
        Some(l) => l,
        None => Layout::detect(dir).ok_or_else(|| {
            bad(
                dir,
                "holds neither parameters.cfg (HCI layout) nor out_RR_CC_Y_X.png views (Stanford layout)",
            )
        })?,
    };
    if let Some(f) = opts.focus {
        if !f.is_finite() {
            return Err(SlabError::Param {
                name: "focus",
                message: format!("{f} must be finite"),
            });
        }
    }
    let mut warnings = Vec::new();
    let (files, rig, parameters, depth_files, unit) = match layout {
        Layout::Hci => {
            let cfg_path = dir.join(HCI_CONFIG);
            let text = lf_core::fsio::read_input_text(&cfg_path, MAX_CONFIG_BYTES, "HCI parameters")?;
            let cfg = HciConfig::parse(&text, &cfg_path)?;
            let rig = hci_rig(&cfg, &cfg_path)?;
            let count = rig.cams.x * rig.cams.y;
            let files = (0..count).map(|k| hci_view(dir, k)).collect::<Result<Vec<_>, _>>()?;
            let depth = if opts.depth { hci_depth_files(dir, count)? } else { None };
            (files, rig, cfg.values.clone(), depth, "m")
        }
        Layout::Stanford => {
            let (files, rig, parameters) = stanford_grid(dir, opts, &mut warnings)?;
            (files, rig, parameters, None, "gantry")
        }
    };
    let g = rig.geometry().ok_or_else(|| {
        bad(
            dir,
            "the rig's parameters give no valid planes (check the focal length, baseline and focus distance)",
        )
    })?;
    // The light field, and beside it while it is assembled the decoded
    // views (12 bytes a pixel) and their axial depth (4).
    lf_core::check_memory(
        g.sample_count() as u64 * (crate::BYTES_PER_SAMPLE + 16),
        "importing these views",
    )?;
    let (cols, rows) = (rig.cams.x, rig.cams.y);
    let (w, h) = (rig.size.x, rig.size.y);
    // One file per view, row-major from the top-left camera.
    progress.start("views", files.len() as u64);
    let views: Vec<Vec<[f32; 3]>> = files
        .par_iter()
        .map(|file| {
            let v = read_view(file)?;
            if v.size != rig.size {
                return Err(bad(
                    file,
                    format!("the view is {}×{}, the grid's views are {w}×{h}", v.size.x, v.size.y),
                ));
            }
            progress.advance(1);
            Ok(v.rgb)
        })
        .collect::<Result<_, SlabError>>()?;
    progress.finish();
    // Axial depth per view, and where it came from.
    let read_map = |p: &Path| -> Result<Vec<f32>, SlabError> {
        let (size, v) = read_pfm(p)?;
        if size != rig.size {
            return Err(bad(
                p,
                format!("the map is {}×{}, the views are {w}×{h}", size.x, size.y),
            ));
        }
        Ok(v)
    };
    let to_depth = |v: Vec<f32>, disparity: bool| -> Vec<f32> {
        if disparity {
            v.into_iter().map(|d| rig.depth_of_disparity(d)).collect()
        } else {
            v.into_iter()
                .map(|z| if z.is_finite() && z > 0.0 { z } else { f32::INFINITY })
                .collect()
        }
    };
    let (axial, depth_source): (Option<Vec<Vec<f32>>>, String) = match depth_files {
        Some(DepthFiles::Views(files, disparity)) => (
            Some(
                files
                    .iter()
                    .map(|p| Ok(to_depth(read_map(p)?, disparity)))
                    .collect::<Result<_, SlabError>>()?,
            ),
            "views".into(),
        ),
        Some(DepthFiles::Centre(file, disparity)) => {
            if cols % 2 == 0 || rows % 2 == 0 {
                return Err(bad(
                    &file,
                    format!("a centre-view map needs a grid with a centre view; this one is {cols}×{rows}"),
                ));
            }
            let raw = read_map(&file)?;
            let disp: Vec<f32> = if disparity {
                raw
            } else {
                raw.into_iter()
                    .map(|z| {
                        if z.is_finite() && z > 0.0 {
                            rig.baseline.x * rig.f_px * (1.0 / z - 1.0 / rig.focus)
                        } else {
                            f32::NAN
                        }
                    })
                    .collect()
            };
            (
                Some(warp_centre_depth(&rig, UVec2::new(cols / 2, rows / 2), &disp)),
                "centre".into(),
            )
        }
        None => match opts.focus {
            Some(d) => {
                let z = rig.depth_of_disparity(d);
                if !z.is_finite() {
                    return Err(SlabError::Param {
                        name: "focus",
                        message: format!("disparity {d} lies at or beyond infinity for this rig"),
                    });
                }
                let count = (cols * rows) as usize;
                (Some(vec![vec![z; (w * h) as usize]; count]), format!("focus:{d}"))
            }
            None => (None, "none".into()),
        },
    };
    if opts.focus.is_some() && depth_source != format!("focus:{}", opts.focus.unwrap_or(0.0)) {
        warnings.push(format!(
            "--focus is not used: the depth comes from the layout's maps ({depth_source})"
        ));
    }
    let count = g.sample_count();
    let mut rgb = vec![[0.0f32; 3]; count];
    let mut depth = vec![0.0f32; if axial.is_some() { count } else { 0 }];
    let (mut near, mut far) = (f32::INFINITY, 0.0f32);
    for (k, view) in views.iter().enumerate() {
        let (i, j) = (k as u32 / cols, k as u32 % cols);
        let (s, t) = (j, rows - 1 - i);
        for y in 0..h {
            for x in 0..w {
                let p = (y * w + x) as usize;
                let (u, v) = (x, h - 1 - y);
                let idx = g.index(s, t, u, v);
                rgb[idx] = view[p].map(to_half_precision);
                if let Some(a) = &axial {
                    let z = a[k][p];
                    // Axial depth → distance along the line from the st
                    // point: the line's length to the uv plane is F at
                    // axial depth F.
                    let line = g.line(s as f32, t as f32, u as f32, v as f32);
                    let len = (g.uv_point(u as f32, v as f32) - line.origin).length();
                    depth[idx] = if z.is_finite() {
                        z * len / rig.focus
                    } else {
                        f32::INFINITY
                    };
                    if z.is_finite() {
                        near = near.min(z);
                        far = far.max(z);
                    }
                }
            }
        }
    }
    if !near.is_finite() {
        (near, far) = (rig.focus, rig.focus);
    }
    let bounds = rig.bounds(&g, near, far);
    let record = ImportRecord {
        layout: layout.name().into(),
        source: dir.display().to_string(),
        depth: depth_source,
        unit: unit.into(),
        parameters,
        camera: rig.camera(),
    };
    let field = LightField {
        params: SlabParams {
            st: cols.max(rows),
            uv: w.max(h),
            spp: 1,
            seed: 0,
            trace: lf_trace::TraceParams {
                max_depth: 0,
                rr_depth: 0,
            },
            slabs: Vec::new(),
            own_surface: false,
            denoise: Denoise::NONE,
        },
        bounds,
        slabs: vec![LightSlab {
            geometry: g,
            rgb,
            depth,
            surface: Vec::new(),
            proxied: None,
        }],
        proxy: None,
        import: Some(record),
    };
    Ok(Imported { field, warnings })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stanford_names_parse_and_bad_ones_do_not() {
        assert_eq!(
            parse_stanford_name("out_03_16_-381.909271_1103.376221.png"),
            Some((3, 16, -381.909271, 1103.376221))
        );
        assert_eq!(parse_stanford_name("out_00_01_2.5_-7_.png"), Some((0, 1, 2.5, -7.0)));
        for bad in [
            "out_00_01_2.5.png",
            "out_a_01_2_3.png",
            "out_00_01_x_3.png",
            "out_00_01_2_3.jpg",
            "out_-1_01_2_3.png",
        ] {
            assert_eq!(parse_stanford_name(bad), None, "{bad}");
        }
    }

    #[test]
    fn config_lines_and_keys_are_named_in_errors() {
        let p = Path::new("parameters.cfg");
        let cfg = HciConfig::parse("[intrinsics]\nfocal_length_mm = 50\n# note\nfstop = x\n", p).unwrap();
        assert_eq!(cfg.number("intrinsics.focal_length_mm", p).unwrap(), 50.0);
        let e = cfg.number("intrinsics.fstop", p).unwrap_err().to_string();
        assert!(e.contains("line 4") && e.contains("fstop"), "{e}");
        let e = cfg.number("extrinsics.baseline_mm", p).unwrap_err().to_string();
        assert!(e.contains("extrinsics.baseline_mm") && e.contains("missing"), "{e}");
        let e = HciConfig::parse("[a]\nthis is not a key\n", p).unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        let e = HciConfig::parse("key = 1\n", p).unwrap_err().to_string();
        assert!(e.contains("before any [section]"), "{e}");
    }

    #[test]
    fn disparity_becomes_depth_by_the_benchmark_formula() {
        // The benchmark's own numbers: 512², focal length 100 mm on a 35 mm
        // sensor, baseline 50 mm, focus 3.5 m. By its formula disp =
        // (β·F/Z − β)/(F·sensor), β = baseline·focal·max_res (mm), depth
        // 2 m has disparity (2.56e6·3500/2000 − 2.56e6)/(3500·35) =
        // 15.6735 px; depth 7 m has −10.449 px.
        let rig = Rig {
            eye: Vec3::ZERO,
            right: Vec3::X,
            up: Vec3::Y,
            forward: -Vec3::Z,
            f_px: 100.0 * 512.0 / 35.0,
            focus: 3.5,
            baseline: Vec2::splat(0.05),
            cams: UVec2::splat(9),
            size: UVec2::splat(512),
        };
        assert!((rig.depth_of_disparity(15.6735) - 2.0).abs() < 1e-4);
        assert!((rig.depth_of_disparity(-10.449) - 7.0).abs() < 2e-3);
        assert!((rig.depth_of_disparity(0.0) - 3.5).abs() < 1e-6);
        // Beyond infinity (d ≤ −b·f/F = −20.9 px) there is no depth.
        assert_eq!(rig.depth_of_disparity(-21.0), f32::INFINITY);
    }

    #[test]
    fn pfm_headers_and_sizes_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.pfm");
        let mut good = b"Pf\n2 1\n-1.0\n".to_vec();
        good.extend(1.5f32.to_le_bytes());
        good.extend(2.5f32.to_le_bytes());
        std::fs::write(&p, &good).unwrap();
        assert_eq!(read_pfm(&p).unwrap(), (UVec2::new(2, 1), vec![1.5, 2.5]));
        // Big-endian (positive scale), and rows from the bottom.
        let mut be = b"Pf\n1 2\n1\n".to_vec();
        be.extend(1.0f32.to_be_bytes());
        be.extend(2.0f32.to_be_bytes());
        std::fs::write(&p, &be).unwrap();
        assert_eq!(read_pfm(&p).unwrap().1, vec![2.0, 1.0]);
        for (bytes, want) in [
            (b"PF\n2 1\n-1\n".to_vec(), "expected `Pf`"),
            (b"Pf\n2 x\n-1\n".to_vec(), "height"),
            (good[..good.len() - 1].to_vec(), "needs 8"),
        ] {
            std::fs::write(&p, &bytes).unwrap();
            let e = read_pfm(&p).unwrap_err().to_string();
            assert!(e.contains(want) && e.contains("d.pfm"), "wanted {want}: {e}");
        }
    }
}
