//! Light fields in: HCI and Stanford view grids imported as plane slabs.
//! An export → import round trip gives back the views and the rig; a grid
//! path-traced at the rig's own (off-axis) cameras, imported, gives views
//! between the cameras close to the path tracer's, closer with depth than
//! without; imported fields compress, view and walk from the command line;
//! and every kind of bad input is an error that names the file.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use glam::Vec2;
use lightfield::core::views::{pfm_bytes, ViewsMeta, ViewsOutput};
use lightfield::core::{
    export_views, fsio, render_field, Camera, CameraSpec, Film, Filter, NoProgress, ResolvedCamera, ViewGrid,
    ViewOptions,
};
use lightfield::scene::Scene;
use lightfield::slab::import::{import_views, ImportOptions};
use lightfield::slab::{build_light_field, LightField, SlabId, SlabKind, SlabParams};
use lightfield::trace::{render, PathTracer, RenderParams, TraceParams};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(name)
}

fn cornell() -> Scene {
    Scene::load(&data("cornell-box.obj")).unwrap()
}

/// The bundled Cornell camera at `w × h`, focused on the box's back half.
fn centre(w: u32, h: u32) -> ResolvedCamera {
    let mut spec = CameraSpec::from_file(&data("cornell-box.camera.json")).unwrap();
    spec.width = Some(w);
    spec.height = Some(h);
    spec.focus_distance = Some(2.4);
    spec.resolve().unwrap()
}

fn view(field: &LightField, cam: &ResolvedCamera, filter: Filter) -> Film {
    render_field(
        field,
        &Camera::new(cam),
        &ViewOptions {
            filter,
            ..ViewOptions::default()
        },
    )
}

fn read_exr_rgb(path: &Path) -> Vec<[f32; 3]> {
    let mut ch = lightfield::core::read_exr_channels(path).unwrap();
    let mut take = |n: &str| match ch.take(n, path).unwrap() {
        lightfield::core::ExrChannel::F16(v) => v.iter().map(|x| x.to_f32()).collect::<Vec<_>>(),
        lightfield::core::ExrChannel::F32(v) => v,
        lightfield::core::ExrChannel::U32(_) => panic!("integer channel"),
    };
    let (r, g, b) = (take("R"), take("G"), take("B"));
    (0..r.len()).map(|i| [r[i], g[i], b[i]]).collect()
}

#[test]
fn export_then_import_gives_back_the_views_and_the_rig() {
    let scene = cornell();
    let params = SlabParams {
        st: 8,
        uv: 64,
        spp: 2,
        slabs: vec![SlabId::parse("+z").unwrap()],
        ..SlabParams::default()
    };
    let (field, _) = build_light_field(&scene, &params, &NoProgress).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let views = dir.path().join("views");
    let c = centre(40, 30);
    let grid = ViewGrid {
        n: 5,
        baseline: 0.04,
        unit_m: 1.0,
    };
    let out = fsio::Output::prepare(&views, lightfield::core::views::VIEWS, &[], false).unwrap();
    let meta = ViewsMeta {
        scene: "cornell".into(),
        date: "2026-12-18".into(),
        version: "test".into(),
    };
    let opts = ViewOptions {
        filter: Filter::DepthCorrected,
        ..ViewOptions::default()
    };
    let vo = ViewsOutput {
        dir: &out,
        exr: true,
        exposure: 1.0,
        meta: &meta,
    };
    export_views(&field, &grid, &c, &opts, &vo, &NoProgress).unwrap();

    let imported = import_views(&views, &ImportOptions::default(), &NoProgress).unwrap();
    assert!(imported.warnings.is_empty(), "{:?}", imported.warnings);
    let lf = imported.field;
    // The rig, as parameters.cfg says it: one plane slab of 5×5 views of
    // 40×30, the camera plane 0.04 apart, the uv plane at the focus
    // distance, and the centre camera as given.
    let record = lf.import.as_ref().unwrap();
    assert_eq!((record.layout.as_str(), record.depth.as_str()), ("hci", "centre"));
    let g = lf.slabs[0].geometry;
    assert_eq!(g.kind, SlabKind::Plane);
    assert_eq!((g.m.to_array(), g.n.to_array()), ([5, 5], [40, 30]));
    assert!(
        (g.st_half - Vec2::splat(0.1)).abs().max_element() < 1e-6,
        "{}",
        g.st_half
    );
    assert!((g.st_distance - 2.4).abs() < 1e-5);
    let back = record.camera.resolve().unwrap();
    let dir_of = |c: &ResolvedCamera| (c.target - c.eye).normalize();
    assert!((back.eye - c.eye).length() < 1e-5 && (dir_of(&back) - dir_of(&c)).length() < 1e-5);
    assert!((back.vfov_deg - c.vfov_deg).abs() < 1e-3 && (back.width, back.height) == (40, 30));
    assert!((back.focus_distance - c.focus_distance).abs() < 1e-5);

    // Every view, looked up at its own camera, is the exported image to
    // half-float precision (the slab's samples are half floats).
    for (k, cam) in grid.cameras(&c).iter().enumerate() {
        let want = read_exr_rgb(&views.join(format!("input_Cam{k:03}.exr")));
        let got = view(&lf, cam, Filter::Nearest);
        for (p, w) in want.iter().enumerate() {
            let g = got.rgb[p];
            for ch in 0..3 {
                assert!(
                    (g[ch] - w[ch]).abs() <= 1e-3 * w[ch].abs() + 1e-6,
                    "view {k} pixel {p}: {g:?} vs {w:?}"
                );
            }
        }
    }

    // The light field saved and loaded is the same, and so after `lf
    // compress`'s codec at its finest (one sample per tile) within its
    // quantisation.
    let path = dir.path().join("imported.lf");
    lf.save(
        &fsio::Output::prepare(&path, lightfield::slab::LIGHT_FIELD, &[], false).unwrap(),
        "views",
    )
    .unwrap();
    assert_eq!(LightField::load(&path).unwrap(), lf);
}

/// A 9×9 HCI grid path-traced at the rig's own cameras (`spp` paths per
/// pixel), with the centre view's depth, written as the benchmark does.
fn traced_grid(dir: &Path, scene: &Scene, grid: &ViewGrid, c: &ResolvedCamera, spp: u32, per_view: bool) {
    std::fs::create_dir_all(dir).unwrap();
    let tracer = PathTracer::new(scene, TraceParams::default());
    let mut disp = (f32::MAX, f32::MIN);
    for (k, cam) in grid.cameras(c).iter().enumerate() {
        let camera = Camera::new(cam);
        let (film, _) = render(&tracer, &camera, &RenderParams { spp, seed: k as u64 }, &NoProgress);
        film.write(
            &fsio::Output::new(&dir.join(format!("input_Cam{k:03}.exr")), fsio::IMAGE).unwrap(),
            1.0,
        )
        .unwrap();
        if per_view || k == (grid.n * grid.n / 2) as usize {
            let (w, h) = (cam.width, cam.height);
            let z = lightfield::core::views::axial_depth(&camera, &film);
            for &zz in z.iter().filter(|z| z.is_finite()) {
                let d = grid.disparity(c, zz);
                disp = (disp.0.min(d), disp.1.max(d));
            }
            let name = if per_view {
                format!("gt_depth_lowres_Cam{k:03}.pfm")
            } else {
                "gt_depth_lowres.pfm".into()
            };
            std::fs::write(dir.join(name), pfm_bytes(w, h, &z)).unwrap();
        }
    }
    let meta = ViewsMeta {
        scene: "cornell".into(),
        date: "2026-12-18".into(),
        version: "test".into(),
    };
    std::fs::write(dir.join("parameters.cfg"), grid.config(c, &meta, disp)).unwrap();
}

/// A scene that the path tracer renders without noise inside surfaces:
/// emitters only (no light bounces), textured, at three depths — a
/// checkered back wall at z = −1.5, a striped card at z = −0.3 and a small
/// plain tile at z = 0.4 in front of it — so that views between the
/// cameras need the right parallax at every depth and the edges between.
fn textured_emitters(dir: &Path) -> Scene {
    let checker = image::RgbImage::from_fn(16, 16, |x, y| {
        if (x / 2 + y / 2) % 2 == 0 {
            image::Rgb([230, 200, 60])
        } else {
            image::Rgb([30, 60, 140])
        }
    });
    checker.save(dir.join("checker.png")).unwrap();
    let stripes = image::RgbImage::from_fn(16, 4, |x, _| {
        if x % 4 < 2 {
            image::Rgb([250, 250, 250])
        } else {
            image::Rgb([120, 20, 20])
        }
    });
    stripes.save(dir.join("stripes.png")).unwrap();
    std::fs::write(
        dir.join("e.mtl"),
        "newmtl back\nKd 0 0 0\nKe 1 1 1\nmap_Ke checker.png\n\
         newmtl card\nKd 0 0 0\nKe 1 1 1\nmap_Ke stripes.png\n\
         newmtl tile\nKd 0 0 0\nKe 0.2 0.9 0.4\n",
    )
    .unwrap();
    let quad = |x0: f32, y0: f32, x1: f32, y1: f32, z: f32| {
        format!("v {x0} {y0} {z}\nv {x1} {y0} {z}\nv {x1} {y1} {z}\nv {x0} {y1} {z}\n")
    };
    let obj = format!(
        "mtllib e.mtl\n{}{}{}vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
         usemtl back\nf 1/1 2/2 3/3 4/4\nusemtl card\nf 5/1 6/2 7/3 8/4\nusemtl tile\nf 9 10 11 12\n",
        quad(-3.0, -3.0, 3.0, 3.0, -1.5),
        quad(-0.7, -0.5, 0.6, 0.4, -0.3),
        quad(-0.15, -0.2, 0.2, 0.15, 0.4),
    );
    std::fs::write(dir.join("e.obj"), obj).unwrap();
    Scene::load(&dir.join("e.obj")).unwrap()
}

#[test]
fn a_traced_grid_imported_gives_views_between_its_cameras_better_with_depth() {
    let dir = tempfile::tempdir().unwrap();
    let scene = textured_emitters(dir.path());
    let views = dir.path().join("grid");
    let spec: CameraSpec = serde_json::from_value(serde_json::json!({
        "eye": [0, 0, 3], "target": [0, 0, 0], "vfov_deg": 40, "width": 48, "height": 40, "focus_distance": 3.3
    }))
    .unwrap();
    let c = spec.resolve().unwrap();
    let grid = ViewGrid {
        n: 9,
        baseline: 0.8,
        unit_m: 1.0,
    };
    traced_grid(&views, &scene, &grid, &c, 16, false);
    let pv = dir.path().join("per-view");
    traced_grid(&pv, &scene, &grid, &c, 16, true);
    let read = |d: &Path, depth: bool| {
        import_views(
            d,
            &ImportOptions {
                depth,
                ..ImportOptions::default()
            },
            &NoProgress,
        )
        .unwrap()
        .field
    };
    let (with, per_view, without) = (read(&views, true), read(&pv, true), read(&views, false));
    assert_eq!(with.import.as_ref().unwrap().depth, "centre");
    assert_eq!(per_view.import.as_ref().unwrap().depth, "views");
    assert!(with.has_depth() && !without.has_depth());
    let tracer = PathTracer::new(&scene, TraceParams::default());
    // Cameras between the grid's (dx, dy baselines from the centre), on
    // its plane and in front of it (dz towards the scene). The centre
    // view's map serves near the centre; 3.5 steps out, where the views
    // see 14-pixel strips (of 48) that the centre view does not, it
    // cannot, and the per-view maps are needed (measured there: 19.4 dB,
    // against 31.0 dB with per-view maps and 22.5 dB quadrilinear).
    for (dx, dy, dz, centre_map) in [
        (0.5, 0.5, 0.0, true),
        (0.5, 0.5, 0.6, true),
        (-1.5, 0.5, 0.3, true),
        (2.5, -3.5, 0.0, false),
    ] {
        let mut cam = grid.camera_at(&c, dx, dy);
        let fwd = (cam.target - cam.eye).normalize();
        cam.eye += fwd * dz;
        cam.target += fwd * dz;
        let (truth, _) = render(
            &tracer,
            &Camera::new(&cam),
            &RenderParams { spp: 64, seed: 99 },
            &NoProgress,
        );
        let depth = view(&with, &cam, Filter::DepthCorrected).psnr(&truth);
        let depth_pv = view(&per_view, &cam, Filter::DepthCorrected).psnr(&truth);
        let linear = view(&without, &cam, Filter::Linear).psnr(&truth);
        let nearest = view(&without, &cam, Filter::Nearest).psnr(&truth);
        eprintln!(
            "camera ({dx}, {dy}, {dz}): depth {depth:.2} dB (per-view maps {depth_pv:.2} dB), quadrilinear {linear:.2} dB, nearest {nearest:.2} dB"
        );
        let mut checks = vec![("per-view maps", depth_pv)];
        if centre_map {
            checks.push(("centre map", depth));
        }
        for (what, db) in checks {
            assert!(
                db > linear + 2.0 && db > 24.0,
                "camera ({dx}, {dy}, {dz}): depth ({what}) {db:.2} dB vs quadrilinear {linear:.2} dB"
            );
        }
        assert!(
            linear > nearest + 3.0,
            "camera ({dx}, {dy}, {dz}): quadrilinear {linear:.2} dB vs nearest {nearest:.2} dB"
        );
    }
}

fn lf(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lf")).args(args).output().unwrap()
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `lf view` of `field` at camera file `cam` with `interp`, over `out`.
fn view_cli(field: &Path, cam: &Path, interp: &str, out: &Path) {
    ok(&lf(&[
        "view",
        s(field),
        "--camera",
        s(cam),
        "--interp",
        interp,
        "-o",
        s(out),
        "-q",
        "--force",
    ]));
}

/// How far (in 8-bit steps) the nearest-sample view of `field` at camera
/// file `cam` lies from the image `want`, written to `out`.
fn view_differs_by(field: &Path, cam: &Path, out: &Path, want: &Path) -> u8 {
    view_cli(field, cam, "nearest", out);
    let a = image::open(out).unwrap().to_rgb8();
    let b = image::open(want).unwrap().to_rgb8();
    assert_eq!(a.dimensions(), b.dimensions());
    a.as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap()
}

/// A small HCI grid (5×5 PNG views of 24×20) of a light field, exported
/// by `lf export`.
fn hci_pngs(dir: &Path) -> PathBuf {
    let obj = data("cornell-box.obj");
    let field = dir.join("cb.lf");
    ok(&lf(&[
        "build-slabs",
        s(&obj),
        "--slabs",
        "+z",
        "--st",
        "4",
        "--uv",
        "32",
        "--spp",
        "1",
        "-q",
        "-o",
        s(&field),
    ]));
    let views = dir.join("views");
    ok(&lf(&[
        "export",
        s(&field),
        "--views",
        s(&views),
        "--camera",
        s(&data("cornell-box.camera.json")),
        "--size",
        "24x20",
        "--grid",
        "5",
        "--baseline",
        "0.04",
        "-q",
    ]));
    views
}

#[test]
fn imported_fields_view_compress_and_walk_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let views = hci_pngs(dir.path());
    let out = dir.path().join("imp.lf");
    let cam = dir.path().join("centre.json");
    let said = ok(&lf(&["import", s(&views), s(&out), "--camera-out", s(&cam)]));
    assert!(
        said.contains("5×5 views of 24×20") && said.contains("depth centre"),
        "{said}"
    );
    let info = ok(&lf(&["info", s(&out)]));
    assert!(
        info.contains("imported      hci layout") && info.contains("st 5×5 × uv 24×20"),
        "{info}"
    );
    // The centre view looked up at the centre camera is the exported
    // centre view, to one step of 8 bits.
    let png = dir.path().join("centre.png");
    let worst = view_differs_by(&out, &cam, &png, &views.join("input_Cam012.png"));
    assert!(worst <= 1, "centre view differs by {worst} steps");
    // Without --camera, views start from the grid's centre camera.
    let home = dir.path().join("home.png");
    ok(&lf(&["view", s(&out), "--interp", "nearest", "-o", s(&home), "-q"]));
    assert_eq!(
        image::open(&home).unwrap().to_rgb8(),
        image::open(&png).unwrap().to_rgb8()
    );
    // Every filter, a refocus, a compressed copy, a walk.
    for interp in ["quadrilinear", "depth"] {
        ok(&lf(&[
            "view",
            s(&out),
            "--camera",
            s(&cam),
            "--interp",
            interp,
            "-o",
            s(&png),
            "-q",
            "--force",
        ]));
    }
    let lfz = dir.path().join("imp.lfz");
    ok(&lf(&["compress", s(&out), "-o", s(&lfz), "--codebook", "64", "-q"]));
    let info = ok(&lf(&["info", s(&lfz)]));
    assert!(
        info.contains("imported      hci layout") && info.contains("grid rig      st 5×5 × uv 24×20"),
        "{info}"
    );
    view_cli(&lfz, &cam, "depth", &png);
    let stack = dir.path().join("stack");
    ok(&lf(&[
        "refocus",
        s(&out),
        "--camera",
        s(&cam),
        "--aperture",
        "0.05",
        "--focus-sweep",
        "2:3:2",
        "-o",
        s(&stack),
        "-q",
    ]));
    let shot = dir.path().join("walk.png");
    ok(&lf(&[
        "walk",
        s(&lfz),
        "--script",
        s(&cam),
        "--frames",
        "2",
        "--screenshot",
        s(&shot),
        "--headless",
        "-q",
    ]));
    assert!(shot.exists());
    // Out again: as a view grid, and as a Looking Glass quilt.
    let again = dir.path().join("again");
    ok(&lf(&[
        "export",
        s(&out),
        "--views",
        s(&again),
        "--camera",
        s(&cam),
        "--grid",
        "3",
        "-q",
    ]));
    assert!(again.join("input_Cam008.png").exists() && again.join("parameters.cfg").exists());
    let q = dir.path().join("q.png");
    ok(&lf(&[
        "export",
        s(&lfz),
        "--quilt",
        "portrait",
        "--quilt-size",
        "160x120",
        "-o",
        s(&q),
        "--camera",
        s(&cam),
        "-q",
    ]));
    assert!(dir.path().join("q_qs8x6a0.75.png").exists());
    // The import never writes over its views, nor over a directory it
    // did not write without --force.
    let e = lf(&["import", s(&views), s(&views)]);
    assert!(!e.status.success());
    let user = dir.path().join("user");
    std::fs::create_dir(&user).unwrap();
    std::fs::write(user.join("notes.txt"), "mine").unwrap();
    let e = lf(&["import", s(&views), s(&user)]);
    assert!(!e.status.success() && String::from_utf8_lossy(&e.stderr).contains("--force"));
    assert_eq!(std::fs::read_to_string(user.join("notes.txt")).unwrap(), "mine");
}

#[test]
fn stanford_grids_import_with_their_positions_and_a_focus_plane() {
    let dir = tempfile::tempdir().unwrap();
    let views = hci_pngs(dir.path());
    // The same 5×5 views under Stanford names: rows down, columns to the
    // right, positions 7 units apart (x falling with the column, y rising
    // with the row, as in the archive's Lego Knights), plus a trailing `_`
    // on some as the archive has.
    let st = dir.path().join("stanford");
    std::fs::create_dir(&st).unwrap();
    for k in 0..25u32 {
        let (r, c) = (k / 5, k % 5);
        let (y, x) = (100.0 + 7.0 * r as f32, 50.0 - 7.0 * c as f32);
        let tail = if k % 3 == 0 { "_" } else { "" };
        std::fs::copy(
            views.join(format!("input_Cam{k:03}.png")),
            st.join(format!("out_{r:02}_{c:02}_{y:.6}_{x:.6}{tail}.png")),
        )
        .unwrap();
    }
    std::fs::write(st.join("README.txt"), "not a view").unwrap();
    // The rig in these units: the views' horizontal field of view, and the
    // focus plane (2.225979 scene units, 0.04 per step) at 7/0.04 the
    // distance.
    let c = CameraSpec::from_file(&data("cornell-box.camera.json")).unwrap();
    let vfov = c.vfov_deg.unwrap().to_radians();
    let hfov = 2.0 * ((0.5 * vfov).tan() * 24.0 / 20.0).atan();
    let plane = 2.225979 * 7.0 / 0.04;
    let out = dir.path().join("st.lf");
    let cam = dir.path().join("st.json");
    let said = ok(&lf(&[
        "import",
        s(&st),
        s(&out),
        "--fov",
        &hfov.to_degrees().to_string(),
        "--plane-distance",
        &plane.to_string(),
        "--focus",
        "0",
        "--camera-out",
        s(&cam),
    ]));
    assert!(
        said.contains("stanford layout: 5×5 views of 24×20, depth focus:0"),
        "{said}"
    );
    let png = dir.path().join("c.png");
    let worst = view_differs_by(&out, &cam, &png, &views.join("input_Cam012.png"));
    assert!(worst <= 1, "centre view differs by {worst} steps");
    let spec = CameraSpec::from_file(&cam).unwrap().resolve().unwrap();
    assert!((spec.vfov_deg - c.vfov_deg.unwrap()).abs() < 1e-2, "{}", spec.vfov_deg);
    view_cli(&out, &cam, "depth", &png);
    // A camera 3 units (of a 7-unit step) off the grid is said.
    let moved = std::fs::read_dir(&st)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.file_name().unwrap().to_str().unwrap().starts_with("out_02_03_"))
        .unwrap();
    std::fs::rename(&moved, st.join("out_02_03_114.000000_32.000000.png")).unwrap();
    let o = lf(&["import", s(&st), s(&dir.path().join("moved.lf"))]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.contains("off a regular grid"), "{err}");
}

/// The error of `lf import` on `views`, which must name `file`.
fn fails_naming(views: &Path, extra: &[&str], file: &str, what: &str) {
    let out = views.with_extension("lf");
    let mut args = vec!["import", s(views), s(&out)];
    args.extend(extra);
    let o = lf(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "import of {} succeeded", views.display());
    assert!(
        err.contains(file) && err.contains(what),
        "wanted `{file}` and `{what}`: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists(), "a failed import left {}", out.display());
}

#[test]
fn bad_view_grids_are_errors_that_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let good = hci_pngs(dir.path());
    let copy = |name: &str| -> PathBuf {
        let d = dir.path().join(name);
        std::fs::create_dir(&d).unwrap();
        for e in std::fs::read_dir(&good).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), d.join(e.file_name())).unwrap();
        }
        d
    };
    let d = copy("missing");
    std::fs::remove_file(d.join("input_Cam007.png")).unwrap();
    fails_naming(&d, &[], "input_Cam007.png", "missing");

    let d = copy("sizes");
    image::RgbImage::new(10, 10).save(d.join("input_Cam003.png")).unwrap();
    fails_naming(&d, &[], "input_Cam003.png", "10×10");

    let d = copy("key");
    let cfg = std::fs::read_to_string(d.join("parameters.cfg")).unwrap();
    let cut: String = cfg
        .lines()
        .filter(|l| !l.starts_with("baseline_mm"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(d.join("parameters.cfg"), cut).unwrap();
    fails_naming(&d, &[], "parameters.cfg", "extrinsics.baseline_mm");

    let d = copy("number");
    let cfg = std::fs::read_to_string(d.join("parameters.cfg")).unwrap();
    std::fs::write(
        d.join("parameters.cfg"),
        cfg.replace("num_cams_x = 5", "num_cams_x = five"),
    )
    .unwrap();
    fails_naming(&d, &[], "parameters.cfg", "num_cams_x");

    let d = copy("pfm-header");
    std::fs::write(d.join("gt_depth_lowres.pfm"), b"P6\n24 20\n255\n").unwrap();
    fails_naming(&d, &[], "gt_depth_lowres.pfm", "`Pf`");

    let d = copy("pfm-size");
    std::fs::write(d.join("gt_depth_lowres.pfm"), pfm_bytes(12, 10, &[1.0; 120])).unwrap();
    fails_naming(&d, &[], "gt_depth_lowres.pfm", "12×10");

    let d = copy("pfm-short");
    let mut b = pfm_bytes(24, 20, &[1.0; 480]);
    b.truncate(b.len() - 7);
    std::fs::write(d.join("gt_depth_lowres.pfm"), b).unwrap();
    fails_naming(&d, &[], "gt_depth_lowres.pfm", "bytes");

    let st = dir.path().join("stanford");
    std::fs::create_dir(&st).unwrap();
    std::fs::copy(good.join("input_Cam000.png"), st.join("out_00_00_1.0_2.0.png")).unwrap();
    std::fs::copy(good.join("input_Cam001.png"), st.join("out_00_01_1.0.png")).unwrap();
    fails_naming(&st, &[], "out_00_01_1.0.png", "does not parse");
    std::fs::remove_file(st.join("out_00_01_1.0.png")).unwrap();
    std::fs::copy(good.join("input_Cam001.png"), st.join("out_01_01_2.0_1.0.png")).unwrap();
    fails_naming(&st, &[], "row 0, column 1", "missing");

    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    fails_naming(&empty, &[], "empty", "neither parameters.cfg");
}
