//! Walk viewer benchmark: frames per second of the viewer's renderer
//! (`lf_walk::render_frame`, the pixels a window shows) for every filter at
//! 512×512 and 1280×720, at full resolution and at the reduction the
//! viewer's governor picks while the camera moves (1/40 s budget), on the
//! bundled Cornell box light field and the sphereman virtual light field.
//! Prints one JSON object.
//!
//! `cargo run --release --example bench_walk -- LIGHT_FIELD VLF [FRAMES]`,
//! with LIGHT_FIELD from `lf build-slabs data/cornell-box.obj` and VLF from
//! `vlf solve data/sphereman.obj` (their defaults). Each measurement replays
//! FRAMES frames (default 60) of a camera path through the scene: the
//! bundled Cornell path for the light field, an orbit inside the room for the
//! virtual light field.

use std::path::{Path, PathBuf};

use lightfield::core::{CameraPath, CameraPathSpec, Filter, KeyframeSpec, RadianceField};
use lightfield::vlf::VirtualLightField;
use lightfield::vq::AnyLightField;
use lightfield::walk::{median, render_frame, Frame, Governor, WalkOptions};
use serde_json::{json, Value};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(name)
}

/// Median seconds per frame over `frames` frames of `path` at `reduction`.
fn time(field: &dyn RadianceField, path: &CameraPath, filter: Filter, reduction: u32, frames: usize) -> f64 {
    let first = path.keyframes[0].camera;
    let opts = WalkOptions::new(first, filter);
    let view = opts.view_options(filter);
    let mut frame = Frame::default();
    let mut times = Vec::with_capacity(frames);
    let count = path.frame_count();
    // One frame to warm the caches and the thread pool.
    render_frame(field, &first, &view, 1.0, reduction, &mut frame);
    for i in 0..frames {
        let c = path.camera_at(path.frame_time(i % count)).unwrap();
        render_frame(field, &c, &view, 1.0, reduction, &mut frame);
        times.push(frame.seconds);
    }
    median(&times)
}

fn measure(name: &str, field: &dyn RadianceField, path: &CameraPath, frames: usize) -> Vec<Value> {
    let mut rows = Vec::new();
    for filter in Filter::ALL {
        if !field.supports(filter) {
            continue;
        }
        for (w, h) in [(512u32, 512u32), (1280, 720)] {
            let sized = path.clone().with_size(w, h).unwrap();
            let full = time(field, &sized, filter, 1, frames);
            let mut governor = Governor::new(1.0 / 40.0);
            governor.record(filter, false, w as u64 * h as u64, full);
            let s = governor.reduction(filter, false, w, h);
            let moving = if s == 1 {
                full
            } else {
                time(field, &sized, filter, s, frames)
            };
            let row = json!({
                "field": name, "filter": filter.name(), "width": w, "height": h,
                "full_ms": 1e3 * full, "full_fps": 1.0 / full,
                "moving_reduction": s, "moving_ms": 1e3 * moving, "moving_fps": 1.0 / moving,
            });
            eprintln!("{row}");
            rows.push(row);
        }
    }
    rows
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(lf_path), Some(vlf_path)) = (args.first(), args.get(1)) else {
        eprintln!("usage: bench_walk LIGHT_FIELD VLF [FRAMES]");
        std::process::exit(2);
    };
    let frames: usize = args.get(2).map_or(60, |s| s.parse().expect("FRAMES is a number"));
    let lf = AnyLightField::open(Path::new(lf_path)).expect("the light field loads");
    let cornell = CameraPath::from_file(&data("cornell-box.path.json")).unwrap();
    let mut rows = measure("cornell light field", &lf, &cornell, frames);
    drop(lf);
    let vlf = VirtualLightField::load(Path::new(vlf_path)).expect("the virtual light field loads");
    // Exact-visibility frames read the surface cache; build it before timing.
    vlf.prepare_exact();
    // Half a turn around the room's centre at head height, looking outwards.
    let keyframes = (0..=4)
        .map(|k| {
            let a = std::f32::consts::PI * k as f32 / 4.0;
            KeyframeSpec {
                time: Some(k as f32),
                eye: Some([0.3 * a.cos(), 1.5, 0.3 * a.sin()]),
                target: Some([2.0 * a.cos(), 1.1, 2.0 * a.sin()]),
                vfov_deg: Some(60.0),
                ..Default::default()
            }
        })
        .collect();
    let orbit = CameraPathSpec {
        fps: Some(15.0),
        width: Some(512),
        height: Some(512),
        keyframes,
    }
    .resolve()
    .unwrap();
    rows.extend(measure("sphereman virtual light field", &vlf, &orbit, frames));
    let out = json!({
        "machine": format!("{} threads", rayon::current_num_threads()),
        "frames_per_measurement": frames,
        "rows": rows,
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap());
}
