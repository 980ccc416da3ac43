//! Whole-pipeline benchmark harness: prints one JSON object with path-tracer
//! and slab-builder throughput (1 and 2 threads), view synthesis frames/s at
//! 512×512 for each filter and for synthetic apertures covering 1, 4 and 16
//! st samples, and the reconstruction-quality table (PSNR and SSIM of
//! light-field views against the path tracer, per filter, resolution, scene
//! and camera). Run with
//! `cargo run --release --example bench_pipeline [-- --quick] [--part main|compression] [--write-docs]`;
//! `--write-docs` also rewrites the generated sections of
//! `docs/benchmarks.md` (between `<!-- BEGIN generated: NAME -->` and
//! `<!-- END generated: NAME -->`) from these results, so the tables there
//! are never typed in.

use std::path::Path;
use std::time::Instant;

use lightfield::core::{render_field, Camera, CameraSpec, Film, Filter, NoProgress, ViewOptions};
use lightfield::scene::Scene;
use lightfield::slab::{build_light_field, LightField, SlabId, SlabParams};
use lightfield::trace::{render, PathTracer, RenderParams, TraceParams};
use lightfield::vq::{compress, TileShape, VqParams};
use serde_json::json;

#[path = "support/docs.rs"]
mod docs;
use docs::replace_section;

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
    let write_docs = std::env::args().any(|a| a == "--write-docs");
    let args: Vec<String> = std::env::args().collect();
    let part = args
        .iter()
        .position(|a| a == "--part")
        .map_or("all", |i| args.get(i + 1).map_or("all", String::as_str))
        .to_string();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&root.join("data/cornell-box.obj")).unwrap();
    let front = camera(&root.join("data/cornell-box.camera.json"), 256);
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

    if part == "compression" {
        let trace = TraceParams {
            max_depth: 15,
            ..TraceParams::default()
        };
        out.insert(
            "compression".into(),
            json!(compression_sweep(root, trace, &pools, quick)),
        );
        finish(root, serde_json::Value::Object(out), write_docs);
        return;
    }

    // Path tracer throughput: Cornell box, 256×256, 16 spp, up to 15 bounces.
    let trace = TraceParams {
        max_depth: 15,
        ..TraceParams::default()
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
    let time_view = |cam: &Camera, filter: Filter| {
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
        median(frames)
    };
    for (name, filter) in [
        ("nearest", Filter::Nearest),
        ("quadrilinear", Filter::Linear),
        ("depth", Filter::DepthCorrected),
    ] {
        for (cname, cam) in [("front", &view_cam), ("oblique", &obl_cam)] {
            out.insert(format!("view_fps_512_{name}_{cname}_2t"), json!(time_view(cam, filter)));
        }
    }
    // Synthetic aperture: lens radii whose footprint on the st plane covers
    // about 1, 4 and 16 st samples (area π r² = k cells), focused on the
    // scene centre, front camera.
    let g = &lf.slabs[SlabId::parse("+z").unwrap().index()].geometry;
    let cell = 2.0 * g.st_half.x / g.m.x as f32;
    let to_focus = view_cam.eye.z - g.center.z;
    let st_to_focus = g.st_distance;
    for k in [1.0f32, 4.0, 16.0] {
        let r_st = (k / std::f32::consts::PI).sqrt() * cell;
        // Lines through the focus and the lens disc cover a disc of radius
        // r·(distance st → focus)/(distance lens → focus) on the st plane.
        let aperture = r_st * to_focus / st_to_focus;
        let cam = Camera {
            aperture,
            focus_distance: to_focus,
            ..view_cam
        };
        out.insert(
            format!("view_fps_512_aperture_{k}_st_samples_2t"),
            json!({"aperture": aperture, "fps": time_view(&cam, Filter::Linear)}),
        );
    }
    drop(lf);

    // Quality: PSNR and SSIM of views against the path tracer (1024 spp)
    // for cameras near, far, in front of and oblique to the +z slab, on both
    // Cornell boxes, from +z-slab light fields at three resolutions (8 paths
    // per sample, so sample noise is alike at every resolution).
    let spp_truth = if quick { 64 } else { 1024 };
    let cams = [
        (
            "front",
            CameraSpec {
                eye: Some([0.0, 0.0, 2.226]),
                target: Some([0.0, 0.0, 0.0]),
                ..CameraSpec::default()
            },
        ),
        (
            "near",
            CameraSpec {
                eye: Some([0.1, 0.05, 1.85]),
                target: Some([0.0, 0.0, 0.0]),
                vfov_deg: Some(45.0),
                ..CameraSpec::default()
            },
        ),
        (
            "far",
            CameraSpec {
                eye: Some([0.0, 0.0, 3.6]),
                target: Some([0.0, 0.0, 0.0]),
                vfov_deg: Some(25.0),
                ..CameraSpec::default()
            },
        ),
        (
            "oblique",
            CameraSpec {
                eye: Some([0.9, 0.35, 2.0]),
                target: Some([0.0, -0.05, 0.0]),
                vfov_deg: Some(42.0),
                ..CameraSpec::default()
            },
        ),
    ];
    let mut table = Vec::new();
    let res: &[(u32, u32)] = if quick {
        &[(8, 64)]
    } else {
        &[(8, 64), (16, 128), (32, 256)]
    };
    for scene_name in ["cornell-box", "cornell-box-mirror"] {
        let scene = Scene::load(&root.join(format!("data/{scene_name}.obj"))).unwrap();
        let tracer = PathTracer::new(&scene, trace);
        let truths: Vec<(&str, Camera, Film)> = cams
            .iter()
            .map(|(n, spec)| {
                let spec = spec.overridden_by(&CameraSpec {
                    width: Some(256),
                    height: Some(256),
                    ..CameraSpec::default()
                });
                let c = Camera::new(&spec.resolve().unwrap());
                let truth = render(
                    &tracer,
                    &c,
                    &RenderParams {
                        spp: spp_truth,
                        seed: 7,
                    },
                    &NoProgress,
                )
                .0;
                (*n, c, truth)
            })
            .collect();
        for &(st, uv) in res {
            let spp = 8;
            let p = SlabParams {
                st,
                uv,
                spp,
                trace,
                slabs: vec![plus_z],
                ..SlabParams::default()
            };
            let t = Instant::now();
            let lf: LightField = build_light_field(&scene, &p, &NoProgress).unwrap().0;
            let build_s = t.elapsed().as_secs_f64();
            for (cname, cam, truth) in &truths {
                for filter in [Filter::Nearest, Filter::Linear, Filter::DepthCorrected] {
                    let v = render_field(
                        &lf,
                        cam,
                        &ViewOptions {
                            filter,
                            ..ViewOptions::default()
                        },
                    );
                    table.push(
                        json!({"scene": scene_name, "st": st, "uv": uv, "spp": spp, "camera": cname,
                        "filter": filter.name(), "psnr_db": v.psnr(truth), "ssim": v.ssim(truth), "build_s": build_s}),
                    );
                }
            }
        }
    }
    out.insert("quality".into(), json!(table));
    if part != "main" {
        out.insert(
            "compression".into(),
            json!(compression_sweep(root, trace, &pools, quick)),
        );
    }
    finish(root, serde_json::Value::Object(out), write_docs);
}

/// Prints the results and, with `--write-docs`, rewrites the sections of
/// docs/benchmarks.md that this run measured.
fn finish(root: &Path, out: serde_json::Value, write_docs: bool) {
    println!("{}", serde_json::to_string_pretty(&out).unwrap());
    if write_docs {
        let path = root.join("docs/benchmarks.md");
        let mut text = std::fs::read_to_string(&path).unwrap();
        if out.get("quality").is_some() {
            text = replace_section(&text, "views", &views_markdown(&out));
            text = replace_section(&text, "quality", &quality_markdown(&out));
        }
        if out.get("compression").is_some() {
            text = replace_section(&text, "compression", &compression_markdown(&out));
        }
        std::fs::write(&path, text).unwrap();
        eprintln!("rewrote the generated sections of {}", path.display());
    }
}

/// Replaces the text between the markers of section `name`.
fn views_markdown(out: &serde_json::Value) -> String {
    let fps = |k: String| out[&k].as_f64().unwrap();
    let mut md = String::from("| filter | front camera | oblique camera |\n|---|---|---|\n");
    for f in ["nearest", "quadrilinear", "depth"] {
        md += &format!(
            "| {f} | {:.1} fps | {:.1} fps |\n",
            fps(format!("view_fps_512_{f}_front_2t")),
            fps(format!("view_fps_512_{f}_oblique_2t"))
        );
    }
    md +=
        "\n| synthetic aperture (front camera, focused on the box centre) | lens radius | frames/s |\n|---|---|---|\n";
    for k in [1, 4, 16] {
        let v = &out[format!("view_fps_512_aperture_{k}_st_samples_2t")];
        md += &format!(
            "| covers about {k} st sample{} | {:.3} | {:.1} fps |\n",
            if k == 1 { "" } else { "s" },
            v["aperture"].as_f64().unwrap(),
            v["fps"].as_f64().unwrap()
        );
    }
    md
}

fn quality_markdown(out: &serde_json::Value) -> String {
    let rows = out["quality"].as_array().unwrap();
    let get = |scene: &str, st: u64, cam: &str, filter: &str| {
        rows.iter()
            .find(|r| r["scene"] == scene && r["st"] == st && r["camera"] == cam && r["filter"] == filter)
            .map(|r| {
                (
                    r["psnr_db"].as_f64().unwrap(),
                    r["ssim"].as_f64().unwrap(),
                    r["uv"].as_u64().unwrap(),
                )
            })
    };
    let mut md = String::new();
    for scene in ["cornell-box", "cornell-box-mirror"] {
        md += &format!(
            "\n**{scene}** — PSNR (dB) / SSIM against `lf render` at 1024 spp\n\n\
             | st / uv | camera | nearest | quadrilinear | depth | depth − quadrilinear |\n|---|---|---|---|---|---|\n"
        );
        for st in [8u64, 16, 32] {
            for cam in ["front", "near", "far", "oblique"] {
                let cells: Vec<_> = ["nearest", "quadrilinear", "depth"]
                    .iter()
                    .map(|f| get(scene, st, cam, f))
                    .collect();
                let (Some(n), Some(q), Some(d)) = (cells[0], cells[1], cells[2]) else {
                    continue;
                };
                md += &format!(
                    "| {st} / {} | {cam} | {:.2} / {:.3} | {:.2} / {:.3} | {:.2} / {:.3} | {:+.2} dB |\n",
                    n.2,
                    n.0,
                    n.1,
                    q.0,
                    q.1,
                    d.0,
                    d.1,
                    d.0 - q.0
                );
            }
        }
    }
    md
}

/// Rate–distortion of vector quantisation on the quick-start light field
/// (6 slabs, st 16, uv 128, 8 spp): for each tile shape and codebook size,
/// the file size and ratios, the distortion of the samples and of views,
/// training and encoding time, and view rates from the compressed form.
fn compression_sweep(
    root: &Path,
    trace: TraceParams,
    pools: &[rayon::ThreadPool; 2],
    quick: bool,
) -> Vec<serde_json::Value> {
    let scene = Scene::load(&root.join("data/cornell-box.obj")).unwrap();
    let (st, uv, spp) = if quick { (8, 64, 2) } else { (16, 128, 8) };
    let p = SlabParams {
        st,
        uv,
        spp,
        trace,
        ..SlabParams::default()
    };
    let lf = pools[1].install(|| build_light_field(&scene, &p, &NoProgress).unwrap().0);
    let view_small = camera(&root.join("data/cornell-box.camera.json"), 256);
    let view_big = camera(&root.join("data/cornell-box.camera.json"), 512);
    let opts = ViewOptions {
        filter: Filter::DepthCorrected,
        ..ViewOptions::default()
    };
    let reference = pools[1].install(|| render_field(&lf, &view_small, &opts));
    let tracer = PathTracer::new(&scene, trace);
    let spp_truth = if quick { 64 } else { 1024 };
    let truth = pools[1].install(|| {
        render(
            &tracer,
            &view_small,
            &RenderParams {
                spp: spp_truth,
                seed: 7,
            },
            &NoProgress,
        )
        .0
    });
    let raw_vs_truth = reference.psnr(&truth);
    let fps = |f: &(dyn Fn() -> Film + Sync)| {
        let frames: Vec<f64> = (0..if quick { 3 } else { 10 })
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(pools[1].install(f));
                1.0 / t.elapsed().as_secs_f64()
            })
            .collect();
        median(frames)
    };
    let raw_fps = fps(&|| render_field(&lf, &view_big, &opts));
    let sweep: Vec<(&str, Vec<usize>)> = if quick {
        vec![("2x2x2x2", vec![256])]
    } else {
        vec![
            ("2x2x2x2", vec![256, 1024, 4096, 16384]),
            ("2x2x4x4", vec![256, 1024, 4096]),
        ]
    };
    let mut rows = Vec::new();
    for (tile, sizes) in sweep {
        let tile = TileShape::parse(tile).unwrap();
        for k in sizes {
            let params = VqParams {
                codebook: k,
                tile,
                train: (16 * k).min(if tile.samples() > 16 { 32_768 } else { 65_536 }),
                iterations: if k >= 16_384 { 4 } else { 10 },
                ..VqParams::default()
            };
            let t = Instant::now();
            let out = match pools[1].install(|| compress(&lf, &params, "data/cornell-box.obj", &NoProgress)) {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("compression {} K={k}: {e}", tile.name());
                    rows.push(json!({"tile": tile.name(), "codebook": k, "train_tiles": params.train, "error": e.to_string()}));
                    continue;
                }
            };
            let total_s = t.elapsed().as_secs_f64();
            let (vq, stats, enc) = (&out.field, &out.stats, &out.encoded);
            let rgb_bytes = enc.total_bytes() - enc.depth_bytes;
            let view = pools[1].install(|| render_field(vq, &view_small, &opts));
            let vq_fps = fps(&|| render_field(vq, &view_big, &opts));
            rows.push(json!({
                "tile": tile.name(), "codebook": k, "train_tiles": stats.quality.train_vectors,
                "iterations": params.iterations,
                "file_bytes": enc.total_bytes(), "depth_bytes": enc.depth_bytes,
                "raw_rgb24_bytes": stats.raw_rgb24_bytes,
                "ratio_total": stats.raw_rgb24_bytes as f64 / enc.total_bytes() as f64,
                "ratio_rgb_only": stats.raw_rgb24_bytes as f64 / rgb_bytes as f64,
                "slab_ratios": stats.slab_ratios,
                "sample_psnr_db": stats.quality.psnr_db,
                "view_psnr_vs_raw_db": view.psnr(&reference),
                "view_psnr_vs_truth_db": view.psnr(&truth),
                "raw_view_psnr_vs_truth_db": raw_vs_truth,
                "train_s": stats.quality.train_seconds, "encode_s": stats.quality.encode_seconds, "compress_total_s": total_s,
                "view_fps_512_depth_2t": vq_fps, "raw_view_fps_512_depth_2t": raw_fps,
                "memory_bytes": vq.memory_bytes(),
            }));
            eprintln!(
                "compression {} K={k}: {:.1}:1, {:.1} s",
                tile.name(),
                stats.raw_rgb24_bytes as f64 / enc.total_bytes() as f64,
                total_s
            );
        }
    }
    rows
}

fn compression_markdown(out: &serde_json::Value) -> String {
    let mut md = String::from(
        "| tile | K | file | total ratio | RGB-only ratio | per-slab ratios (+x −x +y −y +z −z) | sample PSNR | view PSNR vs raw view | view PSNR vs `lf render` (vq / raw) | train | encode | view fps (vq / raw) |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in out["compression"].as_array().unwrap() {
        if let Some(e) = r["error"].as_str() {
            md += &format!(
                "| {} | {} | — | refused: {} | | | | | | | | |\n",
                r["tile"].as_str().unwrap(),
                r["codebook"],
                e.replace('|', "/")
            );
            continue;
        }
        let f = |k: &str| r[k].as_f64().unwrap();
        let slabs: Vec<String> = r["slab_ratios"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| format!("{:.0}", x.as_f64().unwrap()))
            .collect();
        md += &format!(
            "| {} | {} | {:.2} MiB | {:.1}:1 | {:.0}:1 | {} | {:.2} dB | {:.2} dB | {:.2} / {:.2} dB | {:.1} s | {:.1} s | {:.1} / {:.1} |\n",
            r["tile"].as_str().unwrap(),
            r["codebook"],
            f("file_bytes") / 1048576.0,
            f("ratio_total"),
            f("ratio_rgb_only"),
            slabs.join(" "),
            f("sample_psnr_db"),
            f("view_psnr_vs_raw_db"),
            f("view_psnr_vs_truth_db"),
            f("raw_view_psnr_vs_truth_db"),
            f("train_s"),
            f("encode_s"),
            f("view_fps_512_depth_2t"),
            f("raw_view_fps_512_depth_2t"),
        );
    }
    md
}
