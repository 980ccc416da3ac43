//! Light-field view quality against build time, raw and denoised: for the
//! bundled Cornell box and mirror box, light fields are built at several
//! path budgets (6 slabs, st 16 / uv 128, and st 32 / uv 128 for the
//! Cornell box) with `--denoise none` and the default `views:2`, and viewed
//! from each scene's camera at 256×256 with every filter; each view is
//! compared with a 4096-spp `lf render` of the same camera (cached in
//! `target/bench-reference/`). Never a test.
//!
//! `cargo run --release --example bench_denoise [-- --quick] [--write-docs]`
//! (or `-- --from run.json` to write the docs from a saved run)
//!
//! Prints one JSON object. `--write-docs` also writes
//! `docs/denoise-benchmarks.json`, the plot `docs/denoise-quality.png`
//! (depth-corrected view PSNR against build time; the axis labels need the
//! DejaVu Sans font of Debian's `fonts-dejavu-core`) and the generated
//! table of `docs/benchmarks.md`.

use std::path::Path;
use std::time::Instant;

use lightfield::core::{render_field, Camera, Filter, NoProgress, ViewOptions};
use lightfield::scene::Scene;
use lightfield::slab::{build_light_field, Denoise, SlabParams};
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
    let mut runs = Vec::new();
    for (name, grids) in [
        ("cornell-box", &[(16u32, 128u32), (32, 128)][..]),
        ("cornell-box-mirror", &[(16, 128)][..]),
    ] {
        let scene = Scene::load(&root.join(format!("data/{name}.obj"))).unwrap();
        let cam = camera(&root.join(format!("data/{name}.camera.json")));
        let truth = reference(root, &scene, name, &cam, ref_spp);
        for &(st, uv) in grids {
            let budgets: &[u32] = match (quick, st) {
                (true, _) => &[1, 2],
                (false, 16) => &[1, 2, 4, 8, 16],
                _ => &[1, 2, 4],
            };
            for &spp in budgets {
                for denoise in [Denoise::None, Denoise::default()] {
                    let p = SlabParams {
                        st,
                        uv,
                        spp,
                        denoise,
                        ..SlabParams::default()
                    };
                    let t = Instant::now();
                    let (lf, stats) = build_light_field(&scene, &p, &NoProgress).unwrap();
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
                        "build_s": build_s, "denoise_s": stats.denoise_seconds,
                        "denoised_fraction": stats.denoise.filtered as f64 / (stats.denoise.filtered + stats.denoise.kept).max(1) as f64,
                        "mean_views": stats.denoise.mean_views(),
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
        "size": SIZE, "reference_spp": ref_spp, "runs": runs,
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
        "| scene | st / uv | spp | denoise | build (denoise) | nearest | quadrilinear | depth-corrected | depth-corrected mean / reference |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in out["runs"].as_array().unwrap() {
        let v = |f: &str| {
            let x = &r["views"][f];
            format!(
                "{:.2} dB / {:.3}",
                x["psnr_srgb_db"].as_f64().unwrap(),
                x["ssim"].as_f64().unwrap()
            )
        };
        md += &format!(
            "| {} | {} / {} | {} | {} | {:.1} s ({:.1} s) | {} | {} | {} | {:.3} |\n",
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
    md
}

/// Depth-corrected view PSNR (sRGB) against build time, one line per
/// scene, grid and denoise mode.
fn plot(out: &serde_json::Value, file: &Path) {
    use plotters::prelude::*;
    if !docs::plot_font() {
        return;
    }
    let runs = out["runs"].as_array().unwrap();
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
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
            Some(s) => s.1.push(pt),
            None => series.push((label, vec![pt])),
        }
    }
    let (w, h) = (960u32, 600u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).unwrap();
        let pts = series.iter().flat_map(|s| s.1.iter());
        let (xmin, xmax, ymin, ymax) = pts.fold((f64::INFINITY, 1.0f64, f64::INFINITY, 0.0f64), |(a, b, c, d), p| {
            (a.min(p.0), b.max(p.0), c.min(p.1), d.max(p.1))
        });
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Depth-corrected view PSNR (sRGB, 256x256) against build time, 2 cores",
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(
                (xmin * 0.3..xmax * 1.3).log_scale(),
                (ymin - 0.5).floor()..(ymax + 0.5).ceil(),
            )
            .unwrap();
        chart
            .configure_mesh()
            .x_desc("build time (s, log scale)")
            .x_labels(6)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_desc("PSNR (dB)")
            .label_style(("sans-serif", 14))
            .draw()
            .unwrap();
        for (n, (label, p)) in series.iter().enumerate() {
            let colour = Palette99::pick(n).to_rgba();
            let style = if label.ends_with("none") {
                colour.stroke_width(1)
            } else {
                colour.stroke_width(3)
            };
            chart
                .draw_series(LineSeries::new(p.iter().copied(), style))
                .unwrap()
                .label(label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            chart
                .draw_series(p.iter().map(|&q| Circle::new(q, 3, colour.filled())))
                .unwrap();
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .unwrap();
        root.present().unwrap();
    }
    image::RgbImage::from_raw(w, h, buf).unwrap().save(file).unwrap();
}
