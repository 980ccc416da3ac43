//! Image quality against a path-traced reference, shared by the harnesses:
//! references rendered once and cached as raw f32 RGB under
//! `target/bench-reference/`, PSNR of the displayed (8-bit sRGB) images and
//! the mean radiance.

use std::path::{Path, PathBuf};

use lightfield::core::{Camera, CameraSpec, Film, NoProgress, Rgb};
use lightfield::scene::Scene;
use lightfield::trace::{render, PathTracer, RenderParams, TraceParams};

/// The camera of `spec` at `size`×`size`.
#[allow(dead_code)]
pub fn camera_of(spec: CameraSpec, size: u32) -> Camera {
    let spec = spec.overridden_by(&CameraSpec {
        width: Some(size),
        height: Some(size),
        ..CameraSpec::default()
    });
    Camera::new(&spec.resolve().unwrap())
}

/// The camera file `file` at `size`×`size`.
#[allow(dead_code)]
pub fn camera(file: &Path, size: u32) -> Camera {
    camera_of(CameraSpec::from_file(file).unwrap(), size)
}

/// The `spp`-path-per-pixel reference of `scene` through `cam` (named
/// `name` in the cache), rendered once and kept as raw f32 RGB.
pub fn reference(root: &Path, scene: &Scene, name: &str, cam: &Camera, spp: u32) -> Film {
    let dir = root.join("target/bench-reference");
    std::fs::create_dir_all(&dir).unwrap();
    let file: PathBuf = dir.join(format!("ref-{name}-{}-{spp}.bin", cam.width));
    let mut film = Film::new(cam.width, cam.height);
    if let Ok(b) = std::fs::read(&file) {
        if b.len() == film.rgb.len() * 12 {
            for (p, c) in film.rgb.iter_mut().zip(b.chunks_exact(12)) {
                let f = |i: usize| f32::from_le_bytes(c[4 * i..4 * i + 4].try_into().unwrap());
                *p = Rgb::new(f(0), f(1), f(2));
            }
            return film;
        }
    }
    eprintln!("rendering the {spp}-spp reference of {name}");
    let tracer = PathTracer::new(scene, TraceParams::default());
    let (f, _) = render(&tracer, cam, &RenderParams { spp, seed: 99 }, &NoProgress);
    let bytes: Vec<u8> = f
        .rgb
        .iter()
        .flat_map(|c| c.to_array())
        .flat_map(f32::to_le_bytes)
        .collect();
    std::fs::write(&file, bytes).unwrap();
    f
}

/// Mean radiance over the pixels and channels.
pub fn mean(f: &Film) -> f64 {
    f.rgb.iter().map(|c| c.element_sum() as f64).sum::<f64>() / (3 * f.rgb.len()) as f64
}

/// PSNR of the 8-bit sRGB images (what a viewer shows).
pub fn psnr_srgb(a: &Film, b: &Film) -> f64 {
    let (x, y) = (a.to_srgb8(1.0), b.to_srgb8(1.0));
    let mse = x
        .iter()
        .zip(&y)
        .map(|(p, q)| (*p as f64 - *q as f64).powi(2))
        .sum::<f64>()
        / x.len() as f64;
    10.0 * (255.0f64 * 255.0 / mse).log10()
}

/// Where the error of `film` against `truth` is: for each material that the
/// pixel centres' camera rays meet first (`background` where they meet
/// nothing), its share of the squared error of the displayed (8-bit sRGB)
/// image, largest first.
#[allow(dead_code)]
pub fn error_by_material(scene: &Scene, cam: &Camera, film: &Film, truth: &Film) -> Vec<(String, f64)> {
    let (x, y) = (film.to_srgb8(1.0), truth.to_srgb8(1.0));
    let mut by: std::collections::BTreeMap<String, f64> = Default::default();
    let mut total = 0.0;
    for py in 0..cam.height {
        for px in 0..cam.width {
            let ray = cam.ray(px as f32 + 0.5, py as f32 + 0.5, glam::Vec2::ZERO);
            let name = scene
                .intersect(&ray, f32::INFINITY)
                .map_or("background".to_string(), |h| scene.material_of(&h).name.clone());
            let at = 3 * (py * cam.width + px) as usize;
            let e: f64 = (0..3).map(|c| (x[at + c] as f64 - y[at + c] as f64).powi(2)).sum();
            *by.entry(name).or_default() += e;
            total += e;
        }
    }
    let mut shares: Vec<(String, f64)> = by.into_iter().map(|(k, e)| (k, e / total.max(1e-300))).collect();
    shares.sort_by(|a, b| b.1.total_cmp(&a.1));
    shares
}
