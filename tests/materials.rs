//! Scenes as users export them, end to end: MTL illumination models,
//! textures and the bundled still life, through the scene loader, the path
//! tracer, the light-field builder and the command line.

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::Vec3;
use lightfield::core::{render_field, Camera, CameraSpec, Film, NoProgress, ViewOptions};
use lightfield::scene::{Scene, Surface};
use lightfield::slab::{build_light_field, SlabId, SlabParams};
use lightfield::trace::{render, PathTracer, RenderParams, TraceParams};

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn camera(eye: [f32; 3], target: [f32; 3], fov: f32, w: u32, h: u32) -> Camera {
    let spec = CameraSpec {
        eye: Some(eye),
        target: Some(target),
        vfov_deg: Some(fov),
        width: Some(w),
        height: Some(h),
        ..CameraSpec::default()
    };
    Camera::new(&spec.resolve().unwrap())
}

/// A checkerboard PNG of `cells`×`rows` cells, `px` texels each, black and
/// white.
fn checker_png(path: &Path, cells: u32, rows: u32, px: u32) {
    let img = image::RgbImage::from_fn(cells * px, rows * px, |x, y| {
        if (x / px + y / px) % 2 == 0 {
            image::Rgb([255, 255, 255])
        } else {
            image::Rgb([0, 0, 0])
        }
    });
    img.save(path).unwrap();
}

fn psnr(a: &[Vec3], b: &[Vec3], peak: f32) -> f64 {
    let mse = a
        .iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).length_squared() as f64 / 3.0)
        .sum::<f64>()
        / a.len() as f64;
    10.0 * (peak as f64 * peak as f64 / mse.max(1e-20)).log10()
}

/// A floor of the given material, and a wall behind it that emits a fine
/// checkerboard: the floor shows its reflection.
fn reflection_scene(dir: &Path, floor_mtl: &str) -> Scene {
    checker_png(&dir.join("checker.png"), 48, 12, 2);
    write(
        dir,
        "r.mtl",
        &format!("newmtl floor\n{floor_mtl}\nnewmtl wall\nKd 0 0 0\nKe 1 1 1\nmap_Ke checker.png\nillum 1\n"),
    );
    let obj = write(
        dir,
        "r.obj",
        "mtllib r.mtl\n\
         v -2 0 -2\nv 2 0 -2\nv 2 0 2\nv -2 0 2\n\
         v -2 0 -2\nv 2 0 -2\nv 2 2 -2\nv -2 2 -2\n\
         vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
         usemtl floor\nf 1/1 4/4 3/3 2/2\n\
         usemtl wall\nf 5/1 6/2 7/3 8/4\n",
    );
    Scene::load(&obj).unwrap()
}

/// Relative contrast (standard deviation over mean, of the green channel)
/// and mean of the floor pixels that reflect the wall.
fn reflection_stats(scene: &Scene) -> (f32, f32) {
    let cam = camera([0.0, 0.45, 1.8], [0.0, 0.0, -1.0], 40.0, 144, 96);
    let tracer = PathTracer::new(scene, TraceParams::default());
    let (film, _) = render(&tracer, &cam, &RenderParams { spp: 64, seed: 1 }, &NoProgress);
    // The rows of the image's lower middle see the floor reflecting the
    // wall's checkerboard.
    let mut px = Vec::new();
    for y in 66..84 {
        for x in 36..108 {
            px.push(film.rgb[(y * cam.width + x) as usize].y);
        }
    }
    let mean = px.iter().sum::<f32>() / px.len() as f32;
    let var = px.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / px.len() as f32;
    (var.sqrt() / mean, mean)
}

#[test]
fn a_blender_style_material_is_diffuse_with_a_highlight_not_a_mirror() {
    let d = tempfile::tempdir().unwrap();
    // What Blender's exporter writes for its default material.
    let blender = "Ns 250\nKa 1 1 1\nKd 0.8 0.8 0.8\nKs 0.5 0.5 0.5\nKe 0 0 0\nNi 1.45\nd 1\nillum 2";
    let scene = reflection_scene(d.path(), blender);
    let floor = scene.materials().iter().find(|m| m.name == "floor").unwrap();
    assert_eq!(floor.surface, Surface::Glossy { exponent: 250.0 });
    let (glossy_contrast, glossy_mean) = reflection_stats(&scene);
    // The same floor as a mirror shows the checkerboard sharply, and as
    // plain diffuse shows no reflection at all: the test tells them apart.
    let mirror = reflection_scene(d.path(), "Kd 0.49 0.49 0.49\nKs 0.31 0.31 0.31\nillum 3");
    let (mirror_contrast, _) = reflection_stats(&mirror);
    let diffuse = reflection_scene(d.path(), "Kd 0.49 0.49 0.49\nillum 1");
    let (_, diffuse_mean) = reflection_stats(&diffuse);
    assert!(mirror_contrast > 0.4, "mirror contrast {mirror_contrast}");
    assert!(
        glossy_contrast < 0.35 * mirror_contrast,
        "glossy contrast {glossy_contrast} (a mirror's is {mirror_contrast})"
    );
    // The highlight: the glossy floor is brighter than the diffuse part alone.
    assert!(
        glossy_mean > 1.2 * diffuse_mean,
        "glossy {glossy_mean} vs diffuse {diffuse_mean}"
    );
}

#[test]
fn a_textured_quad_seen_head_on_reproduces_its_texture() {
    let d = tempfile::tempdir().unwrap();
    checker_png(&d.path().join("t.png"), 8, 8, 4);
    write(d.path(), "q.mtl", "newmtl q\nKd 0 0 0\nKe 1 1 1\nmap_Ke t.png\n");
    let obj = write(
        d.path(),
        "q.obj",
        "mtllib q.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl q\nf 1/1 2/2 3/3 4/4\n",
    );
    let scene = Scene::load(&obj).unwrap();
    // The camera sees exactly the quad: 32 pixels over 32 texels.
    let dist = 3.0f32;
    let fov = 2.0 * (1.0 / dist).atan().to_degrees();
    let cam = camera([0.0, 0.0, dist], [0.0, 0.0, 0.0], fov, 32, 32);
    // What each pixel should show: the texture, box-filtered over the
    // pixel (8 × 8 points), as the file's texels decode.
    let map = scene.materials()[0].map_ke.clone().unwrap();
    let want: Vec<Vec3> = (0..32 * 32)
        .map(|i| {
            let (x, y) = ((i % 32) as f32, (i / 32) as f32);
            let mut sum = Vec3::ZERO;
            for k in 0..64 {
                let (u, v) = ((k % 8) as f32 + 0.5, (k / 8) as f32 + 0.5);
                let uv = glam::Vec2::new((x + u / 8.0) / 32.0, 1.0 - (y + v / 8.0) / 32.0);
                sum += map.lookup(uv).truncate();
            }
            sum / 64.0
        })
        .collect();
    let tracer = PathTracer::new(&scene, TraceParams::default());
    let (film, _) = render(&tracer, &cam, &RenderParams { spp: 64, seed: 2 }, &NoProgress);
    let p = psnr(&film.rgb, &want, 1.0);
    assert!(p > 30.0, "lf render: {p:.1} dB");
    // Against the same render, a light-field view of it.
    let params = SlabParams {
        st: 8,
        uv: 64,
        spp: 4,
        slabs: vec![SlabId::parse("+z").unwrap()],
        ..SlabParams::default()
    };
    let (field, _) = build_light_field(&scene, &params, &NoProgress).unwrap();
    let view: Film = render_field(&field, &cam, &ViewOptions::default());
    let p = psnr(&view.rgb, &film.rgb, 1.0);
    assert!(p > 20.0, "light-field view against lf render: {p:.1} dB");
}

#[test]
fn the_bundled_still_life_loads_with_every_model() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/still-life.obj");
    let scene = Scene::load(&path).unwrap();
    assert!(scene.report.warnings.is_empty(), "{:?}", scene.report.warnings);
    assert!(scene.normals().is_some() && scene.uvs().is_some());
    let surfaces: Vec<Surface> = scene.materials().iter().map(|m| m.surface).collect();
    assert!(surfaces.iter().any(|s| matches!(s, Surface::Glossy { .. })));
    assert!(surfaces.iter().any(|s| matches!(s, Surface::Glass { .. })));
    assert!(surfaces.contains(&Surface::Mirror));
    assert!(scene.materials().iter().any(|m| m.map_kd.is_some()));
    // The spheres are closed meshes (the virtual light field needs it).
    for (name, open) in scene.object_names().iter().zip(scene.open_edges()) {
        if name.ends_with("sphere") {
            assert_eq!(open, 0, "{name}");
        }
    }
}

#[test]
fn material_problems_on_the_command_line_name_file_and_line() {
    let d = tempfile::tempdir().unwrap();
    let obj = "mtllib m.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nusemtl a\nf 1/1 2/2 3/3\n";
    let obj = write(d.path(), "s.obj", obj);
    let out = d.path().join("o.png");
    let lf = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_lf"))
            .args([
                "render", "-q", "--size", "8x8", "--spp", "1", "--eye", "0,0,3", "--target", "0,0,0",
            ])
            .arg(&obj)
            .arg("-o")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    // A missing texture: a warning with its line; the render goes on.
    write(
        d.path(),
        "m.mtl",
        "newmtl a\nKd 0.5 0.5 0.5\nmap_Kd gone.png\nmap_Bump n.png\nKe 1 1 1\n",
    );
    let r = lf(&[]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert!(err.contains("m.mtl:3") && err.contains("gone.png"), "{err}");
    assert!(err.contains("m.mtl:4") && err.contains("map_Bump"), "{err}");
    // Each warning names its file once: the material file's, not the
    // scene's in front of it.
    assert!(
        err.lines()
            .any(|l| l.starts_with("lf: warning: ") && l.contains("m.mtl:3") && !l.contains(".obj")),
        "{err}"
    );
    // A texture that is no image: an error with its line, and no output.
    write(d.path(), "bad.png", "\u{89}PNG but not really");
    write(d.path(), "m.mtl", "newmtl a\nKd 0.5 0.5 0.5\nmap_Kd bad.png\n");
    std::fs::remove_file(&out).unwrap();
    let r = lf(&[]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("m.mtl:3") && err.contains("bad.png"),
        "{err}"
    );
    assert!(!out.exists());
    // An index of refraction out of range.
    write(d.path(), "m.mtl", "newmtl a\nillum 7\nNi 0\n");
    let r = lf(&[]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("m.mtl:3") && err.contains("Ni"),
        "{err}"
    );
}
