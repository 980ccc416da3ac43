//! Virtual-light-field benchmark harness: prints one JSON object with the
//! sphereman solve at n = 160, m = 6 (scan conversion, elements, cycles,
//! peak memory), 512×512 view times on it and on a version with about ten
//! times the triangles, and the image error of Cornell-box views against
//! the path tracer for n ∈ {80, 160}, m ∈ {5, 6, 7}.
//! `cargo run --release --example bench_vlf [-- --quick]`.

#[path = "sphereman.rs"]
#[allow(dead_code)]
mod sphereman;

use std::path::Path;
use std::time::Instant;

use lightfield::core::{render_field, Camera, CameraSpec, Film, Filter, NoProgress, ViewOptions};
use lightfield::scene::Scene;
use lightfield::trace::{render, PathTracer, RenderParams, TraceParams};
use lightfield::vlf::{solve, SolveParams, VirtualLightField};
use serde_json::json;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn camera(file: &Path, size: u32) -> Camera {
    let spec = CameraSpec::from_file(file).unwrap().overridden_by(&CameraSpec {
        width: Some(size),
        height: Some(size),
        ..Default::default()
    });
    Camera::new(&spec.resolve().unwrap())
}

/// Peak resident memory of this process so far, bytes.
fn peak_rss() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
        .map_or(0, |k| k * 1024)
}

fn view_ms(vlf: &VirtualLightField, cam: &Camera, filter: Filter) -> f64 {
    let opts = ViewOptions {
        filter,
        ..Default::default()
    };
    render_field(vlf, cam, &opts);
    median(
        (0..7)
            .map(|_| {
                let t = Instant::now();
                render_field(vlf, cam, &opts);
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    )
}

fn rel_error(a: &Film, b: &Film) -> f64 {
    let num: f64 = a
        .rgb
        .iter()
        .zip(&b.rgb)
        .map(|(x, y)| (*x - *y).abs().element_sum() as f64)
        .sum();
    let den: f64 = b.rgb.iter().map(|y| y.abs().element_sum() as f64).sum();
    num / den
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let data = root.join("data");
    let (n, m) = if quick { (64, 4) } else { (160, 6) };
    let mut out = serde_json::Map::new();
    out.insert(
        "machine".into(),
        json!(format!("{} threads", rayon::current_num_threads())),
    );

    // Sphereman.
    let scene = Scene::load(&data.join("sphereman.obj")).unwrap();
    let params = SolveParams {
        n,
        m,
        ..SolveParams::default()
    };
    let t = Instant::now();
    let vlf = solve(&scene, "sphereman.obj", &params, &NoProgress, &mut |_| {}).unwrap();
    let wall = t.elapsed().as_secs_f64();
    let peak = peak_rss();
    let i = &vlf.info;
    let cycles = i.convergence.len() - 1;
    let cam = camera(&data.join("sphereman.camera.json"), 512);
    let (near, quad) = (
        view_ms(&vlf, &cam, Filter::Nearest),
        view_ms(&vlf, &cam, Filter::Linear),
    );
    out.insert(
        "sphereman".into(),
        json!({
            "n": n, "m": m, "triangles": scene.triangles().len(), "rays": i.rays,
            "t_intersections": i.t_intersections, "elements": i.elements,
            "scan_s": i.scan_seconds, "elements_s": i.element_seconds,
            "propagate_s": i.propagate_seconds, "cycles": cycles,
            "per_cycle_s": i.propagate_seconds / cycles.max(1) as f64,
            "final_unshot": i.convergence.last().map(|c| c.unshot),
            "solve_s": wall, "peak_rss_bytes": peak, "field_bytes": vlf.memory_bytes(),
            "view_512_nearest_ms": near, "view_512_quadrilinear_ms": quad,
        }),
    );
    eprintln!("{}", serde_json::to_string(&out["sphereman"]).unwrap());
    drop(vlf);

    // Ten times the triangles, same n, m: the view time stays.
    let dir = tempfile::tempdir().unwrap();
    let (obj, mtl) = sphereman::sphereman(3, "fine.mtl");
    std::fs::write(dir.path().join("fine.obj"), obj).unwrap();
    std::fs::write(dir.path().join("fine.mtl"), mtl).unwrap();
    let fine = Scene::load(&dir.path().join("fine.obj")).unwrap();
    let vlf = solve(&fine, "fine.obj", &params, &NoProgress, &mut |_| {}).unwrap();
    out.insert(
        "sphereman_fine".into(),
        json!({
            "triangles": fine.triangles().len(), "t_intersections": vlf.info.t_intersections,
            "solve_s": vlf.info.total_seconds,
            "view_512_nearest_ms": view_ms(&vlf, &cam, Filter::Nearest),
            "view_512_quadrilinear_ms": view_ms(&vlf, &cam, Filter::Linear),
        }),
    );
    eprintln!("{}", serde_json::to_string(&out["sphereman_fine"]).unwrap());
    drop(vlf);

    // Cornell box against the path tracer.
    let scene = Scene::load(&data.join("cornell-box.obj")).unwrap();
    let size = if quick { 96 } else { 256 };
    let cam = camera(&data.join("cornell-box.camera.json"), size);
    let tracer = PathTracer::new(&scene, TraceParams::default());
    let spp = if quick { 64 } else { 1024 };
    let (truth, _) = render(&tracer, &cam, &RenderParams { spp, seed: 1 }, &NoProgress);
    let settings: Vec<(u32, u32)> = if quick {
        vec![(40, 4), (64, 5)]
    } else {
        vec![(80, 5), (80, 6), (80, 7), (160, 5), (160, 6), (160, 7)]
    };
    let mut table = Vec::new();
    for (n, m) in settings {
        let vlf = solve(
            &scene,
            "cornell-box.obj",
            &SolveParams {
                n,
                m,
                ..SolveParams::default()
            },
            &NoProgress,
            &mut |_| {},
        )
        .unwrap();
        for filter in [Filter::Nearest, Filter::Linear] {
            let film = render_field(
                &vlf,
                &cam,
                &ViewOptions {
                    filter,
                    ..Default::default()
                },
            );
            let row = json!({
                "n": n, "m": m, "filter": filter.name(), "psnr_db": film.psnr(&truth),
                "relative_error": rel_error(&film, &truth), "solve_s": vlf.info.total_seconds,
                "t_intersections": vlf.info.t_intersections,
            });
            eprintln!("{row}");
            table.push(row);
        }
    }
    out.insert(
        "cornell".into(),
        json!({"size": size, "reference_spp": spp, "rows": table}),
    );
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::Value::Object(out)).unwrap()
    );
}
