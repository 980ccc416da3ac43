//! Looking Glass quilts: the views of a light-field display as one image
//! of `cols × rows` tiles. View 0 is the leftmost view and the bottom-left
//! tile; tiles run left to right, then bottom to top, so the top-right
//! tile is the rightmost view. The views are off-axis cameras on a
//! horizontal line across the view cone, all converging on the focal
//! plane: each is the base camera moved along its right axis, its frustum
//! sheared back (a principal-point shift) so that the focal plane's
//! rectangle stays the same in every view. A quilt's file name says its
//! layout, `name_qs{cols}x{rows}a{aspect}.png`.

use std::path::{Path, PathBuf};

use glam::Vec2;

use crate::{Film, ResolvedCamera, Rgb};

/// A quilt's layout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuiltLayout {
    /// Tiles across.
    pub cols: u32,
    /// Tiles down.
    pub rows: u32,
    /// Width over height of one view as the display shows it.
    pub aspect: f32,
    /// The quilt image's width, pixels.
    pub width: u32,
    /// The quilt image's height, pixels.
    pub height: u32,
    /// The angle the line of cameras spans, seen from the centre of the
    /// focal plane, degrees.
    pub view_cone_deg: f32,
}

/// Most views in one quilt.
pub const MAX_QUILT_VIEWS: u32 = 256;

/// The layouts of the common displays (their makers' documented quilt
/// settings), by name.
pub const QUILT_PRESETS: &[(&str, QuiltLayout)] = &[
    ("go", QuiltLayout::new(11, 6, 0.5625, 4092, 4092)),
    ("portrait", QuiltLayout::new(8, 6, 0.75, 3360, 3360)),
    ("16-landscape", QuiltLayout::new(7, 7, 16.0 / 9.0, 5999, 5999)),
    ("32-landscape", QuiltLayout::new(7, 7, 16.0 / 9.0, 8190, 8190)),
    ("65", QuiltLayout::new(8, 9, 16.0 / 9.0, 8192, 8192)),
];

impl QuiltLayout {
    /// A layout with the usual 40° view cone.
    pub const fn new(cols: u32, rows: u32, aspect: f32, width: u32, height: u32) -> QuiltLayout {
        QuiltLayout {
            cols,
            rows,
            aspect,
            width,
            height,
            view_cone_deg: 40.0,
        }
    }

    /// The preset called `name` ([`QUILT_PRESETS`]).
    pub fn preset(name: &str) -> Result<QuiltLayout, String> {
        QUILT_PRESETS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, l)| *l)
            .ok_or_else(|| {
                let names: Vec<&str> = QUILT_PRESETS.iter().map(|(n, _)| *n).collect();
                format!("`{name}` is not a quilt preset (known: {})", names.join(", "))
            })
    }

    /// Checks every field; the message names the one at fault.
    pub fn validate(&self) -> Result<(), String> {
        if self.cols == 0 || self.rows == 0 || self.cols * self.rows > MAX_QUILT_VIEWS {
            return Err(format!(
                "{}×{} tiles: cols and rows must be ≥ 1 with at most {MAX_QUILT_VIEWS} views",
                self.cols, self.rows
            ));
        }
        if !(self.aspect.is_finite() && (0.05..=20.0).contains(&self.aspect)) {
            return Err(format!("aspect {} is outside [0.05, 20]", self.aspect));
        }
        if self.width < self.cols || self.height < self.rows || self.width.max(self.height) > crate::MAX_IMAGE_SIDE {
            return Err(format!(
                "quilt size {}x{} must give every tile a pixel and stay within {} a side",
                self.width,
                self.height,
                crate::MAX_IMAGE_SIDE
            ));
        }
        if !(self.view_cone_deg.is_finite() && self.view_cone_deg > 0.0 && self.view_cone_deg < 170.0) {
            return Err(format!("view cone {}° is outside (0, 170)", self.view_cone_deg));
        }
        Ok(())
    }

    /// Number of views, `cols × rows`.
    pub fn views(&self) -> u32 {
        self.cols * self.rows
    }

    /// A tile's size in the quilt, pixels.
    pub fn tile_size(&self) -> (u32, u32) {
        (self.width / self.cols, self.height / self.rows)
    }

    /// The size each view is rendered at: the tile's height, and the width
    /// its aspect asks (the tile then resamples it, as the display stretches
    /// it back).
    pub fn view_size(&self) -> (u32, u32) {
        let (_, h) = self.tile_size();
        (
            ((h as f32 * self.aspect).round() as u32).clamp(1, crate::MAX_IMAGE_SIDE),
            h,
        )
    }

    /// The quilt's naming convention: `aspect` as the shortest decimal of
    /// at most four places.
    pub fn suffix(&self) -> String {
        let a = format!("{:.4}", self.aspect);
        let a = a.trim_end_matches('0').trim_end_matches('.');
        format!("_qs{}x{}a{a}", self.cols, self.rows)
    }

    /// `path` with the layout's suffix before its extension, unless its
    /// name already carries a `_qs…` suffix.
    pub fn file_name(&self, path: &Path) -> PathBuf {
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        if stem.contains("_qs") {
            return path.to_path_buf();
        }
        let ext = path
            .extension()
            .map(|e| format!(".{}", e.to_string_lossy()))
            .unwrap_or_default();
        path.with_file_name(format!("{stem}{}{ext}", self.suffix()))
    }

    /// The view cameras, view 0 (leftmost) first: `base` moved along its
    /// right axis over the view cone at its focus distance, each sheared
    /// back onto the base camera's focal-plane rectangle, at
    /// [`QuiltLayout::view_size`]. A lens on the base camera is kept.
    pub fn cameras(&self, base: &ResolvedCamera) -> Vec<ResolvedCamera> {
        let forward = (base.target - base.eye).normalize();
        let right = forward.cross(base.up).normalize();
        let d = base.focus_distance;
        let half_span = d * (0.5 * self.view_cone_deg.to_radians()).tan();
        let (w, h) = self.view_size();
        let half_width = d * (0.5 * base.vfov_deg.to_radians()).tan() * (w as f32 / h as f32);
        let n = self.views();
        (0..n)
            .map(|i| {
                let t = if n == 1 { 0.0 } else { i as f32 / (n - 1) as f32 - 0.5 };
                let offset = 2.0 * t * half_span;
                ResolvedCamera {
                    eye: base.eye + right * offset,
                    target: base.target + right * offset,
                    width: w,
                    height: h,
                    shift: base.shift + Vec2::new(-offset / half_width, 0.0),
                    ..*base
                }
            })
            .collect()
    }

    /// The quilt of `views` (in view order, each [`QuiltLayout::view_size`]):
    /// each resampled into its tile (a tent filter as wide as the
    /// reduction, in linear radiance), view 0 at the bottom left. Pixels
    /// the tiles leave (where the size does not divide) are black.
    pub fn assemble(&self, views: &[Film]) -> Film {
        assert_eq!(views.len() as u32, self.views(), "one film per view");
        let mut quilt = Film::new(self.width, self.height);
        for (i, v) in views.iter().enumerate() {
            self.place(&mut quilt, i as u32, v);
        }
        quilt
    }

    /// Resamples view `index`'s film into its tile of `quilt` (a film of
    /// the quilt's size), so that a quilt can be filled view by view
    /// without holding every view.
    pub fn place(&self, quilt: &mut Film, index: u32, view: &Film) {
        assert!(index < self.views() && quilt.width == self.width && quilt.height == self.height);
        let (tw, th) = self.tile_size();
        let (col, row) = (index % self.cols, index / self.cols);
        let (x0, y0) = (col * tw, self.height - (row + 1) * th);
        let tile = resample(view, tw, th);
        for y in 0..th {
            let src = &tile[(y * tw) as usize..((y + 1) * tw) as usize];
            let at = ((y0 + y) * self.width + x0) as usize;
            quilt.rgb[at..at + tw as usize].copy_from_slice(src);
        }
    }
}

/// `film` resampled to `w × h` by a separable tent filter whose radius is
/// the larger of one source pixel and the reduction factor (so that a
/// reduction averages, and an enlargement interpolates).
fn resample(film: &Film, w: u32, h: u32) -> Vec<Rgb> {
    let axis = |src: u32, dst: u32| -> Vec<Vec<(usize, f32)>> {
        let scale = src as f32 / dst as f32;
        let radius = scale.max(1.0);
        (0..dst)
            .map(|o| {
                let centre = (o as f32 + 0.5) * scale;
                let lo = ((centre - radius).floor().max(0.0)) as u32;
                let hi = ((centre + radius).ceil() as u32).min(src);
                let mut taps: Vec<(usize, f32)> = (lo..hi)
                    .map(|s| (s as usize, (1.0 - ((s as f32 + 0.5) - centre).abs() / radius).max(0.0)))
                    .filter(|&(_, wt)| wt > 0.0)
                    .collect();
                if taps.is_empty() {
                    taps.push((((centre as u32).min(src - 1)) as usize, 1.0));
                }
                let sum: f32 = taps.iter().map(|t| t.1).sum();
                taps.iter_mut().for_each(|t| t.1 /= sum);
                taps
            })
            .collect()
    };
    let (xs, ys) = (axis(film.width, w), axis(film.height, h));
    let mut rows = vec![Rgb::ZERO; (w * film.height) as usize];
    for y in 0..film.height as usize {
        for (x, taps) in xs.iter().enumerate() {
            rows[y * w as usize + x] = taps
                .iter()
                .map(|&(s, wt)| film.rgb[y * film.width as usize + s] * wt)
                .sum();
        }
    }
    let mut out = vec![Rgb::ZERO; (w * h) as usize];
    for (y, taps) in ys.iter().enumerate() {
        for x in 0..w as usize {
            out[y * w as usize + x] = taps.iter().map(|&(s, wt)| rows[s * w as usize + x] * wt).sum();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Camera, CameraSpec};

    fn base() -> ResolvedCamera {
        CameraSpec::from_json(r#"{"eye":[0,0,4],"target":[0,0,0],"vfov_deg":30,"width":64,"height":64}"#)
            .unwrap()
            .resolve()
            .unwrap()
    }

    #[test]
    fn views_converge_on_the_focal_plane_and_run_left_to_right() {
        let q = QuiltLayout::preset("portrait").unwrap();
        let cams = q.cameras(&base());
        assert_eq!(cams.len(), 48);
        // Leftmost first, moving along +x (the base camera's right).
        assert!(cams.windows(2).all(|w| w[1].eye.x > w[0].eye.x));
        assert!((cams[0].eye.x + cams[47].eye.x).abs() < 1e-5);
        // The span subtends the view cone from the focal centre.
        let half = (cams[47].eye.x / 4.0).atan().to_degrees();
        assert!((2.0 * half - 40.0).abs() < 1e-3, "{half}");
        // Every view sees the focal plane's centre at the image centre and
        // its corner at the same pixel: the frusta are sheared, not turned.
        let (w, h) = q.view_size();
        assert_eq!((w, h), (420, 560));
        for c in &cams {
            let cam = Camera::new(c);
            assert_eq!(cam.forward, -glam::Vec3::Z);
            let p = cam.project(glam::Vec3::ZERO).unwrap();
            assert!((p - Vec2::new(w as f32 / 2.0, h as f32 / 2.0)).length() < 1e-2, "{p}");
            let corner = Camera::new(&cams[0]).eye + Camera::new(&cams[0]).pinhole_direction(0.0, 0.0) * 4.0;
            let q0 = cam.project(corner).unwrap();
            assert!(q0.length() < 2e-2, "{q0}");
        }
    }

    #[test]
    fn tiles_go_left_to_right_then_bottom_to_top() {
        let q = QuiltLayout::new(3, 2, 1.0, 6, 4);
        // View i is a flat film of value i.
        let views: Vec<Film> = (0..6)
            .map(|i| {
                let mut f = Film::new(2, 2);
                f.rgb.iter_mut().for_each(|p| *p = Rgb::splat(i as f32));
                f
            })
            .collect();
        let quilt = q.assemble(&views);
        let at = |x: u32, y: u32| quilt.rgb[(y * 6 + x) as usize].x;
        // Bottom row (y = 2, 3): views 0, 1, 2; top row: 3, 4, 5.
        assert_eq!([at(0, 3), at(2, 3), at(4, 3)], [0.0, 1.0, 2.0]);
        assert_eq!([at(0, 0), at(2, 0), at(5, 1)], [3.0, 4.0, 5.0]);
    }

    #[test]
    fn names_and_bad_layouts() {
        let q = QuiltLayout::preset("portrait").unwrap();
        assert_eq!(
            q.file_name(Path::new("out/view.png")),
            PathBuf::from("out/view_qs8x6a0.75.png")
        );
        assert_eq!(
            q.file_name(Path::new("a_qs8x6a0.75.png")),
            PathBuf::from("a_qs8x6a0.75.png")
        );
        assert_eq!(QuiltLayout::new(7, 7, 16.0 / 9.0, 99, 99).suffix(), "_qs7x7a1.7778");
        assert_eq!(QuiltLayout::new(2, 1, 1.0, 99, 99).suffix(), "_qs2x1a1");
        assert!(QuiltLayout::preset("huge").unwrap_err().contains("portrait"));
        assert!(QuiltLayout::new(0, 6, 0.75, 100, 100).validate().is_err());
        assert!(QuiltLayout::new(8, 6, f32::NAN, 100, 100).validate().is_err());
        assert!(QuiltLayout::new(8, 6, 0.75, 4, 100).validate().is_err());
        for (_, p) in QUILT_PRESETS {
            p.validate().unwrap();
        }
    }

    #[test]
    fn resampling_keeps_a_constant_and_averages_on_reduction() {
        let mut f = Film::new(8, 4);
        for (k, p) in f.rgb.iter_mut().enumerate() {
            *p = Rgb::splat(if k % 2 == 0 { 1.0 } else { 3.0 });
        }
        // Away from the border (where the filter is cut), a pair of
        // alternating pixels averages to their mean.
        let r = resample(&f, 4, 2);
        for y in 0..2 {
            for x in 1..3 {
                assert!((r[y * 4 + x].x - 2.0).abs() < 1e-5, "{r:?}");
            }
        }
        let mut g = Film::new(3, 3);
        g.rgb.iter_mut().for_each(|p| *p = Rgb::splat(0.25));
        assert!(resample(&g, 7, 5).iter().all(|c| (c.x - 0.25).abs() < 1e-6));
    }
}
