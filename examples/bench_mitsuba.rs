//! Side-by-side benchmark of our path tracer against Mitsuba 3's `path`
//! integrator, in the same run on the same machine (never a test).
//!
//! `cargo run --release --example bench_mitsuba [-- --spp 256] [--ref-spp 4096] [--size 256] [--reps 2] [--quick] [--write-docs]`
//!
//! It makes a virtual environment of its own (`target/mitsuba-venv`, `pip
//! install mitsuba numpy`) where none exists, and uses Mitsuba's LLVM
//! backend (`llvm_ad_rgb`) where a libLLVM ≥ 16 is installed (Debian:
//! `apt-get install libllvm19`), else the scalar one (`scalar_rgb`): the
//! report records which ran. Each bundled scene is rendered by both at the
//! same size, samples per pixel and path length (box pixel filter,
//! independent sampler, one-sided area emitters, two-sided diffuse and
//! mirror surfaces, faceted normals), interleaved (ours, theirs, ours,
//! theirs) because this machine's speed drifts; times are medians of the
//! repetitions, Mitsuba's after a warm-up render that pays its JIT. The
//! reference is the mean of both renderers at half the reference samples
//! each, so that neither is favoured; their PSNR against each other is
//! reported as a bias check.
//!
//! Prints one JSON object; `--write-docs` also writes
//! `docs/mitsuba-benchmarks.json` and the generated table of
//! `docs/benchmarks.md`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use lightfield::core::{Camera, CameraSpec, Film, NoProgress, Rgb};
use lightfield::scene::Scene;
use lightfield::trace::{render, PathTracer, RenderParams, TraceParams};
use serde_json::json;

#[path = "support/docs.rs"]
mod docs;

struct Case {
    name: &'static str,
    obj: &'static str,
    mtl: &'static str,
    camera: &'static str,
}

const CASES: &[Case] = &[
    Case {
        name: "cornell",
        obj: "cornell-box.obj",
        mtl: "cornell-box.mtl",
        camera: "cornell-box.camera.json",
    },
    Case {
        name: "sphereman",
        obj: "sphereman.obj",
        mtl: "sphereman.mtl",
        camera: "sphereman.camera.json",
    },
    Case {
        name: "mirror",
        obj: "cornell-box-mirror.obj",
        mtl: "cornell-box-mirror.mtl",
        camera: "cornell-box-mirror.camera.json",
    },
];

struct Args {
    spp: u32,
    ref_spp: u32,
    size: u32,
    reps: usize,
    write_docs: bool,
    /// Most bounces (Mitsuba's `max_depth` is one more: it counts vertices).
    max_depth: u32,
    /// Our first Russian-roulette bounce (default: the tracer's).
    rr_depth: Option<u32>,
    /// Only these scenes (comma-separated names).
    only: Option<String>,
}

fn args() -> Args {
    let v: Vec<String> = std::env::args().skip(1).collect();
    let num = |flag: &str, default: u32| {
        v.iter()
            .position(|a| a == flag)
            .and_then(|i| v.get(i + 1))
            .map(|s| s.parse().unwrap_or_else(|_| panic!("{flag} takes a number")))
            .unwrap_or(default)
    };
    let quick = v.iter().any(|a| a == "--quick");
    Args {
        spp: num("--spp", if quick { 32 } else { 256 }),
        ref_spp: num("--ref-spp", if quick { 256 } else { 4096 }),
        size: num("--size", if quick { 128 } else { 256 }),
        reps: num("--reps", 2) as usize,
        write_docs: v.iter().any(|a| a == "--write-docs"),
        max_depth: num("--max-depth", 16),
        rr_depth: v
            .iter()
            .position(|a| a == "--rr-depth")
            .map(|i| v[i + 1].parse().unwrap()),
        only: v.iter().position(|a| a == "--only").map(|i| v[i + 1].clone()),
    }
}

/// A libLLVM ≥ 16 for Dr.Jit, if one is installed.
fn find_llvm() -> Option<PathBuf> {
    let dirs = [
        "/usr/lib/x86_64-linux-gnu",
        "/usr/lib/aarch64-linux-gnu",
        "/usr/lib64",
        "/usr/lib",
    ];
    for major in (16..=22).rev() {
        for d in dirs {
            for name in [format!("libLLVM.so.{major}.1"), format!("libLLVM-{major}.so")] {
                let p = Path::new(d).join(&name);
                if p.exists() {
                    return Some(p);
                }
            }
        }
    }
    None
}

/// The venv's Python with mitsuba and numpy, made on first use.
fn mitsuba_python(root: &Path) -> PathBuf {
    let venv = root.join("target/mitsuba-venv");
    let py = venv.join("bin/python");
    let ok = |py: &Path| {
        Command::new(py)
            .args(["-c", "import mitsuba, numpy"])
            .status()
            .is_ok_and(|s| s.success())
    };
    if !ok(&py) {
        eprintln!("installing Mitsuba 3 and numpy into {}", venv.display());
        let s = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .expect("python3 runs");
        assert!(s.success(), "python3 -m venv failed");
        let s = Command::new(venv.join("bin/pip"))
            .args(["install", "-q", "mitsuba", "numpy"])
            .status()
            .expect("pip runs");
        assert!(s.success(), "pip install mitsuba numpy failed");
        assert!(ok(&py), "mitsuba does not import after installing");
    }
    py
}

/// One MTL material: name, Kd, Ks, Ke, two-sided.
type Mtl = (String, [f32; 3], [f32; 3], [f32; 3], bool);

/// The MTL's materials.
fn materials(text: &str) -> Vec<Mtl> {
    let mut out: Vec<Mtl> = Vec::new();
    for line in text.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        let rgb = |t: &[&str]| -> [f32; 3] {
            let v: Vec<f32> = t[1..].iter().map(|x| x.parse().unwrap()).collect();
            if v.len() == 1 {
                [v[0]; 3]
            } else {
                [v[0], v[1], v[2]]
            }
        };
        match t.first() {
            Some(&"newmtl") => out.push((t[1].to_string(), [0.0; 3], [0.0; 3], [0.0; 3], false)),
            Some(&"Kd") => out.last_mut().unwrap().1 = rgb(&t),
            Some(&"Ks") => out.last_mut().unwrap().2 = rgb(&t),
            Some(&"Ke") => out.last_mut().unwrap().3 = rgb(&t),
            Some(&"two_sided") => out.last_mut().unwrap().4 = t.get(1) == Some(&"1"),
            _ => {}
        }
    }
    out
}

fn rgb_xml(v: [f32; 3]) -> String {
    format!("{:.6}, {:.6}, {:.6}", v[0], v[1], v[2])
}

/// The BSDF of ours, in Mitsuba's terms: Kd/π + Ks·δ(mirror), both sides.
fn bsdf_xml(kd: [f32; 3], ks: [f32; 3]) -> String {
    let (pd, ps) = (
        kd.iter().cloned().fold(0.0f32, f32::max),
        ks.iter().cloned().fold(0.0f32, f32::max),
    );
    let diffuse = |k: [f32; 3]| {
        format!(
            r#"<bsdf type="diffuse"><rgb name="reflectance" value="{}"/></bsdf>"#,
            rgb_xml(k)
        )
    };
    let mirror = |k: [f32; 3]| {
        format!(
            r#"<bsdf type="conductor"><string name="material" value="none"/><rgb name="specular_reflectance" value="{}"/></bsdf>"#,
            rgb_xml(k)
        )
    };
    let inner = if ps <= 0.0 {
        diffuse(kd)
    } else if pd <= 0.0 {
        mirror(ks)
    } else {
        // Our sampler picks the mirror with probability ps/(pd+ps): a
        // blend with that weight and rescaled parts is the same BSDF.
        let w = ps / (pd + ps);
        format!(
            r#"<bsdf type="blendbsdf"><float name="weight" value="{w}"/>{}{}</bsdf>"#,
            diffuse(kd.map(|x| x / (1.0 - w))),
            mirror(ks.map(|x| x / w))
        )
    };
    format!(r#"<bsdf type="twosided">{inner}</bsdf>"#)
}

/// Writes the scene as Mitsuba XML: one OBJ per material (every `v` line
/// copied verbatim, so positions are the same float32 values).
fn mitsuba_scene(dir: &Path, data: &Path, case: &Case, size: u32, max_depth: u32) -> PathBuf {
    let obj = std::fs::read_to_string(data.join(case.obj)).unwrap();
    let mats = materials(&std::fs::read_to_string(data.join(case.mtl)).unwrap());
    let verts: Vec<&str> = obj.lines().filter(|l| l.starts_with("v ")).collect();
    let mut faces: Vec<(String, Vec<&str>)> = Vec::new();
    let mut current = String::new();
    for l in obj.lines() {
        if let Some(m) = l.strip_prefix("usemtl ") {
            current = m.trim().to_string();
        } else if l.starts_with("f ") {
            assert!(!l.contains(" -"), "the splitter needs positive indices");
            match faces.iter_mut().find(|(m, _)| *m == current) {
                Some((_, f)) => f.push(l),
                None => faces.push((current.clone(), vec![l])),
            }
        }
    }
    let mut shapes = String::new();
    for (mat, fs) in &faces {
        let file = dir.join(format!("{}-{mat}.obj", case.name));
        std::fs::write(&file, format!("{}\n{}\n", verts.join("\n"), fs.join("\n"))).unwrap();
        let (_, kd, ks, ke, two) = mats.iter().find(|m| &m.0 == mat).cloned().expect("material in MTL");
        let bsdf = bsdf_xml(kd, ks);
        let emitter = |flip: bool| {
            let e = if ke.iter().any(|&x| x > 0.0) {
                format!(
                    r#"<emitter type="area"><rgb name="radiance" value="{}"/></emitter>"#,
                    rgb_xml(ke)
                )
            } else {
                String::new()
            };
            format!(
                r#"<shape type="obj"><string name="filename" value="{}"/><boolean name="face_normals" value="true"/><boolean name="flip_normals" value="{flip}"/>{bsdf}{e}</shape>
"#,
                file.display()
            )
        };
        shapes += &emitter(false);
        if two && ke.iter().any(|&x| x > 0.0) {
            // Mitsuba's area lights are one-sided: the back side is a
            // second, flipped shape (its BSDF is the same).
            shapes += &emitter(true);
        }
    }
    let spec = camera_spec(&data.join(case.camera), size);
    let (e, t, u) = (spec.eye, spec.target, spec.up);
    let xml = format!(
        r#"<scene version="3.0.0">
<default name="spp" value="64"/>
<default name="seed" value="0"/>
<integrator type="path"><integer name="max_depth" value="{}"/><integer name="rr_depth" value="5"/></integrator>
<sensor type="perspective">
  <string name="fov_axis" value="y"/><float name="fov" value="{}"/><float name="near_clip" value="0.0001"/>
  <transform name="to_world"><lookat origin="{}, {}, {}" target="{}, {}, {}" up="{}, {}, {}"/></transform>
  <sampler type="independent"><integer name="sample_count" value="$spp"/><integer name="seed" value="$seed"/></sampler>
  <film type="hdrfilm"><integer name="width" value="{size}"/><integer name="height" value="{size}"/><rfilter type="box"/><string name="pixel_format" value="rgb"/></film>
</sensor>
{shapes}</scene>
"#,
        max_depth + 1,
        spec.vfov_deg,
        e.x,
        e.y,
        e.z,
        t.x,
        t.y,
        t.z,
        u.x,
        u.y,
        u.z
    );
    let p = dir.join(format!("{}.xml", case.name));
    std::fs::write(&p, xml).unwrap();
    p
}

fn camera_spec(file: &Path, size: u32) -> lightfield::core::ResolvedCamera {
    CameraSpec::from_file(file)
        .unwrap()
        .overridden_by(&CameraSpec {
            width: Some(size),
            height: Some(size),
            ..CameraSpec::default()
        })
        .resolve()
        .unwrap()
}

const SCRIPT: &str = r#"
import json, sys, time
import mitsuba as mi
import numpy as np
jobs = json.loads(sys.argv[1])
mi.set_variant(jobs["variant"])
out = []
for j in jobs["renders"]:
    scene = mi.load_file(j["xml"])
    if j.get("warmup"):
        mi.render(scene, spp=1, seed=12345)
    t0 = time.perf_counter()
    img = mi.render(scene, spp=j["spp"], seed=j["seed"])
    arr = np.array(img, dtype=np.float32)
    t1 = time.perf_counter()
    np.save(j["out"], arr)
    out.append(t1 - t0)
print(json.dumps(out))
"#;

/// Renders with Mitsuba: `(xml, spp, seed, out.npy, warm-up)` per render;
/// returns the seconds of each.
fn mitsuba(
    py: &Path,
    llvm: &Option<PathBuf>,
    variant: &str,
    renders: &[(PathBuf, u32, u64, PathBuf, bool)],
) -> Vec<f64> {
    let jobs = json!({
        "variant": variant,
        "renders": renders.iter().map(|(x, spp, seed, out, warm)| json!({
            "xml": x, "spp": spp, "seed": seed, "out": out, "warmup": warm})).collect::<Vec<_>>(),
    });
    let mut cmd = Command::new(py);
    cmd.args(["-c", SCRIPT, &jobs.to_string()]);
    if let Some(l) = llvm {
        cmd.env("DRJIT_LIBLLVM_PATH", l);
    }
    let o = cmd.output().expect("the venv's python runs");
    assert!(
        o.status.success(),
        "mitsuba failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(o.stdout.trim_ascii()).expect("timings")
}

/// Reads a float32 (h, w, 3) array written by numpy.save.
fn read_npy(p: &Path, w: u32, h: u32) -> Film {
    let b = std::fs::read(p).unwrap();
    assert_eq!(&b[..6], b"\x93NUMPY");
    let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
    let header = String::from_utf8_lossy(&b[10..10 + hlen]);
    assert!(header.contains("'<f4'") && header.contains("False"), "{header}");
    let data = &b[10 + hlen..];
    let v: Vec<f32> = data
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert_eq!(v.len(), (w * h * 3) as usize);
    Film {
        width: w,
        height: h,
        rgb: v.chunks_exact(3).map(|c| Rgb::new(c[0], c[1], c[2])).collect(),
        depth: None,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn mean_films(a: &Film, b: &Film) -> Film {
    Film {
        rgb: a.rgb.iter().zip(&b.rgb).map(|(x, y)| 0.5 * (*x + *y)).collect(),
        ..a.clone()
    }
}

fn main() {
    let a = args();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let data = root.join("data");
    let py = mitsuba_python(root);
    let llvm = find_llvm();
    let variant = if llvm.is_some() { "llvm_ad_rgb" } else { "scalar_rgb" };
    eprintln!(
        "Mitsuba variant {variant} ({})",
        llvm.as_ref()
            .map_or("no libLLVM >= 16".into(), |l| l.display().to_string())
    );
    // The scenes and images, kept for inspection in target/mitsuba-work.
    let work_dir = root.join("target/mitsuba-work");
    std::fs::create_dir_all(&work_dir).unwrap();
    let work = tempfile::tempdir_in(&work_dir).unwrap().keep();
    eprintln!("scenes and images in {}", work.display());
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let mut trace = TraceParams {
        max_depth: a.max_depth,
        ..TraceParams::default()
    };
    if let Some(r) = a.rr_depth {
        trace.rr_depth = r;
    }
    let mut rows = Vec::new();
    for case in CASES {
        if a.only.as_ref().is_some_and(|o| !o.split(',').any(|n| n == case.name)) {
            continue;
        }
        let xml = mitsuba_scene(work.as_path(), &data, case, a.size, a.max_depth);
        let scene = Scene::load(&data.join(case.obj)).unwrap();
        let camera = Camera::new(&camera_spec(&data.join(case.camera), a.size));
        let tracer = PathTracer::new(&scene, trace);
        let ours_at = |spp: u32, seed: u64| {
            let t = Instant::now();
            let (film, stats) = pool.install(|| render(&tracer, &camera, &RenderParams { spp, seed }, &NoProgress));
            (film, stats, t.elapsed().as_secs_f64())
        };
        // The reference: half from each renderer.
        let half = (a.ref_spp / 2).max(1);
        eprintln!("{}: references at {} spp each", case.name, half);
        let (ours_ref, _, _) = ours_at(half, 1_000_003);
        let mref = work.as_path().join(format!("{}-ref.npy", case.name));
        mitsuba(
            &py,
            &llvm,
            variant,
            &[(xml.clone(), half, 1_000_003, mref.clone(), false)],
        );
        let mts_ref = read_npy(&mref, a.size, a.size);
        let reference = mean_films(&ours_ref, &mts_ref);
        // Interleaved timed renders at equal spp.
        let (mut t_ours, mut t_mts) = (Vec::new(), Vec::new());
        let (mut ours_film, mut ours_stats, mut mts_film) = (None, None, None);
        for rep in 0..a.reps {
            let (f, s, t) = ours_at(a.spp, 7);
            t_ours.push(t);
            ours_film.get_or_insert(f);
            ours_stats.get_or_insert(s);
            let out = work.as_path().join(format!("{}-{rep}.npy", case.name));
            t_mts.extend(mitsuba(
                &py,
                &llvm,
                variant,
                &[(xml.clone(), a.spp, 7, out.clone(), true)],
            ));
            mts_film.get_or_insert_with(|| read_npy(&out, a.size, a.size));
        }
        let (ours, mts) = (ours_film.unwrap(), mts_film.unwrap());
        let (t_o, t_m) = (median(t_ours), median(t_mts));
        let (p_o, p_m) = (ours.psnr(&reference), mts.psnr(&reference));
        let paths = (a.size as f64).powi(2) * a.spp as f64;
        // Unbiased estimators: MSE ∝ 1/time, so the time each needs to reach
        // the other's quality follows from one render each.
        let time_to_equal_quality = (t_o / t_m) * 10f64.powf((p_m - p_o) / 10.0);
        let mean = |f: &Film| {
            f.rgb
                .iter()
                .map(|c| lightfield::core::luminance(*c) as f64)
                .sum::<f64>()
                / f.rgb.len() as f64
        };
        let row = json!({
            "scene": case.name, "size": a.size, "spp": a.spp, "ref_spp": a.ref_spp, "max_depth": a.max_depth,
            "ours_s": t_o, "mitsuba_s": t_m, "speed_ratio": t_m / t_o,
            "ours_mpaths_s": paths / t_o / 1e6, "mitsuba_mpaths_s": paths / t_m / 1e6,
            "ours_mrays_s": ours_stats.unwrap().rays as f64 / t_o / 1e6,
            "ours_psnr": p_o, "mitsuba_psnr": p_m, "psnr_gap_db": p_o - p_m,
            "refs_psnr": ours_ref.psnr(&mts_ref),
            "mean_lum_ours_ref": mean(&ours_ref), "mean_lum_mitsuba_ref": mean(&mts_ref),
            "time_to_equal_quality": time_to_equal_quality,
        });
        eprintln!("{row}");
        rows.push(row);
    }
    let report = json!({
        "machine": format!("{} threads", 2),
        "mitsuba_variant": variant,
        "mitsuba_version": String::from_utf8_lossy(&Command::new(&py).args(["-c", "import mitsuba; print(mitsuba.__version__)"]).output().unwrap().stdout).trim(),
        "rows": rows,
    });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
    if a.write_docs {
        std::fs::write(
            root.join("docs/mitsuba-benchmarks.json"),
            serde_json::to_string_pretty(&report).unwrap() + "\n",
        )
        .unwrap();
        let mut md = format!(
            "Mitsuba {} `{}`, 2 threads, {}×{} px, {} spp, max depth {} (reference: {} spp, half from each renderer).\n\n\
             | scene | lf s | Mitsuba s | lf M paths/s | Mitsuba M paths/s | lf PSNR | Mitsuba PSNR | gap | references agree to | lf time to Mitsuba's quality |\n|---|---|---|---|---|---|---|---|---|---|\n",
            report["mitsuba_version"].as_str().unwrap(), variant, a.size, a.size, a.spp, a.max_depth, a.ref_spp
        );
        for r in report["rows"].as_array().unwrap() {
            let f = |k: &str| r[k].as_f64().unwrap();
            md += &format!(
                "| {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} dB | {:.2} dB | {:+.2} dB | {:.1} dB | {:.2}× |\n",
                r["scene"].as_str().unwrap(),
                f("ours_s"),
                f("mitsuba_s"),
                f("ours_mpaths_s"),
                f("mitsuba_mpaths_s"),
                f("ours_psnr"),
                f("mitsuba_psnr"),
                f("psnr_gap_db"),
                f("refs_psnr"),
                f("time_to_equal_quality")
            );
        }
        docs::write_section(&root.join("docs/benchmarks.md"), "mitsuba", &md);
    }
}
