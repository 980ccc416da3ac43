//! Reconstruction against closed-form answers: emissive patterns on planes
//! (no interreflection, so every radiance is known exactly), viewed through
//! each filter and through a synthetic aperture.

use glam::{Vec2, Vec3};
use lf_core::{render_field, Camera, CameraSpec, Film, Filter, NoProgress, RadianceField, Ray, ViewOptions};
use lf_scene::{Bounds, Material, Scene};
use lf_slab::{build_light_field, padded_box, LightField, SlabGeometry, SlabId, SlabParams};

const BRIGHT: f32 = 1.0;
const DARK: f32 = 0.25;
const PLUS_Z: SlabId = SlabId {
    axis: 2,
    positive: true,
};

/// The scene's box is fixed by four specks at the corners of
/// [−1, 1]² × [−0.6, 0.6], far outside the views, so that the slab geometry
/// is known before the pattern is laid out.
fn specks() -> Vec<[Vec3; 3]> {
    let mut t = Vec::new();
    for (x, y, z) in [(-1.0, -1.0, -0.6), (1.0, 1.0, 0.6), (-1.0, 1.0, 0.6), (1.0, -1.0, -0.6)] {
        let p = Vec3::new(x, y, z);
        let s = 0.01 * Vec3::new(-x, -y, 0.0);
        t.push([p, p + Vec3::new(s.x, 0.0, 0.0), p + Vec3::new(0.0, s.y, 0.0)]);
    }
    t
}

fn slab_geometry(m: u32, n: u32) -> SlabGeometry {
    let b = Bounds {
        min: Vec3::new(-1.0, -1.0, -0.6),
        max: Vec3::new(1.0, 1.0, 0.6),
    };
    SlabGeometry::new(PLUS_Z, padded_box(b), m, n)
}

/// A +z-facing emissive checkerboard at height z over the rectangle
/// [x0, x1] × [y0, y1], with squares of side `square` starting at (x0, y0).
fn checker(
    z: f32,
    (x0, x1): (f32, f32),
    (y0, y1): (f32, f32),
    square: f32,
    tris: &mut Vec<[Vec3; 3]>,
    ids: &mut Vec<u32>,
) {
    let (nx, ny) = (((x1 - x0) / square).round() as i32, ((y1 - y0) / square).round() as i32);
    for j in 0..ny {
        for i in 0..nx {
            let (a, b) = (x0 + i as f32 * square, y0 + j as f32 * square);
            let p = |x: f32, y: f32| Vec3::new(x, y, z);
            let (c00, c10, c11, c01) = (p(a, b), p(a + square, b), p(a + square, b + square), p(a, b + square));
            tris.push([c00, c10, c11]);
            tris.push([c00, c11, c01]);
            let id = if (i + j) % 2 == 0 { 1 } else { 2 };
            ids.extend([id, id]);
        }
    }
}

fn scene(mut tris: Vec<[Vec3; 3]>, mut ids: Vec<u32>) -> Scene {
    let black = Material {
        kd: Vec3::ZERO,
        ..Material::default()
    };
    let glow = |e: f32| Material {
        kd: Vec3::ZERO,
        ke: Vec3::splat(e),
        ..Material::default()
    };
    let n = specks().len();
    tris.extend(specks());
    ids.extend(std::iter::repeat_n(0, n));
    Scene::from_triangles(tris, ids, vec![black, glow(BRIGHT), glow(DARK)]).unwrap()
}

fn build(scene: &Scene, m: u32, n: u32) -> LightField {
    let p = SlabParams {
        st: m,
        uv: n,
        spp: 4,
        slabs: vec![PLUS_Z],
        ..SlabParams::default()
    };
    let lf = build_light_field(scene, &p, &NoProgress).unwrap().0;
    assert_eq!(lf.slabs[0].geometry, slab_geometry(m, n));
    lf
}

fn camera(eye: [f32; 3], fov: f32, size: u32, aperture: Option<f32>, focus: Option<f32>) -> Camera {
    let spec = CameraSpec {
        eye: Some(eye),
        target: Some([0.0, 0.0, 0.0]),
        vfov_deg: Some(fov),
        width: Some(size),
        height: Some(size),
        aperture,
        focus_distance: focus,
        ..CameraSpec::default()
    };
    Camera::new(&spec.resolve().unwrap())
}

fn view(lf: &LightField, cam: &Camera, filter: Filter) -> Film {
    render_field(
        lf,
        cam,
        &ViewOptions {
            filter,
            ..ViewOptions::default()
        },
    )
}

#[test]
fn a_pattern_in_the_uv_plane_is_reconstructed_exactly_by_quadrilinear() {
    // Squares of 3×3 uv cells, aligned with the cells, in the uv plane
    // (z = 0): every sample of every st image is exactly its cell's colour,
    // whatever the jitter, so quadrilinear must equal the bilinear
    // interpolation of the cell colours at the viewing ray's (u, v).
    let (m, n) = (6, 48);
    let g = slab_geometry(m, n);
    let cell = 2.0 * g.uv_half / n as f32;
    // Cells whose squares lie inside [−0.9, 0.9]².
    let first = ((-0.9 + g.uv_half) / cell).map(|c| (c / 3.0).ceil() * 3.0);
    let last = ((0.9 + g.uv_half) / cell).map(|c| (c / 3.0).floor() * 3.0);
    let x0 = -g.uv_half.x + first.x * cell.x;
    let x1 = -g.uv_half.x + last.x * cell.x;
    let y0 = -g.uv_half.y + first.y * cell.y;
    let y1 = -g.uv_half.y + last.y * cell.y;
    assert!((cell.x - cell.y).abs() < 1e-6);
    let (mut tris, mut ids) = (Vec::new(), Vec::new());
    checker(0.0, (x0, x1), (y0, y1), 3.0 * cell.x, &mut tris, &mut ids);
    let lf = build(&scene(tris, ids), m, n);
    let colour = |k: i32, l: i32| {
        let (a, b) = ((k - first.x as i32).div_euclid(3), (l - first.y as i32).div_euclid(3));
        if (a + b).rem_euclid(2) == 0 {
            BRIGHT
        } else {
            DARK
        }
    };
    let cam = camera([0.15, 0.1, 2.6], 18.0, 48, None, None);
    let film = view(&lf, &cam, Filter::Linear);
    let mut worst = 0.0f32;
    for y in 0..48 {
        for x in 0..48 {
            let ray = cam.ray(x as f32 + 0.5, y as f32 + 0.5, Vec2::ZERO);
            let c = g.coords(&ray).unwrap();
            let (k, fu) = (c.u.floor() as i32, c.u - c.u.floor());
            let (l, fv) = (c.v.floor() as i32, c.v - c.v.floor());
            let expect = (1.0 - fu) * (1.0 - fv) * colour(k, l)
                + fu * (1.0 - fv) * colour(k + 1, l)
                + (1.0 - fu) * fv * colour(k, l + 1)
                + fu * fv * colour(k + 1, l + 1);
            worst = worst.max((film.pixel(x, y).x - expect).abs());
        }
    }
    assert!(worst < 1e-4, "quadrilinear differs from the exact answer by {worst}");
}

/// Mean squared error of a view against the analytic image of a checker at
/// height z (the colour where each pixel's ray meets the plane).
fn checker_mse(film: &Film, cam: &Camera, z: f32, x0: f32, y0: f32, square: f32) -> f64 {
    let mut sum = 0.0f64;
    for y in 0..cam.height {
        for x in 0..cam.width {
            let ray: Ray = cam.ray(x as f32 + 0.5, y as f32 + 0.5, Vec2::ZERO);
            let p = ray.at((z - ray.origin.z) / ray.dir.z);
            let (a, b) = (
                ((p.x - x0) / square).floor() as i32,
                ((p.y - y0) / square).floor() as i32,
            );
            let expect = if (a + b).rem_euclid(2) == 0 { BRIGHT } else { DARK };
            sum += ((film.pixel(x, y).x - expect) as f64).powi(2);
        }
    }
    sum / (cam.width * cam.height) as f64
}

#[test]
fn depth_correction_beats_quadrilinear_off_the_uv_plane() {
    let (z, square) = (0.4, 0.2);
    let (mut tris, mut ids) = (Vec::new(), Vec::new());
    checker(z, (-0.8, 0.8), (-0.8, 0.8), square, &mut tris, &mut ids);
    let lf = build(&scene(tris, ids), 8, 64);
    let cam = camera([0.13, 0.07, 2.5], 22.0, 64, None, None);
    let quad = checker_mse(&view(&lf, &cam, Filter::Linear), &cam, z, -0.8, -0.8, square);
    let depth = checker_mse(&view(&lf, &cam, Filter::DepthCorrected), &cam, z, -0.8, -0.8, square);
    assert!(
        depth < 0.5 * quad,
        "depth-corrected MSE {depth:.5} should be well under quadrilinear's {quad:.5}"
    );
}

/// Standard deviation of the radiance over columns x0..x1: the contrast
/// left of a checker there (blurring averages its squares towards grey).
fn contrast(f: &Film, x0: u32, x1: u32) -> f32 {
    let vals: Vec<f32> = (4..f.height - 4)
        .flat_map(|y| (x0..x1).map(move |x| (x, y)))
        .map(|(x, y)| f.pixel(x, y).x)
        .collect();
    let mean = vals.iter().sum::<f32>() / vals.len() as f32;
    (vals.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / vals.len() as f32).sqrt()
}

#[test]
fn an_aperture_blurs_what_is_off_the_focal_plane_and_keeps_the_focal_plane_sharp() {
    // Left half: a checker at z = +0.35; right half: one at z = −0.35.
    let (near_z, far_z, square) = (0.35, -0.35, 0.12);
    let (mut tris, mut ids) = (Vec::new(), Vec::new());
    checker(near_z, (-0.84, 0.0), (-0.84, 0.84), square, &mut tris, &mut ids);
    checker(far_z, (0.0, 0.84), (-0.84, 0.84), square, &mut tris, &mut ids);
    let lf = build(&scene(tris, ids), 16, 96);
    let eye = [0.0, 0.0, 2.5];
    // The contrast of the exact image of the two checkers (each pixel the
    // colour where its centre ray meets its plane) is the reference.
    let pin_cam = camera(eye, 24.0, 64, None, None);
    let mut exact = Film::new(64, 64);
    for y in 0..64 {
        for x in 0..64 {
            let ray: Ray = pin_cam.ray(x as f32 + 0.5, y as f32 + 0.5, Vec2::ZERO);
            let z = if x < 32 { near_z } else { far_z };
            let p = ray.at((z - ray.origin.z) / ray.dir.z);
            let (x0, y0) = (if x < 32 { -0.84 } else { 0.0 }, -0.84);
            let (a, b) = (
                ((p.x - x0) / square).floor() as i32,
                ((p.y - y0) / square).floor() as i32,
            );
            exact.rgb[(y * 64 + x) as usize] = Vec3::splat(if (a + b).rem_euclid(2) == 0 { BRIGHT } else { DARK });
        }
    }
    let (left, right) = ((6, 24), (40, 58));
    let (pin_l, pin_r) = (contrast(&exact, left.0, left.1), contrast(&exact, right.0, right.1));
    for (focus_z, sharp, blurred) in [(near_z, left, right), (far_z, right, left)] {
        // A lens of radius 1.5 covers about 2 st cells of this slab (0.46
        // wide) on either side.
        let cam = camera(eye, 24.0, 64, Some(1.5), Some(2.5 - focus_z));
        let f = view(&lf, &cam, Filter::Linear);
        let s = contrast(&f, sharp.0, sharp.1) / if sharp == left { pin_l } else { pin_r };
        let b = contrast(&f, blurred.0, blurred.1) / if blurred == left { pin_l } else { pin_r };
        // Against the exact image: the plane in focus keeps what the grids
        // resolve of it (st 16 / uv 96 resolve the far checker's small
        // squares to about half their contrast), while the other plane,
        // a sum of the ~16 st images under the aperture, keeps only a faint
        // alias.
        assert!(
            s > 0.45,
            "focused at z = {focus_z}: the plane in focus lost contrast ({s:.2} of the exact image's)"
        );
        assert!(
            b < 0.4 && s > b + 0.3,
            "focused at z = {focus_z}: the other plane is not blurred ({b:.2} of the exact image's)"
        );
    }
}

#[test]
fn aperture_zero_is_the_pinhole_view_bit_for_bit() {
    let (mut tris, mut ids) = (Vec::new(), Vec::new());
    checker(0.2, (-0.8, 0.8), (-0.8, 0.8), 0.2, &mut tris, &mut ids);
    let lf = build(&scene(tris, ids), 4, 32);
    for filter in [Filter::Nearest, Filter::Linear, Filter::DepthCorrected] {
        let pin = view(&lf, &camera([0.1, 0.0, 2.5], 25.0, 32, None, None), filter);
        let zero = view(&lf, &camera([0.1, 0.0, 2.5], 25.0, 32, Some(0.0), Some(1.7)), filter);
        assert_eq!(pin, zero, "{filter:?}");
    }
}

#[test]
fn a_light_field_without_depth_offers_every_filter_but_depth_correction() {
    let (mut tris, mut ids) = (Vec::new(), Vec::new());
    checker(0.2, (-0.8, 0.8), (-0.8, 0.8), 0.2, &mut tris, &mut ids);
    let mut lf = build(&scene(tris, ids), 4, 16);
    assert!(lf.has_depth() && lf.supports(Filter::DepthCorrected));
    for s in &mut lf.slabs {
        s.depth.clear();
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nodepth.lf");
    lf.save(
        &lf_core::fsio::Output::new(&path, lf_slab::LIGHT_FIELD).unwrap(),
        "synthetic",
    )
    .unwrap();
    let back = LightField::load(&path).unwrap();
    assert_eq!(back, lf);
    assert!(!back.has_depth() && !back.supports(Filter::DepthCorrected));
    assert!(back.supports(Filter::Linear));
    // Asked anyway, depth correction falls back to quadrilinear.
    let cam = camera([0.1, 0.0, 2.5], 25.0, 16, None, None);
    assert_eq!(
        view(&back, &cam, Filter::DepthCorrected).rgb,
        view(&back, &cam, Filter::Linear).rgb
    );
}

#[test]
fn depth_is_unfolded_through_mirrors() {
    // A mirror at z = 0 facing +z and a diffuse wall at z = 1 facing it.
    let q = |z: f32, up: bool| {
        let (a, b, c, d) = (
            Vec3::new(-1.0, -1.0, z),
            Vec3::new(1.0, -1.0, z),
            Vec3::new(1.0, 1.0, z),
            Vec3::new(-1.0, 1.0, z),
        );
        if up {
            [[a, b, c], [a, c, d]]
        } else {
            [[a, c, b], [a, d, c]]
        }
    };
    let mirror = Material {
        surface: lf_scene::Surface::Mirror,
        kd: Vec3::ZERO,
        ks: Vec3::splat(0.9),
        ..Material::default()
    };
    let [m0, m1] = q(0.0, true);
    let [w0, w1] = q(1.0, false);
    let scene = Scene::from_triangles(
        vec![m0, m1, w0, w1],
        vec![0, 0, 1, 1],
        vec![mirror, Material::default()],
    )
    .unwrap();
    let ray = Ray::new(Vec3::new(0.1, 0.2, 0.5), Vec3::new(0.0, 0.3, -1.0));
    // 0.5 down to the mirror, then 1 back up to the wall, along the slant.
    let slant = Vec3::new(0.0, 0.3, -1.0).length();
    let d = lf_slab::unfolded_depth(&scene, ray);
    assert!((d - 1.5 * slant).abs() < 1e-4, "{d} vs {}", 1.5 * slant);
    // Straight at the diffuse wall: the plain distance.
    let up = Ray::new(Vec3::new(0.0, 0.0, 0.5), Vec3::Z);
    assert!((lf_slab::unfolded_depth(&scene, up) - 0.5).abs() < 1e-5);
}

/// A uv cell of `g` seen from its st plane: its footprint on the plane at
/// height z (scene units).
fn footprint(g: &SlabGeometry, z: f32) -> f32 {
    let h = z - g.center.z;
    2.0 * g.uv_half.x / g.n.x as f32 * (g.st_distance - h) / g.st_distance
}

/// The light field with only the exact proxy for depth (no stored depth).
fn proxied(scene: &Scene, lf: &LightField) -> LightField {
    let mut p = lf.clone();
    p.keep_proxy_of(scene, lf_slab::ProxyChoice::Exact, false).unwrap();
    assert!(p.slabs.iter().all(|s| s.depth.is_empty() && s.surface.is_empty()));
    assert!(p.has_depth() && p.supports(Filter::DepthCorrected));
    p
}

/// How far (in scene units, in the plane) the point where `ray` meets the
/// plane z lies from the nearest line of a checker of side `square`
/// starting at (x0, y0), and the checker's colour there.
fn checker_at(ray: &Ray, z: f32, x0: f32, y0: f32, square: f32) -> (f32, f32) {
    let p = ray.at((z - ray.origin.z) / ray.dir.z);
    let (u, v) = ((p.x - x0) / square, (p.y - y0) / square);
    let edge = (u - u.round()).abs().min((v - v.round()).abs()) * square;
    let colour = if (u.floor() as i32 + v.floor() as i32).rem_euclid(2) == 0 {
        BRIGHT
    } else {
        DARK
    };
    (edge, colour)
}

#[test]
fn with_the_proxy_a_plane_off_the_uv_plane_is_reprojected_exactly_at_st_4() {
    // A checker at z = 0.4, far from the uv plane (z = −0.6 − padding):
    // with only 4 × 4 st images, any error in the surface point shows as a
    // doubled (ghosted) checker. With the proxy the point is exact, so away
    // from the squares' borders (where the samples themselves are means
    // over their uv cells) every pixel is its square's colour.
    let (z, square) = (0.4, 0.2);
    let (mut tris, mut ids) = (Vec::new(), Vec::new());
    checker(z, (-0.8, 0.8), (-0.8, 0.8), square, &mut tris, &mut ids);
    let scene = scene(tris, ids);
    let lf = build(&scene, 4, 64);
    let px = proxied(&scene, &lf);
    let cam = camera([0.13, 0.07, 2.5], 22.0, 64, None, None);
    let cell = footprint(&slab_geometry(4, 64), z);
    let film = view(&px, &cam, Filter::DepthCorrected);
    let (mut worst, mut inside) = (0.0f32, 0);
    for y in 0..64 {
        for x in 0..64 {
            let ray = cam.ray(x as f32 + 0.5, y as f32 + 0.5, Vec2::ZERO);
            let (edge, expect) = checker_at(&ray, z, -0.8, -0.8, square);
            if edge > 1.5 * cell {
                worst = worst.max((film.pixel(x, y).x - expect).abs());
                inside += 1;
            }
        }
    }
    assert!(inside > 400, "{inside} pixels away from the borders");
    assert!(
        worst < 2e-3,
        "a pixel away from the borders is off by {worst}: ghosting"
    );
    // The stored-depth search cannot do as well at st 4.
    let stored = checker_mse(&view(&lf, &cam, Filter::DepthCorrected), &cam, z, -0.8, -0.8, square);
    let proxy = checker_mse(&film, &cam, z, -0.8, -0.8, square);
    assert!(
        proxy <= stored,
        "proxy MSE {proxy:.5} against the stored depth's {stored:.5}"
    );
}

#[test]
fn proxy_and_stored_depth_agree_where_both_are_exact() {
    // A flat checker at st 8 / uv 64: the stored-depth search converges on
    // the plane, so inside the squares both views are the square's colour;
    // they may differ only near the borders.
    let (z, square) = (0.25, 0.2);
    let (mut tris, mut ids) = (Vec::new(), Vec::new());
    checker(z, (-0.8, 0.8), (-0.8, 0.8), square, &mut tris, &mut ids);
    let scene = scene(tris, ids);
    let lf = build(&scene, 8, 64);
    let px = proxied(&scene, &lf);
    let cam = camera([-0.1, 0.12, 2.4], 22.0, 64, None, None);
    let (a, b) = (
        view(&lf, &cam, Filter::DepthCorrected),
        view(&px, &cam, Filter::DepthCorrected),
    );
    let mut worst = 0.0f32;
    for y in 0..64 {
        for x in 0..64 {
            let ray = cam.ray(x as f32 + 0.5, y as f32 + 0.5, Vec2::ZERO);
            if checker_at(&ray, z, -0.8, -0.8, square).0 > 1.5 * footprint(&slab_geometry(8, 64), z) {
                worst = worst.max((a.pixel(x, y) - b.pixel(x, y)).abs().max_element());
            }
        }
    }
    assert!(
        worst < 1e-3,
        "proxy and stored-depth views differ by {worst} inside the squares"
    );
    // And their depth (distance to the surface point) agrees everywhere the
    // plane is seen, to the stored search's tolerance.
    let (da, db) = (a.depth.as_ref().unwrap(), b.depth.as_ref().unwrap());
    let tau = slab_geometry(8, 64).depth_tolerance();
    for (x, y) in da.iter().zip(db) {
        if x.is_finite() && y.is_finite() {
            assert!((x - y).abs() <= tau, "depth {x} against {y}");
        }
    }
}

#[test]
fn with_the_proxy_samples_blocked_on_their_own_lines_leave_no_ghost() {
    // A uniformly bright plane at z = −0.4 behind a dark occluding square at
    // z = +0.45: the st samples whose lines to a point of the far plane
    // pass through the occluder see the dark square, and must be dropped,
    // or the square's ghost shows on the far plane beside it.
    let (mut tris, mut ids) = (Vec::new(), Vec::new());
    checker(-0.4, (-0.9, 0.9), (-0.9, 0.9), 1.8, &mut tris, &mut ids); // one square: id 1
    checker(0.45, (-0.15, 0.15), (-0.15, 0.15), 0.3, &mut tris, &mut ids);
    let n = ids.len();
    for id in &mut ids[n - 2..] {
        *id = 2;
    }
    let scene = scene(tris, ids);
    let lf = build(&scene, 8, 64);
    let px = proxied(&scene, &lf);
    let cam = camera([0.35, 0.2, 2.4], 26.0, 64, None, None);
    let film = view(&px, &cam, Filter::DepthCorrected);
    let quad = view(&lf, &cam, Filter::Linear);
    let (mut worst, mut worst_quad, mut far) = (0.0f32, 0.0f32, 0);
    for y in 0..64 {
        for x in 0..64 {
            let ray = cam.ray(x as f32 + 0.5, y as f32 + 0.5, Vec2::ZERO);
            let Some(hit) = scene.intersect(&ray, f32::INFINITY) else {
                continue;
            };
            if hit.material != 1 {
                continue;
            }
            // Pixels of the far plane away from the occluder's outline (by
            // more than a uv cell's footprint, 0.05 here) and from the
            // plane's own border.
            let p = hit.point;
            let near_outline = scene
                .intersect(
                    &Ray::new(ray.origin, (p + Vec3::new(0.05, 0.0, 0.0)) - ray.origin),
                    f32::INFINITY,
                )
                .is_some_and(|h| h.material != 1)
                || scene
                    .intersect(
                        &Ray::new(ray.origin, (p - Vec3::new(0.05, 0.0, 0.0)) - ray.origin),
                        f32::INFINITY,
                    )
                    .is_some_and(|h| h.material != 1)
                || scene
                    .intersect(
                        &Ray::new(ray.origin, (p + Vec3::new(0.0, 0.05, 0.0)) - ray.origin),
                        f32::INFINITY,
                    )
                    .is_some_and(|h| h.material != 1)
                || scene
                    .intersect(
                        &Ray::new(ray.origin, (p - Vec3::new(0.0, 0.05, 0.0)) - ray.origin),
                        f32::INFINITY,
                    )
                    .is_some_and(|h| h.material != 1);
            if near_outline || p.x.abs() > 0.8 || p.y.abs() > 0.8 {
                continue;
            }
            far += 1;
            worst = worst.max((film.pixel(x, y).x - BRIGHT).abs());
            worst_quad = worst_quad.max((quad.pixel(x, y).x - BRIGHT).abs());
        }
    }
    assert!(far > 1500, "{far} far-plane pixels");
    // What is left is the samples beside the occluder's outline in their
    // own st images, whose uv cells it partly covers: they count
    // EDGE_WEIGHT as much as the others.
    assert!(worst < 1e-2, "the occluder's ghost on the far plane: off by {worst}");
    // Quadrilinear (no depth) does show the ghost: the test can fail.
    assert!(worst_quad > 0.1, "quadrilinear was expected to ghost ({worst_quad})");
}
