//! Light-field view quality against build time, raw and denoised: for the
//! bundled Cornell box and mirror box, light fields are built at several
//! path budgets (6 slabs, st 16 / uv 128, and st 32 / uv 128 for the
//! Cornell box) with `--denoise none`, across views alone (`views:1`) and
//! the default (`views:1+image`), and viewed
//! from each scene's camera at 256×256 with every filter, 4×4 rays per
//! pixel as `lf view` images them; each view is
//! compared with a 4096-spp `lf render` of the same camera (cached in
//! `target/bench-reference/`). Each light field keeps the exact geometry
//! proxy and no per-sample depth, as `lf build-slabs` does by default
//! (`--proxy none` keeps the stored depth instead, as light fields were
//! built before the proxy). Never a test.
//!
//! `cargo run --release --example bench_denoise [-- --quick] [--write-docs]`
//! (or `-- --from run.json` to write the docs from a saved run);
//! `--scene NAME`, `--st 16`, `--spp 1,4` and `--modes none,views:2` restrict a run
//! to one scene, some budgets and some denoise modes (modes as
//! `lf build-slabs --denoise` takes them). `--floor` also renders a second
//! reference of each camera with another seed and reports how closely it
//! agrees with the first: no view can be measured as closer to the truth
//! than that.
//!
//! Prints one JSON object. `--write-docs` also writes
//! `docs/denoise-benchmarks.json`, the plot `docs/denoise-quality.png`
//! (depth-corrected view PSNR against build time; the axis labels need the
//! DejaVu Sans font of Debian's `fonts-dejavu-core`) and the generated
//! table of `docs/benchmarks.md`.

use std::path::Path;
use std::time::Instant;

use lightfield::core::{render_field, Camera, Filter, NoProgress, ViewOptions, STILL_PIXEL_SAMPLES};
use lightfield::scene::Scene;
use lightfield::slab::{build_light_field, Denoise, ProxyChoice, SlabParams};
use lightfield::trace::{render, PathTracer, RenderParams, TraceParams};
use serde_json::json;

#[path = "support/docs.rs"]
mod docs;
#[path = "support/quality.rs"]
mod quality;
use quality::{mean, psnr_srgb, reference};

const SIZE: u32 = 256;

fn camera(file: &Path) -> Camera {
    quality::camera(file, SIZE)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let write_docs = args.iter().any(|a| a == "--write-docs");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    if let Some(i) = args.iter().position(|a| a == "--from") {
        // Regenerate the docs from a previous run's JSON.
        let out: serde_json::Value = serde_json::from_slice(&std::fs::read(&args[i + 1]).unwrap()).unwrap();
        write(root, &out);
        return;
    }
    let ref_spp = if quick { 256 } else { 4096 };
    let option = |name: &str| args.iter().position(|a| a == name).map(|i| args[i + 1].clone());
    let only_scene = option("--scene");
    let proxy = match option("--proxy").as_deref() {
        None | Some("exact") => ProxyChoice::Exact,
        Some("none") => ProxyChoice::None,
        Some(other) => panic!("--proxy takes exact or none, not {other}"),
    };
    let mut floors = Vec::new();
    let only_st: Option<u32> = option("--st").map(|s| s.parse().unwrap());
    let only_spp: Option<Vec<u32>> = option("--spp").map(|s| s.split(',').map(|x| x.parse().unwrap()).collect());
    // Raw, across views only, and the default (across views, then within
    // images).
    let modes: Vec<Denoise> = match option("--modes") {
        Some(s) => s.split(',').map(|m| Denoise::parse(m).unwrap()).collect(),
        None => vec![
            Denoise::NONE,
            Denoise::views(lightfield::slab::DEFAULT_DENOISE_RADIUS),
            Denoise::default(),
        ],
    };
    let mut runs = Vec::new();
    for (name, grids) in [
        ("cornell-box", &[(16u32, 128u32), (32, 128)][..]),
        ("cornell-box-mirror", &[(16, 128)][..]),
    ] {
        if only_scene.as_ref().is_some_and(|s| s != name) {
            continue;
        }
        let scene = Scene::load(&root.join(format!("data/{name}.obj"))).unwrap();
        let cam = camera(&root.join(format!("data/{name}.camera.json")));
        let truth = reference(root, &scene, name, &cam, ref_spp);
        if args.iter().any(|a| a == "--floor") {
            let tracer = PathTracer::new(&scene, TraceParams::default());
            let (again, _) = render(&tracer, &cam, &RenderParams { spp: ref_spp, seed: 7 }, &NoProgress);
            let row = json!({
                "scene": name, "psnr_srgb_db": psnr_srgb(&again, &truth), "ssim": again.ssim(&truth),
                "mean_ratio": mean(&again) / mean(&truth),
            });
            eprintln!("{row}");
            floors.push(row);
        }
        for &(st, uv) in grids {
            if only_st.is_some_and(|x| x != st) {
                continue;
            }
            let budgets: &[u32] = match (quick, st) {
                (true, _) => &[1, 2],
                (false, 16) => &[1, 2, 4, 8, 16],
                _ => &[1, 2, 4],
            };
            for &spp in budgets {
                if only_spp.as_ref().is_some_and(|l| !l.contains(&spp)) {
                    continue;
                }
                for &denoise in &modes {
                    // As `lf build-slabs` builds with and without a proxy.
                    let p = SlabParams {
                        st,
                        uv,
                        spp,
                        denoise,
                        own_surface: proxy != ProxyChoice::None,
                        ..SlabParams::default()
                    };
                    let t = Instant::now();
                    let (mut lf, stats) = build_light_field(&scene, &p, &NoProgress).unwrap();
                    lf.keep_proxy_of(&scene, proxy, false).unwrap();
                    let build_s = t.elapsed().as_secs_f64();
                    let mut views = serde_json::Map::new();
                    for (fname, f) in [
                        ("nearest", Filter::Nearest),
                        ("quadrilinear", Filter::Linear),
                        ("depth", Filter::DepthCorrected),
                    ] {
                        let v = render_field(
                            &lf,
                            &cam,
                            &ViewOptions {
                                filter: f,
                                pixel_samples: STILL_PIXEL_SAMPLES,
                                ..ViewOptions::default()
                            },
                        );
                        views.insert(
                            fname.into(),
                            json!({
                                "psnr_srgb_db": psnr_srgb(&v, &truth),
                                "psnr_linear_db": v.psnr(&truth),
                                "ssim": v.ssim(&truth),
                                "mean_ratio": mean(&v) / mean(&truth),
                            }),
                        );
                    }
                    let run = json!({
                        "scene": name, "st": st, "uv": uv, "spp": spp, "denoise": denoise.to_string(),
                        "proxy": proxy != ProxyChoice::None,
                        "build_s": build_s, "denoise_s": stats.denoise_seconds,
                        "denoised_fraction": stats.denoise.views_fraction(),
                        "mean_views": stats.denoise.mean_views(),
                        "image_filtered_fraction": stats.denoise.image_fraction(),
                        "views": views,
                    });
                    eprintln!("{run}");
                    runs.push(run);
                }
            }
        }
    }
    let out = json!({
        "machine": format!("{} cores", std::thread::available_parallelism().map_or(0, |n| n.get())),
        "size": SIZE, "reference_spp": ref_spp, "pixel_samples": STILL_PIXEL_SAMPLES, "runs": runs, "reference_floor": floors,
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap());
    if write_docs {
        write(root, &out);
    }
}

fn write(root: &Path, out: &serde_json::Value) {
    {
        std::fs::write(
            root.join("docs/denoise-benchmarks.json"),
            serde_json::to_string_pretty(out).unwrap() + "\n",
        )
        .unwrap();
        plot(out, &root.join("docs/denoise-quality.png"));
        docs::write_section(&root.join("docs/benchmarks.md"), "denoise", &table(out));
    }
}

fn table(out: &serde_json::Value) -> String {
    let mut md = String::from(
        "| scene | st / uv | spp | denoise | build (denoise) | nearest | quadrilinear | depth-corrected (depth from) | depth-corrected mean / reference |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in out["runs"].as_array().unwrap() {
        let depth_from = if r["proxy"].as_bool().unwrap_or(false) {
            "proxy"
        } else {
            "stored depth"
        };
        let v = |f: &str| {
            let x = &r["views"][f];
            format!(
                "{:.2} dB / {:.3}",
                x["psnr_srgb_db"].as_f64().unwrap(),
                x["ssim"].as_f64().unwrap()
            )
        };
        md += &format!(
            "| {} | {} / {} | {} | {} | {:.1} s ({:.1} s) | {} | {} | {} ({depth_from}) | {:.3} |\n",
            r["scene"].as_str().unwrap(),
            r["st"],
            r["uv"],
            r["spp"],
            r["denoise"].as_str().unwrap(),
            r["build_s"].as_f64().unwrap(),
            r["denoise_s"].as_f64().unwrap(),
            v("nearest"),
            v("quadrilinear"),
            v("depth"),
            r["views"]["depth"]["mean_ratio"].as_f64().unwrap()
        );
    }
    if let Some(floors) = out["reference_floor"].as_array().filter(|f| !f.is_empty()) {
        md += &format!(
            "\nA second {}-spp reference (another seed) against the first: ",
            out["reference_spp"]
        );
        let parts: Vec<String> = floors
            .iter()
            .map(|f| {
                format!(
                    "{} {:.2} dB / SSIM {:.3}",
                    f["scene"].as_str().unwrap(),
                    f["psnr_srgb_db"].as_f64().unwrap(),
                    f["ssim"].as_f64().unwrap()
                )
            })
            .collect();
        md += &(parts.join(", ") + ".\n");
    }
    md
}

/// Depth-corrected view PSNR (sRGB) against build time, one line per
/// scene, grid and denoise mode.
fn plot(out: &serde_json::Value, file: &Path) {
    let runs = out["runs"].as_array().unwrap();
    let mut series: Vec<docs::Series> = Vec::new();
    for r in runs {
        let label = format!(
            "{} st {} / uv {}, denoise {}",
            r["scene"].as_str().unwrap(),
            r["st"],
            r["uv"],
            r["denoise"].as_str().unwrap()
        );
        let pt = (
            r["build_s"].as_f64().unwrap(),
            r["views"]["depth"]["psnr_srgb_db"].as_f64().unwrap(),
        );
        match series.iter_mut().find(|s| s.0 == label) {
            Some(s) => s.2.push(pt),
            None => {
                let width = if label.ends_with("none") { 1 } else { 3 };
                series.push((label, width, vec![pt]))
            }
        }
    }
    let plot = docs::LogPlot {
        title: "Depth-corrected view PSNR (sRGB, 256x256) against build time, 2 cores",
        x_desc: "build time (s, log scale)",
        x_labels: 6,
        x_margin: (0.3, 1.3),
        legend: plotters::chart::SeriesLabelPosition::UpperLeft,
        reference: None,
    };
    docs::log_plot(file, &plot, &series);
}
