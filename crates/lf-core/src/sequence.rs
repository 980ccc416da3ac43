//! Image sequences from a radiance field: camera-path walkthroughs (numbered
//! PNG frames plus an animated GIF preview) and focal stacks.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::time::Instant;

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbImage, RgbaImage};
use serde::{Deserialize, Serialize};

use crate::fsio::Output;
use crate::{
    render_field, Camera, CameraPath, CoreError, Film, ImageFormat, Progress, RadianceField, ResolvedCamera,
    ViewOptions,
};

/// Largest side of the animated GIF preview, pixels.
pub const PREVIEW_SIDE: u32 = 256;
/// Largest number of images in one focal stack.
pub const MAX_STACK: usize = 1000;

/// File name of frame `n` of a walkthrough.
pub fn frame_file(n: usize) -> String {
    format!("frame-{n:05}.png")
}

/// File name of the animated preview of a walkthrough.
pub const PREVIEW_FILE: &str = "preview.gif";
/// File name of a focal stack's index.
pub const STACK_INDEX: &str = "stack.json";

/// What rendering a sequence took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SequenceStats {
    /// Images written.
    pub frames: usize,
    /// Seconds spent synthesising views (excluding encoding and writing).
    pub render_seconds: f64,
    /// Seconds in all.
    pub total_seconds: f64,
}

impl SequenceStats {
    /// Views synthesised per second.
    pub fn render_fps(&self) -> f64 {
        self.frames as f64 / self.render_seconds.max(1e-9)
    }
    /// Frames completed per second, encoding and writing included.
    pub fn overall_fps(&self) -> f64 {
        self.frames as f64 / self.total_seconds.max(1e-9)
    }
}

fn write_err(path: &Path, e: impl std::fmt::Display) -> CoreError {
    CoreError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn srgb_image(film: &Film, exposure: f32) -> RgbImage {
    RgbImage::from_raw(film.width, film.height, film.to_srgb8(exposure)).expect("film size matches")
}

fn preview(img: &RgbImage) -> RgbaImage {
    let (w, h) = img.dimensions();
    let scale = (PREVIEW_SIDE as f32 / w.max(h) as f32).min(1.0);
    let (pw, ph) = (
        ((w as f32 * scale).round() as u32).max(1),
        ((h as f32 * scale).round() as u32).max(1),
    );
    let small = if (pw, ph) == (w, h) {
        img.clone()
    } else {
        image::imageops::resize(img, pw, ph, image::imageops::FilterType::Triangle)
    };
    image::DynamicImage::ImageRgb8(small).to_rgba8()
}

/// Renders every frame of `path` from `field` into the directory `out`:
/// `frame-00000.png`, `frame-00001.png`, … (8-bit sRGB after `exposure`)
/// and `preview.gif`, an endlessly looping animation at the path's frame
/// rate, at most [`PREVIEW_SIDE`] pixels on a side. The directory is written
/// atomically (beside `out`, renamed into place when complete; an existing
/// `out` is replaced only then). `progress` advances once per frame.
pub fn render_path<F: RadianceField + ?Sized>(
    field: &F,
    path: &CameraPath,
    opts: &ViewOptions,
    exposure: f32,
    out: &Output,
    progress: &dyn Progress,
) -> Result<SequenceStats, CoreError> {
    crate::check_exposure(exposure)?;
    let start = Instant::now();
    let mut render_seconds = 0.0;
    let frames = path.frame_count();
    crate::fsio::write_dir_atomic(out, |dir| {
        let gif_path = dir.join(PREVIEW_FILE);
        let file = File::create(&gif_path).map_err(|e| write_err(&gif_path, e))?;
        let mut gif = GifEncoder::new_with_speed(BufWriter::new(file), 10);
        gif.set_repeat(Repeat::Infinite).map_err(|e| write_err(&gif_path, e))?;
        let delay = Delay::from_numer_denom_ms(1000, path.fps.round().max(1.0) as u32);
        progress.start("frames", frames as u64);
        for (n, (_, camera)) in path.frames().enumerate() {
            let t = Instant::now();
            let film = render_field(field, &Camera::new(&camera), opts);
            render_seconds += t.elapsed().as_secs_f64();
            film.write(&Output::new(&dir.join(frame_file(n)), crate::fsio::IMAGE)?, exposure)?;
            gif.encode_frame(Frame::from_parts(preview(&srgb_image(&film, exposure)), 0, 0, delay))
                .map_err(|e| write_err(&gif_path, e))?;
            progress.advance(1);
        }
        drop(gif);
        progress.finish();
        Ok(())
    })?;
    Ok(SequenceStats {
        frames,
        render_seconds,
        total_seconds: start.elapsed().as_secs_f64(),
    })
}

/// One image of a focal stack, as listed in `stack.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StackEntry {
    /// Image file name inside the stack directory.
    pub file: String,
    /// Distance of the plane in focus (scene units, along the view direction).
    pub focus_distance: f32,
}

/// `count` focus distances evenly spaced from `near` to `far` inclusive (one
/// distance, `near`, for a count of 1).
pub fn focus_sweep(near: f32, far: f32, count: usize) -> Vec<f32> {
    if count <= 1 {
        return vec![near];
    }
    (0..count)
        .map(|i| near + (far - near) * i as f32 / (count - 1) as f32)
        .collect()
}

/// Where and how a focal stack is written.
#[derive(Debug, Clone)]
pub struct StackOutput<'a> {
    /// The directory to create (of kind [`crate::fsio::FOCAL_STACK`]).
    pub dir: &'a Output,
    /// Image format of every image.
    pub format: ImageFormat,
    /// Exposure multiplier for PNG images.
    pub exposure: f32,
}

/// Renders a focal stack: `camera` with each distance of `focus` in turn
/// (the camera's aperture must be > 0), into the directory `out.dir` as
/// `focus-000.<ext>`, … in the image format `out.format`, plus `stack.json`
/// listing each file with its focus distance. Written atomically, like
/// [`render_path`].
pub fn render_focal_stack<F: RadianceField + ?Sized>(
    field: &F,
    camera: &ResolvedCamera,
    focus: &[f32],
    opts: &ViewOptions,
    out: &StackOutput,
    progress: &dyn Progress,
) -> Result<SequenceStats, CoreError> {
    let invalid = |message: String| CoreError::CameraInvalid {
        field: "focus_distance",
        message,
    };
    if camera.aperture <= 0.0 {
        return Err(CoreError::CameraInvalid {
            field: "aperture",
            message: "a focal stack needs a lens: give an aperture (lens radius) > 0".into(),
        });
    }
    if focus.is_empty() || focus.len() > MAX_STACK {
        return Err(invalid(format!(
            "a focal stack has 1..={MAX_STACK} images, not {}",
            focus.len()
        )));
    }
    if let Some(f) = focus.iter().find(|f| !(f.is_finite() && **f > 0.0)) {
        return Err(invalid(format!("{f} must be finite and > 0")));
    }
    let ext = match out.format {
        ImageFormat::Png => "png",
        ImageFormat::Exr => "exr",
    };
    let start = Instant::now();
    let mut render_seconds = 0.0;
    crate::fsio::write_dir_atomic(out.dir, |dir| {
        progress.start("focus", focus.len() as u64);
        let mut entries = Vec::new();
        for (n, &f) in focus.iter().enumerate() {
            let cam = ResolvedCamera {
                focus_distance: f,
                ..*camera
            };
            let t = Instant::now();
            let film = render_field(field, &Camera::new(&cam), opts);
            render_seconds += t.elapsed().as_secs_f64();
            let file = format!("focus-{n:03}.{ext}");
            film.write(&Output::new(&dir.join(&file), crate::fsio::IMAGE)?, out.exposure)?;
            entries.push(StackEntry {
                file,
                focus_distance: f,
            });
            progress.advance(1);
        }
        let index = dir.join(STACK_INDEX);
        let json = serde_json::to_string_pretty(&entries).expect("plain data serialises");
        crate::fsio::write_atomic(&Output::new(&index, crate::fsio::PART)?, |w| {
            std::io::Write::write_all(w, json.as_bytes()).map_err(|e| e.to_string())
        })?;
        progress.finish();
        Ok(())
    })?;
    Ok(SequenceStats {
        frames: focus.len(),
        render_seconds,
        total_seconds: start.elapsed().as_secs_f64(),
    })
}
