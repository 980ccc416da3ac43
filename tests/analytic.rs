//! Closed-form checks of the whole pipeline through the library: a furnace
//! rendered to an image, a uniformly emitting object reconstructed from its
//! light field, and determinism across thread counts.

use glam::{Vec2, Vec3};
use lightfield::core::{render_field, Camera, CameraSpec, Filter, NoProgress, RadianceField, Ray, ViewOptions};
use lightfield::scene::{Material, Scene};
use lightfield::slab::{build_light_field, SlabId, SlabParams};
use lightfield::trace::{box_inward, render, PathTracer, RenderParams, TraceParams};

fn camera(eye: [f32; 3], target: [f32; 3], fov: f32, size: u32) -> Camera {
    let spec = CameraSpec {
        eye: Some(eye),
        target: Some(target),
        vfov_deg: Some(fov),
        width: Some(size),
        height: Some(size),
        ..CameraSpec::default()
    };
    Camera::new(&spec.resolve().unwrap())
}

#[test]
fn furnace_image_is_two_everywhere() {
    // Every surface of a closed box has Kd 0.5 and Ke 1: L = Ke / (1 − Kd) = 2.
    let m = Material {
        kd: Vec3::splat(0.5),
        ke: Vec3::ONE,
        ..Material::default()
    };
    let scene = Scene::from_triangles(box_inward(Vec3::splat(-1.0), Vec3::splat(1.0)), vec![0; 12], vec![m]).unwrap();
    // 300 bounces: the truncation bias, 0.5^301 relative, is nil.
    let tracer = PathTracer::new(
        &scene,
        TraceParams {
            max_depth: 300,
            rr_depth: 3,
        },
    );
    let cam = camera([0.2, -0.3, 0.9], [0.0, 0.0, -1.0], 100.0, 24);
    let spp = 64;
    let (film, _) = render(&tracer, &cam, &RenderParams { spp, seed: 3 }, &NoProgress);
    // Pixels are independent estimates of the same value 2: their spread
    // measures the Monte Carlo error of one pixel, and the image mean has
    // that error over √(pixels).
    let px: Vec<f64> = film.rgb.iter().map(|c| c.y as f64).collect();
    let n = px.len() as f64;
    let mean = px.iter().sum::<f64>() / n;
    let sd = (px.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    assert!(
        (mean - 2.0).abs() < 4.5 * sd / n.sqrt(),
        "image mean {mean}, pixel sd {sd}"
    );
    // 6σ per pixel over 576 pixels: a false alarm once in a million runs.
    let worst = px.iter().map(|x| (x - 2.0).abs()).fold(0.0, f64::max);
    assert!(worst < 6.0 * sd, "worst pixel off by {worst}, pixel sd {sd}");
    // Channels agree: the furnace is grey.
    assert!(film
        .rgb
        .iter()
        .all(|c| (c.x - c.y).abs() < 1e-6 && (c.z - c.y).abs() < 1e-6));
}

/// A cube of half-size 0.5 whose faces emit `LE` outwards and reflect nothing.
const LE: Vec3 = Vec3::new(1.0, 0.5, 0.25);

fn glowing_cube() -> Scene {
    // box_inward gives inward normals; reverse each triangle to face out.
    let tris: Vec<[Vec3; 3]> = box_inward(Vec3::splat(-0.5), Vec3::splat(0.5))
        .into_iter()
        .map(|[a, b, c]| [a, c, b])
        .collect();
    let glow = Material {
        kd: Vec3::ZERO,
        ke: LE,
        ..Material::default()
    };
    Scene::from_triangles(tris, vec![0; 12], vec![glow]).unwrap()
}

#[test]
fn uniform_emitter_reconstructs_exactly_from_outside_cameras() {
    let scene = glowing_cube();
    let params = SlabParams {
        st: 16,
        uv: 64,
        spp: 1,
        ..SlabParams::default()
    };
    let (field, _) = build_light_field(&scene, &params, &NoProgress).unwrap();
    let cams = [
        camera([0.1, 0.2, 3.0], [0.0, 0.0, 0.0], 30.0, 48),
        camera([2.6, 0.9, 1.3], [0.0, 0.0, 0.0], 30.0, 48),
        camera([-0.4, -2.8, 0.9], [0.0, 0.0, 0.0], 35.0, 48),
        camera([-2.5, 0.3, -1.5], [0.1, 0.0, 0.0], 30.0, 48),
    ];
    for (n, cam) in cams.iter().enumerate() {
        assert!(field.represents_viewpoint(cam.eye));
        for filter in [Filter::Nearest, Filter::Linear] {
            let film = render_field(
                &field,
                cam,
                &ViewOptions {
                    filter,
                    ..ViewOptions::default()
                },
            );
            let mut checked = 0;
            for y in 0..cam.height {
                for x in 0..cam.width {
                    let ray = cam.ray(x as f32 + 0.5, y as f32 + 0.5, Vec2::ZERO);
                    let Some(hit) = scene.intersect(&ray, f32::INFINITY) else {
                        continue;
                    };
                    // Only where every sample the filter reads sees the
                    // cube: on the face that the ray's slab looks at head
                    // on (its axis dominates the ray by more than the blend
                    // slope, so that one slab alone answers), 0.2 from the
                    // face's edges. The neighbouring samples' lines meet
                    // that face within st_spacing·Δ/D + one uv cell ≈ 0.13
                    // of the pixel's point (Δ = 0.5 off the uv plane,
                    // D = 1.5 to the st plane, st spacing 0.34 here); on a
                    // face the slab sees edge-on they can land anywhere.
                    let p = hit.point;
                    let a = hit.normal.abs().max_position();
                    let d = ray.dir.abs();
                    let others = d[(a + 1) % 3].max(d[(a + 2) % 3]);
                    let head_on = d[a] > lightfield::slab::BLEND_SLOPE * others;
                    let inner = head_on && (0..3).filter(|&k| k != a).all(|k| p[k].abs() < 0.3);
                    if inner {
                        let got = film.pixel(x, y);
                        assert!(
                            (got - LE).abs().max_element() < 1e-5,
                            "camera {n} {filter:?} pixel ({x},{y}): {got}"
                        );
                        checked += 1;
                    }
                }
            }
            assert!(checked > 40, "camera {n}: only {checked} pixels checked");
        }
    }
    // Rays that miss the box entirely are not represented: background.
    let away = Ray::new(Vec3::new(0.0, 0.0, 3.0), Vec3::new(0.0, 1.0, 0.2));
    assert!(field
        .radiance(&away, Filter::Linear)
        .is_none_or(|s| s.radiance == Vec3::ZERO));
}

#[test]
fn light_field_is_bit_identical_at_any_thread_count() {
    let scene = Scene::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/cornell-box.obj")).unwrap();
    let params = SlabParams {
        st: 4,
        uv: 16,
        spp: 2,
        slabs: vec![SlabId::parse("+z").unwrap(), SlabId::parse("-y").unwrap()],
        ..SlabParams::default()
    };
    let build = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| build_light_field(&scene, &params, &NoProgress).unwrap().0)
    };
    let (one, two) = (build(1), build(2));
    let bits = |f: &lightfield::slab::LightField| -> Vec<u32> {
        f.slabs
            .iter()
            .flat_map(|s| s.rgb.iter().flatten().chain(&s.depth).map(|x| x.to_bits()))
            .collect()
    };
    assert_eq!(bits(&one), bits(&two));
    assert!(bits(&one).iter().any(|&b| b != 0), "light field is all black");
}
