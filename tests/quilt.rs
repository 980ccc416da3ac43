//! Looking Glass quilts from the command line: the naming convention, the
//! tile order (view 0, the leftmost, at the bottom left) and off-axis views
//! converging on the focal plane, checked on a scene whose one bright
//! marker lies behind the focal plane, so that it moves left to right
//! across the views; and the principal-point shift of a camera file.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn lf(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lf")).args(args).output().unwrap()
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A small emitting square at z = −1 (facing +z) in an otherwise empty,
/// black scene, and a camera at z = 3 looking at the origin (the focal
/// plane, 3 away; the marker lies 4 away, behind it).
fn marker_scene(dir: &Path) -> (PathBuf, PathBuf) {
    std::fs::write(dir.join("m.mtl"), "newmtl glow\nKd 0 0 0\nKe 4 4 4\n").unwrap();
    let obj = dir.join("m.obj");
    std::fs::write(
        &obj,
        "mtllib m.mtl\nv -0.15 -0.15 -1\nv 0.15 -0.15 -1\nv 0.15 0.15 -1\nv -0.15 0.15 -1\nusemtl glow\nf 1 2 3 4\n",
    )
    .unwrap();
    let cam = dir.join("cam.json");
    std::fs::write(
        &cam,
        r#"{"eye": [0, 0, 3], "target": [0, 0, 0], "vfov_deg": 30, "width": 64, "height": 64}"#,
    )
    .unwrap();
    (obj, cam)
}

/// The marker's centroid x in each tile of a 3×2 quilt of 96×64, by view
/// (tile (col, row from the bottom) holds view row·3 + col).
fn marker_by_view(quilt: &Path) -> Vec<f32> {
    let img = image::open(quilt).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (96, 64));
    (0..6)
        .map(|view| {
            let (col, row) = (view % 3, view / 3);
            let (x0, y0) = (col * 32, 64 - (row + 1) * 32);
            let (mut sum, mut n) = (0.0f32, 0.0f32);
            for y in y0..y0 + 32 {
                for x in x0..x0 + 32 {
                    let v = img.get_pixel(x, y).0[1] as f32;
                    if v > 64.0 {
                        sum += (x - x0) as f32 * v;
                        n += v;
                    }
                }
            }
            assert!(n > 0.0, "view {view} shows no marker");
            sum / n
        })
        .collect()
}

const QUILT: &[&str] = &[
    "--quilt",
    "portrait",
    "--cols",
    "3",
    "--rows",
    "2",
    "--quilt-size",
    "96x64",
    "--view-cone",
    "20",
];

#[test]
fn a_quilt_is_named_ordered_and_sheared_as_displays_expect() {
    let d = tempfile::tempdir().unwrap();
    let (obj, cam) = marker_scene(d.path());
    let (obj, cam) = (obj.to_str().unwrap(), cam.to_str().unwrap());
    let out = d.path().join("marker.png");
    let mut args = vec![
        "render",
        obj,
        "--camera",
        cam,
        "--spp",
        "4",
        "-q",
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend(QUILT);
    ok(&lf(&args));
    // The layout is in the name; nothing is written under the name given.
    let named = d.path().join("marker_qs3x2a0.75.png");
    assert!(named.exists() && !out.exists());
    let xs = marker_by_view(&named);
    // Behind the focal plane, the marker moves with the camera: left to
    // right from view 0 to view 5, and symmetrically about the centre.
    assert!(xs.windows(2).all(|w| w[1] > w[0] + 0.5), "{xs:?}");
    assert!(((xs[0] + xs[5]) / 2.0 - 16.0).abs() < 1.0, "{xs:?}");
    // A point on the focal plane stays put: the frusta converge there. The
    // marker's parallax over the 20° cone is its depth's: the eye moves by
    // ±3·tan 10°, and a point 4 away from it shifts by 1 − 3/4 of that
    // against the focal plane, on a focal plane 2·3·tan 15° · (24/32) wide
    // spread over 32 pixels of tile.
    let expected = 2.0 * 3.0 * 10f32.to_radians().tan() * 0.25 / (2.0 * 3.0 * 15f32.to_radians().tan() * 0.75) * 32.0;
    assert!(((xs[5] - xs[0]) - expected).abs() < 1.5, "{xs:?} vs {expected}");

    // The same quilt from a light field of the scene: the same order.
    let field = d.path().join("m.lf");
    ok(&lf(&[
        "build-slabs",
        obj,
        "--slabs",
        "+z",
        "--st",
        "8",
        "--uv",
        "32",
        "--spp",
        "1",
        "-q",
        "-o",
        field.to_str().unwrap(),
    ]));
    let out = d.path().join("from-field_qs3x2a0.75.png");
    let mut args = vec![
        "view",
        field.to_str().unwrap(),
        "--camera",
        cam,
        "-q",
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend(QUILT);
    ok(&lf(&args));
    let ys = marker_by_view(&out);
    assert!(ys.windows(2).all(|w| w[1] > w[0]), "{ys:?}");

    // Bad layouts are named errors.
    let o = lf(&["render", obj, "--camera", cam, "-o", "x.png", "--quilt", "huge"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a quilt preset"));
    let o = lf(&[
        "render", obj, "--camera", cam, "-o", "x.png", "--quilt", "go", "--cols", "0",
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--quilt"));
}

#[test]
fn a_camera_file_shift_moves_the_image_not_the_eye() {
    let d = tempfile::tempdir().unwrap();
    let (obj, _) = marker_scene(d.path());
    // The marker sits on the axis; a shift of half a half-width to the
    // right moves it a quarter of the image to the left.
    let cam = d.path().join("shifted.json");
    std::fs::write(
        &cam,
        r#"{"eye": [0, 0, 3], "target": [0, 0, 0], "vfov_deg": 30, "width": 64, "height": 64, "shift": [0.5, 0]}"#,
    )
    .unwrap();
    let out = d.path().join("s.png");
    ok(&lf(&[
        "render",
        obj.to_str().unwrap(),
        "--camera",
        cam.to_str().unwrap(),
        "--spp",
        "4",
        "-q",
        "-o",
        out.to_str().unwrap(),
    ]));
    let img = image::open(&out).unwrap().to_rgb8();
    let (mut sum, mut n) = (0.0f32, 0.0f32);
    for (x, _, p) in img.enumerate_pixels() {
        if p.0[1] > 64 {
            sum += x as f32 + 0.5;
            n += 1.0;
        }
    }
    assert!(n > 0.0);
    assert!((sum / n - 16.0).abs() < 1.0, "marker at x = {}", sum / n);
    // The flag does the same and a bad value is refused by name.
    let o = lf(&[
        "render",
        obj.to_str().unwrap(),
        "--eye",
        "0,0,3",
        "--target",
        "0,0,0",
        "--shift",
        "x",
        "-o",
        "t.png",
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--shift"));
}
