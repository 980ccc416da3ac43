//! Inputs and outputs that cannot hurt the user: every class of failure a
//! hostile user found (issue 12), run through the real binaries on temporary
//! directories. Each test names the numbered item it covers.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(name)
}

fn run(bin: &str, args: &[&str]) -> Output {
    Command::new(bin).args(args).output().expect("the binary runs")
}

fn lf(args: &[&str]) -> Output {
    run(env!("CARGO_BIN_EXE_lf"), args)
}

fn vlf(args: &[&str]) -> Output {
    run(env!("CARGO_BIN_EXE_vlf"), args)
}

fn ok(o: Output) -> Output {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

/// The error text of a run that must fail cleanly: status 1, a message,
/// and no panic.
fn fails(o: Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(1), "expected a clean failure: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains("error:"), "{err}");
    err
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A copy of the Cornell box (OBJ, MTL, camera) in `dir`.
fn cornell(dir: &Path) -> PathBuf {
    for f in ["cornell-box.obj", "cornell-box.mtl", "cornell-box.camera.json"] {
        std::fs::copy(data(f), dir.join(f)).unwrap();
    }
    dir.join("cornell-box.obj")
}

const TINY: [&str; 8] = ["--st", "2", "--uv", "8", "--spp", "1", "--slabs", "+z"];

fn build(scene: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut a = vec!["build-slabs", s(scene), "-o", s(out), "-q"];
    a.extend(TINY);
    a.extend(extra);
    lf(&a)
}

/// Item 1: an existing output that is not a previous output of the same
/// kind is refused (its files survive); a previous one is replaced; --force
/// overrides.
#[test]
fn outputs_replace_only_their_own_kind() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = cornell(d);
    let keep = d.join("keep");
    std::fs::create_dir(&keep).unwrap();
    std::fs::write(keep.join("thesis.tex"), b"x").unwrap();
    let e = fails(build(&scene, &keep, &[]));
    assert!(
        e.contains("not a light-field directory") && e.contains("--force"),
        "{e}"
    );
    assert_eq!(std::fs::read(keep.join("thesis.tex")).unwrap(), b"x");

    // decompress and export-slabs follow the same rule.
    let lfp = d.join("a.lf");
    ok(build(&scene, &lfp, &[]));
    let lfz = d.join("a.lfz");
    ok(lf(&["compress", s(&lfp), "-o", s(&lfz), "--codebook", "8", "-q"]));
    fails(lf(&["decompress", s(&lfz), "-o", s(&keep), "-q"]));
    let v = d.join("a.vlf");
    ok(vlf(&["solve", s(&scene), "-n", "8", "-m", "2", "-o", s(&v), "-q"]));
    fails(vlf(&[
        "export-slabs",
        s(&v),
        "-o",
        s(&keep),
        "--st",
        "2",
        "--uv",
        "4",
        "-q",
    ]));
    assert_eq!(std::fs::read(keep.join("thesis.tex")).unwrap(), b"x");

    // Single files too: a text file named like an image or a .vlf.
    let notes = d.join("notes.png");
    std::fs::write(&notes, b"my notes").unwrap();
    let cam = d.join("cornell-box.camera.json");
    fails(lf(&[
        "view",
        s(&lfp),
        "--camera",
        s(&cam),
        "--size",
        "8x8",
        "-o",
        s(&notes),
        "-q",
    ]));
    let notes_vlf = d.join("notes.vlf");
    std::fs::write(&notes_vlf, b"my notes").unwrap();
    fails(vlf(&[
        "solve",
        s(&scene),
        "-n",
        "8",
        "-m",
        "2",
        "-o",
        s(&notes_vlf),
        "-q",
    ]));
    assert_eq!(std::fs::read(&notes).unwrap(), b"my notes");
    assert_eq!(std::fs::read(&notes_vlf).unwrap(), b"my notes");

    // Previous outputs of the same kind are replaced.
    ok(build(&scene, &lfp, &["--seed", "7"]));
    let manifest = std::fs::read_to_string(lfp.join("manifest.json")).unwrap();
    assert!(manifest.contains("\"seed\": 7"), "{manifest}");
    ok(lf(&["decompress", s(&lfz), "-o", s(&lfp), "-q"]));
    ok(vlf(&["solve", s(&scene), "-n", "8", "-m", "2", "-o", s(&v), "-q"]));

    // --force replaces the foreign directory.
    ok(build(&scene, &keep, &["--force"]));
    assert!(!keep.join("thesis.tex").exists() && keep.join("manifest.json").exists());
    // A symbolic link is never followed into a replacement.
    #[cfg(unix)]
    {
        let link = d.join("link.lf");
        std::os::unix::fs::symlink(&keep, &link).unwrap();
        let e = fails(build(&scene, &link, &["--force"]));
        assert!(e.contains("symbolic link"), "{e}");
    }
}

/// Item 2: an output equal to, inside, or containing an input is refused
/// before any work, even with --force.
#[test]
fn outputs_never_overwrite_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = cornell(d);
    let obj_before = std::fs::read(&scene).unwrap();
    let mtl = d.join("cornell-box.mtl");
    let mtl_before = std::fs::read(&mtl).unwrap();
    let e = fails(vlf(&[
        "solve",
        s(&scene),
        "-n",
        "8",
        "-m",
        "2",
        "-o",
        s(&scene),
        "--force",
    ]));
    assert!(e.contains("is also an input"), "{e}");
    // The MTL is an input too, known once the scene is read.
    let e = fails(vlf(&[
        "solve",
        s(&scene),
        "-n",
        "8",
        "-m",
        "2",
        "-o",
        s(&mtl),
        "--force",
        "-q",
    ]));
    assert!(e.contains("is also an input"), "{e}");
    // The directory holding the scene.
    let e = fails(build(&scene, d, &["--force"]));
    assert!(e.contains("contains the input"), "{e}");
    let lfp = d.join("in.lf");
    ok(build(&scene, &lfp, &[]));
    let inside = lfp.join("manifest.json");
    let e = fails(lf(&["compress", s(&lfp), "-o", s(&inside), "--force"]));
    assert!(e.contains("lies inside the input"), "{e}");
    // Two outputs of one command that are the same file.
    let x = d.join("x.png");
    let cam = d.join("cornell-box.camera.json");
    let e = fails(vlf(&[
        "solve",
        s(&scene),
        "-n",
        "8",
        "-m",
        "2",
        "-o",
        s(&x),
        "--image",
        s(&x),
        "--camera",
        s(&cam),
    ]));
    assert!(e.contains("also the output"), "{e}");
    assert!(!x.exists());
    assert_eq!(std::fs::read(&scene).unwrap(), obj_before);
    assert_eq!(std::fs::read(&mtl).unwrap(), mtl_before);
    assert!(is_whole(&lfp));
}

/// Whether a light field loads, every check passed.
fn is_whole(lf: &Path) -> bool {
    lightfield::slab::LightField::load(lf).is_ok()
}

/// Item 3: output problems are found before the work: a missing parent, a
/// file where a directory belongs, a directory where a file belongs. Each
/// run ends at once (a build this size takes tens of seconds).
#[test]
fn output_problems_are_found_before_the_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = cornell(d);
    let start = std::time::Instant::now();
    let big = ["--st", "64", "--uv", "256", "--spp", "64"];
    let missing = d.join("no/such/dir.lf");
    let mut a = vec!["build-slabs", s(&scene), "-o", s(&missing)];
    a.extend(big);
    let e = fails(lf(&a));
    assert!(e.contains("does not exist"), "{e}");
    let file = d.join("afile");
    std::fs::write(&file, b"").unwrap();
    let mut a = vec!["build-slabs", s(&scene), "-o", s(&file)];
    a.extend(big);
    let e = fails(lf(&a));
    assert!(e.contains("regular file, where a light-field directory"), "{e}");
    let sub = d.join("sub");
    std::fs::create_dir(&sub).unwrap();
    let e = fails(vlf(&["solve", s(&scene), "-n", "400", "-m", "7", "-o", s(&sub)]));
    assert!(e.contains("a directory, where a virtual light field"), "{e}");
    assert!(start.elapsed().as_secs_f64() < 20.0, "the checks came after the work");
}

/// How many temporaries of ours lie in `dir`.
fn partials(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .unwrap()
        .filter(|e| {
            let n = e.as_ref().unwrap().file_name();
            let n = n.to_string_lossy();
            n.starts_with(".lf-partial-") || n.starts_with(".lf-old-")
        })
        .count()
}

/// Sends `signal` to a running command once its temporary output appears
/// (so the signal lands mid-write), and returns its exit status.
#[cfg(unix)]
fn interrupt_mid_write(mut cmd: Command, dir: &Path, signal: i32) -> std::process::ExitStatus {
    let mut child = cmd.stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let start = std::time::Instant::now();
    loop {
        if partials(dir) > 0 || start.elapsed().as_secs() > 60 {
            break;
        }
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, signal) };
    child.wait().unwrap()
}

/// Item 4: SIGINT or SIGTERM mid-write leaves the previous output intact, no
/// final name created, and no temporary behind; a stale temporary of a
/// killed process is removed by the next write to the same destination.
#[cfg(unix)]
#[test]
fn interrupted_runs_leave_nothing_behind() {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = cornell(d);
    let lfp = d.join("old.lf");
    ok(build(&scene, &lfp, &[]));
    for signal in [libc::SIGINT, libc::SIGTERM] {
        let old = std::fs::read(lfp.join("manifest.json")).unwrap();
        // A build large enough that its write takes a while.
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_lf"));
        cmd.args([
            "build-slabs",
            s(&scene),
            "-o",
            s(&lfp),
            "--st",
            "16",
            "--uv",
            "96",
            "--spp",
            "1",
            "--seed",
            "5",
        ]);
        let status = interrupt_mid_write(cmd, d, signal);
        eprintln!("build-slabs under signal {signal}: {status:?}");
        assert_eq!(partials(d), 0, "a temporary was left behind");
        if status.success() {
            // It finished before the signal: the new output is whole.
            assert!(is_whole(&lfp));
        } else {
            assert_eq!(status.signal(), Some(signal), "{status:?}");
            // Stopped before the new output was renamed into place, the
            // previous one is untouched; after (while the previous one was
            // being removed), the new one is whole.
            let now = std::fs::read(lfp.join("manifest.json")).unwrap();
            assert!(
                now == old || is_whole(&lfp),
                "neither the previous output nor a whole new one"
            );
        }
        let fresh = d.join("fresh.vlf");
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_vlf"));
        cmd.args(["solve", s(&scene), "-n", "96", "-m", "5", "-o", s(&fresh)]);
        let status = interrupt_mid_write(cmd, d, signal);
        eprintln!("solve under signal {signal}: {status:?}");
        assert_eq!(partials(d), 0, "a temporary was left behind");
        assert_eq!(fresh.exists(), status.success(), "{status:?}");
        let _ = std::fs::remove_file(&fresh);
    }
    // A temporary left by a process that no longer exists (pid beyond
    // Linux's pid_max) is removed by the next build of the same name.
    let stale = d.join(".lf-partial-old.lf.99999999.abc");
    std::fs::create_dir(&stale).unwrap();
    std::fs::write(stale.join("slab+z.exr"), b"half").unwrap();
    ok(build(&scene, &lfp, &[]));
    assert!(!stale.exists());
}

fn scene_with_mtl(dir: &Path, mtl: &str) -> PathBuf {
    std::fs::write(dir.join("m.mtl"), mtl).unwrap();
    let obj = "mtllib m.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nusemtl a\nf 1 2 3 4\n";
    std::fs::write(dir.join("m.obj"), obj).unwrap();
    dir.join("m.obj")
}

fn render_tiny(scene: &Path, out: &Path) -> Output {
    lf(&[
        "render",
        s(scene),
        "--eye",
        "0,0,3",
        "--target",
        "0,0,0",
        "--size",
        "4x4",
        "--spp",
        "1",
        "-o",
        s(out),
        "-q",
    ])
}

/// Items 5 and 9 (materials): an MTL colour of one value is grey (as the
/// MTL specification has it), not a panic inside tobj; a negative, NaN or
/// infinite coefficient is an error naming file and line.
#[test]
fn mtl_values_are_checked_with_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("o.exr");
    let scene = scene_with_mtl(d, "newmtl a\nKd 0.5\nKe 2\n");
    ok(render_tiny(&scene, &out));
    let film = lightfield::core::read_exr_channels(&out).unwrap();
    assert!(!film.channels.is_empty());
    for (mtl, line, what) in [
        ("newmtl a\nKd -0.5 0.2 0.2\n", 2, "negative"),
        ("newmtl a\nKe nan 1 1\n", 2, "not finite"),
        ("newmtl a\n\nKd inf 1 1\n", 3, "not finite"),
        ("newmtl a\nKd 0.5 0.5\n", 2, "needs 3 numbers"),
        ("newmtl a\nNs\n", 2, "needs one number"),
        ("newmtl a\nillum x\n", 2, "integer"),
        ("newmtl a\nKd spectral f.rfl\n", 2, "not supported"),
        ("newmtl\n", 1, "material name"),
    ] {
        let scene = scene_with_mtl(d, mtl);
        let e = fails(render_tiny(&scene, &out));
        assert!(
            e.contains(&format!("m.mtl:{line}:")) && e.contains(what),
            "{mtl:?}: {e}"
        );
    }
}

/// Item 6: a full or closed stdout, and a full stderr, end the program with
/// a message and a non-zero status instead of a panic or silence.
#[cfg(target_os = "linux")]
#[test]
fn full_and_closed_standard_streams_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = cornell(d);
    let lfp = d.join("a.lf");
    ok(build(&scene, &lfp, &[]));
    let full = || std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_lf"))
        .args(["info", s(&lfp), "--json"])
        .stdout(full())
        .output()
        .unwrap();
    let e = fails(o);
    assert!(e.contains("cannot write to standard output"), "{e}");
    // A closed stdout (`>&-`).
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!("'{}' info '{}' >&-", env!("CARGO_BIN_EXE_lf"), s(&lfp)))
        .output()
        .unwrap();
    let e = fails(o);
    assert!(e.contains("standard output is closed"), "{e}");
    // Progress notes into a full stderr: status 1, no panic, no temporary.
    let o = Command::new(env!("CARGO_BIN_EXE_lf"))
        .args(["build-slabs", s(&scene), "-o", s(&d.join("b.lf"))])
        .args(TINY)
        .stderr(full())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(partials(d), 0);
}

/// Item 7: devices, FIFOs and directories where files belong are refused
/// by type (nothing blocks or eats memory), and a slab symlinked to
/// /dev/zero is refused instead of checksummed forever.
#[cfg(unix)]
#[test]
fn devices_and_fifos_are_not_read() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = cornell(d);
    let fifo = d.join("fifo");
    let c = std::ffi::CString::new(s(&fifo)).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
    let lfp = d.join("a.lf");
    ok(build(&scene, &lfp, &[]));
    let png = d.join("v.png");
    let cam = d.join("cornell-box.camera.json");
    for (args, what) in [
        (
            vec!["render", "/dev/zero", "--camera", s(&cam), "-o", s(&png)],
            "character device",
        ),
        (vec!["render", s(&fifo), "--camera", s(&cam), "-o", s(&png)], "FIFO"),
        (
            vec!["render", s(&scene), "--camera", "/dev/zero", "-o", s(&png)],
            "character device",
        ),
        (vec!["render", s(&scene), "--camera", s(&fifo), "-o", s(&png)], "FIFO"),
        (vec!["view", s(&lfp), "--path", s(&fifo), "-o", s(&d.join("f"))], "FIFO"),
        (
            vec!["view", s(&fifo), "--camera", s(&cam), "-o", s(&png)],
            "not a light-field directory",
        ),
        (vec!["info", "/dev/zero"], "not a light-field directory"),
    ] {
        let e = fails(lf(&args));
        assert!(e.contains(what), "{args:?}: {e}");
    }
    let e = fails(vlf(&["info", "/dev/zero"]));
    assert!(e.contains("character device"), "{e}");
    // mtllib /dev/zero: a warning that names it, and the default material.
    std::fs::write(
        d.join("z.obj"),
        "mtllib /dev/zero\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    let o = ok(render_tiny(&d.join("z.obj"), &d.join("z.png")));
    assert!(String::from_utf8_lossy(&o.stderr).contains("character device"));
    // Slab, manifest and geometry proxy replaced by links to /dev/zero.
    for name in ["slab+z.exr", "manifest.json", "proxy.bin"] {
        let copy = d.join(format!("copy-{name}.lf"));
        std::fs::create_dir(&copy).unwrap();
        for f in ["slab+z.exr", "manifest.json", "proxy.bin"] {
            std::fs::copy(lfp.join(f), copy.join(f)).unwrap();
        }
        std::fs::remove_file(copy.join(name)).unwrap();
        std::os::unix::fs::symlink("/dev/zero", copy.join(name)).unwrap();
        let e = fails(lf(&["view", s(&copy), "--camera", s(&cam), "-o", s(&png)]));
        assert!(e.contains("character device"), "{e}");
        let e = fails(lf(&["info", s(&copy)]));
        assert!(e.contains("character device"), "{e}");
    }
}

/// Item 8: under `ulimit -v` the memory check refuses the job with its
/// estimate, instead of an abort in the allocator.
#[cfg(target_os = "linux")]
#[test]
fn the_memory_check_honours_the_address_space_limit() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = cornell(d);
    // 6 slabs of 32² × 128² samples at 20 bytes (RGB, depth, surface), and
    // one slab's features (normal, key, albedo) and denoising work space at
    // 28 + 53 bytes: 3.1 GiB, under a 1 GB address space.
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v 1000000 && exec '{}' build-slabs '{}' -o '{}' --st 32 --uv 128 -q",
            env!("CARGO_BIN_EXE_lf"),
            s(&scene),
            s(&d.join("u.lf"))
        ))
        .output()
        .unwrap();
    let e = fails(o);
    assert!(e.contains("needs about 3.1 GiB") && e.contains("available"), "{e}");
}

/// Item 9: non-finite and overflowing values at the boundary.
#[test]
fn non_finite_and_overflowing_values_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = cornell(d);
    let lfp = d.join("a.lf");
    ok(build(&scene, &lfp, &[]));
    let cam = d.join("cornell-box.camera.json");
    let png = d.join("v.png");
    for e in ["NaN", "0", "inf", "-1"] {
        let err = fails(lf(&[
            "view",
            s(&lfp),
            "--camera",
            s(&cam),
            "-o",
            s(&png),
            "--exposure",
            e,
        ]));
        assert!(
            err.contains("exposure") && err.contains("finite number > 0"),
            "{e}: {err}"
        );
    }
    for (flag, v) in [("--up", "3e38,1,0"), ("--eye", "1e30,0,0"), ("--target", "0,-2e20,0")] {
        let err = fails(lf(&["view", s(&lfp), "--camera", s(&cam), "-o", s(&png), flag, v]));
        assert!(err.contains("beyond") && !err.contains("00000000"), "{err}");
    }
    assert!(!png.exists());
    for (obj, what) in [
        ("v 0 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "not finite"),
        ("v 0 0 0\nv 1e20 0 0\nv 0 1 0\nf 1 2 3\n", "beyond"),
    ] {
        std::fs::write(d.join("w.obj"), obj).unwrap();
        let err = fails(vlf(&[
            "solve",
            s(&d.join("w.obj")),
            "-n",
            "8",
            "-m",
            "2",
            "-o",
            s(&d.join("w.vlf")),
        ]));
        assert!(err.contains("w.obj:") && err.contains(what), "{err}");
    }
    // A negative Kd no longer reaches the solver (it reported absorbed
    // 113 % and "converged").
    let bad = scene_with_mtl(d, "newmtl a\nKd -1 0.5 0.5\nKe 1 1 1\n");
    let err = fails(vlf(&[
        "solve",
        s(&bad),
        "-n",
        "8",
        "-m",
        "2",
        "-o",
        s(&d.join("n.vlf")),
    ]));
    assert!(err.contains("negative"), "{err}");
    assert!(!d.join("n.vlf").exists());
}

/// Item 10: `info` checks what it reports.
#[test]
fn info_checks_what_it_reports() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = cornell(d);
    let lfp = d.join("a.lf");
    ok(build(&scene, &lfp, &[]));
    std::fs::remove_file(lfp.join("slab+z.exr")).unwrap();
    let e = fails(lf(&["info", s(&lfp)]));
    assert!(e.contains("slab+z.exr"), "{e}");
    // A hand-edited manifest that is still valid JSON fails its checksum.
    ok(build(&scene, &lfp, &[]));
    let m = lfp.join("manifest.json");
    let text = std::fs::read_to_string(&m).unwrap().replace("\"spp\": 1", "\"spp\": 2");
    std::fs::write(&m, text).unwrap();
    let e = fails(lf(&["info", s(&lfp)]));
    assert!(e.contains("checksum") && e.contains("crc32"), "{e}");
    // Every truncation of a .vlf is an error in `vlf info`.
    let v = d.join("a.vlf");
    ok(vlf(&["solve", s(&scene), "-n", "8", "-m", "2", "-o", s(&v), "-q"]));
    let good = std::fs::read(&v).unwrap();
    let cut = d.join("cut.vlf");
    let step = (good.len() / 40).max(1);
    for n in (0..good.len()).step_by(step).chain([good.len() - 1]) {
        std::fs::write(&cut, &good[..n]).unwrap();
        fails(vlf(&["info", s(&cut)]));
    }
}

/// Item 11: OBJ edge cases.
#[test]
fn obj_edge_cases() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("o.png");
    std::fs::write(d.join("m.mtl"), "newmtl a\nKe 1 1 1\n").unwrap();
    let quad = "mtllib m.mtl\nusemtl a\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvn 0 0 1\n";
    for (body, line, what) in [
        ("f 1/1/1 2/9/1 3/1/1\n", 9, "texture coordinate index 9 is out of range"),
        ("f 1//1 2//2 3//1\n", 9, "normal index 2 is out of range"),
        ("f 1/-3 2/1 3/1\n", 9, "relative texture coordinate index -3"),
    ] {
        std::fs::write(d.join("e.obj"), format!("{quad}{body}")).unwrap();
        let e = fails(render_tiny(&d.join("e.obj"), &out));
        assert!(e.contains(&format!("e.obj:{line}:")) && e.contains(what), "{e}");
    }
    // A byte-order mark and CR-only line endings load, with the lines a
    // text editor shows.
    let text = format!("\u{feff}{quad}f 1 2 3 4\n").replace('\n', "\r");
    std::fs::write(d.join("cr.obj"), text).unwrap();
    ok(render_tiny(&d.join("cr.obj"), &out));
    std::fs::write(d.join("cr.obj"), format!("{quad}f 1 2 x\n").replace('\n', "\r")).unwrap();
    assert!(fails(render_tiny(&d.join("cr.obj"), &out)).contains("cr.obj:9:"));
    // Huge and tiny triangles are valid, not degenerate.
    let obj = "mtllib m.mtl\nusemtl a\nv 0 0 0\nv 1e10 0 0\nv 0 1e10 0\nv 0 0 0\nv 1e-12 0 0\nv 0 1e-12 0\nf 1 2 3\nf 4 5 6\n";
    std::fs::write(d.join("sizes.obj"), obj).unwrap();
    let o = ok(render_tiny(&d.join("sizes.obj"), &out));
    assert!(!String::from_utf8_lossy(&o.stderr).contains("degenerate"));
}

/// Item 12: error messages without repeated causes, Rust debug formatting
/// or command-line flags where a file field is at fault.
#[test]
fn error_messages_say_it_once_and_in_the_files_terms() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = cornell(d);
    let e = fails(lf(&[
        "render",
        s(&d.join("none.obj")),
        "--eye",
        "0,0,3",
        "--target",
        "0,0,0",
        "-o",
        s(&d.join("x.png")),
    ]));
    assert_eq!(e.matches("No such file").count(), 1, "{e}");
    assert!(!e.contains("os error"), "{e}");
    let lfp = d.join("a.lf");
    ok(build(&scene, &lfp, &[]));
    // A manifest error names the manifest's field, not a flag (the checksum
    // is made right, so that the range check is what fails).
    let m = lfp.join("manifest.json");
    let mut man: lightfield::slab::Manifest = serde_json::from_slice(&std::fs::read(&m).unwrap()).unwrap();
    man.max_depth = 5000;
    man.crc32 = Some(man.checksum());
    std::fs::write(&m, serde_json::to_vec_pretty(&man).unwrap()).unwrap();
    let e = fails(lf(&["info", s(&lfp)]));
    assert!(e.contains("field `max_depth`") && !e.contains("--"), "{e}");
    // A camera inside the box: the warning shows the box plainly.
    ok(build(&scene, &lfp, &[]));
    let o = ok(lf(&[
        "view",
        s(&lfp),
        "--eye",
        "0,0,0",
        "--target",
        "0,0,-1",
        "--size",
        "4x4",
        "-o",
        s(&d.join("in.png")),
    ]));
    let w = String::from_utf8_lossy(&o.stderr);
    assert!(w.contains("inside the scene's box [") && !w.contains("Vec3"), "{w}");
    let o = ok(lf(&["info", s(&lfp)]));
    assert!(!String::from_utf8_lossy(&o.stdout).contains("Vec3"));
    // A negative exposure is read as a number and refused with the reason.
    let e = fails(lf(&[
        "view",
        s(&lfp),
        "--eye",
        "0,0,3",
        "--target",
        "0,0,0",
        "-o",
        s(&d.join("x.png")),
        "--exposure",
        "-1",
    ]));
    assert!(e.contains("multiplies radiance"), "{e}");
}

/// Item 10: values a file cannot hold are refused on reading, whatever
/// wrote them: negative or NaN radiance in a slab, depth below zero, a
/// codeword outside the training space.
#[test]
fn impossible_values_in_files_are_refused() {
    use lightfield::core::fsio::Output;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = cornell(d);
    let lfp = d.join("a.lf");
    // With stored depth beside the proxy, so that the depth can be damaged.
    ok(build(&scene, &lfp, &["--keep-depth"]));
    let good = lightfield::slab::LightField::load(&lfp).unwrap();
    for (what, change) in [
        (
            "radiance",
            Box::new(|f: &mut lightfield::slab::LightField| f.slabs[0].rgb[3][1] = -1.0) as Box<dyn Fn(&mut _)>,
        ),
        (
            "radiance",
            Box::new(|f: &mut lightfield::slab::LightField| f.slabs[0].rgb[0][0] = f32::NAN),
        ),
        (
            "depth",
            Box::new(|f: &mut lightfield::slab::LightField| f.slabs[0].depth[5] = -2.0),
        ),
    ] {
        let mut bad = good.clone();
        change(&mut bad);
        let p = d.join("bad.lf");
        bad.save(&Output::new(&p, lightfield::slab::LIGHT_FIELD).unwrap(), "bad")
            .unwrap();
        let e = lightfield::slab::LightField::load(&p).unwrap_err().to_string();
        assert!(e.contains(what) && e.contains("slab+z.exr"), "{e}");
    }
    let params = lightfield::vq::VqParams {
        codebook: 4,
        train: 64,
        ..lightfield::vq::VqParams::default()
    };
    let mut vq = lightfield::vq::compress(&good, &params, "a", &lightfield::core::NoProgress)
        .unwrap()
        .field;
    vq.codebook.words[0] = 1.5;
    let p = d.join("bad.lfz");
    vq.save(&Output::new(&p, lightfield::vq::LFZ_OUTPUT).unwrap()).unwrap();
    let e = lightfield::vq::CompressedLightField::load(&p).unwrap_err().to_string();
    assert!(e.contains("training space"), "{e}");
}
