//! End-to-end runs of the `lf` binary on temporary directories: the whole
//! pipeline against the path tracer, determinism across thread counts, and
//! every kind of bad input giving its error and a non-zero exit status.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lightfield::core::{read_exr_channels, ExrChannel, Film};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(name)
}

fn lf(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lf"))
        .args(args)
        .output()
        .expect("lf runs")
}

fn ok(args: &[&str]) -> Output {
    let out = lf(args);
    assert!(
        out.status.success(),
        "lf {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs lf expecting failure; returns stderr.
fn fails(args: &[&str]) -> String {
    let out = lf(args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "lf {args:?} should fail");
    assert!(!err.contains("panicked"), "lf {args:?} panicked:\n{err}");
    err
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn read_film(path: &Path) -> Film {
    let mut ch = read_exr_channels(path).unwrap();
    let mut get = |n: &str| match ch.take(n, path).unwrap() {
        ExrChannel::F32(v) => v,
        ExrChannel::F16(v) => v.into_iter().map(|x| x.to_f32()).collect(),
        ExrChannel::U32(_) => panic!("channel {n} holds integers"),
    };
    let (r, g, b) = (get("R"), get("G"), get("B"));
    let rgb = r
        .iter()
        .zip(&g)
        .zip(&b)
        .map(|((r, g), b)| glam::Vec3::new(*r, *g, *b))
        .collect();
    Film {
        width: ch.width as u32,
        height: ch.height as u32,
        rgb,
        depth: None,
    }
}

#[test]
fn build_info_view_matches_the_path_tracer() {
    let dir = tempfile::tempdir().unwrap();
    let lfp = dir.path().join("cornell.lf");
    let cam = data("cornell-box.camera.json");
    ok(&[
        "build-slabs",
        s(&data("cornell-box.obj")),
        "-o",
        s(&lfp),
        "--st",
        "16",
        "--uv",
        "64",
        "--spp",
        "4",
        "--slabs",
        "+z",
        "-q",
    ]);

    let info = ok(&["info", s(&lfp), "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(j["st"], 16);
    assert_eq!(j["uv"], 64);
    assert_eq!(j["slabs"], serde_json::json!(["+z"]));
    assert_eq!(j["samples"], 16 * 16 * 64 * 64);
    // RGB f32, depth f32, packed surface u32.
    assert_eq!(j["memory_bytes"], 16 * 16 * 64 * 64 * (12 + 4 + 4));
    assert_eq!(j["denoise"], "views:1+image", "denoising is on by default");
    let human = ok(&["info", s(&lfp)]);
    assert!(String::from_utf8_lossy(&human.stdout).contains("st × uv"));

    let view = dir.path().join("view.exr");
    let truth = dir.path().join("truth.exr");
    ok(&[
        "render",
        s(&data("cornell-box.obj")),
        "--camera",
        s(&cam),
        "--size",
        "64x64",
        "--spp",
        "256",
        "-o",
        s(&truth),
        "-q",
    ]);
    for filter in ["nearest", "quadrilinear", "depth"] {
        ok(&[
            "view",
            s(&lfp),
            "--camera",
            s(&cam),
            "--size",
            "64x64",
            "--interp",
            filter,
            "-o",
            s(&view),
            "-q",
        ]);
        let (v, t) = (read_film(&view), read_film(&truth));
        let psnr = v.psnr(&t);
        // A baseline that knows only the mean colour of the true image: any
        // geometric error (a flipped, shifted or wrongly blended view) falls
        // to about its level.
        let mean = t.rgb.iter().copied().sum::<glam::Vec3>() / t.rgb.len() as f32;
        let flat = Film {
            rgb: vec![mean; t.rgb.len()],
            ..t.clone()
        };
        let baseline = flat.psnr(&t);
        // The same view mirrored left–right (red and green walls swapped).
        let w = v.width as usize;
        let mirrored = Film {
            rgb: (0..v.rgb.len()).map(|i| v.rgb[i - i % w + (w - 1 - i % w)]).collect(),
            ..v.clone()
        };
        let wrong = mirrored.psnr(&t);
        eprintln!("{filter}: PSNR {psnr:.2} dB, flat {baseline:.2} dB, mirrored {wrong:.2} dB");
        assert!(
            psnr > 22.0 && psnr > baseline + 4.0 && psnr > wrong + 2.0,
            "{filter}: PSNR {psnr:.2} dB (flat {baseline:.2} dB, mirrored {wrong:.2} dB)"
        );
    }
    ok(&[
        "view",
        s(&lfp),
        "--camera",
        s(&cam),
        "--size",
        "32x32",
        "-o",
        s(&dir.path().join("v.png")),
        "-q",
    ]);
    assert!(image::open(dir.path().join("v.png")).unwrap().width() == 32);
}

#[test]
fn builds_are_bit_identical_with_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.lf"), dir.path().join("b.lf"));
    for (threads, out) in [("1", &a), ("2", &b)] {
        ok(&[
            "build-slabs",
            s(&data("cornell-box-mirror.obj")),
            "-o",
            s(out),
            "--st",
            "4",
            "--uv",
            "16",
            "--spp",
            "2",
            "--threads",
            threads,
            "-q",
        ]);
    }
    for entry in std::fs::read_dir(&a).unwrap() {
        let name = entry.unwrap().file_name();
        assert_eq!(
            std::fs::read(a.join(&name)).unwrap(),
            std::fs::read(b.join(&name)).unwrap(),
            "{name:?} differs"
        );
    }
    assert_eq!(
        std::fs::read_dir(&a).unwrap().count(),
        8,
        "manifest + 6 slabs + the geometry proxy"
    );
}

#[test]
fn bad_scenes_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = s(&d.join("x.lf")).to_string();
    let e = fails(&["build-slabs", s(&d.join("missing.obj")), "-o", &out]);
    assert!(e.contains("missing.obj"), "{e}");

    std::fs::write(d.join("bad.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 zero\nf 1 2 3\n").unwrap();
    let e = fails(&["build-slabs", s(&d.join("bad.obj")), "-o", &out]);
    assert!(e.contains("bad.obj:3:"), "{e}");

    std::fs::write(d.join("nan.obj"), "v 0 0 0\nv 1 NaN 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let e = fails(&[
        "render",
        s(&d.join("nan.obj")),
        "--eye",
        "0,0,3",
        "--target",
        "0,0,0",
        "-o",
        s(&d.join("a.png")),
    ]);
    assert!(e.contains("nan.obj:2:") && e.contains("not finite"), "{e}");

    // Missing MTL and no emitters: warnings, then the job runs.
    std::fs::write(
        d.join("nomtl.obj"),
        "mtllib gone.mtl\nv -1 -1 0\nv 1 -1 0\nv 0 1 0\nv 5 5 5\nusemtl a\nf 1 2 3\nf 4 4 4\n",
    )
    .unwrap();
    let o = ok(&[
        "render",
        s(&d.join("nomtl.obj")),
        "--eye",
        "0,0,3",
        "--target",
        "0,0,0",
        "--size",
        "8x8",
        "--spp",
        "1",
        "-o",
        s(&d.join("a.png")),
    ]);
    let w = String::from_utf8_lossy(&o.stderr);
    assert!(
        w.contains("gone.mtl") && w.contains("no emitters") && w.contains("1 degenerate"),
        "{w}"
    );
}

#[test]
fn bad_parameters_and_cameras_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = data("cornell-box.obj");
    let out = s(&d.join("x.lf")).to_string();
    for (flag, value, range) in [
        ("--st", "0", "1..=256"),
        ("--uv", "100000", "1..=4096"),
        ("--spp", "0", "1..=65536"),
    ] {
        let e = fails(&["build-slabs", s(&scene), "-o", &out, flag, value]);
        assert!(e.contains(flag) && e.contains(range), "{e}");
    }
    // 6 slabs × 256² × 4096² samples × 16 B: far beyond this machine.
    let e = fails(&["build-slabs", s(&scene), "-o", &out, "--st", "256", "--uv", "4096"]);
    assert!(e.contains("needs about") && e.contains("available"), "{e}");
    assert!(!d.join("x.lf").exists());

    // Camera files: a missing field, a field of the wrong type.
    for (name, text, expect) in [
        (
            "nofield.json",
            r#"{"target": [0, 0, 0], "vfov_deg": 40}"#,
            ["eye", "missing"],
        ),
        (
            "wrongtype.json",
            r#"{"eye": [0, 0, 3], "target": [0, 0, 0], "width": "wide"}"#,
            ["width", "string"],
        ),
    ] {
        std::fs::write(d.join(name), text).unwrap();
        let png = d.join("a.png");
        let e = fails(&["render", s(&scene), "--camera", s(&d.join(name)), "-o", s(&png)]);
        assert!(expect.iter().all(|x| e.contains(x)), "{name}: {e}");
    }
    // Camera flags and outputs.
    let no_dir = d.join("no/such/dir/a.png");
    for (extra, expect) in [
        (
            vec!["--size", "0x10", "-o", s(&d.join("a.png"))],
            vec!["width", "1..=16384"],
        ),
        (vec!["-o", s(&d.join("a.jpg"))], vec![".exr", ".png"]),
        (vec!["-o", s(&no_dir)], vec!["does not exist"]),
    ] {
        let mut args = vec!["render", s(&scene), "--eye", "0,0,3", "--target", "0,0,0"];
        args.extend(&extra);
        let e = fails(&args);
        assert!(expect.iter().all(|x| e.contains(x)), "{extra:?}: {e}");
    }
}

#[test]
fn damaged_light_fields_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = d.join("good.lf");
    ok(&[
        "build-slabs",
        s(&data("cornell-box.obj")),
        "-o",
        s(&good),
        "--st",
        "4",
        "--uv",
        "8",
        "--spp",
        "1",
        "--slabs",
        "+z,-z",
        "-q",
    ]);
    let cam = data("cornell-box.camera.json");
    let copy = |name: &str| {
        let p = d.join(name);
        std::fs::create_dir(&p).unwrap();
        for e in std::fs::read_dir(&good).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), p.join(e.file_name())).unwrap();
        }
        p
    };
    let view = |p: &Path| {
        fails(&[
            "view",
            s(p),
            "--camera",
            s(&cam),
            "--size",
            "8x8",
            "-o",
            s(&d.join("v.png")),
        ])
    };

    let t = copy("truncated.lf");
    let f = t.join("slab+z.exr");
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    let e = view(&t);
    assert!(e.contains("slab+z.exr") && e.contains("truncated"), "{e}");

    let c = copy("corrupt.lf");
    let f = c.join("slab-z.exr");
    let mut bytes = std::fs::read(&f).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x5a;
    std::fs::write(&f, &bytes).unwrap();
    let e = view(&c);
    assert!(e.contains("checksum"), "{e}");

    let m = copy("manifest.lf");
    std::fs::write(
        m.join("manifest.json"),
        "{\"format\": \"lf-slabs\", \"version\": 1, \"st\": ",
    )
    .unwrap();
    let e = view(&m);
    assert!(e.contains("manifest"), "{e}");

    let v = copy("version.lf");
    let text = std::fs::read_to_string(v.join("manifest.json"))
        .unwrap()
        .replace("\"version\": 5", "\"version\": 99");
    std::fs::write(v.join("manifest.json"), text).unwrap();
    let e = fails(&["info", s(&v)]);
    assert!(e.contains("version 99"), "{e}");

    let e = view(&d.join("nothing.lf"));
    assert!(e.contains("not a light-field directory"), "{e}");

    // A camera inside the scene's box is warned about, not silently accepted.
    let o = ok(&[
        "view",
        s(&good),
        "--eye",
        "0,0,0.2",
        "--target",
        "0,0,-1",
        "--size",
        "8x8",
        "-o",
        s(&d.join("in.png")),
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("inside the scene's box"));
}

#[test]
fn failed_writes_leave_existing_outputs_intact() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let img = d.join("a.png");
    std::fs::write(&img, b"previous").unwrap();
    // The scene fails to load after the output check: nothing is written.
    fails(&[
        "render",
        s(&d.join("none.obj")),
        "--eye",
        "0,0,3",
        "--target",
        "0,0,0",
        "-o",
        s(&img),
    ]);
    assert_eq!(std::fs::read(&img).unwrap(), b"previous");
    let names: Vec<_> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 1, "stray files: {names:?}");
}

/// A small +z light field of the Cornell box, built once per test.
fn small_light_field(dir: &Path) -> PathBuf {
    let lfp = dir.join("small.lf");
    ok(&[
        "build-slabs",
        s(&data("cornell-box.obj")),
        "-o",
        s(&lfp),
        "--st",
        "4",
        "--uv",
        "32",
        "--spp",
        "1",
        "--slabs",
        "+z",
        "-q",
    ]);
    lfp
}

fn pixels(path: &Path) -> Vec<u8> {
    image::open(path).unwrap().to_rgb8().into_raw()
}

#[test]
fn camera_paths_render_frames_that_pass_through_every_keyframe() {
    let dir = tempfile::tempdir().unwrap();
    let lfp = small_light_field(dir.path());
    let path = dir.path().join("path.json");
    std::fs::write(
        &path,
        r#"{"fps": 4, "width": 24, "height": 20, "keyframes": [
            {"time": 0, "eye": [-0.5, 0.1, 2.4], "target": [0, 0, 0]},
            {"time": 1, "eye": [0.3, 0.2, 2.2], "target": [0, 0.05, 0], "vfov_deg": 30},
            {"time": 1.5, "eye": [0.6, 0.0, 2.6], "target": [0, 0, 0]}]}"#,
    )
    .unwrap();
    let frames = dir.path().join("frames");
    let out = ok(&["view", s(&lfp), "--path", s(&path), "-o", s(&frames)]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("frames/s"));
    // 1.5 s at 4 frames/s: frames at 0, 0.25, …, 1.5.
    let mut names: Vec<String> = std::fs::read_dir(&frames)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    let expect: Vec<String> = (0..7)
        .map(|n| format!("frame-{n:05}.png"))
        .chain(["preview.gif".to_string()])
        .collect();
    assert_eq!(names, expect);
    let gif = std::fs::File::open(frames.join("preview.gif")).unwrap();
    let decoder = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(gif)).unwrap();
    assert_eq!(image::AnimationDecoder::into_frames(decoder).count(), 7);
    // Frame 4 is at t = 1: keyframe 1 exactly, as `lf view` renders it at
    // the frames' one ray per pixel.
    let k1 = dir.path().join("k1.png");
    ok(&[
        "view",
        s(&lfp),
        "--supersample",
        "1",
        "--eye",
        "0.3,0.2,2.2",
        "--target",
        "0,0.05,0",
        "--fov",
        "30",
        "--size",
        "24x20",
        "-o",
        s(&k1),
        "-q",
    ]);
    assert_eq!(pixels(&frames.join("frame-00004.png")), pixels(&k1));
    assert_ne!(pixels(&frames.join("frame-00003.png")), pixels(&k1));

    // A previous frame directory is replaced; one holding anything else
    // needs --force, and is left alone without it.
    ok(&["view", s(&lfp), "--path", s(&path), "-o", s(&frames), "-q"]);
    std::fs::write(frames.join("notes.txt"), b"mine").unwrap();
    let err = fails(&["view", s(&lfp), "--path", s(&path), "-o", s(&frames), "-q"]);
    assert!(
        err.contains("is not a frame directory") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read(frames.join("notes.txt")).unwrap(), b"mine");
    ok(&["view", s(&lfp), "--path", s(&path), "-o", s(&frames), "-q", "--force"]);
    assert!(!frames.join("notes.txt").exists());

    // Two identical keyframes: every frame the same.
    std::fs::write(
        &path,
        r#"{"fps": 3, "width": 16, "height": 16, "keyframes": [
            {"time": 0, "eye": [0.2, 0.1, 2.4], "target": [0, 0, 0]},
            {"time": 1, "eye": [0.2, 0.1, 2.4], "target": [0, 0, 0]}]}"#,
    )
    .unwrap();
    let still = dir.path().join("still");
    ok(&["view", s(&lfp), "--path", s(&path), "-o", s(&still), "-q"]);
    let first = pixels(&still.join("frame-00000.png"));
    for n in 1..4 {
        assert_eq!(pixels(&still.join(format!("frame-{n:05}.png"))), first, "frame {n}");
    }

    // Bad path files name the keyframe and field.
    for (json, want) in [
        (
            r#"{"keyframes": [{"time": 0, "eye": [0,0,3], "target": [0,0,0]}]}"#,
            "at least two keyframes",
        ),
        (
            r#"{"keyframes": [{"time": 1, "eye": [0,0,3], "target": [0,0,0]}, {"time": 0.5, "eye": [0,0,3], "target": [0,0,0]}]}"#,
            "keyframe 1: time 0.5 is not after",
        ),
        (
            r#"{"keyframes": [{"time": 0, "eye": [0,0,3], "target": [0,0,0]}, {"time": 1, "target": [0,0,0]}]}"#,
            "keyframe 1: field `eye` is missing",
        ),
        ("{\"keyframes\": [", "path.json"),
    ] {
        std::fs::write(&path, json).unwrap();
        let err = fails(&[
            "view",
            s(&lfp),
            "--path",
            s(&path),
            "-o",
            s(&dir.path().join("bad")),
            "-q",
        ]);
        assert!(err.contains(want), "{json}: {err}");
        assert!(!dir.path().join("bad").exists());
    }
}

#[test]
fn apertures_refocus_and_their_bad_values() {
    let dir = tempfile::tempdir().unwrap();
    let lfp = small_light_field(dir.path());
    let cam = data("cornell-box.camera.json");
    let stack = dir.path().join("stack");
    ok(&[
        "refocus",
        s(&lfp),
        "--camera",
        s(&cam),
        "--size",
        "24x24",
        "--aperture",
        "0.1",
        "--focus-sweep",
        "1.8:2.6:3",
        "-o",
        s(&stack),
        "-q",
    ]);
    let index: serde_json::Value = serde_json::from_slice(&std::fs::read(stack.join("stack.json")).unwrap()).unwrap();
    let entries = index.as_array().unwrap();
    assert_eq!(entries.len(), 3);
    for (n, (e, f)) in entries.iter().zip([1.8, 2.2, 2.6]).enumerate() {
        assert_eq!(e["file"], format!("focus-{n:03}.png"));
        assert!((e["focus_distance"].as_f64().unwrap() - f).abs() < 1e-5);
        assert_eq!(
            image::open(stack.join(format!("focus-{n:03}.png"))).unwrap().width(),
            24
        );
    }
    // Refocusing moves the sharp plane: the images differ.
    assert_ne!(
        pixels(&stack.join("focus-000.png")),
        pixels(&stack.join("focus-002.png"))
    );

    let bad = dir.path().join("bad");
    let err = fails(&[
        "refocus",
        s(&lfp),
        "--camera",
        s(&cam),
        "--focus-sweep",
        "1:2:3",
        "-o",
        s(&bad),
        "-q",
    ]);
    assert!(err.contains("--aperture"), "{err}");
    for sweep in ["1:2", "1:x:3", "-1:2:3", "1:2:0"] {
        let err = fails(&[
            "refocus",
            s(&lfp),
            "--camera",
            s(&cam),
            "--aperture",
            "0.1",
            "--focus-sweep",
            sweep,
            "-o",
            s(&bad),
            "-q",
        ]);
        assert!(err.contains("focus-sweep") || err.contains(sweep), "{sweep}: {err}");
    }
    let v = dir.path().join("v.png");
    for (flag, value, want) in [
        ("--aperture", "-0.1", "aperture"),
        ("--aperture", "inf", "aperture"),
        ("--focus", "0", "focus_distance"),
        ("--focus", "nan", "focus_distance"),
    ] {
        let err = fails(&["view", s(&lfp), "--camera", s(&cam), flag, value, "-o", s(&v), "-q"]);
        assert!(err.contains(want), "{flag} {value}: {err}");
    }
    assert!(!bad.exists() && !v.exists());
    // A valid aperture renders.
    ok(&[
        "view",
        s(&lfp),
        "--camera",
        s(&cam),
        "--size",
        "16x16",
        "--aperture",
        "0.05",
        "--focus",
        "2.2",
        "-o",
        s(&v),
        "-q",
    ]);
}

#[test]
fn depth_correction_needs_depth_and_is_otherwise_the_default() {
    let dir = tempfile::tempdir().unwrap();
    let lfp = small_light_field(dir.path());
    let cam = data("cornell-box.camera.json");
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
    // `lf view FIELD --camera CAM --size 24x24 EXTRA... -o OUT -q`.
    let view = |field: &Path, extra: &[&str], out: &Path| {
        let mut args = vec!["view", s(field), "--camera", s(&cam), "--size", "24x24"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", s(out), "-q"]);
        args.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let run_ok = |args: Vec<String>| ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    run_ok(view(&lfp, &[], &a));
    run_ok(view(&lfp, &["--interp", "depth"], &b));
    assert_eq!(pixels(&a), pixels(&b), "depth correction is the default");

    // Neither a proxy nor stored depth: no depth correction.
    let mut field = lightfield::slab::LightField::load(&lfp).unwrap();
    field.set_proxy(None);
    for slab in &mut field.slabs {
        slab.depth.clear();
    }
    let flat = dir.path().join("flat.lf");
    field
        .save(
            &lightfield::core::fsio::Output::new(&flat, lightfield::slab::LIGHT_FIELD).unwrap(),
            "cornell-box.obj",
        )
        .unwrap();
    let args = view(&flat, &["--interp", "depth"], &a);
    let err = fails(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        err.contains("neither a geometry proxy nor") && err.contains("quadrilinear"),
        "{err}"
    );
    let out = ok(&["view", s(&flat), "--camera", s(&cam), "--size", "24x24", "-o", s(&a)]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("quadrilinear"));
    run_ok(view(&flat, &["--interp", "quadrilinear"], &b));
    assert_eq!(pixels(&a), pixels(&b), "without depth the default is quadrilinear");
}

#[test]
fn compress_view_info_and_decompress() {
    let dir = tempfile::tempdir().unwrap();
    let lfp = small_light_field(dir.path());
    let lfz = dir.path().join("small.lfz");
    let out = ok(&[
        "compress",
        s(&lfp),
        "-o",
        s(&lfz),
        "--codebook",
        "64",
        "--train",
        "4096",
    ]);
    assert!(String::from_utf8_lossy(&out.stderr).contains(":1 against raw 24-bit RGB"));
    let info = ok(&["info", s(&lfz), "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(j["codebook_size"], 64);
    assert_eq!(j["tile"], "1x1x2x2");
    assert!(j["ratio_rgb24"].as_f64().unwrap() > 1.0);
    assert!(j["quality"]["psnr_db"].as_f64().unwrap() > 20.0);
    assert!(String::from_utf8_lossy(&ok(&["info", s(&lfz)]).stdout).contains("codebook"));

    // Views straight from the .lfz equal views of its decompressed form.
    let raw = dir.path().join("back.lf");
    ok(&["decompress", s(&lfz), "-o", s(&raw), "-q"]);
    let cam = data("cornell-box.camera.json");
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
    for (field, out) in [(&lfz, &a), (&raw, &b)] {
        ok(&[
            "view",
            s(field),
            "--camera",
            s(&cam),
            "--size",
            "32x32",
            "-o",
            s(out),
            "-q",
        ]);
    }
    assert_eq!(pixels(&a), pixels(&b));

    // Bad input, and an existing output that a failed run leaves alone.
    let again = dir.path().join("again.lfz");
    std::fs::copy(&lfz, &again).unwrap();
    let previous = std::fs::read(&again).unwrap();
    let err = fails(&["compress", s(&lfz), "-o", s(&again)]);
    assert!(err.contains("already compressed"), "{err}");
    let err = fails(&["compress", s(&lfp), "-o", s(&again), "--tile", "2x2"]);
    assert!(err.contains("SxTxUxV"), "{err}");
    let err = fails(&["compress", s(&lfp), "-o", s(&again), "--codebook", "1000000"]);
    assert!(err.contains("--codebook"), "{err}");
    assert_eq!(std::fs::read(&again).unwrap(), previous);
    let mut bytes = std::fs::read(&lfz).unwrap();
    let n = bytes.len();
    bytes[n - 5] ^= 1;
    std::fs::write(&again, &bytes).unwrap();
    let err = fails(&["view", s(&again), "--camera", s(&cam), "-o", s(&a), "-q"]);
    assert!(err.contains("checksum"), "{err}");
}

/// `lf info field | head -1`: the reader goes away, and lf ends quietly (by
/// SIGPIPE, as Unix tools do) instead of panicking in println!.
#[cfg(unix)]
#[test]
fn output_into_a_closed_pipe_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let lfp = small_light_field(dir.path());
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let child = Command::new(env!("CARGO_BIN_EXE_lf"))
        .args(["info", s(&lfp)])
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{:?}: {err}", out.status);
}

#[test]
fn build_slabs_keeps_a_geometry_proxy_and_compress_keeps_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = data("cornell-box.obj");
    let base = ["--st", "6", "--uv", "24", "--spp", "1", "--slabs", "+z", "-q"];
    let info =
        |p: &Path| -> serde_json::Value { serde_json::from_slice(&ok(&["info", s(p), "--json"]).stdout).unwrap() };
    let build = |name: &str, extra: &[&str]| {
        let p = d.join(name);
        let mut a = vec!["build-slabs", s(&scene), "-o", s(&p)];
        a.extend(base);
        a.extend(extra);
        ok(&a);
        p
    };
    // The default: the exact proxy, no per-sample depth.
    let exact = build("exact.lf", &[]);
    let j = info(&exact);
    assert_eq!(
        (j["proxy"].as_str(), j["proxy_triangles"].as_u64()),
        (Some("exact"), Some(32)),
        "{j}"
    );
    assert_eq!(j["stores_depth"], false);
    let human = String::from_utf8_lossy(&ok(&["info", s(&exact)]).stdout).to_string();
    assert!(human.contains("geometry proxy (exact, 32 triangles)"), "{human}");
    // --keep-depth stores both; --proxy none stores depth only.
    let both = build("both.lf", &["--keep-depth"]);
    let j = info(&both);
    assert_eq!(
        (j["proxy"].as_str(), j["stores_depth"].as_bool()),
        (Some("exact"), Some(true)),
        "{j}"
    );
    let none = build("none.lf", &["--proxy", "none"]);
    let j = info(&none);
    assert!(j["proxy"].is_null() && j["stores_depth"] == true, "{j}");
    assert!(j["total_file_bytes"].as_u64() > info(&exact)["total_file_bytes"].as_u64());
    // A simplified proxy keeps at most the scene's triangles.
    let simple = build("simple.lf", &["--proxy", "simplified:16"]);
    let j = info(&simple);
    assert_eq!(j["proxy"], "simplified:16");
    assert!(j["proxy_triangles"].as_u64().unwrap() <= 32);
    // Bad values name the flag and what is accepted.
    let e = fails(&[
        "build-slabs",
        s(&scene),
        "-o",
        s(&d.join("x.lf")),
        "--proxy",
        "wireframe",
    ]);
    assert!(e.contains("--proxy") && e.contains("simplified:N"), "{e}");
    let e = fails(&[
        "build-slabs",
        s(&scene),
        "-o",
        s(&d.join("x.lf")),
        "--proxy",
        "simplified:2",
    ]);
    assert!(e.contains("at least 4"), "{e}");
    // Depth-corrected views of each are the same picture: the proxy's
    // derived depth is the stored depth.
    let cam = data("cornell-box.camera.json");
    let mut views = Vec::new();
    // `lf view FIELD` depth-corrected at 32×32 into `name`.
    let depth_view = |field: &Path, name: &str| {
        let v = d.join(name);
        ok(&[
            "view",
            s(field),
            "--camera",
            s(&cam),
            "--size",
            "32x32",
            "--interp",
            "depth",
            "-o",
            s(&v),
            "-q",
        ]);
        read_film(&v)
    };
    for (p, name) in [(&exact, "a.exr"), (&both, "b.exr"), (&none, "c.exr")] {
        views.push(depth_view(p, name));
    }
    assert_eq!(
        views[0].rgb, views[1].rgb,
        "stored depth beside the proxy changes nothing"
    );
    // Against the stored-depth search, the same picture as a display shows
    // it (clamped to 1, so that the lamp's few pixels do not decide it).
    let shown = |a: &Film, b: &Film| {
        a.rgb
            .iter()
            .zip(&b.rgb)
            .map(|(x, y)| (x.min(glam::Vec3::ONE) - y.min(glam::Vec3::ONE)).abs().element_sum() / 3.0)
            .sum::<f32>()
            / a.rgb.len() as f32
    };
    let d0 = shown(&views[0], &views[2]);
    // Both against the path tracer: the proxy's view is at least as close
    // to it as the stored-depth view (and both are far closer than a view
    // with a geometric error, such as the mirror image).
    let truth = d.join("truth.exr");
    ok(&[
        "render",
        s(&scene),
        "--camera",
        s(&cam),
        "--size",
        "32x32",
        "--spp",
        "256",
        "-o",
        s(&truth),
        "-q",
    ]);
    let truth = read_film(&truth);
    let (ep, es) = (shown(&views[0], &truth), shown(&views[2], &truth));
    let mut mirrored = views[2].clone();
    for row in mirrored.rgb.chunks_mut(32) {
        row.reverse();
    }
    let em = shown(&mirrored, &truth);
    assert!(
        ep <= 1.05 * es && es < 0.7 * em,
        "mean error against the path tracer: proxy {ep}, stored depth {es}, mirrored {em} (the two views differ by {d0})"
    );
    // compress keeps the proxy and no per-sample depth.
    let lfz = d.join("exact.lfz");
    ok(&["compress", s(&exact), "-o", s(&lfz), "--codebook", "64", "-q"]);
    let j = info(&lfz);
    assert_eq!(
        (j["proxy"].as_str(), j["stores_depth"].as_bool()),
        (Some("exact"), Some(false)),
        "{j}"
    );
    let lfz_none = d.join("none.lfz");
    ok(&["compress", s(&none), "-o", s(&lfz_none), "--codebook", "64", "-q"]);
    assert!(info(&lfz_none)["file_bytes"].as_u64() > j["file_bytes"].as_u64());
    let dz = shown(&depth_view(&lfz, "z.exr"), &views[0]);
    assert!(dz < 0.06, "the compressed view differs by {dz} on average");
}
