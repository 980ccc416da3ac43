//! Sub-aperture view grids in the layout of the HCI 4D Light Field
//! Benchmark (Honauer et al. 2016): `input_CamNNN` images of an odd N × N
//! rig, `parameters.cfg`, and the centre view's depth and disparity as PFM.
//! docs/FORMAT.md gives the conventions followed, with their sources.
//!
//! The rig: camera (row i, column j), numbered i·N + j, sits at the centre
//! camera's eye moved (j − c)·b to its right and (i − c)·b down, c =
//! (N − 1)/2, b the baseline; every camera looks the same way (parallel
//! optical axes) with its frustum shifted so that the plane at the centre
//! camera's focus distance F is common to all (zero disparity). A point at
//! depth Z (along the optical axis) then has disparity
//! d = b·f·(1/Z − 1/F) pixels per view step, f the focal length in pixels
//! of the image's larger side.

use std::path::Path;

use glam::Vec2;

use crate::fsio::{Output, OutputKind};
use crate::{Camera, CoreError, Film, RadianceField, ResolvedCamera, ViewOptions};

/// The rig's description file.
pub const VIEWS_CONFIG: &str = "parameters.cfg";
/// The centre view's depth along the optical axis (PFM).
pub const VIEWS_DEPTH: &str = "gt_depth_lowres.pfm";
/// The centre view's disparity in pixels per view step (PFM).
pub const VIEWS_DISPARITY: &str = "gt_disp_lowres.pfm";
/// Largest grid side.
pub const MAX_GRID: u32 = 33;

fn view_file(name: &str) -> bool {
    name.strip_prefix("input_Cam")
        .and_then(|r| r.split_once('.'))
        .is_some_and(|(d, ext)| d.len() == 3 && d.bytes().all(|b| b.is_ascii_digit()) && (ext == "png" || ext == "exr"))
}

/// A view-grid directory ([`export_views`]): recognised by holding only
/// the files it writes.
pub const VIEWS: OutputKind = OutputKind {
    what: "view-grid directory (input_CamNNN images, parameters.cfg, depth and disparity PFM)",
    dir: true,
    recognise: |d| {
        crate::fsio::dir_holds_only(d, |n| {
            n == VIEWS_CONFIG || n == VIEWS_DEPTH || n == VIEWS_DISPARITY || view_file(n)
        })
    },
};

/// An N × N rig around a centre camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewGrid {
    /// Cameras per side (odd).
    pub n: u32,
    /// Distance between neighbouring cameras, scene units.
    pub baseline: f32,
    /// Metres per scene unit (for `parameters.cfg`, which is in mm and m).
    pub unit_m: f32,
}

impl ViewGrid {
    /// Checks the grid; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.n == 0 || self.n % 2 == 0 || self.n > MAX_GRID {
            return Err(format!(
                "grid {}: the benchmark's grids are odd, 1 to {MAX_GRID} cameras a side",
                self.n
            ));
        }
        if !(self.baseline.is_finite() && self.baseline > 0.0) {
            return Err(format!("baseline {} must be finite and > 0", self.baseline));
        }
        if !(self.unit_m.is_finite() && self.unit_m > 0.0) {
            return Err(format!("unit {} m must be finite and > 0", self.unit_m));
        }
        Ok(())
    }

    /// The cameras, numbered row by row from the top left (camera i·N + j
    /// at row i, column j).
    pub fn cameras(&self, centre: &ResolvedCamera) -> Vec<ResolvedCamera> {
        let c = (self.n - 1) as f32 / 2.0;
        (0..self.n * self.n)
            .map(|k| {
                let (i, j) = ((k / self.n) as f32, (k % self.n) as f32);
                self.camera_at(centre, j - c, i - c)
            })
            .collect()
    }

    /// The rig's camera `right` baselines to the centre camera's right and
    /// `down` baselines down (any real numbers: between the grid's cameras
    /// too): moved, not turned, its frustum shifted to keep the plane at
    /// the focus distance.
    pub fn camera_at(&self, centre: &ResolvedCamera, right: f32, down: f32) -> ResolvedCamera {
        let cam = Camera::new(centre);
        let (f, h) = (centre.focus_distance, cam.tan_half_fov);
        let a = centre.width as f32 / centre.height as f32;
        let (right, down) = (right * self.baseline, down * self.baseline);
        let offset = cam.right * right - cam.up * down;
        ResolvedCamera {
            eye: centre.eye + offset,
            target: centre.target + offset,
            shift: centre.shift + Vec2::new(-right / (f * h * a), down / (f * h)),
            ..*centre
        }
    }

    /// Focal length in pixels of the image's larger side, f = max(W, H) /
    /// (2·tan(that side's half angle)).
    pub fn focal_px(centre: &ResolvedCamera) -> f32 {
        let h = (0.5 * centre.vfov_deg.to_radians()).tan();
        let a = centre.width as f32 / centre.height as f32;
        let half_tan = if centre.width >= centre.height { h * a } else { h };
        centre.width.max(centre.height) as f32 / (2.0 * half_tan)
    }

    /// Disparity (pixels per view step) of depth `z` (along the optical
    /// axis, scene units): b·f·(1/z − 1/F).
    pub fn disparity(&self, centre: &ResolvedCamera, z: f32) -> f32 {
        self.baseline * Self::focal_px(centre) * (1.0 / z - 1.0 / centre.focus_distance)
    }

    /// Depth of disparity `d`: 1/(d/(b·f) + 1/F).
    pub fn depth(&self, centre: &ResolvedCamera, d: f32) -> f32 {
        1.0 / (d / (self.baseline * Self::focal_px(centre)) + 1.0 / centre.focus_distance)
    }

    /// `parameters.cfg` of the rig: the three sections and every key the
    /// benchmark's files have (sensor 36 mm on the larger side, a pinhole
    /// written as f/100; positions and rotations in the scene's own axes).
    pub fn config(&self, centre: &ResolvedCamera, meta: &ViewsMeta, disp: (f32, f32)) -> String {
        let sensor_mm = 36.0f64;
        let f_px = Self::focal_px(centre) as f64;
        let max_res = centre.width.max(centre.height) as f64;
        let focal_mm = f_px * sensor_mm / max_res;
        let u = self.unit_m as f64;
        let cam = Camera::new(centre);
        // Blender's camera looks down its −z, +y up: rotation columns
        // (right, up, −forward), as XYZ Euler angles.
        let (r, up, back) = (cam.right.as_dvec3(), cam.up.as_dvec3(), -cam.forward.as_dvec3());
        // (+ 0.0 turns −0 into 0.)
        let ry = (-r.z).clamp(-1.0, 1.0).asin() as f32 + 0.0;
        let rx = up.z.atan2(back.z) as f32 + 0.0;
        let rz = r.y.atan2(r.x) as f32 + 0.0;
        let offset = (self.baseline as f64 * f_px / centre.focus_distance as f64) as f32;
        let focal_mm = focal_mm as f32;
        let (lo, hi) = (
            (10.0 * disp.0 as f64).floor() / 10.0 - 0.1,
            (10.0 * disp.1 as f64).ceil() / 10.0 + 0.1,
        );
        let e = centre.eye.as_dvec3() * u;
        format!(
            "[intrinsics]\nfocal_length_mm = {focal_mm}\nimage_resolution_x_px = {}\nimage_resolution_y_px = {}\nsensor_size_mm = {sensor_mm}\nfstop = 100\n\n\
             [extrinsics]\nnum_cams_x = {n}\nnum_cams_y = {n}\nbaseline_mm = {}\nfocus_distance_m = {}\ncenter_cam_x_m = {}\ncenter_cam_y_m = {}\ncenter_cam_z_m = {}\ncenter_cam_rx_rad = {rx}\ncenter_cam_ry_rad = {ry}\ncenter_cam_rz_rad = {rz}\noffset = {offset}\n\n\
             [meta]\nscene = {}\ncategory = rendered\ndate = {}\nversion = {}\nauthors = \ncontact = \ncycles_seed = 0\ndisp_min = {lo:.1}\ndisp_max = {hi:.1}\nfrustum_disp_min = {lo:.1}\nfrustum_disp_max = {hi:.1}\ndepth_map_scale = 1\n",
            centre.width,
            centre.height,
            // Scene values in f32, printed at their own precision.
            self.baseline * self.unit_m * 1000.0,
            centre.focus_distance * self.unit_m,
            e.x as f32,
            e.y as f32,
            e.z as f32,
            meta.scene,
            meta.date,
            meta.version,
            n = self.n,
        )
    }
}

/// What `parameters.cfg`'s `[meta]` section says.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewsMeta {
    /// The scene's name.
    pub scene: String,
    /// The date, YYYY-MM-DD.
    pub date: String,
    /// The program that wrote it.
    pub version: String,
}

/// Today's date (UTC) as YYYY-MM-DD, from the system clock.
pub fn today() -> String {
    let days = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() / 86_400) as i64;
    // Civil date of a day count (Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

/// A film's depth (the distance along each pixel's central ray) as depth
/// along the camera's optical axis, the benchmark's convention; +∞ where
/// the film has none.
pub fn axial_depth(camera: &Camera, film: &Film) -> Vec<f32> {
    let w = film.width;
    match &film.depth {
        None => vec![f32::INFINITY; film.rgb.len()],
        Some(depth) => depth
            .iter()
            .enumerate()
            .map(|(p, &t)| {
                let d = camera.pinhole_direction((p as u32 % w) as f32 + 0.5, (p as u32 / w) as f32 + 0.5);
                t / d.length()
            })
            .collect(),
    }
}

/// The bytes of a single-channel PFM of `w × h` values given row by row
/// from the top: `Pf`, the size, `-1` (little-endian), then the rows from
/// the bottom, as the benchmark's tools write them.
pub fn pfm_bytes(w: u32, h: u32, values: &[f32]) -> Vec<u8> {
    assert_eq!(values.len(), (w * h) as usize, "one value per pixel");
    let mut out = format!("Pf\n{w} {h}\n-1\n").into_bytes();
    for y in (0..h as usize).rev() {
        for v in &values[y * w as usize..(y + 1) * w as usize] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Where and how [`export_views`] writes.
#[derive(Debug, Clone, Copy)]
pub struct ViewsOutput<'a> {
    /// The directory (a [`VIEWS`] output).
    pub dir: &'a Output,
    /// EXR views (linear RGB + Z) instead of PNG.
    pub exr: bool,
    /// Exposure multiplier of PNG views.
    pub exposure: f32,
    /// What `parameters.cfg`'s `[meta]` says.
    pub meta: &'a ViewsMeta,
}

/// What [`export_views`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewsStats {
    /// Views written.
    pub views: u32,
    /// The centre view's disparity range (finite depths only).
    pub disparity: (f32, f32),
}

/// Renders the rig's views of `field` into the directory `out` in the
/// HCI layout: `input_CamNNN.png` (or `.exr` where `exr`), the centre
/// view's depth along the optical axis (metres) and disparity as PFM (depth ∞ and
/// the disparity of ∞ where the view meets nothing), and
/// `parameters.cfg`; all written atomically as one directory.
///
/// ```no_run
/// # use lf_core::*;
/// # fn demo(field: &(dyn RadianceField + Sync), centre: &ResolvedCamera) -> Result<(), CoreError> {
/// let dir = fsio::Output::prepare(std::path::Path::new("views"), views::VIEWS, &[], false)?;
/// let meta = ViewsMeta { scene: "demo".into(), date: views::today(), version: "demo 1".into() };
/// let grid = ViewGrid { n: 9, baseline: 0.01, unit_m: 1.0 };
/// let out = views::ViewsOutput { dir: &dir, exr: false, exposure: 1.0, meta: &meta };
/// export_views(field, &grid, centre, &ViewOptions::default(), &out, &NoProgress)?;
/// # Ok(()) }
/// ```
pub fn export_views(
    field: &(dyn RadianceField + Sync),
    grid: &ViewGrid,
    centre: &ResolvedCamera,
    opts: &ViewOptions,
    out: &ViewsOutput,
    progress: &dyn crate::Progress,
) -> Result<ViewsStats, CoreError> {
    let (exr, exposure, meta) = (out.exr, out.exposure, out.meta);
    grid.validate()
        .map_err(|message| CoreError::Param { name: "grid", message })?;
    crate::check_exposure(exposure)?;
    let cams = grid.cameras(centre);
    let ext = if exr { "exr" } else { "png" };
    let centre_index = (grid.n * grid.n / 2) as usize;
    let mut stats = ViewsStats {
        views: cams.len() as u32,
        disparity: (0.0, 0.0),
    };
    crate::fsio::write_dir_atomic(out.dir, |dir| {
        progress.start("views", cams.len() as u64);
        for (k, c) in cams.iter().enumerate() {
            let cam = Camera::new(c);
            let film: Film = crate::render_field(field, &cam, opts);
            film.write(
                &Output::new(&dir.join(format!("input_Cam{k:03}.{ext}")), crate::fsio::IMAGE)?,
                exposure,
            )?;
            if k == centre_index {
                let (w, h) = (c.width, c.height);
                let z = axial_depth(&cam, &film);
                let disp: Vec<f32> = z.iter().map(|&z| grid.disparity(c, z)).collect();
                let finite: Vec<f32> = disp
                    .iter()
                    .zip(&z)
                    .filter(|(_, z)| z.is_finite())
                    .map(|(d, _)| *d)
                    .collect();
                stats.disparity = if finite.is_empty() {
                    (0.0, 0.0)
                } else {
                    finite
                        .iter()
                        .fold((f32::MAX, f32::MIN), |(lo, hi), &d| (lo.min(d), hi.max(d)))
                };
                // The benchmark's depth maps are in metres.
                let z_m: Vec<f32> = z.iter().map(|&z| z * grid.unit_m).collect();
                for (name, values) in [(VIEWS_DEPTH, &z_m), (VIEWS_DISPARITY, &disp)] {
                    let bytes = pfm_bytes(w, h, values);
                    crate::fsio::write_atomic(&Output::new(&dir.join(name), crate::fsio::PART)?, |f| {
                        std::io::Write::write_all(f, &bytes).map_err(|e| e.to_string())
                    })?;
                }
            }
            progress.advance(1);
        }
        let cfg = grid.config(centre, meta, stats.disparity);
        crate::fsio::write_atomic(&Output::new(&dir.join(VIEWS_CONFIG), crate::fsio::PART)?, |f| {
            std::io::Write::write_all(f, cfg.as_bytes()).map_err(|e| e.to_string())
        })?;
        progress.finish();
        Ok(())
    })?;
    Ok(stats)
}

/// Whether `path` names a file this layout writes (for tests and tools).
pub fn is_views_file(path: &Path) -> bool {
    path.file_name()
        .and_then(|n| n.to_str())
        .is_some_and(|n| n == VIEWS_CONFIG || n == VIEWS_DEPTH || n == VIEWS_DISPARITY || view_file(n))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::CameraSpec;

    fn centre(json: &str) -> ResolvedCamera {
        CameraSpec::from_json(json).unwrap().resolve().unwrap()
    }

    #[test]
    fn disparity_and_depth_follow_the_benchmark_formula() {
        // A camera as the benchmark's scenes have them: 512², focal length
        // 100 mm on a 35 mm sensor, so f = 100·512/35 px; baseline 50 mm,
        // focus at 3.5 m. In metres as scene units, the benchmark's
        // disp = (β·F/Z − β)/(F·sensor), β = baseline·focal·max_res, all in
        // mm, gives at Z = 2 m: (2.56e6·3500/2000 − 2.56e6)/(3500·35) =
        // 15.6735 px.
        let f_px = 100.0f32 * 512.0 / 35.0;
        let vfov = 2.0 * (256.0 / f_px).atan().to_degrees();
        let c = centre(&format!(
            r#"{{"eye":[0,0,0],"target":[0,0,-1],"vfov_deg":{vfov},"width":512,"height":512,"focus_distance":3.5}}"#
        ));
        assert!((ViewGrid::focal_px(&c) - f_px).abs() < 1e-2);
        let g = ViewGrid {
            n: 9,
            baseline: 0.05,
            unit_m: 1.0,
        };
        assert!(
            (g.disparity(&c, 2.0) - 15.6735).abs() < 1e-3,
            "{}",
            g.disparity(&c, 2.0)
        );
        // Zero disparity on the focal plane, negative beyond it; and back.
        assert!(g.disparity(&c, 3.5).abs() < 1e-5 && g.disparity(&c, 10.0) < 0.0);
        for z in [0.7f32, 2.0, 3.5, 9.0] {
            assert!((g.depth(&c, g.disparity(&c, z)) - z).abs() < 1e-4 * z);
        }
        // The config says what the toolkit's offset formula gives:
        // baseline·f/F = 0.05·1462.857/3.5 = 20.898 px per step.
        let meta = ViewsMeta {
            scene: "s".into(),
            date: "2026-01-01".into(),
            version: "v".into(),
        };
        let cfg = g.config(&c, &meta, (-1.0, 2.0));
        let get = |k: &str| -> f64 {
            let line = cfg.lines().find(|l| l.starts_with(&format!("{k} ="))).unwrap();
            line.split('=').nth(1).unwrap().trim().parse().unwrap()
        };
        assert!((get("offset") - 20.898).abs() < 1e-2);
        assert!((get("focal_length_mm") / get("sensor_size_mm") * 512.0 - f_px as f64).abs() < 1e-2);
        assert_eq!(
            (get("num_cams_x"), get("baseline_mm"), get("focus_distance_m")),
            (9.0, 50.0, 3.5)
        );
        assert_eq!((get("disp_min"), get("disp_max")), (-1.1, 2.1));
        for key in [
            "image_resolution_x_px",
            "image_resolution_y_px",
            "fstop",
            "num_cams_y",
            "center_cam_x_m",
            "center_cam_y_m",
            "center_cam_z_m",
            "center_cam_rx_rad",
            "center_cam_ry_rad",
            "center_cam_rz_rad",
            "cycles_seed",
            "frustum_disp_min",
            "frustum_disp_max",
            "depth_map_scale",
        ] {
            get(key);
        }
        for key in ["scene =", "category =", "date =", "version =", "authors =", "contact ="] {
            assert!(cfg.lines().any(|l| l.starts_with(key)), "{key}");
        }
    }

    #[test]
    fn the_rig_runs_right_and_down_and_converges_on_the_focal_plane() {
        let c = centre(r#"{"eye":[0,0,3],"target":[0,0,0],"vfov_deg":30,"width":64,"height":48}"#);
        let g = ViewGrid {
            n: 3,
            baseline: 0.1,
            unit_m: 1.0,
        };
        let cams = g.cameras(&c);
        assert_eq!(cams[4], c);
        // Cam000 top left, Cam002 top right, Cam006 bottom left.
        assert!(cams[0].eye.x < 0.0 && cams[0].eye.y > 0.0);
        assert!(cams[2].eye.x > 0.0 && cams[6].eye.y < 0.0);
        // A point of the focal plane is at the same pixel in every view; a
        // nearer one moves left as the camera moves right (d > 0).
        for cam in cams.iter().map(Camera::new) {
            let p = cam.project(glam::Vec3::new(0.2, 0.1, 0.0)).unwrap();
            let q = Camera::new(&c).project(glam::Vec3::new(0.2, 0.1, 0.0)).unwrap();
            assert!((p - q).length() < 1e-3, "{p} vs {q}");
        }
        let near = glam::Vec3::new(0.0, 0.0, 1.0);
        let d = g.disparity(&c, 2.0);
        let x5 = Camera::new(&cams[5]).project(near).unwrap();
        let x4 = Camera::new(&cams[4]).project(near).unwrap();
        assert!((x4.x - x5.x - d).abs() < 1e-2, "{} vs {d}", x4.x - x5.x);
        let y7 = Camera::new(&cams[7]).project(near).unwrap();
        assert!((x4.y - y7.y - d).abs() < 1e-2, "{} vs {d}", x4.y - y7.y);
    }

    #[test]
    fn pfm_rows_run_from_the_bottom() {
        let b = pfm_bytes(2, 2, &[1.0, 2.0, 3.0, 4.0]);
        let head = b"Pf\n2 2\n-1\n";
        assert_eq!(&b[..head.len()], head);
        let v: Vec<f32> = b[head.len()..]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(v, [3.0, 4.0, 1.0, 2.0]);
        assert!(grid_errors());
        assert!(is_views_file(Path::new("x/input_Cam040.png")) && !is_views_file(Path::new("input_Cam40.png")));
    }

    fn grid_errors() -> bool {
        let g = |n, b| ViewGrid {
            n,
            baseline: b,
            unit_m: 1.0,
        };
        g(8, 0.1).validate().is_err() && g(9, 0.0).validate().is_err() && g(9, 0.1).validate().is_ok()
    }

    #[test]
    fn today_is_a_civil_date() {
        let t = today();
        assert_eq!(t.len(), 10);
        assert!(t.starts_with("20") && &t[4..5] == "-" && &t[7..8] == "-");
    }
}
