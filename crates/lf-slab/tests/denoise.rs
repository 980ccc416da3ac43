//! Denoising across views and within st images: what it must leave alone
//! (uniform emitters, view-dependent surfaces, albedo, texture and shadow
//! edges, the mean) and what it must improve (noise against a converged
//! light field).

use glam::Vec3;
use lf_core::{render_field, Camera, CameraSpec, Film, Filter, NoProgress, ViewOptions};
use lf_scene::{Material, Scene};
use lf_slab::{build_light_field, Denoise, LightField, SlabId, SlabParams};

const PLUS_Z: SlabId = SlabId {
    axis: 2,
    positive: true,
};

/// An axis-aligned rectangle [x0, x1] × [y0, y1] at height z, of material
/// `id`, facing +z (counter-clockwise seen from +z) or, with `down`, −z.
fn rect(
    tris: &mut Vec<[Vec3; 3]>,
    ids: &mut Vec<u32>,
    (x0, x1): (f32, f32),
    (y0, y1): (f32, f32),
    z: f32,
    down: bool,
    id: u32,
) {
    let p = |x: f32, y: f32| Vec3::new(x, y, z);
    let mut c = [p(x0, y0), p(x1, y0), p(x1, y1), p(x0, y1)];
    if down {
        c.reverse();
    }
    tris.push([c[0], c[1], c[2]]);
    tris.push([c[0], c[2], c[3]]);
    ids.extend([id, id]);
}

fn diffuse(name: &str, kd: f32) -> Material {
    Material {
        name: name.into(),
        kd: Vec3::splat(kd),
        ..Material::default()
    }
}

/// A floor at z = −0.5 made of two halves (x < 0 bright, x > 0 dark: an
/// albedo edge along x = 0), lit by a small emitter facing down at z = 0.5,
/// beside the floor (outside the views).
/// `floor` gives the two halves' materials.
fn lit_floor(left: Material, right: Material) -> Scene {
    let (mut tris, mut ids) = (Vec::new(), Vec::new());
    rect(&mut tris, &mut ids, (-1.0, 0.0), (-1.0, 1.0), -0.5, false, 0);
    rect(&mut tris, &mut ids, (0.0, 1.0), (-1.0, 1.0), -0.5, false, 1);
    // The emitter faces −z, and so lights the floor.
    rect(&mut tris, &mut ids, (-0.1, 0.1), (1.3, 1.5), 0.5, true, 2);
    let lamp = Material {
        name: "lamp".into(),
        kd: Vec3::ZERO,
        ke: Vec3::splat(30.0),
        ..Material::default()
    };
    Scene::from_triangles(tris, ids, vec![left, right, lamp]).unwrap()
}

fn params(spp: u32, denoise: Denoise) -> SlabParams {
    SlabParams {
        st: 8,
        uv: 32,
        spp,
        slabs: vec![PLUS_Z],
        denoise,
        ..SlabParams::default()
    }
}

fn build(scene: &Scene, spp: u32, denoise: Denoise) -> LightField {
    build_light_field(scene, &params(spp, denoise), &NoProgress).unwrap().0
}

/// A view from above of the middle of the floor (its outline, where
/// samples straddle the floor and the void, is outside).
fn view(field: &LightField) -> Film {
    let spec = CameraSpec {
        eye: Some([0.0, -0.3, 1.6]),
        target: Some([0.0, 0.0, -0.5]),
        width: Some(64),
        height: Some(64),
        vfov_deg: Some(30.0),
        ..CameraSpec::default()
    };
    let camera = Camera::new(&spec.resolve().unwrap());
    render_field(
        field,
        &camera,
        &ViewOptions {
            filter: Filter::DepthCorrected,
            ..ViewOptions::default()
        },
    )
}

fn mean(f: &Film) -> f64 {
    f.rgb.iter().map(|c| c.element_sum() as f64).sum::<f64>() / f.rgb.len() as f64
}

const VIEWS: Denoise = Denoise::views(2);
/// Within st images only.
const IMAGES: Denoise = Denoise { radius: 0, image: true };
/// Every kind of filtering: across views, within images, both.
const MODES: [Denoise; 3] = [VIEWS, IMAGES, Denoise { radius: 2, image: true }];

/// Where each of `rows` of `f`, scanned along x (or, with `columns`, each
/// column scanned along y), crosses half-way from its value 8 pixels in
/// from one end to its value 8 pixels in from the other, in pixels.
fn crossings(f: &Film, lines: [u32; 3], columns: bool) -> Vec<f32> {
    lines
        .iter()
        .map(|&y| {
            let line: Vec<f32> = (0..f.width)
                .map(|x| if columns { f.pixel(y, x).x } else { f.pixel(x, y).x })
                .collect();
            let (a, b) = (line[8], line[line.len() - 8]);
            let half = 0.5 * (a + b);
            let x = (8..line.len() - 8)
                .find(|&x| (line[x] - half) * (line[x + 1] - half) <= 0.0 && line[x] != line[x + 1])
                .expect("an edge");
            x as f32 + (line[x] - half) / (line[x] - line[x + 1])
        })
        .collect()
}

/// A uv cell of [`params`] covers about 7 pixels of [`view`] on the floor
/// (3.1 / 32 scene units on the uv plane, 4/3 of that on the floor, which
/// lies 0.5 beyond it seen from 1.5 before it, at 1.13 scene units over
/// 64 pixels): half a cell, the bound the edges must keep.
const HALF_CELL_PX: f32 = 3.5;

#[test]
fn a_uniform_emitter_is_unchanged() {
    // Every sample that sees the emitter holds exactly Ke: averaging equal
    // values must give them back (to the half precision the files keep).
    let glow = Material {
        name: "glow".into(),
        kd: Vec3::ZERO,
        ke: Vec3::new(1.5, 0.75, 0.25),
        ..Material::default()
    };
    let (mut tris, mut ids) = (Vec::new(), Vec::new());
    rect(&mut tris, &mut ids, (-1.0, 1.0), (-1.0, 1.0), 0.0, false, 0);
    let scene = Scene::from_triangles(tris, ids, vec![glow]).unwrap();
    let raw = build(&scene, 2, Denoise::NONE);
    for mode in MODES {
        let filtered = build(&scene, 2, mode);
        let (a, b) = (&raw.slabs[0], &filtered.slabs[0]);
        let mut seen = 0;
        for (x, y) in a.rgb.iter().zip(&b.rgb) {
            assert_eq!(x, y, "{mode}");
            seen += usize::from(x[0] == 1.5);
        }
        assert!(seen > a.rgb.len() / 10, "the emitter fills the slab ({seen} samples)");
    }
}

#[test]
fn view_dependent_surfaces_keep_their_own_samples() {
    // A floor with a mirror part (Ks > 0) reflects what depends on the
    // direction of view: no sample that sees it may change.
    let shiny = Material {
        surface: lf_scene::Surface::Mirror,
        name: "shiny".into(),
        kd: Vec3::splat(0.4),
        ks: Vec3::splat(0.3),
        ..Material::default()
    };
    let scene = lit_floor(shiny.clone(), shiny);
    let raw = build(&scene, 2, Denoise::NONE);
    for mode in MODES {
        assert_eq!(raw.slabs[0].rgb, build(&scene, 2, mode).slabs[0].rgb, "{mode}");
    }
}

#[test]
fn the_mean_is_kept_and_the_noise_falls() {
    let scene = lit_floor(diffuse("white", 0.8), diffuse("grey", 0.2));
    let truth = view(&build(&scene, 256, Denoise::NONE));
    let m_truth = mean(&truth);
    // The mean: the filter across views is linear and keeps every sample's
    // expectation, so raw and filtered views of the same samples differ
    // only by the noise that samples borrowed from outside the view bring
    // in. The filter within images weighs by luminance, so it is not
    // linear: its bias (a bright sample's neighbours count less in its
    // mean than a dark one's) must stay within the same 1 % at 8 paths per
    // sample.
    let raw8 = view(&build(&scene, 8, Denoise::NONE));
    let m_raw = mean(&raw8);
    for mode in [VIEWS, IMAGES, Denoise::default()] {
        let m_filtered = mean(&view(&build(&scene, 8, mode)));
        assert!(
            (m_filtered / m_raw - 1.0).abs() < 0.01,
            "{mode}: filtered mean {m_filtered} against raw {m_raw}"
        );
        assert!(
            (m_filtered / m_truth - 1.0).abs() < 0.02,
            "{mode}: {m_filtered} vs {m_truth}"
        );
    }
    // The noise, at 1 path per sample: each filter must bring the view
    // closer to the converged one than the raw samples are.
    let psnr = |mode| view(&build(&scene, 1, mode)).psnr(&truth);
    let p_raw = psnr(Denoise::NONE);
    for (mode, gain) in [(VIEWS, 3.0), (IMAGES, 1.5), (Denoise::default(), 3.5)] {
        let p = psnr(mode);
        assert!(p > p_raw + gain, "{mode}: {p:.2} dB against raw {p_raw:.2} dB");
    }
}

/// The edge crossings of the converged raw view of `scene` and, per mode,
/// of its 4-path denoised views (`columns`: the edge runs along x).
fn edges_of(scene: &Scene, columns: bool) -> (Vec<f32>, Vec<(Denoise, Vec<f32>)>) {
    let lines = [24, 32, 40];
    let truth = crossings(&view(&build(scene, 256, Denoise::NONE)), lines, columns);
    let modes = MODES
        .iter()
        .map(|&mode| (mode, crossings(&view(&build(scene, 4, mode)), lines, columns)))
        .collect();
    (truth, modes)
}

/// Asserts that every mode's edge lies within `bound` pixels of the
/// converged one.
fn assert_edges_kept(what: &str, (truth, modes): (Vec<f32>, Vec<(Denoise, Vec<f32>)>), bound: f32) {
    for (mode, got) in modes {
        for (a, b) in truth.iter().zip(&got) {
            assert!(
                (a - b).abs() <= bound,
                "{what}, {mode}: edge at {b:.2} px, converged at {a:.2} px"
            );
        }
    }
}

#[test]
fn an_albedo_edge_does_not_move() {
    // Along the view's rows the floor goes from bright to dark at x = 0 (two
    // materials); the half-way crossing of each denoised view must lie
    // where the converged raw view puts it, within half a uv cell.
    let scene = lit_floor(diffuse("white", 0.8), diffuse("black", 0.05));
    let edges = edges_of(&scene, false);
    assert_edges_kept("albedo edge", edges, 1.2);
}

#[test]
fn a_texture_edge_does_not_move() {
    // One material whose texture goes from bright to dark at x = 0: the
    // same key on both sides, so only the filter's demodulation by the
    // albedo keeps the edge within images.
    let texels: Vec<[f32; 4]> = (0..64)
        .map(|x| {
            if x < 32 {
                [0.8, 0.8, 0.8, 1.0]
            } else {
                [0.05, 0.05, 0.05, 1.0]
            }
        })
        .collect();
    let mut floor = diffuse("textured", 1.0);
    let mut map = lf_scene::TextureMap::new(std::sync::Arc::new(lf_scene::Texture::from_linear(
        "edge", 64, 1, texels,
    )));
    map.clamp = true;
    floor.map_kd = Some(map);
    let base = lit_floor(floor.clone(), floor);
    let (tris, ids) = (
        base.corners().to_vec(),
        base.triangles().iter().map(|t| t.material).collect::<Vec<_>>(),
    );
    let uvs = tris
        .iter()
        .map(|t| t.map(|v| glam::Vec2::new((v.x + 1.0) / 2.0, 0.5)))
        .collect();
    let scene = Scene::from_mesh(
        lf_scene::Mesh {
            objects: ids.clone(),
            object_names: vec!["a".into(), "b".into(), "lamp".into()],
            triangles: tris,
            materials: ids,
            normals: None,
            uvs: Some(uvs),
        },
        base.materials().to_vec(),
    )
    .unwrap();
    let edges = edges_of(&scene, false);
    assert_edges_kept("texture edge", edges, HALF_CELL_PX);
}

#[test]
fn a_shadow_edge_does_not_move() {
    // A floor of one material lit by a thin strip of light beyond the view
    // (y = 1.4, z = 0.5); a black wall at y = 1 up to z = 0.214 shadows
    // the floor for y > 0: a sharp shadow edge across the middle of the
    // view, with the same key and albedo on both sides, which only the
    // luminance weight of the filter within images can keep.
    let (mut tris, mut ids) = (Vec::new(), Vec::new());
    rect(&mut tris, &mut ids, (-1.0, 1.0), (-1.0, 1.0), -0.5, false, 0);
    rect(&mut tris, &mut ids, (-0.3, 0.3), (1.39, 1.41), 0.5, true, 1);
    // The wall, facing −y, in the plane y = 1.
    let (w0, w1) = (Vec3::new(-2.0, 1.0, -0.5), Vec3::new(2.0, 1.0, 0.214));
    let (p, q) = (Vec3::new(w1.x, 1.0, w0.z), Vec3::new(w0.x, 1.0, w1.z));
    tris.extend([[w0, q, w1], [w0, w1, p]]);
    ids.extend([2, 2]);
    let lamp = Material {
        name: "lamp".into(),
        kd: Vec3::ZERO,
        ke: Vec3::splat(300.0),
        ..Material::default()
    };
    let scene = Scene::from_triangles(tris, ids, vec![diffuse("white", 0.8), lamp, diffuse("black", 0.0)]).unwrap();
    let edges = edges_of(&scene, true);
    assert_edges_kept("shadow edge", edges, HALF_CELL_PX);
}

#[test]
fn the_denoise_mode_round_trips_through_the_manifest() {
    let scene = lit_floor(diffuse("white", 0.8), diffuse("grey", 0.2));
    let field = build(&scene, 1, Denoise::views(3));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.lf");
    let out = lf_core::fsio::Output::prepare(&path, lf_slab::LIGHT_FIELD, &[], false).unwrap();
    field.save(&out, "floor").unwrap();
    let back = LightField::load(&path).unwrap();
    assert_eq!(back.params.denoise, Denoise::views(3));
    assert_eq!(LightField::info(&path).unwrap().denoise, "views:3");
    for bad in [
        "views:0",
        "views:x",
        "all",
        "",
        "image:1",
        "image+image",
        "views+views",
        "views:2+",
        "image+views:x",
    ] {
        assert!(Denoise::parse(bad).is_err(), "{bad}");
    }
    // Every mode is written as it is read.
    for mode in [Denoise::NONE, VIEWS, IMAGES, Denoise::default()] {
        assert_eq!(Denoise::parse(&mode.to_string()).unwrap(), mode);
    }
    // `views` alone takes the default radius; the order does not matter.
    assert_eq!(
        Denoise::parse("views").unwrap(),
        Denoise::views(lf_slab::DEFAULT_DENOISE_RADIUS)
    );
    assert_eq!(
        Denoise::parse("image+views:3").unwrap(),
        Denoise { radius: 3, image: true }
    );
}

/// A lamp set into a ceiling (coplanar, 0.1 mm proud of it) seen at a
/// grazing angle: depth cannot tell them apart, the packed surfaces can.
/// Around the lamp, the view must keep the path tracer's energy (within
/// the bounds below) and bleed less into the ring outside the lamp than
/// the same light field without surfaces; with the geometry proxy and
/// samples of their own surface (the default build), closer still.
#[test]
fn a_lamp_set_into_its_ceiling_keeps_its_edge() {
    let (mut tris, mut ids) = (Vec::new(), Vec::new());
    // The ceiling, facing +z, at z = -0.5; the lamp on it, emitting to +z.
    rect(&mut tris, &mut ids, (-1.0, 1.0), (-1.0, 1.0), -0.5, false, 0);
    rect(&mut tris, &mut ids, (-0.3, 0.3), (-0.2, 0.2), -0.4999, false, 1);
    let lamp = Material {
        name: "lamp".into(),
        kd: Vec3::splat(0.5),
        ke: Vec3::splat(10.0),
        ..Material::default()
    };
    let scene = Scene::from_triangles(tris, ids, vec![diffuse("white", 0.7), lamp]).unwrap();
    let spec = CameraSpec {
        eye: Some([0.0, -2.6, 0.3]),
        target: Some([0.0, 0.0, -0.5]),
        width: Some(96),
        height: Some(96),
        vfov_deg: Some(30.0),
        ..CameraSpec::default()
    };
    let camera = Camera::new(&spec.resolve().unwrap());
    let tracer = lf_trace::PathTracer::new(&scene, lf_trace::TraceParams::default());
    let (truth, _) = lf_trace::render(
        &tracer,
        &camera,
        &lf_trace::RenderParams { spp: 256, seed: 1 },
        &NoProgress,
    );
    let p = SlabParams {
        st: 16,
        uv: 64,
        spp: 8,
        slabs: vec![SlabId::parse("-y").unwrap()],
        own_surface: false,
        ..SlabParams::default()
    };
    let field = build_light_field(&scene, &p, &NoProgress).unwrap().0;
    let mut proxied = build_light_field(
        &scene,
        &SlabParams {
            own_surface: true,
            ..p.clone()
        },
        &NoProgress,
    )
    .unwrap()
    .0;
    proxied
        .keep_proxy_of(&scene, lf_slab::ProxyChoice::Exact, false)
        .unwrap();
    let opts = ViewOptions {
        filter: Filter::DepthCorrected,
        ..ViewOptions::default()
    };
    let with = render_field(&field, &camera, &opts);
    let mut without = field.clone();
    without.slabs[0].surface.clear();
    let without = render_field(&without, &camera, &opts);
    // The window: every pixel within 4 of one the path tracer sees lit.
    let w = 96i32;
    let lit = |x: i32, y: i32| x >= 0 && y >= 0 && x < w && y < w && truth.rgb[(y * w + x) as usize].x > 5.0;
    let near: Vec<usize> = (0..w * w)
        .filter(|i| (-4..=4).any(|dy| (-4..=4).any(|dx| lit(i % w + dx, i / w + dy))))
        .map(|i| i as usize)
        .collect();
    let energy = |f: &Film| near.iter().map(|&i| f.rgb[i].element_sum() as f64).sum::<f64>();
    let (e_truth, e_with, e_without) = (energy(&truth), energy(&with), energy(&without));
    let with_proxy = render_field(&proxied, &camera, &opts);
    // The ring: pixels of the window the path tracer does not see lit.
    let ring: Vec<usize> = near
        .iter()
        .copied()
        .filter(|&i| !lit(i as i32 % w, i as i32 / w))
        .collect();
    let bleed = |f: &Film| ring.iter().map(|&i| f.rgb[i].element_sum() as f64).sum::<f64>() / e_truth;
    let (b_truth, b_with, b_without) = (bleed(&truth), bleed(&with), bleed(&without));
    let (e_proxy, b_proxy) = (energy(&with_proxy), bleed(&with_proxy));
    // Measured (st 16, uv 64, 8 spp, stored depth, cell means): the path
    // tracer puts 3 % of the window's energy in the ring (pixels the
    // lamp's edge crosses), the light field 11 % with its surfaces and 20 %
    // without; the window's energy is 5 % low with them and 7 % high
    // without. The bounds leave a margin over the first and none for the
    // second.
    assert!(b_truth < 0.05, "the ring is outside the lamp ({b_truth:.3})");
    assert!(
        b_with < 0.15 && b_with < 0.75 * b_without,
        "the lamp bleeds into its ring: {b_with:.3} of its energy (without surfaces {b_without:.3}, path tracer {b_truth:.3})"
    );
    assert!(
        (e_with / e_truth - 1.0).abs() < 0.08,
        "energy around the lamp {:.3} of the path tracer's (without surfaces {:.3})",
        e_with / e_truth,
        e_without / e_truth
    );
    // With the proxy and samples of their own surface (measured: 1.036 of
    // the energy, 1.4 % in the ring, where the path tracer's box filter
    // puts 2.8 %): no mixed sample is left to bleed.
    assert!(
        b_proxy < 0.5 * b_with,
        "with the proxy the lamp bleeds {b_proxy:.3} into its ring (stored depth {b_with:.3})"
    );
    assert!(
        (e_proxy / e_truth - 1.0).abs() < 0.06,
        "with the proxy the energy around the lamp is {:.3} of the path tracer's",
        e_proxy / e_truth
    );
}

/// Two emitters side by side in one plane (x < 0 of radiance 1, x > 0 of
/// radiance 4; nothing reflects), so that every ray that meets one carries
/// its radiance exactly. With `own_surface` every sample whose line meets
/// one holds that one's radiance alone, also where its uv cell straddles
/// the edge between them or the edge of the plane; the mean over the cell
/// mixes them there.
#[test]
fn samples_on_an_edge_hold_their_own_surfaces_radiance() {
    let (mut tris, mut ids) = (Vec::new(), Vec::new());
    // The edges lie inside uv cells, not on their borders.
    rect(&mut tris, &mut ids, (-0.93, 0.117), (-0.91, 0.93), -0.5, false, 0);
    rect(&mut tris, &mut ids, (0.117, 0.93), (-0.91, 0.93), -0.5, false, 1);
    let emitter = |name: &str, le: f32| Material {
        name: name.into(),
        kd: Vec3::ZERO,
        ke: Vec3::splat(le),
        ..Material::default()
    };
    let scene = Scene::from_triangles(tris, ids, vec![emitter("dim", 1.0), emitter("bright", 4.0)]).unwrap();
    for own_surface in [false, true] {
        let p = SlabParams {
            st: 4,
            uv: 32,
            spp: 16,
            slabs: vec![PLUS_Z],
            denoise: Denoise::NONE,
            own_surface,
            ..SlabParams::default()
        };
        let lf = build_light_field(&scene, &p, &NoProgress).unwrap().0;
        let slab = &lf.slabs[0];
        let (mut seen, mut mixed) = (0, 0);
        for (rgb, &surface) in slab.rgb.iter().zip(&slab.surface) {
            if surface != 0 {
                seen += 1;
                mixed += usize::from(rgb[0] != 1.0 && rgb[0] != 4.0);
            }
        }
        assert!(seen > 1000, "{seen} samples see the emitters");
        if own_surface {
            assert_eq!(mixed, 0, "of {seen} samples that see an emitter");
        } else {
            assert!(
                mixed > 100,
                "the cell means mix the emitters in {mixed} of {seen} samples"
            );
        }
    }
}
