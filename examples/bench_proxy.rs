//! The geometry proxy against per-sample depth: view quality, view speed
//! and the rate–distortion of compression, on the quick-start light field
//! (the bundled Cornell box, 6 slabs, st 16 / uv 128, 4 paths per sample,
//! denoised). The light field is built once with both the exact proxy and
//! the stored depth, so every comparison is on the same samples:
//!
//! * views at 256×256 (4×4 rays per pixel, as `lf view` images stills)
//!   from both bundled Cornell-box cameras with every
//!   filter, depth correction once from the stored depth and once from the
//!   proxy, against a 4096-spp `lf render` of the same camera (cached in
//!   `target/bench-reference/`);
//! * frame rates at 512×512 and one ray per pixel, as camera paths and
//!   the walk viewer image frames (median of 30 frames; the proxy's first frame,
//!   which derives the depth of the st images it touches, apart);
//! * `lf compress` at several codebook sizes with the proxy (no per-sample
//!   depth stored), with the 12-bit per-sample depth instead, and with
//!   neither (`--no-depth`): the ratio against the view PSNR.
//!
//! Never a test. `cargo run --release --example bench_proxy [-- --quick]
//! [--write-docs]` (or `-- --from run.json` to write the docs from a saved
//! run). Prints one JSON object; `--write-docs` also writes
//! `docs/proxy-benchmarks.json`, the plot `docs/proxy-rate-distortion.png`
//! and the generated tables of `docs/benchmarks.md`.

use std::path::Path;
use std::time::Instant;

use lightfield::core::{render_field, Camera, Filter, NoProgress, RadianceField, ViewOptions, STILL_PIXEL_SAMPLES};
use lightfield::scene::Scene;
use lightfield::slab::{build_light_field, LightField, ProxyChoice, SlabParams};
use lightfield::vq::{compress, VqParams};
use serde_json::json;

#[path = "support/docs.rs"]
mod docs;
#[path = "support/quality.rs"]
mod quality;
use quality::{mean, psnr_srgb, reference};

const SIZE: u32 = 256;
const FPS_SIZE: u32 = 512;

/// A view at `pixel_samples`² rays per pixel.
fn view_at(field: &dyn RadianceField, cam: &Camera, filter: Filter, pixel_samples: u32) -> lightfield::core::Film {
    render_field(
        field,
        cam,
        &ViewOptions {
            filter,
            pixel_samples,
            ..ViewOptions::default()
        },
    )
}

/// A still as `lf view` images it (4×4 rays per pixel).
fn view(field: &dyn RadianceField, cam: &Camera, filter: Filter) -> lightfield::core::Film {
    view_at(field, cam, filter, STILL_PIXEL_SAMPLES)
}

/// Median frame time (s) over `frames` frames at one ray per pixel (as
/// camera paths and the walk viewer image them), after one frame not
/// counted.
fn frame_time(field: &dyn RadianceField, cam: &Camera, filter: Filter, frames: usize) -> (f64, f64) {
    let t = Instant::now();
    view_at(field, cam, filter, 1);
    let first = t.elapsed().as_secs_f64();
    let mut times: Vec<f64> = (0..frames)
        .map(|_| {
            let t = Instant::now();
            view_at(field, cam, filter, 1);
            t.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    (first, times[times.len() / 2])
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let write_docs = args.iter().any(|a| a == "--write-docs");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    if let Some(i) = args.iter().position(|a| a == "--from") {
        let out: serde_json::Value = serde_json::from_slice(&std::fs::read(&args[i + 1]).unwrap()).unwrap();
        write(root, &out);
        return;
    }
    let scene = Scene::load(&root.join("data/cornell-box.obj")).unwrap();
    let params = if quick {
        SlabParams {
            st: 8,
            uv: 64,
            spp: 1,
            ..SlabParams::default()
        }
    } else {
        SlabParams::default()
    };
    let ref_spp = if quick { 256 } else { 4096 };
    let cameras: Vec<(&str, Camera, Camera)> = ["cornell-box", "cornell-box-oblique"]
        .into_iter()
        .map(|name| {
            let file = root.join(format!("data/{name}.camera.json"));
            (name, quality::camera(&file, SIZE), quality::camera(&file, FPS_SIZE))
        })
        .collect();
    let truths: Vec<_> = cameras
        .iter()
        .map(|(name, cam, _)| reference(root, &scene, name, cam, ref_spp))
        .collect();

    let t = Instant::now();
    let (mut both, _) = build_light_field(&scene, &params, &NoProgress).unwrap();
    let build_s = t.elapsed().as_secs_f64();
    both.keep_proxy_of(&scene, ProxyChoice::Exact, true).unwrap();
    // The same samples three ways: stored depth only, proxy only, neither.
    let mut stored: LightField = both.clone();
    stored.set_proxy(None);
    let mut proxied: LightField = both.clone();
    proxied.drop_stored_depth();
    drop(both);

    // Views.
    let mut views = Vec::new();
    for ((name, cam, _), truth) in cameras.iter().zip(&truths) {
        let mut row = serde_json::Map::new();
        for (label, field, filter) in [
            ("nearest", &stored, Filter::Nearest),
            ("quadrilinear", &stored, Filter::Linear),
            ("depth, stored depth", &stored, Filter::DepthCorrected),
            ("depth, proxy", &proxied, Filter::DepthCorrected),
        ] {
            let v = view(field, cam, filter);
            row.insert(
                label.into(),
                json!({
                    "psnr_srgb_db": psnr_srgb(&v, truth),
                    "ssim": v.ssim(truth),
                    "mean_ratio": mean(&v) / mean(truth),
                }),
            );
        }
        // Where both are exact, the two depth-corrected views agree.
        let a = view(&stored, cam, Filter::DepthCorrected);
        let b = view(&proxied, cam, Filter::DepthCorrected);
        row.insert("proxy_vs_stored_psnr_db".into(), json!(psnr_srgb(&a, &b)));
        let run = json!({ "camera": name, "filters": row });
        eprintln!("{run}");
        views.push(run);
    }

    // Frame rates.
    let frames = if quick { 5 } else { 30 };
    let mut speed = Vec::new();
    for (name, _, cam) in &cameras {
        // A fresh proxy cache, so that the first frame pays for it.
        let mut fresh = proxied.clone();
        fresh.set_proxy(proxied.proxy.clone());
        let mut row = serde_json::Map::new();
        for (label, field, filter) in [
            ("nearest", &stored, Filter::Nearest),
            ("quadrilinear", &stored, Filter::Linear),
            ("depth, stored depth", &stored, Filter::DepthCorrected),
            ("depth, proxy", &fresh, Filter::DepthCorrected),
        ] {
            let (first, median) = frame_time(field, cam, filter, frames);
            row.insert(
                label.into(),
                json!({ "first_frame_s": first, "median_frame_s": median, "fps": 1.0 / median }),
            );
        }
        let computed: usize = fresh.slabs.iter().map(|s| s.proxied.as_ref().unwrap().computed()).sum();
        let run = json!({ "camera": name, "filters": row, "proxy_images_derived": computed,
            "st_images": fresh.slabs.len() * (params.st as usize).pow(2) });
        eprintln!("{run}");
        speed.push(run);
    }

    // Rate–distortion.
    let books: &[usize] = if quick { &[64, 256] } else { &[256, 1024, 4096] };
    let mut rd = Vec::new();
    for &k in books {
        for (mode, field, keep) in [
            ("proxy", &proxied, true),
            ("stored depth", &stored, true),
            ("no depth", &stored, false),
        ] {
            let vq = VqParams {
                codebook: k,
                keep_depth: keep,
                ..VqParams::default()
            };
            let t = Instant::now();
            let out = compress(field, &vq, "cornell-box", &NoProgress).unwrap();
            let secs = t.elapsed().as_secs_f64();
            let filter = if keep { Filter::DepthCorrected } else { Filter::Linear };
            let psnr: Vec<f64> = cameras
                .iter()
                .zip(&truths)
                .map(|((_, cam, _), truth)| psnr_srgb(&view(&out.field, cam, filter), truth))
                .collect();
            let run = json!({
                "codebook": k, "mode": mode, "compress_s": secs,
                "file_bytes": out.stats.file_bytes, "ratio": out.stats.ratio_rgb24,
                "depth_bytes": out.stats.depth_bytes, "proxy_bytes": out.stats.proxy_bytes,
                "sample_psnr_db": out.stats.quality.psnr_db,
                "view_psnr_srgb_db": psnr,
            });
            eprintln!("{run}");
            rd.push(run);
        }
    }
    // Tile shapes at the default codebook size, with the proxy.
    let shapes: &[&str] = if quick {
        &["1x2x2x2", "2x2x2x2"]
    } else {
        &["2x2x2x2", "1x2x2x2", "2x1x2x2", "2x2x2x1", "2x2x1x1", "1x1x2x2"]
    };
    let mut tiles = Vec::new();
    for &shape in shapes {
        let vq = VqParams {
            tile: lightfield::vq::TileShape::parse(shape).unwrap(),
            codebook: if quick { 64 } else { VqParams::default().codebook },
            ..VqParams::default()
        };
        let t = Instant::now();
        let out = compress(&proxied, &vq, "cornell-box", &NoProgress).unwrap();
        let secs = t.elapsed().as_secs_f64();
        let psnr: Vec<f64> = cameras
            .iter()
            .zip(&truths)
            .map(|((_, cam, _), truth)| psnr_srgb(&view(&out.field, cam, Filter::DepthCorrected), truth))
            .collect();
        let run = json!({
            "tile": shape, "codebook": vq.codebook, "compress_s": secs, "file_bytes": out.stats.file_bytes,
            "ratio": out.stats.ratio_rgb24, "sample_psnr_db": out.stats.quality.psnr_db, "view_psnr_srgb_db": psnr,
        });
        eprintln!("{run}");
        tiles.push(run);
    }
    let uncompressed: Vec<f64> = cameras
        .iter()
        .zip(&truths)
        .map(|((_, cam, _), truth)| psnr_srgb(&view(&proxied, cam, Filter::DepthCorrected), truth))
        .collect();
    let out = json!({
        "machine": format!("{} cores", std::thread::available_parallelism().map_or(0, |n| n.get())),
        "light_field": { "st": params.st, "uv": params.uv, "spp": params.spp, "denoise": params.denoise.to_string(),
            "build_s": build_s, "proxy_triangles": proxied.proxy.as_ref().map(|p| p.scene().triangles().len()) },
        "size": SIZE, "fps_size": FPS_SIZE, "reference_spp": ref_spp, "pixel_samples": STILL_PIXEL_SAMPLES,
        "views": views, "speed": speed, "rate_distortion": rd, "tiles": tiles,
        "default_tile": VqParams::default().tile.name(),
        "uncompressed_proxy_view_psnr_srgb_db": uncompressed,
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap());
    if write_docs {
        write(root, &out);
    }
}

fn write(root: &Path, out: &serde_json::Value) {
    std::fs::write(
        root.join("docs/proxy-benchmarks.json"),
        serde_json::to_string_pretty(out).unwrap() + "\n",
    )
    .unwrap();
    plot(out, &root.join("docs/proxy-rate-distortion.png"));
    docs::write_section(&root.join("docs/benchmarks.md"), "proxy-views", &views_table(out));
    docs::write_section(&root.join("docs/benchmarks.md"), "proxy-rd", &rd_table(out));
    docs::write_section(&root.join("docs/benchmarks.md"), "proxy-tiles", &tiles_table(out));
}

fn tiles_table(out: &serde_json::Value) -> String {
    let unc: Vec<f64> = out["uncompressed_proxy_view_psnr_srgb_db"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let mut md = String::from(
        "| tile | K | file | ratio | sample PSNR | view PSNR (loss), front | view PSNR (loss), oblique | compress time |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in out["tiles"].as_array().unwrap() {
        let v: Vec<f64> = r["view_psnr_srgb_db"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        md += &format!(
            "| {} | {} | {:.0} KiB | {:.0}:1 | {:.2} dB | {:.2} dB ({:+.2}) | {:.2} dB ({:+.2}) | {:.1} s |\n",
            r["tile"].as_str().unwrap(),
            r["codebook"],
            r["file_bytes"].as_f64().unwrap() / 1024.0,
            r["ratio"].as_f64().unwrap(),
            r["sample_psnr_db"].as_f64().unwrap(),
            v[0],
            v[0] - unc[0],
            v[1],
            v[1] - unc[1],
            r["compress_s"].as_f64().unwrap()
        );
    }
    md
}

fn views_table(out: &serde_json::Value) -> String {
    let filters = ["nearest", "quadrilinear", "depth, stored depth", "depth, proxy"];
    let mut md = format!(
        "View PSNR (8-bit sRGB) / SSIM at {0}×{0} ({4}×{4} rays per pixel, as `lf view` images a still) against a {1}-spp `lf render`; frame rates at {2}×{2} and one ray per pixel (as camera paths and the walk viewer image frames), median of the frames after the first (the proxy's first frame, which derives the depth of the st images it touches, in brackets).\n\n| camera | {3} | proxy and stored-depth views agree to |\n|---|---|---|---|---|---|\n",
        out["size"], out["reference_spp"], out["fps_size"], filters.join(" | "), out["pixel_samples"].as_u64().unwrap_or(1)
    );
    for (v, s) in out["views"]
        .as_array()
        .unwrap()
        .iter()
        .zip(out["speed"].as_array().unwrap())
    {
        md += &format!("| {} |", v["camera"].as_str().unwrap());
        for f in filters {
            let x = &v["filters"][f];
            let y = &s["filters"][f];
            let first = if f == "depth, proxy" {
                format!(" ({:.0} ms first)", 1e3 * y["first_frame_s"].as_f64().unwrap())
            } else {
                String::new()
            };
            md += &format!(
                " {:.2} dB / {:.3}, {:.1} fps{first} |",
                x["psnr_srgb_db"].as_f64().unwrap(),
                x["ssim"].as_f64().unwrap(),
                y["fps"].as_f64().unwrap()
            );
        }
        md += &format!(
            " {:.1} dB |\n",
            v["filters"]["proxy_vs_stored_psnr_db"].as_f64().unwrap()
        );
    }
    md
}

fn rd_table(out: &serde_json::Value) -> String {
    let cams: Vec<String> = out["views"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["camera"].as_str().unwrap().to_string())
        .collect();
    let unc: Vec<String> = out["uncompressed_proxy_view_psnr_srgb_db"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| format!("{:.2} dB", x.as_f64().unwrap()))
        .collect();
    let mut md = format!(
        "Uncompressed, depth-corrected with the proxy: {}.\n\n| codebook | depth from | file | ratio | depth + surfaces | proxy | sample PSNR | {} | compress time |\n|---|---|---|---|---|---|---|{}---|\n",
        cams.iter().zip(&unc).map(|(c, u)| format!("{c} {u}")).collect::<Vec<_>>().join(", "),
        cams.iter().map(|c| format!("view PSNR, {c}")).collect::<Vec<_>>().join(" | "),
        "---|".repeat(cams.len())
    );
    for r in out["rate_distortion"].as_array().unwrap() {
        let mode = r["mode"].as_str().unwrap();
        let views: Vec<String> = r["view_psnr_srgb_db"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| format!("{:.2} dB", x.as_f64().unwrap()))
            .collect();
        md += &format!(
            "| {} | {} | {:.0} KiB | {:.0}:1 | {:.0} KiB | {:.1} KiB | {:.2} dB | {} | {:.1} s |\n",
            r["codebook"],
            if mode == "no depth" {
                "none (quadrilinear views)"
            } else {
                mode
            },
            r["file_bytes"].as_f64().unwrap() / 1024.0,
            r["ratio"].as_f64().unwrap(),
            r["depth_bytes"].as_f64().unwrap() / 1024.0,
            r["proxy_bytes"].as_f64().unwrap() / 1024.0,
            r["sample_psnr_db"].as_f64().unwrap(),
            views.join(" | "),
            r["compress_s"].as_f64().unwrap()
        );
    }
    md
}

/// Front-camera view PSNR against the compression ratio, one line per way
/// of keeping depth.
fn plot(out: &serde_json::Value, file: &Path) {
    let mut series: Vec<docs::Series> = Vec::new();
    for r in out["rate_distortion"].as_array().unwrap() {
        let label = match r["mode"].as_str().unwrap() {
            "proxy" => "depth-corrected, geometry proxy".to_string(),
            "stored depth" => "depth-corrected, 12-bit per-sample depth".to_string(),
            _ => "quadrilinear, no depth".to_string(),
        };
        let pt = (
            r["ratio"].as_f64().unwrap(),
            r["view_psnr_srgb_db"][0].as_f64().unwrap(),
        );
        match series.iter_mut().find(|s| s.0 == label) {
            Some(s) => s.2.push(pt),
            None => series.push((label, 3, vec![pt])),
        }
    }
    let plot = docs::LogPlot {
        title: "Front view PSNR (sRGB, 256x256) against compression ratio, Cornell box st 16 / uv 128",
        x_desc: "compression ratio against raw 24-bit RGB (log scale)",
        x_labels: 8,
        x_margin: (0.7, 1.4),
        legend: plotters::chart::SeriesLabelPosition::LowerLeft,
        reference: Some((
            "uncompressed, geometry proxy",
            out["uncompressed_proxy_view_psnr_srgb_db"][0].as_f64().unwrap(),
        )),
    };
    docs::log_plot(file, &plot, &series);
}
