//! Compression round trips, determinism, and damaged files.

use glam::Vec3;
use lf_core::{render_field, Camera, CameraSpec, Filter, NoProgress, RadianceField, Rng, ViewOptions};
use lf_scene::{Bounds, Scene};
use lf_slab::{build_light_field, padded_box, LightField, LightSlab, SlabGeometry, SlabId, SlabParams, SlabSamples};
use lf_vq::{compress, Compressed, CompressedLightField, TileGrid, TileShape, Transform, VqError, VqParams};

/// A slab of M = 4, N = 8 whose tiles (of the default shape) are each one of `patterns`
/// distinct random tiles (values exactly representable in half floats).
fn patterned(patterns: usize, seed: u64) -> LightField {
    let bounds = padded_box(Bounds {
        min: Vec3::splat(-1.0),
        max: Vec3::splat(1.0),
    });
    let g = SlabGeometry::new(SlabId::ALL[4], bounds, 4, 8);
    let grid = TileGrid::new(TileShape::default(), glam::UVec2::splat(4), glam::UVec2::splat(8));
    let mut rng = Rng::new(seed, 0, 0);
    let pats: Vec<Vec<[f32; 3]>> = (0..patterns)
        .map(|_| {
            (0..16)
                .map(|_| [0, 1, 2].map(|_| (rng.next_u32() % 64) as f32 / 16.0))
                .collect()
        })
        .collect();
    let mut rgb = vec![[0.0; 3]; g.sample_count()];
    let mut depth = vec![0.0; g.sample_count()];
    for t in 0..grid.len() {
        let p = &pats[(t * 7 + t / 3) % patterns];
        for (n, (i, j, k, l)) in grid.samples_of(t).enumerate() {
            rgb[g.index(i, j, k, l)] = p[n];
            depth[g.index(i, j, k, l)] = if n % 5 == 0 {
                f32::INFINITY
            } else {
                2.0 + 0.01 * n as f32
            };
        }
    }
    LightField {
        params: SlabParams {
            st: 4,
            uv: 8,
            slabs: vec![SlabId::ALL[4]],
            ..SlabParams::default()
        },
        bounds,
        slabs: vec![LightSlab {
            geometry: g,
            rgb,
            depth,
            surface: Vec::new(),
            proxied: None,
        }],
        proxy: None,
        import: None,
    }
}

fn params(k: usize) -> VqParams {
    VqParams {
        codebook: k,
        train: 4096,
        ..VqParams::default()
    }
}

#[test]
fn tiles_that_are_codewords_are_lossless() {
    let field = patterned(7, 3);
    let Compressed { field: vq, stats, .. } = compress(&field, &params(7), "test", &NoProgress).unwrap();
    let back = vq.decompress();
    assert_eq!(back.slabs[0].rgb, field.slabs[0].rgb, "radiance");
    assert_eq!(stats.quality.psnr_db, 999.0);
    // Depth is quantised to 12 bits: within d_max/8188, infinities kept.
    for (a, b) in back.slabs[0].depth.iter().zip(&field.slabs[0].depth) {
        assert!(a == b || (a - b).abs() <= 2.16 / 8188.0 + 1e-6, "{a} vs {b}");
    }
    // A draw too small to hold every distinct tile grows until it does.
    let small = VqParams { train: 7, ..params(7) };
    let Compressed { field: vq, stats, .. } = compress(&field, &small, "test", &NoProgress).unwrap();
    assert!(stats.quality.train_vectors > 7, "{}", stats.quality.train_vectors);
    assert_eq!(vq.decompress().slabs[0].rgb, field.slabs[0].rgb);
    // Fewer codewords than distinct tiles is lossy.
    let Compressed { field: vq, stats, .. } = compress(&field, &params(4), "test", &NoProgress).unwrap();
    assert_ne!(vq.decompress().slabs[0].rgb, field.slabs[0].rgb);
    assert!(stats.quality.psnr_db < 999.0);
}

/// Files whose codebook is in the older training space x/(1+x) are read
/// and decoded in it: the same radiance as the same codebook in the cube
/// root space that `compress` writes now. The header names the space.
#[test]
fn codebooks_in_the_older_training_space_still_decode() {
    let field = patterned(7, 5);
    let Compressed { field: mut vq, .. } = compress(&field, &params(7), "test", &NoProgress).unwrap();
    assert_eq!(vq.transform, Transform::ReinhardCubeRoot);
    let dir = tempfile::tempdir().unwrap();
    let (new, old) = (dir.path().join("new.lfz"), dir.path().join("old.lfz"));
    vq.save(&lf_core::fsio::Output::new(&new, lf_vq::LFZ_OUTPUT).unwrap())
        .unwrap();
    // The same codewords, moved into the older space.
    for w in &mut vq.codebook.words {
        *w = Transform::Reinhard.encode(Transform::ReinhardCubeRoot.decode(*w));
    }
    vq.transform = Transform::Reinhard;
    vq.save(&lf_core::fsio::Output::new(&old, lf_vq::LFZ_OUTPUT).unwrap())
        .unwrap();
    let transform = |p: &std::path::Path| CompressedLightField::header(p).unwrap().transform;
    assert_eq!(transform(&old), "x/(1+x)");
    assert_eq!(transform(&new), "(x/(1+x))^(1/3)");
    for path in [&new, &old] {
        let back = CompressedLightField::load(path).unwrap().decompress();
        assert_eq!(back.slabs[0].rgb, field.slabs[0].rgb, "{}", path.display());
    }
    // Both map [0, ∞) into [0, 1), increasing, and invert to f32 precision
    // (which 1 − y loses as y nears 1).
    for t in Transform::ALL {
        let mut last = -1.0;
        for x in [0.0f32, 1e-4, 0.01, 0.5, 1.0, 17.0, 1e4] {
            let y = t.encode(x);
            assert!((0.0..1.0).contains(&y) && y > last, "{t:?} {x}");
            assert!(
                (t.decode(y) - x).abs() <= 1e-3 * (1.0 + x),
                "{t:?} {x}: {}",
                t.decode(y)
            );
            last = y;
        }
    }
}

fn cornell(st: u32, uv: u32) -> LightField {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/cornell-box.obj");
    let scene = Scene::load(&root).unwrap();
    let p = SlabParams {
        st,
        uv,
        spp: 1,
        slabs: vec![SlabId::parse("+z").unwrap()],
        ..SlabParams::default()
    };
    build_light_field(&scene, &p, &NoProgress).unwrap().0
}

#[test]
fn compressed_views_equal_decompressed_views_bit_for_bit() {
    let field = cornell(6, 32);
    let Compressed { field: vq, .. } = compress(&field, &params(64), "test", &NoProgress).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.lfz");
    vq.save(&lf_core::fsio::Output::new(&path, lf_vq::LFZ_OUTPUT).unwrap())
        .unwrap();
    let loaded = CompressedLightField::load(&path).unwrap();
    assert_eq!(loaded.slabs, vq.slabs);
    assert!(loaded.slabs[0].has_surface(), "packed surfaces travel with the depth");
    let raw = loaded.decompress();
    let spec = CameraSpec {
        eye: Some([0.1, 0.05, 2.3]),
        target: Some([0.0, 0.0, 0.0]),
        width: Some(40),
        height: Some(40),
        ..CameraSpec::default()
    };
    for (aperture, filter) in [
        (None, Filter::Nearest),
        (None, Filter::Linear),
        (None, Filter::DepthCorrected),
        (Some(0.2), Filter::Linear),
    ] {
        let cam = Camera::new(
            &CameraSpec {
                aperture,
                ..spec.clone()
            }
            .resolve()
            .unwrap(),
        );
        let opts = ViewOptions {
            filter,
            ..ViewOptions::default()
        };
        assert_eq!(
            render_field(&loaded, &cam, &opts),
            render_field(&raw, &cam, &opts),
            "{filter:?} {aperture:?}"
        );
    }
    // And the decompressed field survives the raw format unchanged.
    let lf = dir.path().join("d.lf");
    raw.save(
        &lf_core::fsio::Output::new(&lf, lf_slab::LIGHT_FIELD).unwrap(),
        "cornell",
    )
    .unwrap();
    assert_eq!(LightField::load(&lf).unwrap(), raw);
}

#[test]
fn the_same_seed_gives_the_same_file_at_any_thread_count() {
    let field = cornell(4, 16);
    let run = |threads: usize, seed: u64| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let p = VqParams { seed, ..params(32) };
        pool.install(|| compress(&field, &p, "test", &NoProgress).unwrap().encoded.bytes)
    };
    let one = run(1, 5);
    // Timings differ between runs; everything else is the same.
    let strip = |b: &[u8]| {
        let n = u64::from_le_bytes(b[8..16].try_into().unwrap()) as usize;
        let mut h: serde_json::Value = serde_json::from_slice(&b[20..20 + n]).unwrap();
        h["quality"]["train_seconds"] = 0.into();
        h["quality"]["encode_seconds"] = 0.into();
        (h, b[20 + n..].to_vec())
    };
    assert_eq!(strip(&one), strip(&run(2, 5)));
    assert_ne!(
        strip(&one).1,
        strip(&run(1, 6)).1,
        "another seed trains another codebook"
    );
}

#[test]
fn damaged_files_and_bad_parameters_are_errors() {
    let field = cornell(4, 16);
    let Compressed { field: vq, .. } = compress(&field, &params(16), "test", &NoProgress).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.lfz");
    vq.save(&lf_core::fsio::Output::new(&path, lf_vq::LFZ_OUTPUT).unwrap())
        .unwrap();
    let good = std::fs::read(&path).unwrap();
    let expect = |bytes: &[u8], want: &str| {
        std::fs::write(&path, bytes).unwrap();
        let e = CompressedLightField::load(&path).unwrap_err().to_string();
        assert!(e.contains(want) && e.contains("c.lfz"), "wanted `{want}`: {e}");
    };
    expect(&good[..good.len() - 10], "truncated");
    expect(&good[..6], "magic");
    expect(&good[..12], "truncated");
    let mut flipped = good.clone();
    let last = flipped.len() - 100;
    flipped[last] ^= 0x40;
    expect(&flipped, "checksum");
    // The header is checksummed: an edit that keeps it valid JSON is found.
    let key = b"\"version\": 5";
    let at = good.windows(key.len()).position(|w| w == key).unwrap();
    let mut b = good.clone();
    b[at + key.len() - 1] = b'6';
    expect(&b, "header fails its checksum");
    // With the checksum made right, the version itself is refused.
    let n = u64::from_le_bytes(good[8..16].try_into().unwrap()) as usize;
    let recrc = |b: &mut Vec<u8>| {
        let crc = crc32fast::hash(&b[20..20 + n]).to_le_bytes();
        b[16..20].copy_from_slice(&crc);
    };
    recrc(&mut b);
    expect(&b, "version 6");
    // Version 2 is read, but has no packed surfaces (nor denoising).
    b[at + key.len() - 1] = b'2';
    recrc(&mut b);
    expect(&b, "not part of version 2");
    expect(b"not a light field at all", "magic");

    // Parameters.
    let e = compress(&field, &params(100_000), "test", &NoProgress).unwrap_err();
    assert!(matches!(e, VqError::Param { name: "codebook", .. }), "{e}");
    let tiles = TileGrid::new(TileShape::default(), glam::UVec2::splat(4), glam::UVec2::splat(16)).len();
    let e = compress(
        &field,
        &VqParams {
            train: 100_000,
            ..params(tiles + 1)
        },
        "test",
        &NoProgress,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("only") && e.contains(&tiles.to_string()), "{e}");
    // A tile shape that does not divide the grid pads, and says so.
    let odd = VqParams {
        tile: TileShape::parse("3x3x3x3").unwrap(),
        ..params(8)
    };
    let Compressed { field: vq, stats, .. } = compress(&field, &odd, "test", &NoProgress).unwrap();
    assert!(stats.quality.padded);
    assert_eq!(vq.decompress().slabs[0].rgb.len(), field.slabs[0].rgb.len());
    assert!(TileShape::parse("2x2x2").is_err() && TileShape::parse("0x2x2x2").is_err());
}

#[test]
fn dropping_depth_shrinks_the_file_and_disables_depth_correction() {
    let field = cornell(4, 32);
    let Compressed { field: with, .. } = compress(&field, &params(32), "test", &NoProgress).unwrap();
    let without = compress(
        &field,
        &VqParams {
            keep_depth: false,
            ..params(32)
        },
        "test",
        &NoProgress,
    )
    .unwrap();
    assert!(with.has_depth() && !without.field.has_depth());
    assert!(without.stats.file_bytes < with.to_bytes().unwrap().total_bytes());
    // The encoded bytes are those that saving writes.
    assert_eq!(without.encoded.total_bytes(), without.stats.file_bytes);
    assert_eq!(without.field.to_bytes().unwrap(), without.encoded);
}

#[test]
fn a_proxied_light_field_compresses_without_depth_and_views_within_the_vq_loss() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/cornell-box.obj");
    let scene = Scene::load(&root).unwrap();
    let mut field = cornell(6, 32);
    let stored = compress(&field, &params(64), "test", &NoProgress).unwrap();
    field.keep_proxy_of(&scene, lf_slab::ProxyChoice::Exact, false).unwrap();
    let Compressed { field: vq, stats, .. } = compress(&field, &params(64), "test", &NoProgress).unwrap();
    // No per-sample depth or surfaces: only the proxy (a few hundred bytes).
    assert_eq!(stats.depth_bytes, 0);
    assert!(
        stats.proxy_bytes > 0 && stats.proxy_bytes < 2048,
        "{}",
        stats.proxy_bytes
    );
    // The same codebook and indices, without the depth (the proxy adds its
    // triangles and, in the header, its materials and object names).
    assert!(
        stats.file_bytes < stored.stats.file_bytes - stored.stats.depth_bytes + stats.proxy_bytes + 4096,
        "{} against {} with stored depth ({} of it depth)",
        stats.file_bytes,
        stored.stats.file_bytes,
        stored.stats.depth_bytes
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.lfz");
    vq.save(&lf_core::fsio::Output::new(&path, lf_vq::LFZ_OUTPUT).unwrap())
        .unwrap();
    let loaded = CompressedLightField::load(&path).unwrap();
    assert!(loaded == vq, "the .lfz did not read back as written");
    assert!(loaded.proxy.is_some() && loaded.has_depth() && loaded.supports(Filter::DepthCorrected));
    let info = CompressedLightField::info(&path).unwrap();
    assert_eq!(info.proxy.as_deref(), Some("exact"));
    assert!(!info.stores_depth);
    let cam = Camera::new(
        &CameraSpec {
            eye: Some([0.1, 0.05, 2.3]),
            target: Some([0.0, 0.0, 0.0]),
            width: Some(48),
            height: Some(48),
            ..CameraSpec::default()
        }
        .resolve()
        .unwrap(),
    );
    let opts = ViewOptions {
        filter: Filter::DepthCorrected,
        ..ViewOptions::default()
    };
    let raw_view = render_field(&field, &cam, &opts);
    let vq_view = render_field(&loaded, &cam, &opts);
    // The compressed view is the raw view up to the quantisation: the same
    // geometry (same proxy, same depth), so the difference is about the
    // samples' own distortion, not the few dB a geometric error costs.
    let view_psnr = vq_view.psnr(&raw_view);
    assert!(
        view_psnr > stats.quality.psnr_db - 3.0,
        "view PSNR {view_psnr:.1} dB against the samples' {:.1} dB",
        stats.quality.psnr_db
    );
    // Decompressing keeps the proxy, and its views are the compressed ones.
    let back = loaded.decompress();
    assert!(back.proxy.is_some() && !back.stores_depth());
    assert_eq!(render_field(&back, &cam, &opts).rgb, vq_view.rgb);
    // Without depth (`--no-depth`), the proxy is dropped too.
    let none = compress(
        &field,
        &VqParams {
            keep_depth: false,
            ..params(64)
        },
        "test",
        &NoProgress,
    )
    .unwrap();
    assert!(none.field.proxy.is_none() && !none.field.has_depth());
}
