//! Light fields out, from the command line: Looking Glass quilts (the
//! naming convention, the tile order — view 0, the leftmost, at the bottom
//! left — and off-axis views converging on the focal plane) and HCI view
//! grids (files, parameters, depth and disparity that agree with the
//! views), checked on a scene whose one bright marker lies behind the focal
//! plane, so that it moves left to right across the views; and the
//! principal-point shift of a camera file.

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

/// A light field of the +z slab of `obj` (st 8, uv `uv`, 1 path per
/// sample) beside it.
fn light_field(obj: &Path, uv: u32) -> PathBuf {
    let field = obj.with_extension("lf");
    let uv = uv.to_string();
    ok(&lf(&[
        "build-slabs",
        obj.to_str().unwrap(),
        "--slabs",
        "+z",
        "--st",
        "8",
        "--uv",
        &uv,
        "--spp",
        "1",
        "-q",
        "-o",
        field.to_str().unwrap(),
    ]));
    field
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
    let field = light_field(Path::new(obj), 32);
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

/// The centroid (x, y) of the bright pixels of a PNG.
fn centroid(path: &Path) -> (f32, f32) {
    let img = image::open(path).unwrap().to_rgb8();
    let (mut sx, mut sy, mut n) = (0.0f32, 0.0f32, 0.0f32);
    for (x, y, p) in img.enumerate_pixels() {
        let v = p.0[1] as f32;
        if v > 64.0 {
            sx += (x as f32 + 0.5) * v;
            sy += (y as f32 + 0.5) * v;
            n += v;
        }
    }
    assert!(n > 0.0, "{} shows no marker", path.display());
    (sx / n, sy / n)
}

/// A PFM's values, rows from the top.
fn read_pfm(path: &Path) -> (u32, u32, Vec<f32>) {
    let b = std::fs::read(path).unwrap();
    let text = String::from_utf8_lossy(&b[..b.len().min(32)]).to_string();
    let mut lines = text.splitn(4, '\n');
    assert_eq!(lines.next(), Some("Pf"));
    let size: Vec<u32> = lines.next().unwrap().split(' ').map(|x| x.parse().unwrap()).collect();
    assert_eq!(lines.next(), Some("-1"));
    let head = format!("Pf\n{} {}\n-1\n", size[0], size[1]).len();
    assert_eq!(b.len(), head + 4 * (size[0] * size[1]) as usize);
    let v: Vec<f32> = b[head..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let w = size[0] as usize;
    let rows: Vec<f32> = v.chunks_exact(w).rev().flatten().copied().collect();
    (size[0], size[1], rows)
}

#[test]
fn an_hci_view_grid_agrees_with_its_own_depth_and_disparity() {
    let d = tempfile::tempdir().unwrap();
    let (obj, cam) = marker_scene(d.path());
    let field = light_field(&obj, 64);
    let views = d.path().join("views");
    let (f, c, v) = (field.to_str().unwrap(), cam.to_str().unwrap(), views.to_str().unwrap());
    let export = [
        "export",
        f,
        "--views",
        v,
        "--camera",
        c,
        "--grid",
        "3",
        "--baseline",
        "0.1",
        "-q",
    ];
    ok(&lf(&export));
    let names: Vec<String> = std::fs::read_dir(&views)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert_eq!(names.len(), 12, "{names:?}");
    for k in 0..9 {
        assert!(names.contains(&format!("input_Cam{k:03}.png")), "{names:?}");
    }
    // The centre view is the view of the camera itself, bit for bit.
    let single = d.path().join("centre.png");
    ok(&lf(&["view", f, "--camera", c, "-q", "-o", single.to_str().unwrap()]));
    assert_eq!(
        std::fs::read(&single).unwrap(),
        std::fs::read(views.join("input_Cam004.png")).unwrap()
    );
    // The parameters say the rig: 3×3, 100 mm apart (scene units are metres
    // by default), focused at the eye–target distance.
    let cfg = std::fs::read_to_string(views.join("parameters.cfg")).unwrap();
    let get = |k: &str| -> f64 {
        let line = cfg
            .lines()
            .find(|l| l.starts_with(&format!("{k} =")))
            .unwrap_or_else(|| panic!("{k}: {cfg}"));
        line.split('=').nth(1).unwrap().trim().parse().unwrap()
    };
    assert_eq!(
        (
            get("num_cams_x"),
            get("num_cams_y"),
            get("baseline_mm"),
            get("focus_distance_m")
        ),
        (3.0, 3.0, 100.0, 3.0)
    );
    // Depth along the axis at the marker: 4 (the marker is at z = −1, the
    // eye at z = 3); its disparity b·f·(1/4 − 1/3), f in pixels from the
    // focal length and sensor.
    let (w, h, depth) = read_pfm(&views.join("gt_depth_lowres.pfm"));
    let (_, _, disp) = read_pfm(&views.join("gt_disp_lowres.pfm"));
    assert_eq!((w, h), (64, 64));
    let (mx, my) = centroid(&views.join("input_Cam004.png"));
    let at = (my as usize) * 64 + mx as usize;
    assert!((depth[at] - 4.0).abs() < 0.05, "depth {}", depth[at]);
    let f_px = get("focal_length_mm") / get("sensor_size_mm") * 64.0;
    let want = 0.1 * f_px * (1.0 / 4.0 - 1.0 / 3.0);
    assert!(
        (disp[at] as f64 - want).abs() < 0.02,
        "disparity {} vs {want}",
        disp[at]
    );
    // And the views move by it: one camera right moves the marker by −d,
    // one camera down by −d downwards (it is farther than the focal plane).
    let (x3, y3) = centroid(&views.join("input_Cam003.png"));
    let (x5, _) = centroid(&views.join("input_Cam005.png"));
    let (_, y1) = centroid(&views.join("input_Cam001.png"));
    let (_, y7) = centroid(&views.join("input_Cam007.png"));
    assert!(((x5 - x3) as f64 + 2.0 * want).abs() < 0.5, "{x3} → {x5}, d {want}");
    assert!(
        ((y7 - y1) as f64 + 2.0 * want).abs() < 0.5 && (y3 - my).abs() < 0.5,
        "{y1} → {y7}, d {want}"
    );
    // Exporting again replaces its own output; an even grid is refused.
    ok(&lf(&export));
    let o = lf(&["export", f, "--views", v, "--camera", c, "--grid", "4", "-q"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("odd"));
}
