//! The bundled still life (textured floor, smooth glossy sphere, glass
//! sphere, mirror) at 256×256 from its front camera: `lf render` at several
//! path budgets, light fields of it (the +z slab: st 16, uv 128 at two
//! budgets and st 32, uv 256; with the exact geometry proxy that
//! `lf build-slabs` keeps by default, and samples of their own surface),
//! and a virtual light field's exact view, all imaged 4×4 rays per pixel
//! as `lf view` and `vlf view` image them, each against a
//! 4096-spp path-traced reference (cached in `target/bench-reference/`).
//! Never a test.
//!
//! `cargo run --release --example bench_materials [-- --quick] [--write-docs] [--images DIR]`
//! (or `-- --from run.json` to write the docs from a saved run)
//!
//! Prints one JSON object (with each view's share of the squared error by
//! the material its pixels see); `--images DIR` writes every view and the
//! reference there as PNG; `--write-docs` also writes
//! `docs/materials-benchmarks.json` and the generated table of
//! `docs/benchmarks.md`.

use std::path::Path;
use std::time::Instant;

use lightfield::core::{render_field, Filter, NoProgress, ViewOptions, STILL_PIXEL_SAMPLES};
use lightfield::scene::Scene;
use lightfield::slab::{build_light_field, ProxyChoice, SlabId, SlabParams};
use lightfield::trace::{render, PathTracer, RenderParams, TraceParams};
use lightfield::vlf::{solve, SolveParams};
use serde_json::json;

#[path = "support/docs.rs"]
mod docs;
#[path = "support/quality.rs"]
mod quality;
use quality::{error_by_material, mean, psnr_srgb, reference};

const SIZE: u32 = 256;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let write_docs = args.iter().any(|a| a == "--write-docs");
    let images = args
        .iter()
        .position(|a| a == "--images")
        .map(|i| std::path::PathBuf::from(&args[i + 1]));
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    if let Some(i) = args.iter().position(|a| a == "--from") {
        let out: serde_json::Value = serde_json::from_slice(&std::fs::read(&args[i + 1]).unwrap()).unwrap();
        write(root, &out);
        return;
    }
    let ref_spp = if quick { 256 } else { 4096 };
    let scene = Scene::load(&root.join("data/still-life.obj")).unwrap();
    let cam = quality::camera(&root.join("data/still-life.camera.json"), SIZE);
    let truth = reference(root, &scene, "still-life", &cam, ref_spp);
    let mut rows = Vec::new();
    let tracer = PathTracer::new(&scene, TraceParams::default());
    let budgets: &[u32] = if quick { &[16, 64] } else { &[16, 64, 256, 1024] };
    let mut render256 = None;
    for &spp in budgets {
        let t = Instant::now();
        let (film, stats) = render(&tracer, &cam, &RenderParams { spp, seed: 1 }, &NoProgress);
        let s = t.elapsed().as_secs_f64();
        let row = json!({
            "method": "lf render", "setting": format!("{spp} spp"), "seconds": s,
            "paths_per_s": stats.paths as f64 / s,
            "psnr_db": psnr_srgb(&film, &truth), "ssim": film.ssim(&truth), "mean_ratio": mean(&film) / mean(&truth),
        });
        eprintln!("{row}");
        rows.push(row);
        if spp == 256 || (quick && spp == 64) {
            render256 = Some(film);
        }
    }
    let render256 = render256.expect("a 256-spp render");
    // The +z slab alone (the one the front camera looks through), with the
    // default denoising.
    let lf_budgets: &[(u32, u32, u32)] = if quick {
        &[(8, 64, 2)]
    } else {
        &[(16, 128, 8), (16, 128, 32), (32, 256, 4)]
    };
    for &(st, uv, spp) in lf_budgets {
        let params = SlabParams {
            st,
            uv,
            spp,
            slabs: vec![SlabId::parse("+z").unwrap()],
            ..SlabParams::default()
        };
        let t = Instant::now();
        let (mut field, _) = build_light_field(&scene, &params, &NoProgress).unwrap();
        // As `lf build-slabs` does by default: the exact geometry proxy.
        field.keep_proxy_of(&scene, ProxyChoice::Exact, false).unwrap();
        let s = t.elapsed().as_secs_f64();
        for filter in [Filter::Linear, Filter::DepthCorrected] {
            let film = render_field(
                &field,
                &cam,
                &ViewOptions {
                    filter,
                    pixel_samples: STILL_PIXEL_SAMPLES,
                    ..ViewOptions::default()
                },
            );
            let row = json!({
                "method": format!("light field, {}", filter.name()), "setting": format!("+z slab, st {st}, uv {uv}, {spp} spp"),
                "seconds": s, "psnr_db": psnr_srgb(&film, &truth), "ssim": film.ssim(&truth),
                "mean_ratio": mean(&film) / mean(&truth), "psnr_vs_render256_db": psnr_srgb(&film, &render256),
                "error_share": error_by_material(&scene, &cam, &film, &truth),
            });
            save(
                images.as_deref(),
                &format!("lf-{}-st{st}-uv{uv}-{spp}spp.png", filter.name()),
                &film,
            );
            eprintln!("{row}");
            rows.push(row);
        }
    }
    let (n, m) = if quick { (48, 4) } else { (128, 5) };
    let t = Instant::now();
    let mut warnings = Vec::new();
    let vlf = solve(
        &scene,
        "still-life",
        &SolveParams {
            n,
            m,
            ..SolveParams::default()
        },
        &NoProgress,
        &mut |_| {},
    )
    .unwrap();
    let s = t.elapsed().as_secs_f64();
    warnings.extend(vlf.info.warnings.clone());
    let film = render_field(
        &vlf,
        &cam,
        &ViewOptions {
            pixel_samples: STILL_PIXEL_SAMPLES,
            ..ViewOptions::default()
        },
    );
    let row = json!({
        "method": "virtual light field, exact view", "setting": format!("n {n}, m {m}"), "seconds": s,
        "psnr_db": psnr_srgb(&film, &truth), "ssim": film.ssim(&truth), "mean_ratio": mean(&film) / mean(&truth),
        "psnr_vs_render256_db": psnr_srgb(&film, &render256),
        "error_share": error_by_material(&scene, &cam, &film, &truth),
    });
    save(images.as_deref(), &format!("vlf-n{n}-m{m}.png"), &film);
    save(images.as_deref(), "reference.png", &truth);
    eprintln!("{row}");
    rows.push(row);
    let out = json!({
        "machine": format!("{} threads", rayon::current_num_threads()),
        "size": SIZE, "reference_spp": ref_spp, "rows": rows, "vlf_warnings": warnings,
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap());
    if write_docs {
        write(root, &out);
    }
}

/// Writes `film` as `name` (8-bit sRGB PNG) into `dir`, where one is given.
fn save(dir: Option<&Path>, name: &str, film: &lightfield::core::Film) {
    let Some(dir) = dir else { return };
    std::fs::create_dir_all(dir).unwrap();
    let out = lightfield::core::fsio::Output::new(&dir.join(name), lightfield::core::fsio::IMAGE).unwrap();
    film.write(&out, 1.0).unwrap();
}

fn write(root: &Path, out: &serde_json::Value) {
    std::fs::write(
        root.join("docs/materials-benchmarks.json"),
        serde_json::to_string_pretty(out).unwrap() + "\n",
    )
    .unwrap();
    docs::write_section(&root.join("docs/benchmarks.md"), "materials", &table(out));
}

fn table(out: &serde_json::Value) -> String {
    let mut md = format!(
        "Still life, front camera, {0}×{0}, against {1} spp; {2}; views 4×4 rays per pixel.\n\n| method | setting | seconds | PSNR | SSIM | mean / reference | PSNR against the 256-spp render |\n|---|---|---|---|---|---|---|\n",
        out["size"], out["reference_spp"], out["machine"].as_str().unwrap_or("")
    );
    for r in out["rows"].as_array().unwrap() {
        let vs = r["psnr_vs_render256_db"]
            .as_f64()
            .map_or("—".to_string(), |v| format!("{v:.1} dB"));
        md += &format!(
            "| {} | {} | {:.1} | {:.1} dB | {:.3} | {:.3} | {vs} |\n",
            r["method"].as_str().unwrap(),
            r["setting"].as_str().unwrap(),
            r["seconds"].as_f64().unwrap(),
            r["psnr_db"].as_f64().unwrap(),
            r["ssim"].as_f64().unwrap(),
            r["mean_ratio"].as_f64().unwrap(),
        );
    }
    md
}
