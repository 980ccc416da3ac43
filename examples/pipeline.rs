//! Whole-pipeline benchmark harness: prints one JSON object with path-tracer
//! and slab-builder throughput (1 and 2 threads), view synthesis frames/s at
//! 512×512 for each filter, and the reconstruction-quality table (PSNR of
//! light-field views against the path tracer). Run with
//! `cargo run --release --example pipeline [-- --quick]`.

use std::path::Path;
use std::time::Instant;

use lightfield::core::{render_field, Camera, CameraSpec, Film, Filter, NoProgress, ViewOptions};
use lightfield::scene::Scene;
use lightfield::slab::{build_light_field, LightField, SlabId, SlabParams};
use lightfield::trace::{render, PathTracer, RenderParams, TraceParams};
use serde_json::json;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn camera(file: &Path, size: u32) -> Camera {
    let spec = CameraSpec::from_file(file).unwrap();
    let spec = spec.overridden_by(&CameraSpec {
        width: Some(size),
        height: Some(size),
        ..CameraSpec::default()
    });
    Camera::new(&spec.resolve().unwrap())
}

fn pool(n: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap()
}

/// Pools made once, outside every timed region (starting threads inside it
/// would be measured as part of the frame).
fn pools() -> [rayon::ThreadPool; 2] {
    [pool(1), pool(2)]
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&root.join("data/cornell-box.obj")).unwrap();
    let front = camera(&root.join("data/cornell-box.camera.json"), 256);
    let oblique = camera(&root.join("data/cornell-box-oblique.camera.json"), 256);
    let reps = if quick { 1 } else { 3 };
    let pools = pools();
    let mut out = serde_json::Map::new();
    out.insert(
        "machine".into(),
        json!(format!(
            "{} cores",
            std::thread::available_parallelism().map_or(0, |n| n.get())
        )),
    );

    // Path tracer throughput: Cornell box, 256×256, 16 spp, up to 15 bounces.
    let trace = TraceParams {
        max_depth: 15,
        rr_depth: 3,
    };
    let tracer = PathTracer::new(&scene, trace);
    for threads in [1, 2] {
        let (mut pps, mut rps) = (Vec::new(), Vec::new());
        for _ in 0..reps {
            let t = Instant::now();
            let (_, stats) =
                pools[threads - 1].install(|| render(&tracer, &front, &RenderParams { spp: 16, seed: 1 }, &NoProgress));
            let s = t.elapsed().as_secs_f64();
            pps.push(stats.paths as f64 / s);
            rps.push(stats.rays as f64 / s);
        }
        out.insert(format!("render_paths_per_s_{threads}t"), json!(median(pps)));
        out.insert(format!("render_rays_per_s_{threads}t"), json!(median(rps)));
    }

    // Slab builder throughput: the +z slab at st 8, uv 64, 4 spp.
    let plus_z = SlabId::parse("+z").unwrap();
    let bp = SlabParams {
        st: 8,
        uv: 64,
        spp: 4,
        trace,
        slabs: vec![plus_z],
        ..SlabParams::default()
    };
    for threads in [1, 2] {
        let (mut pps, mut rps) = (Vec::new(), Vec::new());
        for _ in 0..reps {
            let t = Instant::now();
            let (_, stats) = pools[threads - 1].install(|| build_light_field(&scene, &bp, &NoProgress).unwrap());
            let s = t.elapsed().as_secs_f64();
            pps.push(stats.paths as f64 / s);
            rps.push(stats.rays as f64 / s);
        }
        out.insert(format!("build_paths_per_s_{threads}t"), json!(median(pps)));
        out.insert(format!("build_rays_per_s_{threads}t"), json!(median(rps)));
    }

    // View synthesis at 512×512 on 2 threads, from a light field in memory.
    let lf = build_light_field(
        &scene,
        &SlabParams {
            st: 16,
            uv: 128,
            spp: 1,
            trace,
            ..SlabParams::default()
        },
        &NoProgress,
    )
    .unwrap()
    .0;
    let view_cam = camera(&root.join("data/cornell-box.camera.json"), 512);
    let obl_cam = camera(&root.join("data/cornell-box-oblique.camera.json"), 512);
    for (name, filter) in [("nearest", Filter::Nearest), ("quadrilinear", Filter::Linear)] {
        for (cname, cam) in [("front", &view_cam), ("oblique", &obl_cam)] {
            let frames: Vec<f64> = (0..if quick { 5 } else { 30 })
                .map(|_| {
                    let t = Instant::now();
                    let f = pools[1].install(|| {
                        render_field(
                            &lf,
                            cam,
                            &ViewOptions {
                                filter,
                                ..ViewOptions::default()
                            },
                        )
                    });
                    std::hint::black_box(f);
                    1.0 / t.elapsed().as_secs_f64()
                })
                .collect();
            out.insert(format!("view_fps_512_{name}_{cname}_2t"), json!(median(frames)));
        }
    }
    drop(lf);

    // Quality: PSNR of views against the path tracer (1024 spp), front and
    // oblique cameras, light fields of the slabs those cameras use.
    let spp_truth = if quick { 64 } else { 1024 };
    let truths: Vec<(&str, &Camera, Film)> = [("front", &front), ("oblique", &oblique)]
        .into_iter()
        .map(|(n, c)| {
            (
                n,
                c,
                render(
                    &tracer,
                    c,
                    &RenderParams {
                        spp: spp_truth,
                        seed: 7,
                    },
                    &NoProgress,
                )
                .0,
            )
        })
        .collect();
    let mut table = Vec::new();
    let res: &[(u32, u32)] = if quick {
        &[(8, 64)]
    } else {
        &[(8, 64), (16, 128), (32, 256)]
    };
    for &(st, uv) in res {
        let spp = 4;
        let p = SlabParams {
            st,
            uv,
            spp,
            trace,
            slabs: vec![SlabId::parse("+x").unwrap(), plus_z],
            ..SlabParams::default()
        };
        let t = Instant::now();
        let lf: LightField = build_light_field(&scene, &p, &NoProgress).unwrap().0;
        let build_s = t.elapsed().as_secs_f64();
        for (cname, cam, truth) in &truths {
            for (fname, filter) in [("nearest", Filter::Nearest), ("quadrilinear", Filter::Linear)] {
                let v = render_field(
                    &lf,
                    cam,
                    &ViewOptions {
                        filter,
                        ..ViewOptions::default()
                    },
                );
                table.push(json!({"st": st, "uv": uv, "spp": spp, "camera": cname, "filter": fname, "psnr_db": v.psnr(truth), "build_s": build_s}));
            }
        }
    }
    out.insert("quality".into(), json!(table));
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::Value::Object(out)).unwrap()
    );
}
