//! End-to-end runs of `lf walk` and `vlf walk`: the scripted replay (headless
//! and in a window on a virtual display) gives `lf view`'s and `vlf view`'s
//! PNGs bit for bit; the interactive window, driven by synthetic key and
//! mouse input, saves screenshots and cameras that `lf view` reproduces; and
//! bad input (no display, files that fail to load, bad scripts) is reported
//! before any window opens.
//!
//! The window tests start their own Xvfb (and use xdotool for input). Where
//! those programs are missing they say so and pass, unless
//! `LF_REQUIRE_XVFB` is set, as `.ci/run` sets it after installing them.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(name)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn bin(name: &str) -> &'static str {
    match name {
        "lf" => env!("CARGO_BIN_EXE_lf"),
        _ => env!("CARGO_BIN_EXE_vlf"),
    }
}

/// Runs a binary with no display in its environment.
fn run<A: AsRef<std::ffi::OsStr> + std::fmt::Debug>(name: &str, args: &[A]) -> Output {
    Command::new(bin(name))
        .args(args)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("binary runs")
}

fn ok<A: AsRef<std::ffi::OsStr> + std::fmt::Debug>(name: &str, args: &[A]) -> Output {
    let out = run(name, args);
    assert!(
        out.status.success(),
        "{name} {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn fails<A: AsRef<std::ffi::OsStr> + std::fmt::Debug>(name: &str, args: &[A]) -> String {
    let out = run(name, args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "{name} {args:?} should fail");
    assert!(!err.contains("panicked"), "{name} {args:?} panicked:\n{err}");
    err
}

fn same_png(a: &Path, b: &Path) {
    let (x, y) = (image::open(a).unwrap().to_rgb8(), image::open(b).unwrap().to_rgb8());
    assert_eq!(x.dimensions(), y.dimensions(), "{} vs {}", a.display(), b.display());
    let differ = x.pixels().zip(y.pixels()).filter(|(p, q)| p != q).count();
    assert_eq!(
        differ,
        0,
        "{} and {} differ in {differ} pixels",
        a.display(),
        b.display()
    );
}

/// A small light field of the Cornell box (all six slabs, with depth).
fn small_light_field(dir: &Path) -> PathBuf {
    let lfp = dir.join("small.lf");
    ok(
        "lf",
        &[
            "build-slabs",
            s(&data("cornell-box.obj")),
            "-o",
            s(&lfp),
            "--st",
            "4",
            "--uv",
            "24",
            "--spp",
            "1",
            "-q",
        ],
    );
    lfp
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn headless_replays_are_lf_view_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let lfp = small_light_field(d);
    let path = data("cornell-box.path.json");
    for interp in ["nearest", "quadrilinear", "depth"] {
        let frames = d.join(format!("frames-{interp}"));
        ok(
            "lf",
            &[
                "view",
                s(&lfp),
                "--path",
                s(&path),
                "--size",
                "48x40",
                "--interp",
                interp,
                "-o",
                s(&frames),
                "-q",
            ],
        );
        // 30 frames end on frame 29; the path has 97, so 100 wrap to frame 2.
        for (n, last) in [("30", 29), ("100", 2)] {
            let shot = d.join(format!("shot-{interp}-{n}.png"));
            let out = ok(
                "lf",
                &[
                    "walk",
                    s(&lfp),
                    "--script",
                    s(&path),
                    "--size",
                    "48x40",
                    "--frames",
                    n,
                    "--interp",
                    interp,
                    "--screenshot",
                    s(&shot),
                    "--headless",
                ],
            );
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(err.contains(&format!("replayed {n} frames of 48x40")), "{err}");
            same_png(&shot, &frames.join(format!("frame-{last:05}.png")));
        }
    }
    // A camera file as the script, through a lens, with an exposure.
    let cam = write(
        d,
        "lens.json",
        r#"{"eye": [0.3, 0.1, 2.4], "target": [0, 0, 0], "vfov_deg": 35, "width": 40, "height": 30,
            "aperture": 0.08, "focus_distance": 2.2}"#,
    );
    let want = d.join("lens-view.png");
    ok(
        "lf",
        &[
            "view",
            s(&lfp),
            "--camera",
            s(&cam),
            "--exposure",
            "1.5",
            "--supersample",
            "1",
            "-o",
            s(&want),
            "-q",
        ],
    );
    let shot = d.join("lens-shot.png");
    ok(
        "lf",
        &[
            "walk",
            s(&lfp),
            "--script",
            s(&cam),
            "--frames",
            "2",
            "--exposure",
            "1.5",
            "--screenshot",
            s(&shot),
            "--headless",
            "-q",
        ],
    );
    same_png(&shot, &want);
    // A compressed light field walks the same way.
    let lfz = d.join("small.lfz");
    ok("lf", &["compress", s(&lfp), "-o", s(&lfz), "--codebook", "64", "-q"]);
    let want = d.join("lfz-view.png");
    ok(
        "lf",
        &[
            "view",
            s(&lfz),
            "--camera",
            s(&cam),
            "--supersample",
            "1",
            "-o",
            s(&want),
            "-q",
        ],
    );
    let shot = d.join("lfz-shot.png");
    ok(
        "lf",
        &[
            "walk",
            s(&lfz),
            "--script",
            s(&cam),
            "--screenshot",
            s(&shot),
            "--headless",
            "-q",
        ],
    );
    same_png(&shot, &want);
}

#[test]
fn vlf_replays_are_vlf_view_bit_for_bit_from_outside_and_inside() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let v = d.join("cornell.vlf");
    ok(
        "vlf",
        &[
            "solve",
            s(&data("cornell-box.obj")),
            "-n",
            "24",
            "-m",
            "3",
            "-o",
            s(&v),
            "-q",
        ],
    );
    let outside = data("cornell-box.camera.json");
    let inside = write(
        d,
        "inside.json",
        r#"{"eye": [0.1, 0.0, 0.2], "target": [0.0, -0.2, -1.0], "vfov_deg": 60, "width": 40, "height": 32}"#,
    );
    for (cam, interp) in [(&outside, "nearest"), (&inside, "quadrilinear"), (&inside, "nearest")] {
        let want = d.join("vlf-view.png");
        ok(
            "vlf",
            &[
                "view",
                s(&v),
                "--camera",
                s(cam),
                "--size",
                "40x32",
                "--interp",
                interp,
                "--supersample",
                "1",
                "-o",
                s(&want),
                "-q",
            ],
        );
        let shot = d.join("vlf-shot.png");
        let out = ok(
            "vlf",
            &[
                "walk",
                s(&v),
                "--script",
                s(cam),
                "--size",
                "40x32",
                "--interp",
                interp,
                "--frames",
                "3",
                "--screenshot",
                s(&shot),
                "--headless",
            ],
        );
        // A virtual light field has no region where views are invalid.
        assert!(!String::from_utf8_lossy(&out.stderr).contains("warning"));
        same_png(&shot, &want);
    }
    // The light field of the same box does warn from inside.
    let lfp = small_light_field(d);
    let out = ok(
        "lf",
        &[
            "walk",
            s(&lfp),
            "--script",
            s(&inside),
            "--headless",
            "--screenshot",
            s(&d.join("in.png")),
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("enters the scene's box") && err.contains("frame 0"),
        "{err}"
    );
}

#[test]
fn without_a_display_the_error_says_so_and_suggests_the_headless_replay() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // No display is checked before the field is read: this file does not exist.
    let missing = d.join("nothing.lf");
    let err = fails("lf", &["walk", s(&missing)]);
    assert!(
        err.contains("no display") && err.contains("DISPLAY is not set"),
        "{err}"
    );
    assert!(err.contains("--headless") && err.contains("--script"), "{err}");
    let err = fails(
        "vlf",
        &[
            "walk",
            s(&d.join("x.vlf")),
            "--script",
            s(&data("cornell-box.camera.json")),
        ],
    );
    assert!(err.contains("no display") && err.contains("--headless"), "{err}");
    // A display that is set but cannot be reached.
    let out = Command::new(bin("lf"))
        .args(["walk", s(&small_light_field(d))])
        .env("DISPLAY", ":4093")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("cannot connect to the display") && err.contains(":4093"),
        "{err}"
    );
    assert!(err.contains("--headless") && !err.contains("panicked"), "{err}");
}

#[test]
fn bad_fields_scripts_and_options_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cam = data("cornell-box.camera.json");
    let shot = d.join("s.png");
    let headless = |field: &Path, extra: &[&str]| {
        let mut args = vec!["walk", s(field), "--script", s(&cam), "--headless"];
        args.extend_from_slice(extra);
        args.iter().map(|a| a.to_string()).collect::<Vec<_>>()
    };
    let f = |name: &str, args: Vec<String>| fails(name, &args);
    // Fields that fail to load, before any window.
    let err = f("lf", headless(&d.join("none.lf"), &[]));
    assert!(err.contains("none.lf"), "{err}");
    let bad = write(d, "bad.vlf", "VLF? not really");
    let err = f("vlf", headless(&bad, &[]));
    assert!(err.contains("bad.vlf"), "{err}");
    let lfp = small_light_field(d);
    let trunc = d.join("trunc.lfz");
    ok("lf", &["compress", s(&lfp), "-o", s(&trunc), "--codebook", "64", "-q"]);
    let bytes = std::fs::read(&trunc).unwrap();
    std::fs::write(&trunc, &bytes[..bytes.len() / 2]).unwrap();
    let err = f("lf", headless(&trunc, &[]));
    assert!(err.contains("trunc.lfz"), "{err}");
    // Scripts.
    let script = write(d, "typo.json", r#"{"eye": [0, 0, 3], "taget": [0, 0, 0]}"#);
    let err = fails("lf", &["walk", s(&lfp), "--script", s(&script), "--headless"]);
    assert!(err.contains("taget"), "{err}");
    let script = write(
        d,
        "short.json",
        r#"{"keyframes": [{"time": 0, "eye": [0, 0, 3], "target": [0, 0, 0]}]}"#,
    );
    let err = fails("lf", &["walk", s(&lfp), "--script", s(&script), "--headless"]);
    assert!(err.contains("keyframe"), "{err}");
    let err = fails(
        "lf",
        &["walk", s(&lfp), "--script", s(&d.join("gone.json")), "--headless"],
    );
    assert!(err.contains("gone.json"), "{err}");
    // Options.
    let err = f("lf", headless(&lfp, &["--screenshot", s(&d.join("s.exr"))]));
    assert!(err.contains("PNG"), "{err}");
    let err = f("lf", headless(&lfp, &["--screenshot", s(&d.join("no/such/dir.png"))]));
    assert!(err.contains("does not exist"), "{err}");
    let err = f("lf", headless(&lfp, &["--frames", "0"]));
    assert!(err.contains("--frames"), "{err}");
    let err = f("lf", headless(&lfp, &["--exposure", "-1"]));
    assert!(err.contains("exposure"), "{err}");
    let err = f("lf", headless(&lfp, &["--eye", "0,0,3"]));
    assert!(err.contains("--eye") && err.contains("--script"), "{err}");
    let err = f("lf", headless(&lfp, &["--size", "0x10"]));
    assert!(err.contains("width"), "{err}");
    let err = fails("lf", &["walk", s(&lfp), "--frames", "3"]);
    assert!(err.contains("--script"), "{err}");
    let err = fails("lf", &["walk", s(&lfp), "--out-dir", s(&d.join("nowhere"))]);
    assert!(err.contains("nowhere") && err.contains("no such directory"), "{err}");
    assert!(!shot.exists());
}

/// An Xvfb server of our own, stopped when dropped.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start() -> Option<Xvfb> {
        let required = std::env::var_os("LF_REQUIRE_XVFB").is_some();
        let spawned = Command::new("Xvfb")
            .args(["-displayfd", "1", "-screen", "0", "1024x768x24", "-nolisten", "tcp"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn();
        let mut child = match spawned {
            Ok(c) => c,
            Err(e) if !required => {
                eprintln!("skipping the window test: cannot start Xvfb ({e}); .ci/run installs it");
                return None;
            }
            Err(e) => panic!("LF_REQUIRE_XVFB is set but Xvfb does not start: {e}"),
        };
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let n = line.trim();
        assert!(!n.is_empty(), "Xvfb printed no display number");
        Some(Xvfb {
            child,
            display: format!(":{n}"),
        })
    }

    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("DISPLAY", &self.display).env_remove("WAYLAND_DISPLAY");
        c
    }

    /// A display with xdotool for input, or `None` (the test is skipped)
    /// where either is missing and `LF_REQUIRE_XVFB` is not set.
    fn start_with_input() -> Option<Xvfb> {
        let x = Xvfb::start()?;
        if x.command("xdotool").arg("version").output().is_err() {
            assert!(
                std::env::var_os("LF_REQUIRE_XVFB").is_none(),
                "LF_REQUIRE_XVFB is set but xdotool is missing"
            );
            eprintln!("skipping the window test: xdotool is missing; .ci/run installs it");
            return None;
        }
        Some(x)
    }

    /// Starts `lf ARGS` on this display and focuses its window.
    fn open_viewer(&self, args: &[&str]) -> (Child, String) {
        let viewer = self
            .command(bin("lf"))
            .args(args)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let found = xdotool(self, &["search", "--sync", "--name", "lf walk"]);
        let win = found.lines().next().unwrap().to_string();
        xdotool(self, &["windowfocus", "--sync", &win]);
        (viewer, win)
    }

    /// Presses Esc, checks that the viewer ends cleanly, and returns what
    /// it wrote on stderr.
    fn quit(&self, mut viewer: Child) -> String {
        xdotool(self, &["key", "Escape"]);
        let start = Instant::now();
        let status = loop {
            if let Some(status) = viewer.try_wait().unwrap() {
                break status;
            }
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "the viewer did not quit on Esc"
            );
            std::thread::sleep(Duration::from_millis(50));
        };
        let mut err = String::new();
        std::io::Read::read_to_string(&mut viewer.stderr.take().unwrap(), &mut err).unwrap();
        assert!(status.success() && !err.contains("panicked"), "{status:?}: {err}");
        err
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn a_replay_in_a_window_on_a_virtual_display_is_lf_view_bit_for_bit() {
    let Some(x) = Xvfb::start() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let lfp = small_light_field(d);
    let path = data("cornell-box.path.json");
    let frames = d.join("frames");
    ok(
        "lf",
        &[
            "view",
            s(&lfp),
            "--path",
            s(&path),
            "--size",
            "64x48",
            "--interp",
            "quadrilinear",
            "-o",
            s(&frames),
            "-q",
        ],
    );
    let shot = d.join("shot.png");
    let out = x
        .command(bin("lf"))
        .args([
            "walk",
            s(&lfp),
            "--script",
            s(&path),
            "--size",
            "64x48",
            "--frames",
            "12",
            "--interp",
            "quadrilinear",
            "--screenshot",
            s(&shot),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("replayed 12 frames of 64x48 (quadrilinear, in a window)"),
        "{err}"
    );
    same_png(&shot, &frames.join("frame-00011.png"));
}

fn xdotool(x: &Xvfb, args: &[&str]) -> String {
    let out = x.command("xdotool").args(args).output().expect("xdotool runs");
    assert!(
        out.status.success(),
        "xdotool {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

fn wait_for(path: &Path, within: Duration) {
    let start = Instant::now();
    while !path.exists() {
        assert!(start.elapsed() < within, "{} did not appear", path.display());
        std::thread::sleep(Duration::from_millis(50));
    }
    // Written atomically: once the name exists the file is complete.
}

fn camera_of(path: &Path) -> lightfield::core::ResolvedCamera {
    lightfield::core::CameraSpec::from_file(path)
        .unwrap()
        .resolve()
        .unwrap()
}

#[test]
fn the_window_takes_keys_and_mouse_and_saves_what_lf_view_reproduces() {
    let Some(x) = Xvfb::start_with_input() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let lfp = small_light_field(d);
    let cam = data("cornell-box.camera.json");
    let out_dir = d.join("shots");
    std::fs::create_dir(&out_dir).unwrap();
    let (viewer, win) = x.open_viewer(&[
        "walk",
        s(&lfp),
        "--camera",
        s(&cam),
        "--size",
        "96x64",
        "--interp",
        "nearest",
        "--out-dir",
        s(&out_dir),
    ]);
    // The untouched view: the start camera at the window's size.
    xdotool(&x, &["key", "p"]);
    let first = out_dir.join("walk-001");
    wait_for(&first.with_extension("png"), Duration::from_secs(20));
    wait_for(&first.with_extension("camera.json"), Duration::from_secs(5));
    let want = d.join("start.png");
    ok(
        "lf",
        &[
            "view",
            s(&lfp),
            "--supersample",
            "1",
            "--camera",
            s(&cam),
            "--size",
            "96x64",
            "--interp",
            "nearest",
            "-o",
            s(&want),
            "-q",
        ],
    );
    same_png(&first.with_extension("png"), &want);
    // Walk forward: hold W, saving the camera (C) until it has moved (on a
    // busy machine the window may see the press late), then let go.
    let start = camera_of(&cam);
    xdotool(&x, &["keydown", "w"]);
    let began = Instant::now();
    for n in 1.. {
        std::thread::sleep(Duration::from_millis(200));
        xdotool(&x, &["key", "c"]);
        let saved = out_dir.join(format!("camera-{n:03}.json"));
        wait_for(&saved, Duration::from_secs(20));
        if camera_of(&saved).eye.z < start.eye.z - 0.01 {
            break;
        }
        assert!(
            began.elapsed() < Duration::from_secs(20),
            "holding W never moved the camera"
        );
    }
    xdotool(&x, &["keyup", "w"]);
    // Turn with a drag to the right, switch to quadrilinear, screenshot.
    xdotool(&x, &["mousemove", "--window", &win, "20", "30"]);
    xdotool(&x, &["mousedown", "1"]);
    for step in 1..=5 {
        xdotool(&x, &["mousemove", "--window", &win, &(20 + 8 * step).to_string(), "30"]);
    }
    xdotool(&x, &["mouseup", "1"]);
    xdotool(&x, &["key", "2", "p"]);
    let second = out_dir.join("walk-002");
    wait_for(&second.with_extension("png"), Duration::from_secs(20));
    wait_for(&second.with_extension("camera.json"), Duration::from_secs(5));
    let moved = camera_of(&second.with_extension("camera.json"));
    assert!(
        moved.eye.z < start.eye.z - 0.01,
        "W moves forward: {} -> {}",
        start.eye,
        moved.eye
    );
    let (f0, f1) = (
        (start.target - start.eye).normalize(),
        (moved.target - moved.eye).normalize(),
    );
    assert!(f1.x > f0.x + 0.01, "a drag to the right turns right: {f0} -> {f1}");
    assert_eq!((moved.width, moved.height), (96, 64));
    let want = d.join("moved.png");
    ok(
        "lf",
        &[
            "view",
            s(&lfp),
            "--supersample",
            "1",
            "--camera",
            s(&second.with_extension("camera.json")),
            "--interp",
            "quadrilinear",
            "-o",
            s(&want),
            "-q",
        ],
    );
    same_png(&second.with_extension("png"), &want);
    // A resized window renders (and saves) at its new size.
    xdotool(&x, &["windowsize", &win, "120", "72"]);
    std::thread::sleep(Duration::from_millis(300));
    xdotool(&x, &["key", "p"]);
    let third = out_dir.join("walk-003");
    wait_for(&third.with_extension("camera.json"), Duration::from_secs(20));
    let resized = camera_of(&third.with_extension("camera.json"));
    assert_eq!((resized.width, resized.height), (120, 72));
    let want = d.join("resized.png");
    ok(
        "lf",
        &[
            "view",
            s(&lfp),
            "--supersample",
            "1",
            "--camera",
            s(&third.with_extension("camera.json")),
            "--interp",
            "quadrilinear",
            "-o",
            s(&want),
            "-q",
        ],
    );
    same_png(&third.with_extension("png"), &want);
    // F focuses on what the centre of the view sees: here the back wall
    // (the plane z = -0.5765 of data/cornell-box.obj), since the view looks
    // along -z, turned a little to the right, past the blocks on the left.
    let cameras = std::fs::read_dir(&out_dir)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with("camera-"))
        .count();
    xdotool(&x, &["key", "f", "c"]);
    let focused = out_dir.join(format!("camera-{:03}.json", cameras + 1));
    wait_for(&focused, Duration::from_secs(20));
    let f = camera_of(&focused);
    let dir = (f.target - f.eye).normalize();
    let wall = (f.eye.z + 0.5765) / -dir.z;
    assert!(
        (f.focus_distance - wall).abs() < 0.05 * wall,
        "focus {} against the back wall at {wall}",
        f.focus_distance
    );
    // ] opens the aperture; the lens view saved is lf view's of its camera.
    xdotool(&x, &["key", "bracketright", "bracketright", "p"]);
    let fourth = out_dir.join("walk-004");
    wait_for(&fourth.with_extension("camera.json"), Duration::from_secs(20));
    let lens = camera_of(&fourth.with_extension("camera.json"));
    assert!(lens.aperture > 0.0 && lens.focus_distance == f.focus_distance);
    let want = d.join("lens.png");
    ok(
        "lf",
        &[
            "view",
            s(&lfp),
            "--supersample",
            "1",
            "--camera",
            s(&fourth.with_extension("camera.json")),
            "--interp",
            "quadrilinear",
            "-o",
            s(&want),
            "-q",
        ],
    );
    same_png(&fourth.with_extension("png"), &want);
    let err = x.quit(viewer);
    assert!(err.contains("saved") && !err.contains("panicked"), "{err}");
}

#[test]
fn without_a_camera_file_the_walk_starts_outside_and_flags_adjust_it() {
    let Some(x) = Xvfb::start_with_input() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let lfp = small_light_field(d);
    let (viewer, _) = x.open_viewer(&[
        "walk",
        s(&lfp),
        "--fov",
        "50",
        "--size",
        "80x60",
        "--out-dir",
        s(d),
        "-q",
    ]);
    xdotool(&x, &["key", "c"]);
    let cam = d.join("camera-001.json");
    wait_for(&cam, Duration::from_secs(20));
    x.quit(viewer);
    let c = camera_of(&cam);
    assert_eq!((c.vfov_deg, c.width, c.height), (50.0, 80, 60));
    // data/cornell-box.obj spans [-0.58, 0.58]^3 around the origin: the
    // default view looks at its centre from +z, outside it.
    assert!(c.eye.z > 1.5 && c.eye.x.abs() < 1e-3, "{}", c.eye);
    assert!(c.target.length() < 0.1, "{}", c.target);
}
