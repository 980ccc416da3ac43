//! The 8-bit sRGB encoding of PNGs and of the walk viewer's window: the
//! table-driven `srgb8` against the formula it tabulates (`powf` per value),
//! over 2^20 linear values spread across [0, 1.2).

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use lf_core::{srgb8, srgb_encode};

fn encode(c: &mut Criterion) {
    let values: Vec<f32> = (0..1u32 << 20).map(|i| (i as f32 * 0.618_034).fract() * 1.2).collect();
    let mut g = c.benchmark_group("srgb8");
    g.throughput(Throughput::Elements(values.len() as u64));
    g.bench_function("table", |b| {
        b.iter(|| values.iter().map(|&v| srgb8(black_box(v), 1.0) as u32).sum::<u32>())
    });
    g.bench_function("formula", |b| {
        b.iter(|| {
            values
                .iter()
                .map(|&v| (srgb_encode(black_box(v).clamp(0.0, 1.0)) * 255.0 + 0.5) as u8 as u32)
                .sum::<u32>()
        })
    });
    g.finish();
}

criterion_group!(benches, encode);
criterion_main!(benches);
