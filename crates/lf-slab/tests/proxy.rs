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
