//! End-to-end runs of the `vlf` binary on temporary directories, and the
//! virtual light field against analytic answers and the path tracer.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use glam::Vec3;
use lightfield::core::{read_exr_channels, Camera, CameraSpec, ExrChannel, Filter, NoProgress, ViewOptions};
use lightfield::scene::{Material, Scene};
use lightfield::vlf::{solve, NormalizeMode, SolveParams, VirtualLightField};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(name)
}

fn run(bin: &str, args: &[&str]) -> Output {
    Command::new(bin).args(args).output().expect("the binary runs")
}

fn vlf(args: &[&str]) -> Output {
    run(env!("CARGO_BIN_EXE_vlf"), args)
}

fn ok(args: &[&str]) -> Output {
    let out = vlf(args);
    assert!(
        out.status.success(),
        "vlf {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn fails(args: &[&str]) -> String {
    let out = vlf(args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "vlf {args:?} should fail");
    assert!(!err.contains("panicked"), "vlf {args:?} panicked:\n{err}");
    err
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn read_rgb(path: &Path) -> Vec<Vec3> {
    let mut ch = read_exr_channels(path).unwrap();
    let mut get = |n: &str| match ch.take(n, path).unwrap() {
        ExrChannel::F32(v) => v,
        ExrChannel::F16(v) => v.into_iter().map(|x| x.to_f32()).collect(),
        ExrChannel::U32(_) => panic!("channel {n} holds integers"),
    };
    let (r, g, b) = (get("R"), get("G"), get("B"));
    r.iter()
        .zip(&g)
        .zip(&b)
        .map(|((r, g), b)| Vec3::new(*r, *g, *b))
        .collect()
}

/// Relative L1 error of an image against a reference.
fn rel_error(a: &[Vec3], b: &[Vec3]) -> f32 {
    let num: f32 = a.iter().zip(b).map(|(x, y)| (*x - *y).abs().element_sum()).sum();
    let den: f32 = b.iter().map(|y| y.abs().element_sum()).sum();
    num / den
}

#[test]
fn solve_info_view_and_export() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c.vlf");
    let img = dir.path().join("now.exr");
    let cam = data("cornell-box.camera.json");
    let o = ok(&[
        "solve",
        s(&data("cornell-box.obj")),
        "-n",
        "48",
        "-m",
        "4",
        "-o",
        s(&out),
        "--camera",
        s(&cam),
        "--image",
        s(&img),
        "--size",
        "32x32",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("cycle   1"), "{err}");
    // The Cornell box is open (its walls are single quads): warned, solved.
    assert!(err.contains("open"), "{err}");
    assert!(img.exists());
    // info --json reports what the issue asks for.
    let info: serde_json::Value = serde_json::from_slice(&ok(&["info", s(&out), "--json"]).stdout).unwrap();
    assert_eq!(info["n"], 48);
    assert_eq!(info["m"], 4);
    assert_eq!(info["directions"], 1 + 3 * 8 * 9 / 2);
    assert_eq!(info["rays"], 48 * 48 * 109);
    let per_object: u64 = info["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["t_intersections"].as_u64().unwrap())
        .sum();
    assert_eq!(per_object, info["t_intersections"].as_u64().unwrap());
    assert_eq!(info["normalize"], "fit");
    assert!(info["convergence"].as_array().unwrap().len() >= 2);
    let text = String::from_utf8_lossy(&ok(&["info", s(&out)]).stdout).to_string();
    assert!(text.contains("T-intersections") && text.contains("absorbed"), "{text}");
    // A view later is the view the solve rendered.
    let later = dir.path().join("later.exr");
    ok(&["view", s(&out), "--camera", s(&cam), "--size", "32x32", "-o", s(&later)]);
    assert_eq!(read_rgb(&img), read_rgb(&later));
    ok(&[
        "view",
        s(&out),
        "--camera",
        s(&cam),
        "--size",
        "32x32",
        "--interp",
        "nearest",
        "-o",
        s(&dir.path().join("n.png")),
    ]);
    // Supersampling: S×S rays per pixel, checked.
    ok(&[
        "view",
        s(&out),
        "--camera",
        s(&cam),
        "--size",
        "16x16",
        "--supersample",
        "3",
        "-o",
        s(&dir.path().join("ss.png")),
    ]);
    let e = fails(&[
        "view",
        s(&out),
        "--camera",
        s(&cam),
        "--supersample",
        "0",
        "-o",
        s(&dir.path().join("ss0.png")),
    ]);
    assert!(e.contains("--supersample") && e.contains("outside"), "{e}");
    // A camera path renders frames.
    let frames = dir.path().join("frames");
    ok(&[
        "view",
        s(&out),
        "--path",
        s(&data("cornell-box.path.json")),
        "--size",
        "16x16",
        "-o",
        s(&frames),
    ]);
    assert!(frames.join("frame-00000.png").exists() && frames.join("preview.gif").exists());
    // The slab export is an ordinary light field for lf view.
    let lfp = dir.path().join("c.lf");
    ok(&[
        "export-slabs",
        s(&out),
        "-o",
        s(&lfp),
        "--st",
        "4",
        "--uv",
        "16",
        "--samples",
        "1",
        "--slabs",
        "+z",
    ]);
    // With the solved scene as its geometry proxy.
    let o = run(env!("CARGO_BIN_EXE_lf"), &["info", s(&lfp), "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["proxy"], "exact", "{j}");
    assert_eq!(j["stores_depth"], false, "{j}");
    let view = dir.path().join("slab.exr");
    let o = run(
        env!("CARGO_BIN_EXE_lf"),
        &["view", s(&lfp), "--camera", s(&cam), "--size", "32x32", "-o", s(&view)],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Both show the same scene: the same mean brightness within 25 %
    // (different discretisations of it), clamped as a display would so
    // that the light's few pixels do not decide it.
    let mean = |v: &[Vec3]| v.iter().map(|c| c.min(Vec3::ONE).element_sum()).sum::<f32>() / v.len() as f32;
    let (a, b) = (mean(&read_rgb(&later)), mean(&read_rgb(&view)));
    assert!(a > 0.01 && (a / b - 1.0).abs() < 0.25, "vlf {a} against slabs {b}");
}

#[test]
fn bad_input_gets_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.vlf");
    let obj = data("cornell-box.obj");
    let e = fails(&["solve", s(&obj), "-n", "5000", "-o", s(&out)]);
    assert!(
        e.contains("--n") && e.contains("2..=4096") && e.contains("would need"),
        "{e}"
    );
    let e = fails(&["solve", s(&obj), "-m", "11", "-o", s(&out)]);
    assert!(
        e.contains("--m") && e.contains("1..=10") && e.contains("would need"),
        "{e}"
    );
    // A request beyond the machine's memory is refused with the amount.
    let e = fails(&["solve", s(&obj), "-n", "4096", "-m", "9", "-o", s(&out)]);
    assert!(e.contains("need"), "{e}");
    // --normalize none on a scene outside the unit ball.
    let big = dir.path().join("big.obj");
    std::fs::write(&big, "v -3 0 0\nv 3 0 0\nv 0 3 0\nf 1 2 3\n").unwrap();
    let e = fails(&[
        "solve",
        s(&big),
        "-n",
        "8",
        "-m",
        "2",
        "--normalize",
        "none",
        "-o",
        s(&out),
    ]);
    assert!(e.contains("outside the unit ball"), "{e}");
    // No emitters: ends at once with a warning, and a (black) field.
    let o = ok(&["solve", s(&big), "-n", "8", "-m", "2", "-o", s(&out)]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("no emitters"));
    assert!(out.exists());
    // Truncated and corrupted files, and files that are not .vlf.
    let good = std::fs::read(&out).unwrap();
    let bad = dir.path().join("bad.vlf");
    std::fs::write(&bad, &good[..good.len() - 7]).unwrap();
    let e = fails(&[
        "view",
        s(&bad),
        "--eye",
        "0,0,3",
        "--target",
        "0,0,0",
        "-o",
        s(&dir.path().join("v.png")),
    ]);
    assert!(e.contains("truncated"), "{e}");
    let mut flipped = good.clone();
    let k = flipped.len() - 3;
    flipped[k] ^= 0x40;
    std::fs::write(&bad, &flipped).unwrap();
    let e = fails(&[
        "view",
        s(&bad),
        "--eye",
        "0,0,3",
        "--target",
        "0,0,0",
        "-o",
        s(&dir.path().join("v.png")),
    ]);
    // The last section is the embedded scene's triangles.
    assert!(e.contains("triangle section fails its checksum"), "{e}");
    // `info` checks what it reports: the damaged section is found there too.
    assert!(fails(&["info", s(&bad)]).contains("triangle section fails its checksum"));
    // So is one in each of the other sections: the last byte of each
    // (docs/FORMAT.md: magic, header length u64, CRC u32, the header, then
    // the sections at their offsets from its end).
    let header_len = u64::from_le_bytes(good[8..16].try_into().unwrap());
    let header: serde_json::Value = serde_json::from_slice(&good[20..20 + header_len as usize]).unwrap();
    let sections_at = 20 + header_len;
    for name in ["counts", "t", "radiance", "surfaces"] {
        let sec = &header["sections"][name];
        let end = sections_at + sec["offset"].as_u64().unwrap() + sec["bytes"].as_u64().unwrap() - 1;
        let mut flipped = good.clone();
        flipped[end as usize] ^= 0x40;
        std::fs::write(&bad, &flipped).unwrap();
        let e = fails(&["info", s(&bad)]);
        let what = match name {
            "counts" => "ray counts",
            "surfaces" => "surface section",
            other => other,
        };
        assert!(e.contains(what) && e.contains("checksum"), "{name}: {e}");
    }
    std::fs::write(&bad, b"hello").unwrap();
    assert!(fails(&["info", s(&bad)]).contains("magic bytes are missing"));
    assert!(fails(&["info", s(&obj)]).contains("not a virtual light field (.vlf)"));
    // Output checks happen before the work.
    let e = fails(&["solve", s(&obj), "-n", "8", "-m", "2", "-o", "/nonexistent/dir/x.vlf"]);
    assert!(e.contains("does not exist"), "{e}");
    let e = fails(&[
        "solve",
        s(&obj),
        "-n",
        "8",
        "-m",
        "2",
        "-o",
        s(&out),
        "--camera",
        s(&data("cornell-box.camera.json")),
    ]);
    assert!(e.contains("--image"), "{e}");
}

fn small_solve(scene: &Scene, n: u32, m: u32) -> VirtualLightField {
    let params = SolveParams {
        n,
        m,
        tolerance: 1e-4,
        ..SolveParams::default()
    };
    solve(scene, "test", &params, &NoProgress, &mut |_| {}).unwrap()
}

fn camera(json: &str) -> Camera {
    let spec: CameraSpec = serde_json::from_str(json).unwrap();
    Camera::new(&spec.resolve().unwrap())
}

/// A mirror floor under a small emitter facing down: seen from above, the
/// emitter's reflection appears at its mirror image below the floor, and
/// nowhere else.
#[test]
fn a_mirror_shows_the_emitter_where_geometry_says() {
    let light = Material {
        kd: Vec3::ZERO,
        ke: Vec3::splat(4.0),
        ..Material::default()
    };
    let mirror = Material {
        surface: lightfield::scene::Surface::Mirror,
        kd: Vec3::ZERO,
        ks: Vec3::splat(0.9),
        ..Material::default()
    };
    let (h, e) = (0.4f32, 0.12f32);
    let l = [
        Vec3::new(-e, h, -e),
        Vec3::new(e, h, -e),
        Vec3::new(e, h, e),
        Vec3::new(-e, h, e),
    ];
    let f = 0.6;
    let m = [
        Vec3::new(-f, 0.0, -f),
        Vec3::new(-f, 0.0, f),
        Vec3::new(f, 0.0, f),
        Vec3::new(f, 0.0, -f),
    ];
    // Light faces −y (clockwise seen from above), mirror faces +y.
    let tris = vec![
        [l[0], l[1], l[2]],
        [l[0], l[2], l[3]],
        [m[0], m[1], m[2]],
        [m[0], m[2], m[3]],
    ];
    let scene = Scene::from_triangles(tris, vec![0, 0, 1, 1], vec![light, mirror]).unwrap();
    let params = SolveParams {
        n: 96,
        m: 6,
        normalize: NormalizeMode::None,
        ..SolveParams::default()
    };
    let vlf = solve(&scene, "mirror", &params, &NoProgress, &mut |_| {}).unwrap();
    let eye = Vec3::new(0.0, 0.5, 0.55);
    let image = Vec3::new(0.0, -h, 0.0); // the emitter's centre, mirrored
    let look = |target: Vec3| {
        let ray = lightfield::core::Ray::new(eye, target - eye);
        vlf.nearest_radiance(ray.origin, ray.dir).map_or(0.0, |(c, _)| c.x)
    };
    // Towards the mirror image: the emitter's radiance times Ks.
    let inside: Vec<f32> = [(0.0, 0.0), (0.04, 0.0), (-0.04, 0.03), (0.0, -0.04)]
        .iter()
        .map(|&(x, z)| look(image + Vec3::new(x, 0.0, z)))
        .collect();
    let mean = inside.iter().sum::<f32>() / inside.len() as f32;
    assert!((mean / 3.6 - 1.0).abs() < 0.35, "reflection {inside:?}, expected 3.6");
    // Beside it, on the mirror: black.
    for off in [
        Vec3::new(0.3, 0.0, 0.0),
        Vec3::new(-0.3, 0.0, 0.1),
        Vec3::new(0.0, 0.0, -0.35),
    ] {
        assert!(look(image + off) < 0.05, "{off}: {}", look(image + off));
    }
    // Exact visibility traces the reflection: Ks·Le exactly (to half-float
    // precision) right up to the mirrored emitter's edge, 0 just beyond it.
    let exact = |target: Vec3| {
        let ray = lightfield::core::Ray::new(eye, target - eye);
        lightfield::core::RadianceField::radiance(&vlf, &ray, Filter::Exact).map_or(0.0, |s| s.radiance.x)
    };
    for d in [0.0, 0.5 * e, 0.95 * e] {
        for dir in [Vec3::X, -Vec3::X, Vec3::Z, -Vec3::Z] {
            let v = exact(image + d * dir);
            assert!((v - 3.6).abs() < 0.01, "{d} {dir}: {v}");
        }
    }
    for dir in [Vec3::X, -Vec3::X, Vec3::Z, -Vec3::Z] {
        assert_eq!(exact(image + 1.05 * e * dir), 0.0, "{dir}");
    }
}

/// Views from inside a closed room: the furnace answer Le/(1 − ρ) in every
/// direction, pinhole or lens, from anywhere; and lens settings change an
/// image of a real scene without solving again.
#[test]
fn views_from_inside_and_lens_changes_need_no_resolve() {
    let glow = Material {
        kd: Vec3::splat(0.6),
        ke: Vec3::splat(0.5),
        ..Material::default()
    };
    let p = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
    let c = [
        p(-1., -1., -1.),
        p(1., -1., -1.),
        p(1., 1., -1.),
        p(-1., 1., -1.),
        p(-1., -1., 1.),
        p(1., -1., 1.),
        p(1., 1., 1.),
        p(-1., 1., 1.),
    ];
    let faces = [
        [0, 1, 2, 3],
        [4, 7, 6, 5],
        [0, 4, 5, 1],
        [2, 6, 7, 3],
        [1, 5, 6, 2],
        [0, 3, 7, 4],
    ];
    let tris: Vec<[Vec3; 3]> = faces
        .iter()
        .flat_map(|f| [[c[f[0]], c[f[1]], c[f[2]]], [c[f[0]], c[f[2]], c[f[3]]]])
        .collect();
    let room = Scene::from_triangles(tris, vec![0; 12], vec![glow]).unwrap();
    let vlf = small_solve(&room, 24, 4);
    for json in [
        r#"{"eye": [0.3, -0.2, 0.1], "target": [0, 0, -1], "up": [0, 1, 0], "vfov_deg": 90, "width": 12, "height": 12}"#,
        r#"{"eye": [-0.6, 0.5, 0.7], "target": [1, 1, 1], "up": [0, 0, 1], "vfov_deg": 70, "width": 12, "height": 12, "aperture": 0.2, "focus_distance": 1.0}"#,
    ] {
        for filter in [Filter::Nearest, Filter::Linear] {
            let film = lightfield::core::render_field(
                &vlf,
                &camera(json),
                &ViewOptions {
                    filter,
                    ..Default::default()
                },
            );
            for px in &film.rgb {
                assert!((px.x / 1.25 - 1.0).abs() < 0.02, "{px} against 1.25");
            }
        }
    }
    // Sphereman at low resolution: a camera inside the room; a lens blurs
    // the figure, from the same solution.
    let scene = Scene::load(&data("sphereman.obj")).unwrap();
    let vlf = small_solve(&scene, 48, 4);
    let base =
        r#""eye": [0, 1.3, 1.6], "target": [0, 1.1, 0], "up": [0, 1, 0], "vfov_deg": 60, "width": 24, "height": 24"#;
    let pin = lightfield::core::render_field(&vlf, &camera(&format!("{{{base}}}")), &ViewOptions::default());
    let lens = lightfield::core::render_field(
        &vlf,
        &camera(&format!(r#"{{{base}, "aperture": 0.3, "focus_distance": 4.0}}"#)),
        &ViewOptions::default(),
    );
    assert!(
        pin.rgb.iter().all(|c| c.max_element() > 0.0),
        "a closed, lit room: every pixel sees something"
    );
    assert!(rel_error(&lens.rgb, &pin.rgb) > 0.02, "the lens changed nothing");
}

/// The VLF view of the Cornell box from outside the opening approaches the
/// path tracer's as n and m grow.
#[test]
fn cornell_box_error_shrinks_as_n_and_m_grow() {
    let scene = Scene::load(&data("cornell-box.obj")).unwrap();
    let spec = CameraSpec::from_file(&data("cornell-box.camera.json")).unwrap();
    let small = spec.overridden_by(&CameraSpec {
        width: Some(48),
        height: Some(48),
        ..Default::default()
    });
    let cam = Camera::new(&small.resolve().unwrap());
    let tracer = lightfield::trace::PathTracer::new(&scene, Default::default());
    let (truth, _) = lightfield::trace::render(
        &tracer,
        &cam,
        &lightfield::trace::RenderParams {
            spp: 256,
            ..Default::default()
        },
        &NoProgress,
    );
    let errors: Vec<f32> = [(24, 3), (64, 5)]
        .iter()
        .map(|&(n, m)| {
            let vlf = small_solve(&scene, n, m);
            let film = lightfield::core::render_field(&vlf, &cam, &ViewOptions::default());
            rel_error(&film.rgb, &truth.rgb)
        })
        .collect();
    assert!(errors[1] < 0.8 * errors[0], "relative errors {errors:?}");
}
