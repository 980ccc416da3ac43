//! Virtual-light-field view quality against n and m: for the bundled
//! sphereman room (three cameras inside it) and Cornell box (from the front
//! and from inside), solves at several (n, m) and views every camera at
//! 256×256 with each view mode — nearest and quadrilinear lookups, exact
//! visibility, exact visibility with a 16-ray final gather — against a
//! path-traced reference of the same camera (`lf render`'s tracer, cached in
//! `target/bench-reference/`). Reports sRGB PSNR, SSIM, the mean radiance
//! against the reference's, the solve's time and peak memory, and the
//! 512×512 view time of each mode. Never a test.
//!
//! `cargo run --release --example bench_vlf_quality [-- --quick] [--write-docs]
//! [--grid 96:5,128:6] [--scenes cornell-box,sphereman] [--smooth R]
//! [--floor]`
//! (or `-- --from run.json` to write the docs from a saved run)
//!
//! `--floor` renders a second reference of each camera with another seed
//! and reports its PSNR and SSIM against the first: the most any view can
//! score against a reference of that noise.
//!
//! Prints one JSON object. `--write-docs` also writes
//! `docs/vlf-quality.json`, the plot `docs/vlf-quality.png` (PSNR against n
//! per view mode, at m = 6; the labels need Debian's `fonts-dejavu-core`)
//! and the generated table of `docs/benchmarks.md`.

use std::path::Path;
use std::time::Instant;

use lightfield::core::{render_field, Camera, CameraSpec, Film, Filter, NoProgress, ViewOptions};
use lightfield::scene::Scene;
use lightfield::vlf::{solve, ExactOptions, SolveParams, VirtualLightField};
use serde_json::json;

#[path = "support/docs.rs"]
mod docs;
#[path = "support/quality.rs"]
mod quality;
use quality::{mean, psnr_srgb, reference};

const SIZE: u32 = 256;

/// The view modes compared: (name, filter, final-gather rays, S of S×S
/// rays per pixel).
const MODES: [(&str, Filter, u32, u32); 5] = [
    ("nearest", Filter::Nearest, 0, 1),
    ("quadrilinear", Filter::Linear, 0, 1),
    ("exact", Filter::Exact, 0, 1),
    ("exact 4x4", Filter::Exact, 0, 4),
    ("exact+gather16", Filter::Exact, 16, 1),
];

fn cameras(root: &Path, scene: &str) -> Vec<(&'static str, Camera)> {
    let spec = |eye: [f32; 3], target: [f32; 3], fov: f32| {
        let s: CameraSpec = serde_json::from_value(json!({
            "eye": eye, "target": target, "up": [0, 1, 0], "vfov_deg": fov, "width": SIZE, "height": SIZE
        }))
        .unwrap();
        quality::camera_of(s, SIZE)
    };
    match scene {
        "sphereman" => vec![
            (
                "bundled",
                quality::camera(&root.join("data/sphereman.camera.json"), SIZE),
            ),
            ("low", spec([1.2, 0.4, 1.3], [-0.2, 2.2, -0.6], 70.0)),
            ("side", spec([-1.6, 1.3, -1.3], [0.6, 0.9, 0.9], 65.0)),
        ],
        _ => vec![
            (
                "front",
                quality::camera(&root.join("data/cornell-box.camera.json"), SIZE),
            ),
            ("inside", spec([0.25, 0.1, 0.45], [-0.2, -0.1, -0.5], 70.0)),
        ],
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn view(vlf: &VirtualLightField, cam: &Camera, filter: Filter, pixel_samples: u32) -> Film {
    render_field(
        vlf,
        cam,
        &ViewOptions {
            filter,
            pixel_samples,
            ..Default::default()
        },
    )
}

fn view_ms(vlf: &VirtualLightField, cam: &Camera, filter: Filter, pixel_samples: u32) -> f64 {
    view(vlf, cam, filter, pixel_samples);
    median(
        (0..5)
            .map(|_| {
                let t = Instant::now();
                view(vlf, cam, filter, pixel_samples);
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    )
}

fn parse_grid(s: &str) -> Vec<(u32, u32)> {
    s.split(',')
        .map(|p| {
            let (n, m) = p.split_once(':').expect("n:m");
            (n.parse().unwrap(), m.parse().unwrap())
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let arg = |name: &str| args.iter().position(|a| a == name).map(|i| args[i + 1].clone());
    if let Some(from) = arg("--from") {
        let out: serde_json::Value = serde_json::from_slice(&std::fs::read(from).unwrap()).unwrap();
        write(root, &out);
        return;
    }
    let scenes: Vec<String> = arg("--scenes")
        .unwrap_or("sphereman,cornell-box".into())
        .split(',')
        .map(String::from)
        .collect();
    let smooth: u32 = arg("--smooth").map_or(lightfield::vlf::DEFAULT_SMOOTH, |s| s.parse().unwrap());
    let mut runs = Vec::new();
    let mut floors = Vec::new();
    for name in &scenes {
        let scene = Scene::load(&root.join(format!("data/{name}.obj"))).unwrap();
        let ref_spp = if quick { 128 } else { 2048 };
        let cams = cameras(root, name);
        let truths: Vec<Film> = cams
            .iter()
            .map(|(c, cam)| reference(root, &scene, &format!("{name}-{c}"), cam, ref_spp))
            .collect();
        if args.iter().any(|a| a == "--floor") {
            for ((cname, cam), truth) in cams.iter().zip(&truths) {
                let tracer = lightfield::trace::PathTracer::new(&scene, lightfield::trace::TraceParams::default());
                let (again, _) = lightfield::trace::render(
                    &tracer,
                    cam,
                    &lightfield::trace::RenderParams { spp: ref_spp, seed: 7 },
                    &NoProgress,
                );
                let row = json!({
                    "scene": name, "camera": cname, "reference_floor": true,
                    "psnr_db": psnr_srgb(&again, truth), "ssim": again.ssim(truth),
                    "mean_ratio": mean(&again) / mean(truth),
                });
                eprintln!("{row}");
                floors.push(row);
            }
        }
        let grid = match (arg("--grid"), quick) {
            (Some(g), _) => parse_grid(&g),
            (None, true) => vec![(48, 4), (64, 5)],
            (None, false) => vec![
                (64, 6),
                (96, 6),
                (128, 6),
                (160, 6),
                (192, 6),
                (160, 4),
                (160, 5),
                (128, 7),
            ],
        };
        for (n, m) in grid {
            let t = Instant::now();
            let mut vlf = solve(
                &scene,
                name,
                &SolveParams {
                    n,
                    m,
                    ..SolveParams::default()
                },
                &NoProgress,
                &mut |_| {},
            )
            .unwrap();
            let solve_s = t.elapsed().as_secs_f64();
            vlf.set_exact_options(ExactOptions {
                radius: smooth,
                ..ExactOptions::default()
            })
            .unwrap();
            let t = Instant::now();
            let cache_bytes = vlf.prepare_exact();
            let prepare_s = t.elapsed().as_secs_f64();
            let big = Camera {
                width: 512,
                height: 512,
                ..cams[0].1
            };
            for (mode, filter, gather, pixel_samples) in MODES {
                vlf.set_exact_options(ExactOptions {
                    gather,
                    ..vlf.exact_options()
                })
                .unwrap();
                let ms512 = view_ms(&vlf, &big, filter, pixel_samples);
                for ((cname, cam), truth) in cams.iter().zip(&truths) {
                    let film = view(&vlf, cam, filter, pixel_samples);
                    let row = json!({
                        "scene": name, "camera": cname, "n": n, "m": m, "mode": mode,
                        "psnr_db": psnr_srgb(&film, truth), "ssim": film.ssim(truth),
                        "mean_ratio": mean(&film) / mean(truth),
                        "solve_s": solve_s, "solve_memory_bytes": vlf.info.solve_memory_bytes,
                        "rays": vlf.info.rays, "t_intersections": vlf.info.t_intersections,
                        "view_512_ms": ms512, "smooth": smooth,
                        "prepare_s": prepare_s, "surface_cache_bytes": cache_bytes,
                    });
                    eprintln!("{row}");
                    runs.push(row);
                }
            }
        }
    }
    let out = json!({
        "machine": format!("{} threads", rayon::current_num_threads()),
        "size": SIZE, "reference_spp": if quick { 128 } else { 2048 }, "rows": runs,
        "reference_floor": floors,
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap());
    if args.iter().any(|a| a == "--write-docs") {
        write(root, &out);
    }
}

fn write(root: &Path, out: &serde_json::Value) {
    std::fs::write(
        root.join("docs/vlf-quality.json"),
        serde_json::to_string_pretty(out).unwrap() + "\n",
    )
    .unwrap();
    docs::write_section(&root.join("docs/benchmarks.md"), "vlf-quality", &table(out));
    plot(out, &root.join("docs/vlf-quality.png"));
}

fn rows(out: &serde_json::Value) -> &Vec<serde_json::Value> {
    out["rows"].as_array().unwrap()
}

/// One line per (scene, n, m, mode): PSNR, SSIM and mean ratio per camera
/// (worst PSNR first), solve time and memory, 512² view time.
fn table(out: &serde_json::Value) -> String {
    let mut s = String::from(
        "| scene | n | m | mode | PSNR dB (per camera) | SSIM (per camera) | mean / reference | solve s | solve memory | 512² view ms |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    let rs = rows(out);
    let mut seen = Vec::new();
    for r in rs {
        let key = (r["scene"].clone(), r["n"].clone(), r["m"].clone(), r["mode"].clone());
        if seen.contains(&key) {
            continue;
        }
        seen.push(key.clone());
        let group: Vec<&serde_json::Value> = rs
            .iter()
            .filter(|x| (x["scene"].clone(), x["n"].clone(), x["m"].clone(), x["mode"].clone()) == key)
            .collect();
        let list =
            |f: &dyn Fn(&serde_json::Value) -> String| group.iter().map(|x| f(x)).collect::<Vec<_>>().join(" / ");
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {:.1} | {:.2} GiB | {:.0} |\n",
            r["scene"].as_str().unwrap(),
            r["n"],
            r["m"],
            r["mode"].as_str().unwrap(),
            list(&|x| format!("{:.1}", x["psnr_db"].as_f64().unwrap())),
            list(&|x| format!("{:.3}", x["ssim"].as_f64().unwrap())),
            list(&|x| format!("{:.3}", x["mean_ratio"].as_f64().unwrap())),
            r["solve_s"].as_f64().unwrap(),
            r["solve_memory_bytes"].as_f64().unwrap() / (1u64 << 30) as f64,
            r["view_512_ms"].as_f64().unwrap(),
        ));
    }
    if let Some(floors) = out["reference_floor"].as_array().filter(|f| !f.is_empty()) {
        s.push_str(
            "\nA second reference (another seed, the same paths per pixel) against the first: \
             the most a view can score against a reference of this noise.\n\n\
             | scene | camera | PSNR dB | SSIM | mean / reference |\n|---|---|---|---|---|\n",
        );
        for f in floors {
            s.push_str(&format!(
                "| {} | {} | {:.1} | {:.3} | {:.3} |\n",
                f["scene"].as_str().unwrap(),
                f["camera"].as_str().unwrap(),
                f["psnr_db"].as_f64().unwrap(),
                f["ssim"].as_f64().unwrap(),
                f["mean_ratio"].as_f64().unwrap()
            ));
        }
    }
    s
}

/// Mean PSNR over a scene's cameras against n, one line per view mode, at
/// m = 6, one panel per scene.
fn plot(out: &serde_json::Value, file: &Path) {
    use plotters::prelude::*;
    if !docs::plot_font() {
        return;
    }
    let rs = rows(out);
    let scenes: Vec<String> = {
        let mut v: Vec<String> = rs.iter().map(|r| r["scene"].as_str().unwrap().to_string()).collect();
        v.dedup();
        v
    };
    let (w, h) = (560 * scenes.len() as u32, 420);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).unwrap();
        let panels = root.split_evenly((1, scenes.len()));
        let colours = [
            RGBColor(120, 120, 120),
            RGBColor(31, 119, 180),
            RGBColor(214, 39, 40),
            RGBColor(44, 160, 44),
        ];
        for (panel, scene) in panels.iter().zip(&scenes) {
            let series: Vec<(&str, Vec<(f64, f64)>)> = MODES
                .iter()
                .map(|(mode, ..)| {
                    let mut ns: Vec<u64> = rs
                        .iter()
                        .filter(|r| r["scene"] == scene.as_str() && r["m"] == 6 && r["mode"] == *mode)
                        .map(|r| r["n"].as_u64().unwrap())
                        .collect();
                    ns.sort();
                    ns.dedup();
                    let pts = ns
                        .iter()
                        .map(|&n| {
                            let v: Vec<f64> = rs
                                .iter()
                                .filter(|r| {
                                    r["scene"] == scene.as_str() && r["m"] == 6 && r["mode"] == *mode && r["n"] == n
                                })
                                .map(|r| r["psnr_db"].as_f64().unwrap())
                                .collect();
                            (n as f64, v.iter().sum::<f64>() / v.len() as f64)
                        })
                        .collect();
                    (*mode, pts)
                })
                .collect();
            let all: Vec<&(f64, f64)> = series.iter().flat_map(|s| &s.1).collect();
            if all.is_empty() {
                continue;
            }
            let (x0, x1) = all
                .iter()
                .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.0), a.1.max(p.0)));
            let (y0, y1) = all
                .iter()
                .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
            let mut chart = ChartBuilder::on(panel)
                .caption(
                    format!("{scene}, m = 6: mean PSNR over its cameras"),
                    ("sans-serif", 17),
                )
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(48)
                .build_cartesian_2d((x0 - 8.0)..(x1 + 8.0), (y0 - 1.0).floor()..(y1 + 1.0).ceil())
                .unwrap();
            chart
                .configure_mesh()
                .x_desc("n (rays per side of a subfield)")
                .y_desc("PSNR, dB (sRGB)")
                .label_style(("sans-serif", 13))
                .draw()
                .unwrap();
            for ((mode, pts), colour) in series.iter().zip(colours) {
                chart
                    .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))
                    .unwrap()
                    .label(*mode)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2)));
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                    .unwrap();
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .position(SeriesLabelPosition::LowerRight)
                .draw()
                .unwrap();
        }
        root.present().unwrap();
    }
    image::RgbImage::from_raw(w, h, buf).unwrap().save(file).unwrap();
}
