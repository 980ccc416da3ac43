//! Camera paths: keyframed walkthroughs, interpolated smoothly into frames.

use std::path::Path;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::{CameraSpec, CoreError, ResolvedCamera};

/// Largest accepted frame rate.
pub const MAX_FPS: f32 = 1000.0;
/// Largest accepted number of frames in one path.
pub const MAX_FRAMES: usize = 100_000;

/// One keyframe as written in a camera path file: the camera fields of the
/// camera file (docs/METHOD.md §5) plus `time` in seconds. `time`, `eye` and
/// `target` are required; the others take the camera file's defaults.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyframeSpec {
    /// Time of the keyframe, seconds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time: Option<f32>,
    /// Eye position.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eye: Option<[f32; 3]>,
    /// Point looked at.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target: Option<[f32; 3]>,
    /// Up vector.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub up: Option<[f32; 3]>,
    /// Vertical field of view, degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vfov_deg: Option<f32>,
    /// Lens radius (0: pinhole).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub aperture: Option<f32>,
    /// Distance of the plane in focus.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub focus_distance: Option<f32>,
    /// Principal-point shift, in image half-sizes (as in a camera file).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shift: Option<[f32; 2]>,
}

/// A camera path file: `{"fps": 24, "width": 512, "height": 512,
/// "keyframes": [{"time": 0, "eye": [..], "target": [..]}, ...]}`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraPathSpec {
    /// Frames per second of the rendered sequence (default 24).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fps: Option<f32>,
    /// Frame width in pixels (default 512).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub width: Option<u32>,
    /// Frame height in pixels (default 512).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub height: Option<u32>,
    /// At least two keyframes, in increasing time.
    pub keyframes: Vec<KeyframeSpec>,
}

/// A validated keyframe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keyframe {
    /// Time, seconds.
    pub time: f32,
    /// The camera at that time.
    pub camera: ResolvedCamera,
}

/// A validated camera path. Between keyframes, `eye` and `target` follow a
/// cubic Hermite spline in time whose tangents are the central differences
/// of the neighbouring keyframes (Catmull–Rom for uneven spacing; one-sided
/// at the ends), so the motion is C¹ and passes through every keyframe;
/// `up`, `vfov_deg`, `aperture`, `focus_distance` and `shift` are
/// interpolated linearly, so they never overshoot.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraPath {
    /// Frames per second.
    pub fps: f32,
    /// Keyframes, times strictly increasing; all share one image size.
    pub keyframes: Vec<Keyframe>,
}

fn hermite(p0: Vec3, m0: Vec3, p1: Vec3, m1: Vec3, h: f32, x: f32) -> Vec3 {
    let (x2, x3) = (x * x, x * x * x);
    let h10 = x3 - 2.0 * x2 + x;
    let h01 = -2.0 * x3 + 3.0 * x2;
    let h11 = x3 - x2;
    // p0·h00 + p1·h01 with h00 = 1 − h01, written so that a segment whose
    // ends and tangents agree returns p0 exactly.
    p0 + h01 * (p1 - p0) + h * (h10 * m0 + h11 * m1)
}

impl CameraPathSpec {
    /// Checks the path and fills in defaults. Messages name the keyframe
    /// (by position, from 0) and the field at fault.
    pub fn resolve(&self) -> Result<CameraPath, String> {
        let fps = self.fps.unwrap_or(24.0);
        if !(fps.is_finite() && fps > 0.0 && fps <= MAX_FPS) {
            return Err(format!(
                "field `fps`: {fps} is outside the accepted range (0, {MAX_FPS}]"
            ));
        }
        if self.keyframes.len() < 2 {
            return Err(format!(
                "a camera path needs at least two keyframes, found {}",
                self.keyframes.len()
            ));
        }
        let mut keyframes: Vec<Keyframe> = Vec::with_capacity(self.keyframes.len());
        for (n, k) in self.keyframes.iter().enumerate() {
            let time = k.time.ok_or_else(|| format!("keyframe {n}: field `time` is missing"))?;
            if !time.is_finite() {
                return Err(format!("keyframe {n}: field `time` must be finite"));
            }
            if let Some(prev) = keyframes.last() {
                if time <= prev.time {
                    return Err(format!(
                        "keyframe {n}: time {time} is not after keyframe {}'s time {} (times must increase)",
                        n - 1,
                        prev.time
                    ));
                }
            }
            for (field, v) in [("eye", k.eye), ("target", k.target)] {
                if v.is_none() {
                    return Err(format!("keyframe {n}: field `{field}` is missing"));
                }
            }
            let camera = CameraSpec {
                eye: k.eye,
                target: k.target,
                up: k.up,
                vfov_deg: k.vfov_deg,
                width: self.width,
                height: self.height,
                aperture: k.aperture,
                focus_distance: k.focus_distance,
                shift: k.shift,
            }
            .resolve()
            .map_err(|e| match e {
                CoreError::CameraInvalid { field, message } => format!("keyframe {n}: field `{field}`: {message}"),
                e => format!("keyframe {n}: {e}"),
            })?;
            keyframes.push(Keyframe { time, camera });
        }
        let path = CameraPath { fps, keyframes };
        let frames = path.duration() as f64 * fps as f64 + 1.0;
        if frames > MAX_FRAMES as f64 {
            return Err(format!(
                "{:.0} frames ({} s at {fps} frames/s) is more than the {MAX_FRAMES} accepted",
                frames,
                path.duration()
            ));
        }
        // Every interpolated camera must itself be valid.
        for f in 0..path.frame_count() {
            let t = path.frame_time(f);
            path.camera_at(t)
                .map_err(|e| format!("frame {f} (t = {t:.3} s) between keyframes: {e}"))?;
        }
        Ok(path)
    }
}

impl CameraPath {
    /// Reads and validates a camera path file; errors name the file, the
    /// keyframe and the field.
    pub fn from_file(path: &Path) -> Result<CameraPath, CoreError> {
        let err = |message: String| CoreError::CameraPath {
            path: path.to_path_buf(),
            message,
        };
        let text = crate::fsio::read_input_text(path, crate::camera::MAX_CAMERA_FILE, "camera path")?;
        Self::from_json(&text).map_err(err)
    }

    /// Parses and validates camera path JSON.
    pub fn from_json(text: &str) -> Result<CameraPath, String> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let spec: CameraPathSpec = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            if path == "." || path.is_empty() {
                e.into_inner().to_string()
            } else {
                format!("field `{path}`: {}", e.into_inner())
            }
        })?;
        spec.resolve()
    }

    /// The same path rendered at another image size, checked as a camera
    /// file's size is (the error names `width` or `height`).
    pub fn with_size(mut self, width: u32, height: u32) -> Result<CameraPath, CoreError> {
        CameraSpec {
            width: Some(width),
            height: Some(height),
            ..self.keyframes[0].camera.to_spec()
        }
        .resolve()?;
        for k in &mut self.keyframes {
            k.camera.width = width;
            k.camera.height = height;
        }
        Ok(self)
    }

    /// Time from the first keyframe to the last, seconds.
    pub fn duration(&self) -> f32 {
        self.keyframes[self.keyframes.len() - 1].time - self.keyframes[0].time
    }

    /// Number of frames: one at the first keyframe and one every 1/fps
    /// seconds up to the last keyframe.
    pub fn frame_count(&self) -> usize {
        (self.duration() as f64 * self.fps as f64 + 1e-6).floor() as usize + 1
    }

    /// Time of frame `n`.
    pub fn frame_time(&self, n: usize) -> f32 {
        (self.keyframes[0].time as f64 + n as f64 / self.fps as f64) as f32
    }

    /// The camera at time `t` (clamped to the path's time span).
    pub fn camera_at(&self, t: f32) -> Result<ResolvedCamera, CoreError> {
        let k = &self.keyframes;
        let last = k.len() - 1;
        let t = t.clamp(k[0].time, k[last].time);
        let seg = k.partition_point(|f| f.time <= t).clamp(1, last) - 1;
        let (a, b) = (&k[seg], &k[seg + 1]);
        if t == a.time {
            return Ok(a.camera);
        }
        if t == b.time {
            return Ok(b.camera);
        }
        let h = b.time - a.time;
        let x = (t - a.time) / h;
        let tangent = |i: usize, f: fn(&ResolvedCamera) -> Vec3| {
            let (lo, hi) = (i.saturating_sub(1), (i + 1).min(last));
            (f(&k[hi].camera) - f(&k[lo].camera)) / (k[hi].time - k[lo].time)
        };
        let spline = |f: fn(&ResolvedCamera) -> Vec3| {
            hermite(f(&a.camera), tangent(seg, f), f(&b.camera), tangent(seg + 1, f), h, x)
        };
        let lerp = |p: f32, q: f32| p + (q - p) * x;
        let up = a.camera.up.lerp(b.camera.up, x);
        CameraSpec {
            eye: Some(spline(|c| c.eye).to_array()),
            target: Some(spline(|c| c.target).to_array()),
            up: Some(up.to_array()),
            vfov_deg: Some(lerp(a.camera.vfov_deg, b.camera.vfov_deg)),
            width: Some(a.camera.width),
            height: Some(a.camera.height),
            aperture: Some(lerp(a.camera.aperture, b.camera.aperture)),
            focus_distance: Some(lerp(a.camera.focus_distance, b.camera.focus_distance)),
            shift: Some(a.camera.shift.lerp(b.camera.shift, x).to_array()),
        }
        .resolve()
    }

    /// Every frame's time and camera, in order.
    pub fn frames(&self) -> impl Iterator<Item = (f32, ResolvedCamera)> + '_ {
        (0..self.frame_count()).map(|n| {
            let t = self.frame_time(n);
            (
                t,
                self.camera_at(t)
                    .expect("every frame was checked when the path was resolved"),
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = r#"{"fps": 10, "width": 8, "height": 6, "keyframes": [
        {"time": 0, "eye": [0, 0, 4], "target": [0, 0, 0]},
        {"time": 1, "eye": [2, 0, 4], "target": [0, 1, 0], "vfov_deg": 20},
        {"time": 3, "eye": [4, 1, 3], "target": [0, 0, 0], "aperture": 0.1}]}"#;

    #[test]
    fn passes_through_every_keyframe_and_moves_smoothly() {
        let p = CameraPath::from_json(TWO).unwrap();
        assert_eq!(p.frame_count(), 31);
        for k in &p.keyframes {
            assert_eq!(p.camera_at(k.time).unwrap(), k.camera);
        }
        // Frame 10 is at t = 1: exactly keyframe 1.
        let frames: Vec<_> = p.frames().collect();
        assert_eq!(frames[10].1.eye, Vec3::new(2.0, 0.0, 4.0));
        assert_eq!(frames[10].1.vfov_deg, 20.0);
        // C¹: the velocity just before and after keyframe 1 agrees.
        let e = |t: f32| p.camera_at(t).unwrap().eye;
        let dt = 1e-3;
        let (before, after) = ((e(1.0) - e(1.0 - dt)) / dt, (e(1.0 + dt) - e(1.0)) / dt);
        assert!(
            (before - after).length() < 0.02 * before.length(),
            "{before} vs {after}"
        );
        // Linear fields do not overshoot.
        for (_, c) in &frames {
            assert!(c.vfov_deg >= 20.0 && c.vfov_deg <= 39.3 + 1e-4);
            assert!(c.aperture >= 0.0 && c.aperture <= 0.1);
            assert_eq!((c.width, c.height), (8, 6));
        }
    }

    #[test]
    fn identical_keyframes_give_identical_frames() {
        let p = CameraPath::from_json(
            r#"{"keyframes": [{"time": 0, "eye": [1, 2, 3], "target": [0, 0, 0]},
                              {"time": 2, "eye": [1, 2, 3], "target": [0, 0, 0]}]}"#,
        )
        .unwrap();
        let frames: Vec<_> = p.frames().map(|f| f.1).collect();
        assert_eq!(frames.len(), 49);
        assert!(frames.iter().all(|c| *c == frames[0]));
    }

    #[test]
    fn bad_paths_name_the_keyframe_and_field() {
        let cases = [
            (
                r#"{"keyframes": [{"time": 0, "eye": [0,0,1], "target": [0,0,0]}]}"#,
                "at least two keyframes",
            ),
            (
                r#"{"keyframes": [{"time": 0, "eye": [0,0,1], "target": [0,0,0]}, {"time": 1, "target": [0,0,0]}]}"#,
                "keyframe 1: field `eye` is missing",
            ),
            (
                r#"{"keyframes": [{"eye": [0,0,1], "target": [0,0,0]}, {"time": 1, "eye": [0,0,1], "target": [0,0,0]}]}"#,
                "keyframe 0: field `time` is missing",
            ),
            (
                r#"{"keyframes": [{"time": 2, "eye": [0,0,1], "target": [0,0,0]}, {"time": 1, "eye": [0,0,1], "target": [0,0,0]}]}"#,
                "keyframe 1: time 1 is not after keyframe 0's time 2",
            ),
            (
                r#"{"keyframes": [{"time": 0, "eye": [0,0,1], "target": [0,0,0]}, {"time": 1, "eye": [0,0,1], "target": [0,0,0], "aperture": -1}]}"#,
                "keyframe 1: field `aperture`",
            ),
            (
                r#"{"keyframes": [{"time": 0, "eye": [0,0,1], "target": [0,0,0], "fov": 3}, {"time": 1, "eye": [0,0,1], "target": [0,0,0]}]}"#,
                "keyframes[0]",
            ),
            (r#"{"fps": 0, "keyframes": []}"#, "field `fps`"),
            (
                r#"{"fps": 1000, "keyframes": [{"time": 0, "eye": [0,0,1], "target": [0,0,0]}, {"time": 1000, "eye": [0,0,1], "target": [0,0,0]}]}"#,
                "frames",
            ),
        ];
        for (json, want) in cases {
            let e = CameraPath::from_json(json).unwrap_err();
            assert!(e.contains(want), "{json}\n→ {e}\n(wanted `{want}`)");
        }
    }
}
