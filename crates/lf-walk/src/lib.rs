//! Real-time walkthroughs of light fields and virtual light fields.
//!
//! A frame of either method costs one lookup per pixel, not a render, so a
//! scene with global illumination can be walked through at interactive
//! rates on the CPU. This crate is the walk viewer that `lf walk` and
//! `vlf walk` open:
//!
//! - [`run_window`] opens a window (X11, through `winit` and `softbuffer`)
//!   and images the field continuously at the window's size, in parallel
//!   over rows, with the [`Controller`] turning keys and mouse into camera
//!   motion and a [`Governor`] lowering the resolution while the view moves;
//! - [`replay`] plays a [`Script`] (a camera path or a camera) frame by
//!   frame, in the window or without one, and can save the last frame;
//! - [`render_frame`] is the renderer both use. At full resolution its
//!   pixels are exactly the PNG that [`lf_core::render_field`] gives for
//!   the same camera at one ray per pixel, so what the viewer shows, its
//!   screenshots and `lf view`/`vlf view --supersample 1` agree bit for
//!   bit.
//!
//! Any [`RadianceField`] can be walked: a [`WalkField`] adds what the viewer
//! needs to know about it (a name, the scene's box, where views are valid).
//!
//! ```
//! use glam::Vec3;
//! use lf_core::{FieldSample, Filter, RadianceField, Ray};
//! use lf_scene::Bounds;
//! use lf_walk::{replay, Script, WalkField, WalkOptions};
//!
//! /// A sky that is brighter towards +y.
//! struct Sky;
//! impl RadianceField for Sky {
//!     fn radiance(&self, ray: &Ray, _: Filter) -> Option<FieldSample> {
//!         Some(FieldSample { radiance: Vec3::splat(0.5 + 0.5 * ray.dir.y), depth: f32::INFINITY })
//!     }
//!     fn supports(&self, f: Filter) -> bool { f != Filter::DepthCorrected }
//! }
//!
//! let field = WalkField {
//!     field: &Sky,
//!     label: "sky",
//!     bounds: Bounds { min: Vec3::splat(-1.0), max: Vec3::splat(1.0) },
//! };
//! let camera = field.default_camera(64, 48);
//! let opts = WalkOptions::new(camera, Filter::Linear);
//! // Ten frames of a still camera, without a window.
//! let stats = replay(&field, &opts, &Script::Still(camera), 10, None, false).unwrap();
//! assert_eq!(stats.frames, 10);
//! let last = stats.last_frame.unwrap();
//! assert_eq!((last.width, last.height), (64, 48));
//! // The default camera looks along -z with +y up: the top row is brighter.
//! let blue = |x: usize, y: usize| last.pixels[y * 64 + x] & 0xff;
//! assert!(blue(32, 0) > blue(32, 47));
//! ```

#![warn(missing_docs)]

mod controls;
mod frame;
mod overlay;
mod window;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::Vec3;
use lf_core::fsio::Output;
use lf_core::{CameraPath, CoreError, Filter, RadianceField, ResolvedCamera, ViewOptions};
use lf_scene::Bounds;

pub use controls::{
    help_for, Command, Controller, Governor, Key, Response, FOV_RANGE, HELP, MAX_REDUCTION, SETTLE_SECONDS,
};
pub use frame::{frame_memory_bytes, pack, render_frame, unpack_rgb8, Frame};
pub use overlay::Canvas;
pub use window::{display_available, run_window};

/// A radiance field with what the viewer needs to know about it.
#[derive(Clone, Copy)]
pub struct WalkField<'a> {
    /// The field.
    pub field: &'a dyn RadianceField,
    /// A short name for the window title (the file's name).
    pub label: &'a str,
    /// The scene's box in scene units: it sets the walking speed and the
    /// default camera.
    pub bounds: Bounds,
}

impl WalkField<'_> {
    /// Whether a camera at `eye` sees valid radiance
    /// ([`RadianceField::represents_viewpoint`]).
    pub fn represents(&self, eye: Vec3) -> bool {
        self.field.represents_viewpoint(eye)
    }

    /// Which of nearest, linear, depth-corrected and exact
    /// ([`Filter::ALL`]) the field offers.
    pub fn supported(&self) -> [bool; 4] {
        Filter::ALL.map(|f| self.field.supports(f))
    }

    /// The diagonal of the scene's box (1 where the box is empty).
    pub fn scene_size(&self) -> f32 {
        let d = (self.bounds.max - self.bounds.min).length();
        if d.is_finite() && d > 0.0 {
            d
        } else {
            1.0
        }
    }

    /// A camera that sees the whole scene: on the +z side of the box,
    /// looking at its centre along −z with +y up, far enough that the
    /// box's bounding sphere fills the default 39.3° field of view (and so
    /// outside the box, where a light field is valid).
    pub fn default_camera(&self, width: u32, height: u32) -> ResolvedCamera {
        let b = &self.bounds;
        let centre = if b.min.cmple(b.max).all() {
            (b.min + b.max) * 0.5
        } else {
            Vec3::ZERO
        };
        let radius = 0.5 * self.scene_size();
        let vfov = 39.3f32;
        let distance = radius / (0.5 * vfov.to_radians()).sin() * 1.05;
        ResolvedCamera {
            eye: centre + Vec3::Z * distance,
            target: centre,
            up: Vec3::Y,
            vfov_deg: vfov,
            width,
            height,
            aperture: 0.0,
            focus_distance: distance,
            shift: glam::Vec2::ZERO,
        }
    }
}

/// How the viewer starts.
#[derive(Debug, Clone)]
pub struct WalkOptions {
    /// The starting camera (R returns to it); its size is the window's.
    pub camera: ResolvedCamera,
    /// The starting reconstruction filter.
    pub filter: Filter,
    /// Exposure multiplier applied before the sRGB encoding, as for PNGs.
    pub exposure: f32,
    /// Lens points per pixel for fields without their own aperture
    /// integration (as `ViewOptions::lens_samples`).
    pub lens_samples: u32,
    /// Where screenshots and camera files go.
    pub out_dir: PathBuf,
    /// Seconds a frame may take while the view moves: the resolution drops
    /// until a frame fits (default 1/40 s, for at least 30 frames/s with
    /// the overlay and the copy to the window).
    pub moving_budget: f64,
    /// The program's name for the window title and messages (`lf walk`).
    pub title: String,
    /// Print nothing on stderr but errors (saved files are still shown in
    /// the window).
    pub quiet: bool,
}

impl WalkOptions {
    /// Options with the defaults: exposure 1, 16 lens points, screenshots
    /// in the current directory, 1/40 s per moving frame.
    pub fn new(camera: ResolvedCamera, filter: Filter) -> WalkOptions {
        WalkOptions {
            camera,
            filter,
            exposure: 1.0,
            lens_samples: ViewOptions::default().lens_samples,
            out_dir: PathBuf::from("."),
            moving_budget: 1.0 / 40.0,
            title: "walk".into(),
            quiet: false,
        }
    }

    /// The view options of a frame with `filter`: those of `lf view`.
    pub fn view_options(&self, filter: Filter) -> ViewOptions {
        ViewOptions {
            filter,
            lens_samples: self.lens_samples,
            ..ViewOptions::default()
        }
    }
}

/// Errors of the viewer.
#[derive(Debug, thiserror::Error)]
pub enum WalkError {
    /// No display to open a window on.
    #[error(
        "no display to open a window on: {reason}. The walk viewer needs an X11 display \
(on Wayland desktops, XWayland provides one). To render without a window, replay a camera path \
headless: --script PATH.json --frames N --screenshot OUT.png --headless (or run under xvfb-run)"
    )]
    NoDisplay {
        /// What failed.
        reason: String,
    },
    /// The window or its pixel surface failed.
    #[error("the window system failed: {0}")]
    Window(String),
    /// A screenshot or camera file could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Save {
        /// The file.
        path: PathBuf,
        /// Why.
        source: CoreError,
    },
    /// A bad script or camera.
    #[error(transparent)]
    Core(#[from] CoreError),
}

/// What a replay plays.
#[derive(Debug, Clone)]
pub enum Script {
    /// A keyframed camera path: frame i is the path at time i/fps, wrapping
    /// around at the end of the path.
    Path(CameraPath),
    /// The same camera every frame (to time a view).
    Still(ResolvedCamera),
}

impl Script {
    /// Reads a camera path file or, where the JSON has no `keyframes`, a
    /// camera file (docs/METHOD.md §5).
    pub fn from_file(path: &Path) -> Result<Script, CoreError> {
        let text = lf_core::fsio::read_input_text(path, lf_core::MAX_CAMERA_FILE, "script")?;
        let is_path = serde_json::from_str::<serde_json::Value>(&text)
            .map(|v| v.get("keyframes").is_some())
            .unwrap_or(true);
        if is_path {
            CameraPath::from_file(path).map(Script::Path)
        } else {
            let spec = lf_core::CameraSpec::from_json(&text).map_err(|message| CoreError::CameraParse {
                path: path.to_path_buf(),
                message,
            })?;
            spec.resolve().map(Script::Still)
        }
    }

    /// The same script at another frame size, checked as a camera file's
    /// size is.
    pub fn with_size(self, width: u32, height: u32) -> Result<Script, CoreError> {
        Ok(match self {
            Script::Path(p) => Script::Path(p.with_size(width, height)?),
            Script::Still(c) => Script::Still(
                lf_core::CameraSpec {
                    width: Some(width),
                    height: Some(height),
                    ..c.to_spec()
                }
                .resolve()?,
            ),
        })
    }

    /// The number of distinct frames (those of the path; 1 for a camera).
    pub fn len(&self) -> usize {
        match self {
            Script::Path(p) => p.frame_count(),
            Script::Still(_) => 1,
        }
    }

    /// Whether the script has no frames (never: a path has two keyframes).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The camera of replayed frame `i` (wrapping around).
    pub fn camera(&self, i: usize) -> Result<ResolvedCamera, CoreError> {
        match self {
            Script::Path(p) => p.camera_at(p.frame_time(i % p.frame_count().max(1))),
            Script::Still(c) => Ok(*c),
        }
    }

    /// The first replayed frame's camera whose eye lies where `field` holds
    /// no valid view, with its frame number, among the first `frames`.
    pub fn first_invalid(
        &self,
        field: &WalkField,
        frames: usize,
    ) -> Result<Option<(usize, ResolvedCamera)>, CoreError> {
        for i in 0..frames.min(self.len()) {
            let c = self.camera(i)?;
            if !field.represents(c.eye) {
                return Ok(Some((i, c)));
            }
        }
        Ok(None)
    }
}

/// Timings of a replay.
#[derive(Debug, Clone, Default)]
pub struct ReplayStats {
    /// Frames shown.
    pub frames: usize,
    /// Frame size.
    pub width: u32,
    /// Frame size.
    pub height: u32,
    /// Whether a window showed them.
    pub windowed: bool,
    /// Seconds to render each frame.
    pub render_seconds: Vec<f64>,
    /// Seconds to draw the overlay and present each frame (0 without a
    /// window).
    pub present_seconds: Vec<f64>,
    /// Wall-clock seconds from the first frame to the last.
    pub total_seconds: f64,
    /// The last frame (the one a screenshot saves).
    pub last_frame: Option<Frame>,
}

/// The median of a list (0 for none).
pub fn median(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

impl ReplayStats {
    /// Median seconds per frame, rendering and presenting.
    pub fn median_frame_seconds(&self) -> f64 {
        let per: Vec<f64> = self
            .render_seconds
            .iter()
            .zip(self.present_seconds.iter().chain(std::iter::repeat(&0.0)))
            .map(|(r, p)| r + p)
            .collect();
        median(&per)
    }

    /// Frames per second at the median frame time.
    pub fn fps(&self) -> f64 {
        let t = self.median_frame_seconds();
        if t > 0.0 {
            1.0 / t
        } else {
            0.0
        }
    }
}

/// Plays `frames` frames of `script` (wrapping around a path), each at full
/// resolution, and saves the last one as a PNG to `screenshot` if given.
/// With `window`, the frames are shown in a window as they are rendered
/// ([`run_window`]'s renderer and surface, without input); without, nothing
/// but the renderer runs. Either way the screenshot is the frame's pixels,
/// which at full resolution are `lf view`'s PNG of the same camera.
pub fn replay(
    field: &WalkField,
    opts: &WalkOptions,
    script: &Script,
    frames: usize,
    screenshot: Option<&Output>,
    window: bool,
) -> Result<ReplayStats, WalkError> {
    if window {
        return window::replay_in_window(field, opts, script, frames, screenshot);
    }
    let view = opts.view_options(opts.filter);
    let mut stats = ReplayStats::default();
    let start = Instant::now();
    let mut frame = Frame::default();
    for i in 0..frames {
        let camera = script.camera(i)?;
        render_frame(field.field, &camera, &view, opts.exposure, 1, &mut frame);
        stats.render_seconds.push(frame.seconds);
        stats.present_seconds.push(0.0);
        (stats.width, stats.height) = (camera.width, camera.height);
    }
    stats.frames = frames;
    stats.total_seconds = start.elapsed().as_secs_f64();
    if let Some(path) = screenshot {
        save_frame(&frame, path)?;
    }
    stats.last_frame = (frames > 0).then_some(frame);
    Ok(stats)
}

/// Writes a frame as PNG, atomically, to a destination checked by
/// [`lf_core::fsio::Output`] (an image may replace only an image).
pub fn save_frame(frame: &Frame, out: &Output) -> Result<(), WalkError> {
    frame.write_png(out).map_err(|source| WalkError::Save {
        path: out.path().to_path_buf(),
        source,
    })
}

/// Writes a camera file (docs/METHOD.md §5), atomically.
pub fn save_camera(camera: &ResolvedCamera, path: &Path) -> Result<(), WalkError> {
    let text = serde_json::to_string_pretty(&camera.to_spec()).expect("a camera serialises") + "\n";
    Output::new(path, lf_core::fsio::CAMERA_FILE)
        .and_then(|out| lf_core::fsio::write_atomic(&out, |w| w.write_all(text.as_bytes()).map_err(|e| e.to_string())))
        .map_err(|source| WalkError::Save {
            path: path.to_path_buf(),
            source,
        })
}

/// The first `dir/PREFIX-NNN.EXT` (NNN from 001) for which none of the
/// given extensions exists yet.
pub fn next_free_name(dir: &Path, prefix: &str, exts: &[&str]) -> PathBuf {
    (1..)
        .map(|n| dir.join(format!("{prefix}-{n:03}")))
        .find(|stem| exts.iter().all(|e| !stem.with_extension(e).exists()))
        .expect("a free name exists")
}

#[cfg(test)]
mod tests {
    use super::*;
    use lf_core::{FieldSample, Ray};

    struct Grey;
    impl RadianceField for Grey {
        fn radiance(&self, _: &Ray, _: Filter) -> Option<FieldSample> {
            Some(FieldSample {
                radiance: Vec3::splat(0.25),
                depth: 2.0,
            })
        }
        fn supports(&self, f: Filter) -> bool {
            f == Filter::Nearest
        }
        fn represents_viewpoint(&self, eye: Vec3) -> bool {
            !BOX.contains(eye)
        }
    }

    struct GreyAnywhere;
    impl RadianceField for GreyAnywhere {
        fn radiance(&self, r: &Ray, f: Filter) -> Option<FieldSample> {
            Grey.radiance(r, f)
        }
        fn supports(&self, f: Filter) -> bool {
            Grey.supports(f)
        }
    }

    const BOX: Bounds = Bounds {
        min: Vec3::new(-1.0, 0.0, -1.0),
        max: Vec3::new(1.0, 2.0, 1.0),
    };

    fn field() -> WalkField<'static> {
        WalkField {
            field: &Grey,
            label: "grey",
            bounds: BOX,
        }
    }

    #[test]
    fn the_default_camera_sees_the_whole_box_from_outside() {
        let f = field();
        let c = f.default_camera(320, 240);
        assert!(f.represents(c.eye));
        assert!(!f.represents(Vec3::new(0.0, 1.0, 0.0)));
        assert_eq!(c.target, Vec3::new(0.0, 1.0, 0.0));
        // Every box corner lies within the vertical field of view.
        let half = (c.vfov_deg * 0.5).to_radians();
        for i in 0..8 {
            let p = Vec3::new(
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { 0.0 } else { 2.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            );
            let d = (p - c.eye).normalize();
            assert!(d.angle_between(-Vec3::Z) < half, "corner {p}");
        }
        c.to_spec().resolve().unwrap();
        assert_eq!(f.supported(), [true, false, false, false]);
        let anywhere = WalkField {
            field: &GreyAnywhere,
            ..f
        };
        assert!(anywhere.represents(Vec3::new(0.0, 1.0, 0.0)));
    }

    #[test]
    fn a_headless_replay_saves_its_last_frame() {
        let dir = tempfile::tempdir().unwrap();
        let f = field();
        let c = f.default_camera(16, 8);
        let out = dir.path().join("shot.png");
        let stats = replay(
            &f,
            &WalkOptions::new(c, Filter::Nearest),
            &Script::Still(c),
            3,
            Some(&Output::new(&out, lf_core::fsio::IMAGE).unwrap()),
            false,
        )
        .unwrap();
        assert_eq!(
            (stats.frames, stats.width, stats.height, stats.windowed),
            (3, 16, 8, false)
        );
        assert_eq!(stats.render_seconds.len(), 3);
        let img = image::open(&out).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (16, 8));
        let want = lf_core::srgb8(0.25, 1.0);
        assert!(img.pixels().all(|p| p.0 == [want; 3]));
    }

    #[test]
    fn names_count_up_past_existing_files_and_cameras_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let a = next_free_name(dir.path(), "walk", &["png", "camera.json"]);
        assert_eq!(a, dir.path().join("walk-001"));
        std::fs::write(a.with_extension("camera.json"), "{}").unwrap();
        let b = next_free_name(dir.path(), "walk", &["png", "camera.json"]);
        assert_eq!(b, dir.path().join("walk-002"));
        let c = field().default_camera(33, 17);
        let p = dir.path().join("cam.json");
        save_camera(&c, &p).unwrap();
        let back = lf_core::CameraSpec::from_file(&p).unwrap().resolve().unwrap();
        assert_eq!(back, c);
        assert!(matches!(Script::from_file(&p).unwrap(), Script::Still(s) if s == c));
    }

    #[test]
    fn medians_and_fps() {
        assert_eq!(median(&[]), 0.0);
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        let s = ReplayStats {
            render_seconds: vec![0.01, 0.03, 0.02],
            present_seconds: vec![0.0, 0.0, 0.0],
            ..Default::default()
        };
        assert!((s.fps() - 50.0).abs() < 1e-9);
    }
}
