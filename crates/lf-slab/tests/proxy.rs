//! The geometry proxy: derived depth equals stored depth, proxy-corrected
//! views equal stored-depth views where both are exact, occluders do not
//! ghost, and the proxy travels through the file.

use std::path::Path;

use lf_core::NoProgress;
use lf_scene::Scene;
use lf_slab::{build_light_field, ProxyChoice, SlabId, SlabParams};

fn cornell() -> Scene {
    Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/cornell-box.obj")).unwrap()
}

#[test]
fn derived_depth_and_surfaces_equal_the_stored_ones_for_the_exact_proxy() {
    let scene = cornell();
    let params = SlabParams {
        st: 4,
        uv: 16,
        spp: 1,
        slabs: vec![SlabId::parse("+z").unwrap(), SlabId::parse("-x").unwrap()],
        ..SlabParams::default()
    };
    let (mut lf, _) = build_light_field(&scene, &params, &NoProgress).unwrap();
    lf.keep_proxy_of(&scene, ProxyChoice::Exact, true).unwrap();
    let mut bad = 0;
    for slab in &lf.slabs {
        let g = slab.geometry;
        let p = slab.proxied.as_ref().unwrap();
        for j in 0..g.m.y {
            for i in 0..g.m.x {
                for l in 0..g.n.y {
                    for k in 0..g.n.x {
                        let idx = g.index(i, j, k, l);
                        let seen = p.at(i, j, k, l);
                        if seen.depth() != slab.depth[idx] || seen.surface() != slab.surface[idx] {
                            if bad < 10 {
                                eprintln!(
                                    "{:?} ({i},{j},{k},{l}): derived {:?}, stored {} {:#x}",
                                    g.kind, seen, slab.depth[idx], slab.surface[idx]
                                );
                            }
                            bad += 1;
                        }
                    }
                }
            }
        }
    }
    assert_eq!(bad, 0);
}

/// A small light field of the Cornell box with its exact proxy and no
/// stored depth, saved at `dir/p.lf`.
fn saved(dir: &Path) -> (lf_slab::LightField, std::path::PathBuf) {
    let scene = cornell();
    let params = SlabParams {
        st: 4,
        uv: 16,
        spp: 1,
        slabs: vec![SlabId::parse("+z").unwrap()],
        ..SlabParams::default()
    };
    let (mut lf, _) = build_light_field(&scene, &params, &NoProgress).unwrap();
    lf.keep_proxy_of(&scene, ProxyChoice::Exact, false).unwrap();
    let path = dir.join("p.lf");
    lf.save(
        &lf_core::fsio::Output::new(&path, lf_slab::LIGHT_FIELD).unwrap(),
        "cornell",
    )
    .unwrap();
    (lf, path)
}

#[test]
fn the_proxy_travels_with_the_light_field() {
    let dir = tempfile::tempdir().unwrap();
    let (lf, path) = saved(dir.path());
    assert!(path.join(lf_slab::PROXY_FILE).is_file());
    let back = lf_slab::LightField::load(&path).unwrap();
    assert!(back == lf, "the light field did not read back as written");
    assert!(back.proxy.is_some() && !back.stores_depth() && back.has_depth());
    let info = lf_slab::LightField::info(&path).unwrap();
    assert_eq!((info.proxy.as_deref(), info.proxy_triangles), (Some("exact"), 32));
    assert!(!info.stores_depth);
    // No Z channel: the slab file holds radiance only.
    assert!(
        info.slab_file_bytes[0] < 4 * 4 * 16 * 16 * 8,
        "{}",
        info.slab_file_bytes[0]
    );
}

/// Rewrites the light field's proxy file with `triangles` (raw bytes of
/// the embedding) and makes the manifest's checksums match, so that only
/// the content is wrong.
fn replace_proxy(path: &Path, triangles: &[u8]) {
    use lf_core::container::{Codec, SectionsBuilder};
    let file = path.join(lf_slab::PROXY_FILE);
    let mut manifest = lf_slab::LightField::read_manifest(path).unwrap();
    let scene = cornell();
    let mut b = SectionsBuilder::new();
    let rec = lf_slab::ProxyRecord {
        kind: "exact".into(),
        scene: lf_scene::embed::SceneRecord::of(&scene),
        triangles: b.add(triangles, Codec::Zstd, 3).unwrap(),
    };
    std::fs::remove_file(&file).unwrap();
    b.write(
        &lf_core::fsio::Output::new(&file, lf_core::fsio::PART).unwrap(),
        &lf_slab::PROXY_FORMAT,
        &serde_json::json!({ "proxy": rec }),
    )
    .unwrap();
    let bytes = std::fs::read(&file).unwrap();
    let entry = manifest.proxy.as_mut().unwrap();
    entry.bytes = bytes.len() as u64;
    entry.crc32 = crc32fast::hash(&bytes);
    manifest.crc32 = Some(0);
    manifest.crc32 = Some(manifest.checksum());
    std::fs::write(
        path.join(lf_slab::MANIFEST),
        serde_json::to_vec_pretty(&manifest).unwrap(),
    )
    .unwrap();
}

#[test]
fn a_damaged_proxy_is_a_named_error() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = saved(dir.path());
    let file = path.join(lf_slab::PROXY_FILE);
    let good = std::fs::read(&file).unwrap();
    let load_err = || lf_slab::LightField::load(&path).unwrap_err().to_string();

    // A flipped byte: the manifest's checksum of the file fails.
    let mut flipped = good.clone();
    let at = flipped.len() - 5;
    flipped[at] ^= 0x10;
    std::fs::write(&file, &flipped).unwrap();
    let e = load_err();
    assert!(e.contains("proxy.bin") && e.contains("checksum"), "{e}");

    // A NaN vertex, with every checksum made right.
    let scene = cornell();
    let mut tris = lf_scene::embed::SceneRecord::triangle_bytes(&scene);
    tris[4..8].copy_from_slice(&f32::NAN.to_le_bytes());
    replace_proxy(&path, &tris);
    let e = load_err();
    assert!(e.contains("proxy") && e.contains("NaN"), "{e}");

    // The whole proxy moved far outside the light field's box.
    let mut far = lf_scene::embed::SceneRecord::triangle_bytes(&scene);
    for t in far.chunks_exact_mut(lf_scene::embed::TRIANGLE_BYTES) {
        for v in 0..3 {
            let x = f32::from_le_bytes(t[12 * v..12 * v + 4].try_into().unwrap());
            t[12 * v..12 * v + 4].copy_from_slice(&(x + 100.0).to_le_bytes());
        }
    }
    replace_proxy(&path, &far);
    let e = load_err();
    assert!(
        e.contains("proxy") && e.contains("outside the light field's box"),
        "{e}"
    );

    // A truncated triangle section (the header says more triangles).
    replace_proxy(&path, &lf_scene::embed::SceneRecord::triangle_bytes(&scene)[..440]);
    let e = load_err();
    assert!(e.contains("proxy triangle section"), "{e}");
}

/// Triangles share a proxy plane exactly when they lie on one plane
/// (checked here from their vertices, either way round), in the Cornell
/// box (walls of two triangles, two boxes whose tops are parallel to the
/// floor) and the still life (curved, smooth-shaded objects).
#[test]
fn triangles_share_a_plane_id_when_they_are_coplanar() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data");
    for (name, min_shared) in [("cornell-box.obj", 10), ("still-life.obj", 1)] {
        let scene = Scene::load(&root.join(name)).unwrap();
        let proxy = lf_slab::Proxy::of_scene(&scene, ProxyChoice::Exact).unwrap().unwrap();
        let tris = proxy.scene().triangles();
        let size = (proxy.scene().bounds().max - proxy.scene().bounds().min).max_element();
        let (mut shared, mut pairs) = (0, 0);
        for a in 0..tris.len() {
            for b in a + 1..tris.len() {
                let (ta, tb) = (&tris[a], &tris[b]);
                let turn = (ta.normal - tb.normal)
                    .abs()
                    .max_element()
                    .min((ta.normal + tb.normal).abs().max_element());
                let off = tb
                    .vertices()
                    .iter()
                    .map(|v| (*v - ta.v0).dot(ta.normal).abs())
                    .fold(0.0, f32::max);
                let coplanar = turn < 1e-6 && off < 1e-6 * size;
                let apart = turn > 1e-4 || off > 1e-4 * size;
                let same = proxy.plane(a as u32) == proxy.plane(b as u32);
                assert!(proxy.plane(a as u32) != 0);
                if apart {
                    assert!(
                        !same,
                        "{name}: triangles {a} and {b} are not coplanar but share a plane"
                    );
                }
                if coplanar {
                    assert!(
                        same,
                        "{name}: triangles {a} and {b} are coplanar but have planes {} and {}",
                        proxy.plane(a as u32),
                        proxy.plane(b as u32)
                    );
                    shared += 1;
                }
                pairs += 1;
            }
        }
        assert!(shared >= min_shared, "{name}: {shared} coplanar pairs of {pairs}");
    }
}

/// What a ray sees carries the plane of the triangle it meets, and no
/// plane (0) where its line was unfolded through a mirror (the virtual
/// image's plane is not a triangle's).
#[test]
fn seen_planes_are_those_of_direct_hits_only() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data");
    let scene = Scene::load(&root.join("cornell-box-mirror.obj")).unwrap();
    let proxy = lf_slab::Proxy::of_scene(&scene, ProxyChoice::Exact).unwrap().unwrap();
    let cam = lf_core::Camera::new(
        &lf_core::CameraSpec::from_file(&root.join("cornell-box-mirror.camera.json"))
            .unwrap()
            .resolve()
            .unwrap(),
    );
    let (mut direct, mut mirrored) = (0, 0);
    let step = (cam.width / 24).max(1);
    for y in (0..cam.height).step_by(step as usize) {
        for x in (0..cam.width).step_by(step as usize) {
            let ray = cam.ray(x as f32 + 0.5, y as f32 + 0.5, glam::Vec2::ZERO);
            let Some(seen) = proxy.seen(&ray).0 else { continue };
            let first = proxy.scene().intersect(&ray, f32::INFINITY).unwrap();
            let mirror = matches!(proxy.scene().material_of(&first).surface, lf_scene::Surface::Mirror);
            if mirror {
                assert_eq!(seen.plane, 0, "({x}, {y}) seen through the mirror");
                mirrored += 1;
            } else {
                assert_eq!(seen.plane, proxy.plane(first.triangle), "({x}, {y})");
                assert_eq!(seen.t, first.t);
                direct += 1;
            }
        }
    }
    assert!(
        direct > 50 && mirrored > 10,
        "{direct} direct, {mirrored} through the mirror"
    );
}

/// Views cast against the proxy a row at a time (what `render_field` and
/// the walk viewer do) equal views cast ray by ray, at one ray and at 2×2
/// rays per pixel, from outside the box, in the Cornell box and through
/// the mirror box's mirror.
#[test]
fn rows_cast_together_give_the_views_of_rays_cast_alone() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data");
    for name in ["cornell-box", "cornell-box-mirror"] {
        let scene = Scene::load(&root.join(format!("{name}.obj"))).unwrap();
        let params = SlabParams {
            st: 4,
            uv: 16,
            spp: 1,
            ..SlabParams::default()
        };
        let (mut lf, _) = build_light_field(&scene, &params, &NoProgress).unwrap();
        lf.keep_proxy_of(&scene, ProxyChoice::Exact, false).unwrap();
        let spec = lf_core::CameraSpec::from_file(&root.join(format!("{name}.camera.json"))).unwrap();
        let spec = spec.overridden_by(&lf_core::CameraSpec {
            width: Some(48),
            height: Some(40),
            ..Default::default()
        });
        let cam = lf_core::Camera::new(&spec.resolve().unwrap());
        for s in [1, 2] {
            let opts = lf_core::ViewOptions {
                filter: lf_core::Filter::DepthCorrected,
                pixel_samples: s,
                ..Default::default()
            };
            let rows = lf_core::render_field(&lf, &cam, &opts);
            let sampler = lf_core::PixelSampler::new(&cam, &opts);
            // Ray by ray: the field seen through a wrapper that has only
            // `radiance`, so the default one-by-one `radiance_many` runs.
            struct Alone<'a>(&'a lf_slab::LightField);
            impl lf_core::RadianceField for Alone<'_> {
                fn radiance(&self, ray: &lf_core::Ray, f: lf_core::Filter) -> Option<lf_core::FieldSample> {
                    self.0.radiance(ray, f)
                }
                fn supports(&self, f: lf_core::Filter) -> bool {
                    self.0.supports(f)
                }
            }
            let mut differ = 0;
            for y in 0..40 {
                for x in 0..48 {
                    let (alone, _) = sampler.sample(&Alone(&lf), x, y);
                    if alone != rows.pixel(x, y) {
                        differ += 1;
                    }
                }
            }
            // Only where the proxy meets two triangles at exactly the same
            // distance (a shared edge) may the two differ.
            assert!(differ <= 4, "{name} at {s}x{s}: {differ} of {} pixels differ", 48 * 40);
        }
    }
}

/// Each derived sample's block flags are what they say: the 2×2 block at
/// it is uniform where it lies inside its st image (none of the four
/// clamped at the border) and all four see one surface on one known plane,
/// or all four see nothing; flat where it is uniform on a known plane and
/// none of the four lies on an edge. Over two slabs of the Cornell box,
/// whose blocks include faces (flat), edges of faces (uniform, not flat),
/// the lamp in its ceiling (same plane, another surface), silhouettes, the
/// open side (nothing) and the border of each st image; every answer must
/// occur.
#[test]
fn block_flags_say_what_the_block_sees() {
    let scene = cornell();
    let params = SlabParams {
        st: 4,
        uv: 32,
        spp: 1,
        slabs: vec![SlabId::parse("+z").unwrap(), SlabId::parse("-y").unwrap()],
        ..SlabParams::default()
    };
    let (mut lf, _) = build_light_field(&scene, &params, &NoProgress).unwrap();
    lf.keep_proxy_of(&scene, ProxyChoice::Exact, false).unwrap();
    // flat, uniform on a plane with edges, uniform seeing nothing, others
    let mut counts = [0; 4];
    for slab in &lf.slabs {
        let g = slab.geometry;
        let p = slab.proxied.as_ref().unwrap();
        for (j, i, l, k) in (0..g.m.y).flat_map(|j| {
            (0..g.m.x).flat_map(move |i| (0..g.n.y).flat_map(move |l| (0..g.n.x).map(move |k| (j, i, l, k))))
        }) {
            let inside = k + 1 < g.n.x && l + 1 < g.n.y;
            let b = p.block(i, j, k, l);
            let one = b
                .iter()
                .all(|x| x.surface() == b[0].surface() && x.plane() == b[0].plane());
            let nothing = b.iter().all(|x| x.surface() == 0 && x.depth().is_infinite());
            let uniform = inside && one && (b[0].plane() != 0 || nothing);
            let flat = uniform && b[0].plane() != 0 && b.iter().all(|x| !x.edge());
            let at = p.at(i, j, k, l);
            assert_eq!(
                (at.uniform_block(), at.flat_block()),
                (uniform, flat),
                "{:?} ({i},{j},{k},{l}): {b:?}",
                g.kind
            );
            counts[match (flat, uniform, nothing) {
                (true, _, _) => 0,
                (_, true, false) => 1,
                (_, true, true) => 2,
                _ => 3,
            }] += 1;
        }
    }
    assert!(
        counts.iter().all(|&c| c > 0),
        "{counts:?} flat, uniform, nothing, other blocks"
    );
}
