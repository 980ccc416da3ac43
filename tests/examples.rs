//! The user-facing examples run, on small settings, and write what they say.
//! `cargo test` builds every example before it runs the tests; this runs the
//! built programs in a temporary directory.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The built example `name`, beside this test's own executable
/// (`target/<profile>/deps/examples-…` → `target/<profile>/examples/name`).
fn example(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent().and_then(Path::parent).unwrap();
    let p = profile_dir
        .join("examples")
        .join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        p.exists(),
        "{} is not built: `cargo test` builds the examples first",
        p.display()
    );
    p
}

fn run(name: &str, dir: &Path, args: &[&str]) -> String {
    let o = Command::new(example(name))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn data(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data")
        .join(name)
        .display()
        .to_string()
}

fn png_size(p: &Path) -> (u32, u32) {
    image::image_dimensions(p).unwrap()
}

#[test]
fn build_and_view_writes_the_light_field_and_the_view() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (scene, camera) = (data("cornell-box.obj"), data("cornell-box.camera.json"));
    let args = [scene.as_str(), camera.as_str(), "v.png", "4", "16", "1"];
    let out = run("build_and_view", d, &args);
    assert!(out.contains("written"), "{out}");
    assert_eq!(png_size(&d.join("v.png")), (512, 512));
    lightfield::slab::LightField::load(&d.join("v.lf")).unwrap();
    // A second run may replace its own outputs (they are of their kind).
    run("build_and_view", d, &args);
}

#[test]
fn vlf_inside_views_from_inside() {
    let dir = tempfile::tempdir().unwrap();
    let out = run(
        "vlf_inside",
        dir.path(),
        &[&data("cornell-box.obj"), "in.png", "16", "3"],
    );
    assert!(out.contains("T-intersections"), "{out}");
    assert_eq!(png_size(&dir.path().join("in.png")), (256, 256));
}

#[test]
fn compress_and_view_reports_ratio_and_psnr() {
    let dir = tempfile::tempdir().unwrap();
    let out = run("compress_and_view", dir.path(), &[&data("cornell-box.obj"), "."]);
    assert!(out.contains(":1") && out.contains("dB"), "{out}");
    lightfield::vq::CompressedLightField::load(&dir.path().join("compressed.lfz")).unwrap();
    assert!(dir.path().join("raw.png").exists() && dir.path().join("compressed.png").exists());
}

#[test]
fn camera_path_writes_every_frame_and_the_preview() {
    let dir = tempfile::tempdir().unwrap();
    let out = run(
        "camera_path",
        dir.path(),
        &[&data("cornell-box.path.json"), "frames", "24x16"],
    );
    let frames = std::fs::read_dir(dir.path().join("frames"))
        .unwrap()
        .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with("frame-"))
        .count();
    let path = lightfield::core::CameraPath::from_file(Path::new(&data("cornell-box.path.json"))).unwrap();
    assert_eq!(frames, path.frame_count(), "{out}");
    assert_eq!(png_size(&dir.path().join("frames/frame-00000.png")), (24, 16));
    assert!(dir.path().join("frames/preview.gif").exists());
}
