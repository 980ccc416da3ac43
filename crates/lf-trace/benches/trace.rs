//! Kernel benchmarks of the path tracer: one path through the Cornell box.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use glam::Vec2;
use lf_core::{Camera, CameraSpec, Rng};
use lf_scene::Scene;
use lf_trace::{PathStats, PathTracer, TraceParams};
use std::path::Path;

fn paths(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data");
    let scene = Scene::load(&root.join("cornell-box.obj")).unwrap();
    let spec = CameraSpec::from_file(&root.join("cornell-box.camera.json")).unwrap();
    let cam = Camera::new(&spec.resolve().unwrap());
    let tracer = PathTracer::new(
        &scene,
        TraceParams {
            max_depth: 15,
            ..TraceParams::default()
        },
    );
    let n = 4096u64;
    let mut g = c.benchmark_group("path_tracer");
    g.throughput(Throughput::Elements(n));
    g.bench_function("cornell_paths_1t", |b| {
        b.iter(|| {
            let mut stats = PathStats::default();
            for i in 0..n {
                let mut rng = Rng::new(0, i, 0);
                let (x, y) = ((i % 64) as f32 * 8.0, (i / 64) as f32 * 8.0);
                let ray = cam.ray(x + rng.next_f32(), y + rng.next_f32(), Vec2::ZERO);
                std::hint::black_box(tracer.trace(&ray, &mut rng, &mut stats));
            }
            stats
        })
    });
    g.finish();
}

criterion_group!(benches, paths);
criterion_main!(benches);
