//! Denoising across views: what it must leave alone (uniform emitters,
//! view-dependent surfaces, edges, the mean) and what it must improve
//! (noise against a converged light field).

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

const VIEWS: Denoise = Denoise::Views { radius: 2 };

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
    let (raw, filtered) = (build(&scene, 2, Denoise::None), build(&scene, 2, VIEWS));
    let (a, b) = (&raw.slabs[0], &filtered.slabs[0]);
    let mut seen = 0;
    for (x, y) in a.rgb.iter().zip(&b.rgb) {
        assert_eq!(x, y);
        seen += usize::from(x[0] == 1.5);
    }
    assert!(seen > a.rgb.len() / 10, "the emitter fills the slab ({seen} samples)");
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
    let (raw, filtered) = (build(&scene, 2, Denoise::None), build(&scene, 2, VIEWS));
    assert_eq!(raw.slabs[0].rgb, filtered.slabs[0].rgb);
}

#[test]
fn the_mean_is_kept_and_the_noise_falls() {
    let scene = lit_floor(diffuse("white", 0.8), diffuse("grey", 0.2));
    let truth = view(&build(&scene, 256, Denoise::None));
    // The mean: the filter is linear and keeps every sample's expectation,
    // so raw and filtered views of the same samples differ only by the
    // noise that samples borrowed from outside the view bring in; at 8
    // paths per sample that is well under the 1 % asked for.
    let (raw8, filtered8) = (view(&build(&scene, 8, Denoise::None)), view(&build(&scene, 8, VIEWS)));
    let (m_truth, m_raw, m_filtered) = (mean(&truth), mean(&raw8), mean(&filtered8));
    assert!(
        (m_filtered / m_raw - 1.0).abs() < 0.01,
        "filtered mean {m_filtered} against raw {m_raw}"
    );
    assert!((m_filtered / m_truth - 1.0).abs() < 0.02, "{m_filtered} vs {m_truth}");
    // The noise, at 1 path per sample.
    let raw = view(&build(&scene, 1, Denoise::None));
    let filtered = view(&build(&scene, 1, VIEWS));
    let (p_raw, p_filtered) = (raw.psnr(&truth), filtered.psnr(&truth));
    assert!(
        p_filtered > p_raw + 3.0,
        "denoised {p_filtered:.2} dB against raw {p_raw:.2} dB"
    );
}

#[test]
fn an_albedo_edge_does_not_move() {
    // Along the view's rows the floor goes from bright to dark at x = 0;
    // the half-way crossing of the denoised view must lie where the
    // converged raw view puts it, within half a uv cell (here: much less).
    let scene = lit_floor(diffuse("white", 0.8), diffuse("black", 0.05));
    let truth = view(&build(&scene, 256, Denoise::None));
    let filtered = view(&build(&scene, 4, VIEWS));
    let crossing = |f: &Film, y: u32| {
        let row: Vec<f32> = (0..f.width).map(|x| f.pixel(x, y).x).collect();
        let (hi, lo) = (row[8], row[f.width as usize - 8]);
        let half = 0.5 * (hi + lo);
        let x = (8..f.width as usize - 8)
            .find(|&x| row[x] >= half && row[x + 1] < half)
            .unwrap();
        x as f32 + (row[x] - half) / (row[x] - row[x + 1])
    };
    // A uv cell (3.1 / 32 scene units on the uv plane, 4/3 of that on the
    // floor, which lies 0.5 beyond it seen from 1.5 before it) covers about
    // 7 view pixels here (1.13 scene units over 64 pixels at the floor);
    // the bound asked for is a sixth of that, well within half a cell.
    let half_cell_px = 1.2;
    for y in [24, 32, 40] {
        let (a, b) = (crossing(&truth, y), crossing(&filtered, y));
        assert!(
            (a - b).abs() <= half_cell_px,
            "row {y}: edge at {b:.2} px, converged at {a:.2} px"
        );
    }
}

#[test]
fn the_denoise_mode_round_trips_through_the_manifest() {
    let scene = lit_floor(diffuse("white", 0.8), diffuse("grey", 0.2));
    let field = build(&scene, 1, Denoise::Views { radius: 3 });
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.lf");
    let out = lf_core::fsio::Output::prepare(&path, lf_slab::LIGHT_FIELD, &[], false).unwrap();
    field.save(&out, "floor").unwrap();
    let back = LightField::load(&path).unwrap();
    assert_eq!(back.params.denoise, Denoise::Views { radius: 3 });
    assert_eq!(LightField::info(&path).unwrap().denoise, "views:3");
    for bad in ["views:0", "views:x", "all", ""] {
        assert!(Denoise::parse(bad).is_err(), "{bad}");
    }
    assert_eq!(Denoise::parse("views").unwrap(), Denoise::default());
}

/// A lamp set into a ceiling (coplanar, 0.1 mm proud of it) seen at a
/// grazing angle: depth cannot tell them apart, the packed surfaces can.
/// Around the lamp, the view must keep the path tracer's energy (within
/// the bound below) and bleed less into the ring outside the lamp than the
/// same light field without surfaces.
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
        ..SlabParams::default()
    };
    let field = build_light_field(&scene, &p, &NoProgress).unwrap().0;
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
    // The ring: pixels of the window the path tracer does not see lit.
    let ring: Vec<usize> = near
        .iter()
        .copied()
        .filter(|&i| !lit(i as i32 % w, i as i32 / w))
        .collect();
    let bleed = |f: &Film| ring.iter().map(|&i| f.rgb[i].element_sum() as f64).sum::<f64>() / e_truth;
    let (b_truth, b_with, b_without) = (bleed(&truth), bleed(&with), bleed(&without));
    // Measured (st 16, uv 64, 8 spp): the path tracer puts 3 % of the
    // window's energy in the ring (pixels the lamp's edge crosses), the
    // light field 11 % with its surfaces and 20 % without; the window's
    // energy is 5 % low with them and 7 % high without. The bounds leave
    // a margin over the first and none for the second.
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
}
