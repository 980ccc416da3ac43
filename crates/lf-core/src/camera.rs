use std::path::Path;

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::{concentric_disk, Aperture, CoreError, Ray};

/// Largest accepted camera or camera-path file, bytes.
pub const MAX_CAMERA_FILE: u64 = 16 << 20;
/// Largest accepted magnitude of a camera coordinate (eye, target, up), in
/// scene units: beyond it the camera's arithmetic (differences, squared
/// lengths) leaves f32.
pub const MAX_CAMERA_COORD: f32 = 1e15;

/// Largest accepted principal-point shift, in image half-sizes.
pub const MAX_SHIFT: f32 = 1000.0;

/// Largest accepted image side, in pixels.
pub const MAX_IMAGE_SIDE: u32 = 16384;

/// A camera as written in a camera file or given by flags: every field is
/// optional here so that flags can complete or override a file;
/// [`CameraSpec::resolve`] checks that the result is complete and sane.
///
/// The JSON form is the project's camera file:
/// `{"eye": [x,y,z], "target": [x,y,z], "up": [x,y,z], "vfov_deg": 39.3,
///   "width": 512, "height": 512, "aperture": 0.0, "focus_distance": 3.0,
///   "shift": [0.0, 0.0]}`
/// in scene units (`shift` in half-widths and half-heights of the image). Unknown keys are an error, so that a misspelt field is not
/// silently ignored.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Eye position.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eye: Option<[f32; 3]>,
    /// Point looked at.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target: Option<[f32; 3]>,
    /// Up vector (need not be orthogonal to the view direction).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub up: Option<[f32; 3]>,
    /// Vertical field of view in degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vfov_deg: Option<f32>,
    /// Image width in pixels.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub width: Option<u32>,
    /// Image height in pixels.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub height: Option<u32>,
    /// Lens radius; absent or 0 means a pinhole.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub aperture: Option<f32>,
    /// Distance of the plane in focus, along the view direction.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub focus_distance: Option<f32>,
    /// Principal-point (lens) shift [x, y], in half-widths and half-heights
    /// of the image: the frustum is sheared so that the point the view
    /// centres on moves by that much (x right, y up), as rigs with a
    /// common focal plane and light-field displays need. Absent: [0, 0].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shift: Option<[f32; 2]>,
}

impl CameraSpec {
    /// Reads a camera file. Errors name the file and the field at fault.
    pub fn from_file(path: &Path) -> Result<CameraSpec, CoreError> {
        let text = crate::fsio::read_input_text(path, MAX_CAMERA_FILE, "camera file")?;
        Self::from_json(&text).map_err(|message| CoreError::CameraParse {
            path: path.to_path_buf(),
            message,
        })
    }

    /// Parses camera JSON; the error message names the field at fault.
    pub fn from_json(text: &str) -> Result<CameraSpec, String> {
        let de = &mut serde_json::Deserializer::from_str(text);
        serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            if path == "." || path.is_empty() {
                e.into_inner().to_string()
            } else {
                format!("field `{path}`: {}", e.into_inner())
            }
        })
    }

    /// Returns this spec with every field that `over` sets replaced by it
    /// (flags override the file).
    pub fn overridden_by(&self, over: &CameraSpec) -> CameraSpec {
        CameraSpec {
            eye: over.eye.or(self.eye),
            target: over.target.or(self.target),
            up: over.up.or(self.up),
            vfov_deg: over.vfov_deg.or(self.vfov_deg),
            width: over.width.or(self.width),
            height: over.height.or(self.height),
            aperture: over.aperture.or(self.aperture),
            focus_distance: over.focus_distance.or(self.focus_distance),
            shift: over.shift.or(self.shift),
        }
    }

    /// Checks that the camera is complete and sane. `eye` and `target` are
    /// required; `up` defaults to +y, `vfov_deg` to 39.3, the size to
    /// 512×512, `aperture` to 0 (pinhole) and `focus_distance` to the
    /// eye–target distance.
    pub fn resolve(&self) -> Result<ResolvedCamera, CoreError> {
        let vec = |field: &'static str, v: Option<[f32; 3]>| -> Result<Option<Vec3>, CoreError> {
            match v {
                None => Ok(None),
                Some(a) => {
                    let v = Vec3::from_array(a);
                    if !v.is_finite() {
                        Err(CoreError::CameraInvalid {
                            field,
                            message: "must be finite".into(),
                        })
                    } else if v.abs().max_element() > MAX_CAMERA_COORD {
                        Err(CoreError::CameraInvalid {
                            field,
                            message: format!(
                                "[{}, {}, {}] is beyond ±{MAX_CAMERA_COORD:e}, where single-precision camera arithmetic overflows",
                                crate::human_number(a[0]),
                                crate::human_number(a[1]),
                                crate::human_number(a[2])
                            ),
                        })
                    } else {
                        Ok(Some(v))
                    }
                }
            }
        };
        let missing = |field: &'static str| CoreError::CameraInvalid {
            field,
            message: "missing (give it in the camera file or as a flag)".into(),
        };
        let eye = vec("eye", self.eye)?.ok_or_else(|| missing("eye"))?;
        let target = vec("target", self.target)?.ok_or_else(|| missing("target"))?;
        let up = vec("up", self.up)?.unwrap_or(Vec3::Y);
        let forward = target - eye;
        if forward.length() < 1e-12 {
            return Err(CoreError::CameraInvalid {
                field: "target",
                message: "equals eye; the view direction is undefined".into(),
            });
        }
        let up_dir = (up.as_dvec3() / up.as_dvec3().length()).as_vec3();
        if !up_dir.is_finite() || forward.normalize().cross(up_dir).length() < 1e-6 {
            return Err(CoreError::CameraInvalid {
                field: "up",
                message: "is parallel to the view direction (or zero)".into(),
            });
        }
        let vfov_deg = self.vfov_deg.unwrap_or(39.3);
        if !(vfov_deg.is_finite() && vfov_deg > 0.0 && vfov_deg < 180.0) {
            return Err(CoreError::CameraInvalid {
                field: "vfov_deg",
                message: format!("{vfov_deg} is outside the accepted range (0, 180) degrees"),
            });
        }
        let side = |field: &'static str, v: Option<u32>| -> Result<u32, CoreError> {
            let v = v.unwrap_or(512);
            if v == 0 || v > MAX_IMAGE_SIDE {
                Err(CoreError::CameraInvalid {
                    field,
                    message: format!("{v} is outside the accepted range 1..={MAX_IMAGE_SIDE} pixels"),
                })
            } else {
                Ok(v)
            }
        };
        let width = side("width", self.width)?;
        let height = side("height", self.height)?;
        let aperture = self.aperture.unwrap_or(0.0);
        if !(aperture.is_finite() && aperture >= 0.0) {
            return Err(CoreError::CameraInvalid {
                field: "aperture",
                message: format!("{aperture} must be finite and >= 0 (0 is a pinhole)"),
            });
        }
        let focus_distance = self.focus_distance.unwrap_or(forward.length());
        if !(focus_distance.is_finite() && focus_distance > 0.0) {
            return Err(CoreError::CameraInvalid {
                field: "focus_distance",
                message: format!("{focus_distance} must be finite and > 0"),
            });
        }
        let shift = Vec2::from_array(self.shift.unwrap_or([0.0, 0.0]));
        if !(shift.is_finite() && shift.abs().max_element() <= MAX_SHIFT) {
            return Err(CoreError::CameraInvalid {
                field: "shift",
                message: format!(
                    "[{}, {}] must be finite and within ±{MAX_SHIFT} image half-sizes",
                    shift.x, shift.y
                ),
            });
        }
        Ok(ResolvedCamera {
            eye,
            target,
            up,
            vfov_deg,
            width,
            height,
            aperture,
            focus_distance,
            shift,
        })
    }
}

/// A complete, validated camera description (scene units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResolvedCamera {
    /// Eye position.
    pub eye: Vec3,
    /// Point looked at.
    pub target: Vec3,
    /// Up vector.
    pub up: Vec3,
    /// Vertical field of view, degrees.
    pub vfov_deg: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Lens radius (0: pinhole).
    pub aperture: f32,
    /// Distance of the plane in focus.
    pub focus_distance: f32,
    /// Principal-point shift, in image half-sizes (x right, y up).
    pub shift: Vec2,
}

impl ResolvedCamera {
    /// The camera-file form of this camera.
    pub fn to_spec(&self) -> CameraSpec {
        CameraSpec {
            eye: Some(self.eye.to_array()),
            target: Some(self.target.to_array()),
            up: Some(self.up.to_array()),
            vfov_deg: Some(self.vfov_deg),
            width: Some(self.width),
            height: Some(self.height),
            aperture: Some(self.aperture),
            focus_distance: Some(self.focus_distance),
            shift: (self.shift != Vec2::ZERO).then(|| self.shift.to_array()),
        }
    }
}

/// A pinhole or thin-lens camera, ready to generate rays.
///
/// Frame: forward f = normalize(target − eye), right r = normalize(f × up),
/// true up w = r × f. The pinhole ray through continuous pixel position
/// (x, y) (pixel centres at +0.5; y down) has direction
/// f + (2x/width − 1 + sx)·h·a·r + (1 − 2y/height + sy)·h·w with
/// h = tan(vfov/2), a = width/height and (sx, sy) the principal-point
/// shift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Eye (centre of the lens).
    pub eye: Vec3,
    /// Unit forward vector f.
    pub forward: Vec3,
    /// Unit right vector r.
    pub right: Vec3,
    /// Unit true-up vector w.
    pub up: Vec3,
    /// tan(vfov/2).
    pub tan_half_fov: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Lens radius (0: pinhole).
    pub aperture: f32,
    /// Distance of the plane in focus, along `forward`.
    pub focus_distance: f32,
    /// Principal-point shift, in image half-sizes (x right, y up).
    pub shift: Vec2,
}

impl Camera {
    /// Builds the camera frame from a validated description.
    pub fn new(c: &ResolvedCamera) -> Camera {
        let forward = (c.target - c.eye).normalize();
        let right = forward.cross(c.up).normalize();
        let up = right.cross(forward);
        Camera {
            eye: c.eye,
            forward,
            right,
            up,
            tan_half_fov: (c.vfov_deg.to_radians() * 0.5).tan(),
            width: c.width,
            height: c.height,
            aperture: c.aperture,
            focus_distance: c.focus_distance,
            shift: c.shift,
        }
    }

    /// True where the lens has a non-zero radius.
    pub fn is_thin_lens(&self) -> bool {
        self.aperture > 0.0
    }

    /// The (unnormalised) pinhole direction through continuous pixel
    /// position (x, y); its component along `forward` is 1.
    #[inline]
    pub fn pinhole_direction(&self, x: f32, y: f32) -> Vec3 {
        let a = self.width as f32 / self.height as f32;
        let sx = (2.0 * x / self.width as f32 - 1.0 + self.shift.x) * self.tan_half_fov * a;
        let sy = (1.0 - 2.0 * y / self.height as f32 + self.shift.y) * self.tan_half_fov;
        self.forward + sx * self.right + sy * self.up
    }

    /// The thin lens as seen from continuous pixel position (x, y): the lens
    /// disc and the point of the focal plane (at `focus_distance` along
    /// `forward`) on which every ray through the pixel converges.
    #[inline]
    pub fn aperture(&self, x: f32, y: f32) -> Aperture {
        Aperture {
            center: self.eye,
            right: self.right,
            up: self.up,
            radius: self.aperture,
            focus: self.eye + self.pinhole_direction(x, y) * self.focus_distance,
        }
    }

    /// The ray through continuous pixel position (x, y) (pixel centres at
    /// +0.5). `lens` in [0,1)² picks the point on the lens (mapped to the
    /// disc by [`concentric_disk`]); it is ignored by a pinhole. A thin lens
    /// focuses every ray through the same pixel onto one point of the plane
    /// at `focus_distance`.
    #[inline]
    pub fn ray(&self, x: f32, y: f32, lens: Vec2) -> Ray {
        if self.aperture <= 0.0 {
            return Ray::new(self.eye, self.pinhole_direction(x, y));
        }
        self.aperture(x, y).ray(concentric_disk(lens))
    }

    /// The pinhole rays through pixel positions (x, `y`) for each x of
    /// `xs`, appended to `out`: each bit for bit `self.ray(x, y,
    /// Vec2::ZERO)` of a camera without aperture, computed a row at a time
    /// (the row's terms once, the rest four rays at a time, in SSE
    /// registers on x86-64). A thin-lens camera's rays are its chief rays,
    /// as [`Camera::ray`] gives them.
    pub fn pinhole_rays(&self, y: f32, xs: &[f32], out: &mut Vec<Ray>) {
        if self.aperture > 0.0 {
            out.extend(xs.iter().map(|&x| self.ray(x, y, Vec2::ZERO)));
            return;
        }
        // `pinhole_direction` and `Ray::new`'s normalisation, operation for
        // operation: d = (forward + sx·right) + sy·up, d / |d| as
        // d · (1 / sqrt((dx·dx + dy·dy) + dz·dz)).
        let a = self.width as f32 / self.height as f32;
        let sy = (1.0 - 2.0 * y / self.height as f32 + self.shift.y) * self.tan_half_fov;
        let up = sy * self.up;
        let (f, r) = (self.forward, self.right);
        let (w, shift, tan) = (self.width as f32, self.shift.x, self.tan_half_fov);
        for xs in xs.chunks(4) {
            // Whole groups of four (the last padded), each lane the scalar
            // code's operations in their order.
            let mut x = [0.0f32; 4];
            x[..xs.len()].copy_from_slice(xs);
            let dir = directions4(x, (w, shift, tan, a), f, r, up);
            out.extend(dir[..xs.len()].iter().map(|&dir| Ray { origin: self.eye, dir }));
        }
    }

    /// The continuous pixel position at which the world point `p` appears,
    /// or `None` if it is behind the camera.
    pub fn project(&self, p: Vec3) -> Option<Vec2> {
        let v = p - self.eye;
        let z = v.dot(self.forward);
        if z <= 0.0 {
            return None;
        }
        let a = self.width as f32 / self.height as f32;
        let sx = v.dot(self.right) / z / (self.tan_half_fov * a) - self.shift.x;
        let sy = v.dot(self.up) / z / self.tan_half_fov - self.shift.y;
        Some(Vec2::new(
            (sx + 1.0) * 0.5 * self.width as f32,
            (1.0 - sy) * 0.5 * self.height as f32,
        ))
    }
}

/// Unit pinhole directions at four pixel positions `x` (`Camera::pinhole_rays`):
/// sx = (((2x / w) − 1 + shift) · tan) · a, d = (f + sx·r) + up, d · (1 /
/// sqrt((dx·dx + dy·dy) + dz·dz)), lane by lane in SSE registers (baseline
/// on x86-64), elsewhere one by one.
#[inline]
fn directions4(x: [f32; 4], (w, shift, tan, a): (f32, f32, f32, f32), f: Vec3, r: Vec3, up: Vec3) -> [Vec3; 4] {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SAFETY: SSE and SSE2 are part of every x86-64 CPU; the loads and
        // stores read and write four floats each, unaligned.
        unsafe {
            let (mul, add, sub, div, splat) = (_mm_mul_ps, _mm_add_ps, _mm_sub_ps, _mm_div_ps, _mm_set1_ps);
            let xv = _mm_loadu_ps(x.as_ptr());
            let sx = mul(
                mul(
                    add(sub(div(mul(splat(2.0), xv), splat(w)), splat(1.0)), splat(shift)),
                    splat(tan),
                ),
                splat(a),
            );
            let d = [(f.x, r.x, up.x), (f.y, r.y, up.y), (f.z, r.z, up.z)]
                .map(|(f, r, u)| add(add(splat(f), mul(sx, splat(r))), splat(u)));
            let len = _mm_sqrt_ps(add(add(mul(d[0], d[0]), mul(d[1], d[1])), mul(d[2], d[2])));
            let inv = div(splat(1.0), len);
            let mut c = [[0.0f32; 4]; 3];
            for (c, d) in c.iter_mut().zip(d) {
                _mm_storeu_ps(c.as_mut_ptr(), mul(d, inv));
            }
            std::array::from_fn(|k| Vec3::new(c[0][k], c[1][k], c[2][k]))
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    x.map(|x| {
        let sx = (2.0 * x / w - 1.0 + shift) * tan * a;
        ((f + sx * r) + up).normalize()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row's pinhole rays are bit for bit the rays one by one, for
    /// cameras looking along and across the axes, with lens shift, wide
    /// and narrow, at pixel centres and at off-centre sample positions.
    #[test]
    fn pinhole_rows_are_the_rays_one_by_one() {
        let specs = [
            r#"{"eye": [0, 0, 3], "target": [0, 0, 0], "width": 37, "height": 20}"#,
            r#"{"eye": [1.3, -0.7, 0.4], "target": [-0.2, 0.5, -1], "width": 64, "height": 64, "vfov_deg": 90, "shift": [0.3, -0.2]}"#,
            r#"{"eye": [0, 5, 0], "target": [0, 0, 0], "up": [0, 0, -1], "width": 9, "height": 31, "vfov_deg": 12}"#,
        ];
        for text in specs {
            let cam = Camera::new(&spec(text).resolve().unwrap());
            for y in [0.5, 3.25, cam.height as f32 - 0.5] {
                let xs: Vec<f32> = (0..cam.width * 2).map(|i| i as f32 * 0.5 + 0.25).collect();
                let mut rays = Vec::new();
                cam.pinhole_rays(y, &xs, &mut rays);
                assert_eq!(rays.len(), xs.len());
                for (&x, r) in xs.iter().zip(&rays) {
                    let want = cam.ray(x, y, Vec2::ZERO);
                    assert_eq!(
                        (
                            r.origin.to_array().map(f32::to_bits),
                            r.dir.to_array().map(f32::to_bits)
                        ),
                        (
                            want.origin.to_array().map(f32::to_bits),
                            want.dir.to_array().map(f32::to_bits)
                        ),
                        "{text} at ({x}, {y})"
                    );
                }
            }
        }
    }

    fn spec(text: &str) -> CameraSpec {
        CameraSpec::from_json(text).unwrap()
    }

    #[test]
    fn missing_and_wrong_fields_are_named() {
        let e = spec(r#"{"target":[0,0,0]}"#).resolve().unwrap_err().to_string();
        assert!(e.contains("eye"), "{e}");
        let e = CameraSpec::from_json(r#"{"eye":[0,0,1],"target":[0,0,0],"vfov_deg":"wide"}"#).unwrap_err();
        assert!(e.contains("vfov_deg"), "{e}");
        let e = CameraSpec::from_json(r#"{"eye":[0,0,1],"taget":[0,0,0]}"#).unwrap_err();
        assert!(e.contains("taget"), "{e}");
        let e = spec(r#"{"eye":[0,0,1],"target":[0,0,0],"width":0}"#)
            .resolve()
            .unwrap_err()
            .to_string();
        assert!(e.contains("width") && e.contains("1..=16384"), "{e}");
    }

    #[test]
    fn centre_ray_looks_at_target_and_corners_follow_convention() {
        let c = spec(r#"{"eye":[1,2,3],"target":[1,2,0],"up":[0,1,0],"vfov_deg":90,"width":4,"height":2}"#);
        let cam = Camera::new(&c.resolve().unwrap());
        let r = cam.ray(2.0, 1.0, Vec2::ZERO);
        assert!((r.dir - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-6);
        // Top-left corner: left (−x) and up (+y), with tan(45°) = 1 and aspect 2.
        let d = cam.pinhole_direction(0.0, 0.0);
        assert!((d - Vec3::new(-2.0, 1.0, -1.0)).length() < 1e-5, "{d}");
        let p = cam.project(cam.eye + d).unwrap();
        assert!(p.length() < 1e-4, "{p}");
    }

    #[test]
    fn a_shifted_camera_shears_its_frustum() {
        let base = r#"{"eye":[0,0,2],"target":[0,0,0],"vfov_deg":90,"width":8,"height":4"#;
        let plain = Camera::new(&spec(&format!("{base}}}")).resolve().unwrap());
        let shifted = Camera::new(&spec(&format!(r#"{base},"shift":[0.5,-1]}}"#)).resolve().unwrap());
        // The image centre of the shifted camera looks where the plain one's
        // point half a half-width right and one half-height down looks.
        let d = shifted.pinhole_direction(4.0, 2.0);
        let e = plain.pinhole_direction(6.0, 4.0);
        assert!((d - e).length() < 1e-6, "{d} vs {e}");
        // Same eye, same orientation: a sheared frustum, not a turned camera.
        assert_eq!((shifted.eye, shifted.forward), (plain.eye, plain.forward));
        // Projection inverts it.
        let p = shifted
            .project(shifted.eye + shifted.pinhole_direction(1.5, 3.25))
            .unwrap();
        assert!((p - Vec2::new(1.5, 3.25)).length() < 1e-4, "{p}");
        // It survives the camera file and refuses nonsense.
        let r = spec(&format!(r#"{base},"shift":[0.5,-1]}}"#)).resolve().unwrap();
        assert_eq!(r.to_spec().resolve().unwrap(), r);
        let e = spec(&format!(r#"{base},"shift":[1e9,0]}}"#))
            .resolve()
            .unwrap_err()
            .to_string();
        assert!(e.contains("shift"), "{e}");
    }

    #[test]
    fn thin_lens_rays_meet_on_the_focal_plane() {
        let c = spec(r#"{"eye":[0,0,5],"target":[0,0,0],"aperture":0.3,"focus_distance":4,"width":10,"height":10}"#);
        let cam = Camera::new(&c.resolve().unwrap());
        let a = cam.ray(3.5, 6.5, Vec2::new(0.1, 0.9));
        let b = cam.ray(3.5, 6.5, Vec2::new(0.8, 0.3));
        // Intersect both with the plane z = 1 (4 units in front of the eye).
        let hit = |r: Ray| r.at((1.0 - r.origin.z) / r.dir.z);
        assert!((hit(a) - hit(b)).length() < 1e-4);
        assert!(a.origin != b.origin);
    }
}
