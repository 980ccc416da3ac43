//! Sharded builds through the library: the merged light field equals the
//! unsharded one sample for sample, and shards of different builds of the
//! program, or of a different scene, are never merged.

use std::path::{Path, PathBuf};

use lf_core::fsio::Output;
use lf_core::shard::{ShardSpec, SHARD_OUTPUT};
use lf_core::NoProgress;
use lf_scene::Scene;
use lf_slab::shard::{build_shard, merge_shards, ShardSource, ShardedBuild};
use lf_slab::{build_light_field, Denoise, ProxyChoice, SlabId, SlabParams};

fn scene(name: &str) -> Scene {
    Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data").join(name)).unwrap()
}

fn params() -> SlabParams {
    SlabParams {
        st: 3,
        uv: 8,
        spp: 2,
        slabs: vec![SlabId::parse("+z").unwrap(), SlabId::parse("+y").unwrap()],
        // Both filters: the merge denoises from what the shards carry (the
        // albedo included).
        denoise: Denoise::default(),
        ..SlabParams::default()
    }
}

fn job<'a>(s: &'a Scene, producer: &str) -> ShardedBuild<'a> {
    ShardedBuild {
        source: ShardSource::Scene(s),
        name: "cornell".into(),
        checksum: lf_scene::embed::checksum(s),
        producer: producer.into(),
        params: params(),
        proxy: Some((s, ProxyChoice::Exact, true)),
    }
}

fn shard(dir: &Path, b: &ShardedBuild<'_>, i: u32, n: u32) -> PathBuf {
    let f = dir.join(format!("{}-{i}.lfshard", b.producer));
    let out = Output::prepare(&f, SHARD_OUTPUT, &[], false).unwrap();
    let r = build_shard(b, ShardSpec { index: i, count: n }, &out, &NoProgress).unwrap();
    assert_eq!(r.units.1, 6, "two slabs of three st rows");
    f
}

#[test]
fn merged_shards_equal_the_unsharded_light_field() {
    let s = scene("cornell-box.obj");
    let (mut whole, _) = build_light_field(&s, &params(), &NoProgress).unwrap();
    whole.keep_proxy_of(&s, ProxyChoice::Exact, true).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let b = job(&s, "a");
    let files: Vec<PathBuf> = (1..=4).map(|i| shard(dir.path(), &b, i, 4)).collect();
    let m = merge_shards(&files, &NoProgress).unwrap();
    assert_eq!(m.shards.0, 4);
    assert_eq!(m.field.slabs.len(), 2);
    for (a, b) in whole.slabs.iter().zip(&m.field.slabs) {
        assert_eq!(a.geometry, b.geometry);
        let bits = |v: &[[f32; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.rgb), bits(&b.rgb));
        assert_eq!(
            a.depth.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            b.depth.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(a.surface, b.surface);
    }
    assert_eq!(whole.bounds, m.field.bounds);
    assert_eq!(whole.proxy.as_deref(), m.field.proxy.as_deref());
    // Every path was traced once, plus the pilots' few.
    let samples = 2 * 9 * 64;
    assert_eq!(m.shard_stats.paths, samples * 2);
}

#[test]
fn shards_of_another_build_or_scene_are_refused() {
    let s = scene("cornell-box.obj");
    let dir = tempfile::tempdir().unwrap();
    let a = job(&s, "a");
    let b = job(&s, "b");
    let files = [shard(dir.path(), &a, 1, 2), shard(dir.path(), &b, 2, 2)];
    let e = merge_shards(&files, &NoProgress).err().unwrap().to_string();
    assert!(e.contains("`producer` (\"a\" vs \"b\")"), "{e}");
    let mirror = scene("cornell-box-mirror.obj");
    let mut c = job(&mirror, "a");
    c.name = "cornell".into();
    let other = dir.path().join("mirror");
    std::fs::create_dir(&other).unwrap();
    let files = [files[0].clone(), shard(&other, &c, 2, 2)];
    let e = merge_shards(&files, &NoProgress).err().unwrap().to_string();
    assert!(e.contains("`source_checksum`"), "{e}");
}
