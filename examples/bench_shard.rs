//! What sharding costs: the quick-start build (`lf build-slabs
//! data/cornell-box.obj`, six slabs, st 16 / uv 128, 4 paths per sample,
//! denoised, exact proxy) unsharded and in N = 1, 2, 4, 8 shards, each
//! shard a process of its own run one after another on this machine (as N
//! nodes would run them at once), then `lf merge`. Measured per run: CPU
//! time (user + system, from the kernel's accounting of the child) and wall
//! time of every process, the shards' own reported work and pilot time, the
//! shard files' bytes, and whether the merged light field equals the
//! unsharded one byte for byte. From these: the sharding overhead in CPU
//! time (the least total over the repeats against the least unsharded
//! total, since interference on a shared machine only ever adds time; and
//! paired within each repeat, median and range), each shard's start-up (its wall time less its own work), the merge
//! rate, and the model of a cluster run (time ≈ build / N + start-up +
//! merge).
//!
//! Runs the `lf` binary beside this example (`cargo build --release`
//! first). Never a test. `cargo run --release --example bench_shard [--
//! --quick] [--repeats R] [--write-docs]` (or `-- --from run.json`). Prints
//! one JSON object; `--write-docs` also writes `docs/shard-benchmarks.json`
//! and the generated table of `docs/benchmarks.md`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use serde_json::json;

#[path = "support/docs.rs"]
mod docs;

/// CPU seconds (user + system) of all waited-for children so far.
fn children_cpu() -> f64 {
    // SAFETY: getrusage writes into the struct it is given and nothing else.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: as above; RUSAGE_CHILDREN is a valid `who`.
    let rc = unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut u) };
    assert_eq!(rc, 0, "getrusage failed");
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}

/// Runs `lf args`, returning (wall s, CPU s); panics with its stderr on
/// failure.
fn run(lf: &Path, args: &[&str]) -> (f64, f64) {
    let cpu = children_cpu();
    let t = Instant::now();
    let out = Command::new(lf).args(args).output().unwrap();
    let wall = t.elapsed().as_secs_f64();
    assert!(
        out.status.success(),
        "lf {} failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    (wall, children_cpu() - cpu)
}

fn same_dir(a: &Path, b: &Path) -> bool {
    let names = |d: &Path| {
        let mut v: Vec<PathBuf> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().path()).collect();
        v.sort();
        v
    };
    let (x, y) = (names(a), names(b));
    x.len() == y.len()
        && x.iter()
            .zip(&y)
            .all(|(p, q)| p.file_name() == q.file_name() && std::fs::read(p).unwrap() == std::fs::read(q).unwrap())
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn dir_bytes(d: &Path) -> u64 {
    std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let write_docs = args.iter().any(|a| a == "--write-docs");
    if let Some(i) = args.iter().position(|a| a == "--from") {
        let out: serde_json::Value = serde_json::from_slice(&std::fs::read(&args[i + 1]).unwrap()).unwrap();
        write(root, &out);
        return;
    }
    let quick = args.iter().any(|a| a == "--quick");
    let repeats: usize = args
        .iter()
        .position(|a| a == "--repeats")
        .map_or(if quick { 1 } else { 5 }, |i| args[i + 1].parse().unwrap());
    let lf = std::env::current_exe()
        .unwrap()
        .parent()
        .and_then(Path::parent)
        .unwrap()
        .join("lf");
    assert!(
        lf.is_file(),
        "{} not found: run `cargo build --release` first",
        lf.display()
    );
    let scene = root.join("data/cornell-box.obj");
    let scene = scene.to_str().unwrap();
    let build: Vec<&str> = if quick { vec!["--st", "8", "--uv", "64"] } else { vec![] };
    let shard_counts = [1u32, 2, 4, 8];
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let whole = t.join("whole.lf");
    let mut unsharded = (vec![], vec![]);
    let mut per_n: Vec<serde_json::Value> = vec![];
    let mut samples: Vec<(u32, Vec<[f64; 10]>)> = shard_counts.iter().map(|&n| (n, vec![])).collect();
    let mut identical = true;
    let mut shard_file_bytes = vec![0u64; shard_counts.len()];
    let mut light_field_bytes = 0;
    for rep in 0..repeats {
        let _ = std::fs::remove_dir_all(&whole);
        let mut a = vec!["-q", "build-slabs", scene, "-o", whole.to_str().unwrap()];
        a.extend(&build);
        let (w, c) = run(&lf, &a);
        eprintln!("repeat {}: unsharded {w:.2} s wall, {c:.2} s CPU", rep + 1);
        unsharded.0.push(w);
        unsharded.1.push(c);
        light_field_bytes = dir_bytes(&whole);
        for (k, &n) in shard_counts.iter().enumerate() {
            let dir = t.join(format!("shards-{n}"));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir(&dir).unwrap();
            let (mut sw, mut sc, mut own, mut pilot, mut startup_max) = (0.0, 0.0, 0.0, 0.0, 0.0f64);
            let mut files = vec![];
            for i in 1..=n {
                let f = dir.join(format!("shard-{i}.lfshard"));
                let spec = format!("{i}/{n}");
                let mut a = vec!["-q", "build-slabs", scene, "--shard", &spec, "-o", f.to_str().unwrap()];
                a.extend(&build);
                let (w, c) = run(&lf, &a);
                let r = lightfield::core::container::Reader::open(&f, &lightfield::core::shard::SHARD_FORMAT).unwrap();
                let h: serde_json::Value = r.parse().unwrap();
                let secs = h["stats"]["seconds"].as_f64().unwrap();
                sw += w;
                sc += c;
                own += secs;
                pilot += h["stats"]["pilot_seconds"].as_f64().unwrap();
                startup_max = startup_max.max(w - secs);
                files.push(f);
            }
            shard_file_bytes[k] = files.iter().map(|f| std::fs::metadata(f).unwrap().len()).sum();
            let merged = t.join(format!("merged-{n}.lf"));
            let _ = std::fs::remove_dir_all(&merged);
            let mut a = vec!["-q", "merge"];
            a.extend(files.iter().map(|f| f.to_str().unwrap()));
            a.extend(["-o", merged.to_str().unwrap()]);
            let (mw, mc) = run(&lf, &a);
            let same = same_dir(&whole, &merged);
            // The merge's own part (reading and assembling), in process.
            let m = lightfield::slab::shard::merge_shards(&files, &lightfield::core::NoProgress).unwrap();
            let (read_s, sample_bytes) = (m.read_seconds, m.sample_bytes);
            drop(m);
            identical &= same;
            eprintln!(
                "  N = {n}: shards {sw:.2} s wall / {sc:.2} s CPU (own work {own:.2} s, pilots {pilot:.3} s), merge {mw:.2} s wall / {mc:.2} s CPU, identical: {same}"
            );
            // The overhead against the unsharded build of the same repeat
            // (paired, so that the machine's drift between repeats cancels).
            let paired = (sc + mc) / c - 1.0;
            samples[k].1.push([
                sw,
                sc,
                own,
                pilot,
                startup_max,
                mw,
                mc,
                read_s,
                sample_bytes as f64,
                paired,
            ]);
        }
    }
    let unsharded_runs = unsharded.1.clone();
    let unsharded_min = unsharded_runs.iter().copied().fold(f64::INFINITY, f64::min);
    let (uw, uc) = (median(&mut unsharded.0), median(&mut unsharded.1));
    for (k, (n, s)) in samples.iter().enumerate() {
        let col = |i: usize| median(&mut s.iter().map(|x| x[i]).collect::<Vec<_>>());
        let (sw, sc, own, pilot, startup, mw, mc) = (col(0), col(1), col(2), col(3), col(4), col(5), col(6));
        let (read_s, sample_bytes) = (col(7), col(8));
        let paired: Vec<f64> = s.iter().map(|x| x[9]).collect();
        let totals: Vec<f64> = s.iter().map(|x| x[1] + x[6]).collect();
        let total_min = totals.iter().copied().fold(f64::INFINITY, f64::min);
        per_n.push(json!({
            "shards": n,
            "shards_wall_s": sw,
            "shards_cpu_s": sc,
            "shards_own_work_s": own,
            "pilot_s": pilot,
            "startup_max_s": startup,
            "merge_wall_s": mw,
            "merge_cpu_s": mc,
            "total_cpu_s": sc + mc,
            "total_cpu_runs_s": totals,
            "cpu_overhead_min_to_min": total_min / unsharded_min - 1.0,
            "cpu_overhead": median(&mut paired.clone()),
            "cpu_overhead_min": paired.iter().copied().fold(f64::INFINITY, f64::min),
            "cpu_overhead_max": paired.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            "shard_file_bytes": shard_file_bytes[k],
            "merge_read_s": read_s,
            "merge_read_sample_mib_per_s": sample_bytes / read_s / (1u64 << 20) as f64,
            "merge_read_file_mib_per_s": shard_file_bytes[k] as f64 / read_s / (1u64 << 20) as f64,
        }));
    }
    let out = json!({
        "machine": "2-core Xeon VM (model not reported), 24 GiB, no GPU",
        "build": if quick { "st 8 / uv 64, 4 spp, denoised, exact proxy (quick)" } else { "st 16 / uv 128, 4 spp, denoised, exact proxy (quick start)" },
        "repeats": repeats,
        "unsharded_wall_s": uw,
        "unsharded_cpu_s": uc,
        "unsharded_cpu_runs_s": unsharded_runs,
        "light_field_bytes": light_field_bytes,
        "sample_data_bytes_per_sample": 26,
        "samples": if quick { 6u64 * 64 * 64 * 64 } else { 6u64 * 256 * 128 * 128 },
        "identical_at_every_n": identical,
        "per_shard_count": per_n,
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap());
    if write_docs {
        std::fs::write(
            root.join("docs/shard-benchmarks.json"),
            serde_json::to_string_pretty(&out).unwrap() + "\n",
        )
        .unwrap();
        write(root, &out);
    }
}

/// The generated table of docs/benchmarks.md.
fn write(root: &Path, out: &serde_json::Value) {
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    let mib = (1u64 << 20) as f64;
    let mut t = format!(
        "{}; medians of {} runs. Unsharded: {:.1} s wall, {:.1} s CPU. Merged light field byte-identical to the unsharded one at every N: {}.\n\n",
        out["build"].as_str().unwrap(),
        out["repeats"],
        f(&out["unsharded_wall_s"]),
        f(&out["unsharded_cpu_s"]),
        if out["identical_at_every_n"].as_bool().unwrap() { "yes" } else { "**no**" }
    );
    t += "| N | shards: CPU s (sum) | largest start-up s | pilots s (sum) | shard files | merge: wall s | merge CPU s | merge read: s (sample data / files MiB/s) | total CPU s | CPU overhead: least of each (paired: median, range) |\n|---|---|---|---|---|---|---|---|---|---|\n";
    for r in out["per_shard_count"].as_array().unwrap() {
        t += &format!(
            "| {} | {:.1} | {:.2} | {:.3} | {:.1} MiB | {:.2} | {:.2} | {:.2} ({:.0} / {:.0}) | {:.1} | {:+.1} % ({:+.1} %, {:+.1} to {:+.1} %) |\n",
            r["shards"],
            f(&r["shards_cpu_s"]),
            f(&r["startup_max_s"]),
            f(&r["pilot_s"]),
            r["shard_file_bytes"].as_u64().unwrap() as f64 / mib,
            f(&r["merge_wall_s"]),
            f(&r["merge_cpu_s"]),
            f(&r["merge_read_s"]),
            f(&r["merge_read_sample_mib_per_s"]),
            f(&r["merge_read_file_mib_per_s"]),
            f(&r["total_cpu_s"]),
            100.0 * f(&r["cpu_overhead_min_to_min"]),
            100.0 * f(&r["cpu_overhead"]),
            100.0 * f(&r["cpu_overhead_min"]),
            100.0 * f(&r["cpu_overhead_max"]),
        );
    }
    docs::write_section(&root.join("docs/benchmarks.md"), "shard", &t);
}
