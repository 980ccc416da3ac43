//! Kernel benchmarks of light-field reconstruction: radiance lookups along
//! the pixel rays of a 128×128 view, nearest, quadrilinear and depth-corrected.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use glam::Vec2;
use lf_core::{Camera, CameraSpec, Filter, NoProgress, RadianceField};
use lf_scene::Scene;
use lf_slab::{build_light_field, SlabId, SlabParams};
use std::path::Path;

fn lookups(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data");
    let scene = Scene::load(&root.join("cornell-box.obj")).unwrap();
    let params = SlabParams {
        st: 16,
        uv: 64,
        spp: 1,
        slabs: vec![SlabId::parse("+z").unwrap()],
        ..SlabParams::default()
    };
    let (field, _) = build_light_field(&scene, &params, &NoProgress).unwrap();
    let spec = CameraSpec::from_file(&root.join("cornell-box.camera.json")).unwrap();
    let small = spec.overridden_by(&CameraSpec {
        width: Some(128),
        height: Some(128),
        ..CameraSpec::default()
    });
    let cam = Camera::new(&small.resolve().unwrap());
    let rays: Vec<_> = (0..128 * 128)
        .map(|i| cam.ray((i % 128) as f32 + 0.5, (i / 128) as f32 + 0.5, Vec2::ZERO))
        .collect();
    let mut g = c.benchmark_group("slab_lookup");
    g.throughput(Throughput::Elements(rays.len() as u64));
    for (name, filter) in [
        ("nearest", Filter::Nearest),
        ("quadrilinear", Filter::Linear),
        ("depth", Filter::DepthCorrected),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| rays.iter().filter_map(|r| field.radiance(r, filter)).count())
        });
    }
    g.finish();
}

criterion_group!(benches, lookups);
criterion_main!(benches);
