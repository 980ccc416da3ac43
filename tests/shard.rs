//! Sharded runs without a scheduler: `lf build-slabs`, `lf render` and
//! `vlf export-slabs` with `--shard I/N`, then `lf merge`, against the
//! unsharded command byte for byte; and every kind of bad shard set giving
//! its named error with nothing written. (tests/slurm.rs runs the same
//! through a real Slurm.)

#[path = "support/dirs.rs"]
mod dirs;
use dirs::assert_same_dir;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(name)
}

fn run(bin: &str, args: &[&str]) -> Output {
    Command::new(bin).args(args).output().expect("the program runs")
}

const LF: &str = env!("CARGO_BIN_EXE_lf");
const VLF: &str = env!("CARGO_BIN_EXE_vlf");

fn ok(bin: &str, args: &[&str]) -> Output {
    let out = run(bin, args);
    assert!(
        out.status.success(),
        "{bin} {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs `lf` expecting failure; returns stderr.
fn fails(args: &[&str]) -> String {
    let out = run(LF, args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "lf {args:?} should fail");
    assert!(!err.contains("panicked"), "lf {args:?} panicked:\n{err}");
    err
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Builds `scene` whole and in `n` shards (merged from the shard files in
/// reverse order); returns (whole, merged, shard files).
fn build_both(dir: &Path, scene: &Path, args: &[&str], n: u32) -> (PathBuf, PathBuf, Vec<PathBuf>) {
    let whole = dir.join("whole.lf");
    let mut a = vec!["-q", "build-slabs", s(scene), "-o", s(&whole)];
    a.extend(args);
    ok(LF, &a);
    let shards: Vec<PathBuf> = (1..=n).map(|i| dir.join(format!("part-{i}.lfshard"))).collect();
    for (i, f) in shards.iter().enumerate() {
        let spec = format!("{}/{n}", i + 1);
        let mut a = vec!["-q", "build-slabs", s(scene), "--shard", &spec, "-o", s(f)];
        a.extend(args);
        ok(LF, &a);
    }
    let merged = dir.join("merged.lf");
    let mut a = vec!["merge"];
    a.extend(shards.iter().rev().map(|p| s(p)));
    a.extend(["-o", s(&merged)]);
    let out = ok(LF, &a);
    let note = String::from_utf8_lossy(&out.stderr);
    assert!(note.contains(&format!("merged {n} shards")), "{note}");
    (whole, merged, shards)
}

const SMALL: [&str; 6] = ["--st", "5", "--uv", "12", "--spp", "2"];

#[test]
fn sharded_builds_merge_into_the_unsharded_light_field_byte_for_byte() {
    let cases: [&[&str]; 3] = [
        &[],
        &["--proxy", "none", "--denoise", "none", "--seed", "9"],
        &["--proxy", "simplified:30", "--keep-depth", "--slabs", "+z,-x"],
    ];
    for (k, extra) in cases.iter().enumerate() {
        let dir = tempfile::tempdir().unwrap();
        let mut args = SMALL.to_vec();
        args.extend(*extra);
        // 4 shards of 6 × 5 st rows, and one shard alone.
        let (whole, merged, _) = build_both(dir.path(), &data("cornell-box.obj"), &args, 4 - 3 * (k as u32 % 2));
        assert_same_dir(&whole, &merged);
    }
    // The mirror box, whose depth is unfolded through mirrors.
    let dir = tempfile::tempdir().unwrap();
    let (whole, merged, _) = build_both(dir.path(), &data("cornell-box-mirror.obj"), &SMALL, 3);
    assert_same_dir(&whole, &merged);
}

#[test]
fn sharded_renders_merge_into_the_unsharded_image() {
    let dir = tempfile::tempdir().unwrap();
    let cam = data("cornell-box.camera.json");
    let scene = data("cornell-box.obj");
    let common = [
        s(&scene),
        "--camera",
        s(&cam),
        "--size",
        "40x30",
        "--spp",
        "3",
        "--exposure",
        "1.7",
    ];
    for ext in ["png", "exr"] {
        let whole = dir.path().join(format!("whole.{ext}"));
        let mut a = vec!["-q", "render"];
        a.extend(common);
        a.extend(["-o", s(&whole)]);
        ok(LF, &a);
        let mut files = vec![];
        for i in 1..=3 {
            let f = dir.path().join(format!("{ext}-{i}.lfshard"));
            let spec = format!("{i}/3");
            let mut a = vec!["-q", "render"];
            a.extend(common);
            a.extend(["--shard", &spec, "-o", s(&f)]);
            ok(LF, &a);
            files.push(f);
        }
        let merged = dir.path().join(format!("merged.{ext}"));
        let mut a = vec!["-q", "merge"];
        a.extend(files.iter().map(|p| s(p)));
        a.extend(["-o", s(&merged)]);
        ok(LF, &a);
        assert!(
            std::fs::read(&whole).unwrap() == std::fs::read(&merged).unwrap(),
            "{ext} differs"
        );
    }
    // A shard named as an image is refused before any work.
    let e = fails(&[
        "render",
        s(&data("cornell-box.obj")),
        "--camera",
        s(&cam),
        "--shard",
        "1/2",
        "-o",
        s(&dir.path().join("x.png")),
    ]);
    assert!(e.contains("names the shard file"), "{e}");
    assert!(!dir.path().join("x.png").exists());
}

#[test]
fn sharded_vlf_exports_merge_into_the_unsharded_light_field() {
    let dir = tempfile::tempdir().unwrap();
    let v = dir.path().join("c.vlf");
    ok(
        VLF,
        &[
            "-q",
            "solve",
            s(&data("cornell-box.obj")),
            "-n",
            "16",
            "-m",
            "3",
            "-o",
            s(&v),
        ],
    );
    let args = ["--st", "4", "--uv", "10", "--samples", "2"];
    let whole = dir.path().join("whole.lf");
    let mut a = vec!["-q", "export-slabs", s(&v), "-o", s(&whole)];
    a.extend(args);
    ok(VLF, &a);
    let mut files = vec![];
    for i in 1..=3 {
        let f = dir.path().join(format!("v-{i}.lfshard"));
        let spec = format!("{i}/3");
        let mut a = vec!["-q", "export-slabs", s(&v), "--shard", &spec, "-o", s(&f)];
        a.extend(args);
        ok(VLF, &a);
        files.push(f);
    }
    let merged = dir.path().join("merged.lf");
    let mut a = vec!["-q", "merge"];
    a.extend(files.iter().map(|p| s(p)));
    a.extend(["-o", s(&merged)]);
    ok(LF, &a);
    assert_same_dir(&whole, &merged);
}

#[test]
fn bad_shard_sets_are_named_errors_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (_, _, shards) = build_both(d, &data("cornell-box.obj"), &SMALL, 3);
    let out = d.join("out.lf");
    let merge = |files: &[&Path]| {
        let mut a = vec!["merge"];
        a.extend(files.iter().map(|p| s(p)));
        a.extend(["-o", s(&out)]);
        let e = fails(&a);
        assert!(!out.exists(), "a failed merge wrote {}", out.display());
        e
    };
    let [a, b, c] = [&shards[0], &shards[1], &shards[2]].map(PathBuf::as_path);

    // `lf info` describes a shard (and checks every section).
    let info = String::from_utf8_lossy(&ok(LF, &["info", s(b)]).stdout).to_string();
    assert!(info.contains("shard         2/3 of a `light-field` job"), "{info}");
    assert!(info.contains("every section checked"), "{info}");
    let json: serde_json::Value = serde_json::from_slice(&ok(LF, &["info", "--json", s(b)]).stdout).unwrap();
    assert_eq!(json["job"]["spp"], 2);
    assert_eq!(json["units"][2], 30, "6 slabs of 5 st rows");

    // Missing and duplicated shards.
    let e = merge(&[a, c]);
    assert!(e.contains("missing shard 2/3"), "{e}");
    let e = merge(&[a, b, b, c]);
    assert!(e.contains("shard 2/3 is given twice"), "{e}");

    // A shard of another seed, another scene, other parameters.
    let other = |name: &str, scene: &str, args: &[&str]| {
        let f = d.join(name);
        let mut x = vec!["-q", "build-slabs", scene, "--shard", "2/3", "-o", s(&f)];
        x.extend(SMALL);
        x.extend(args);
        ok(LF, &x);
        f
    };
    let cornell = data("cornell-box.obj");
    let seeded = other("seed.lfshard", s(&cornell), &["--seed", "5"]);
    let e = merge(&[a, &seeded, c]);
    assert!(e.contains("different jobs") && e.contains("`seed` (0 vs 5)"), "{e}");
    let mirror = other("mirror.lfshard", s(&data("cornell-box-mirror.obj")), &[]);
    let e = merge(&[a, &mirror, c]);
    assert!(e.contains("`source_checksum`"), "{e}");
    let spp = d.join("spp.lfshard");
    ok(
        LF,
        &[
            "-q",
            "build-slabs",
            s(&cornell),
            "--shard",
            "2/3",
            "-o",
            s(&spp),
            "--st",
            "5",
            "--uv",
            "12",
            "--spp",
            "3",
        ],
    );
    let e = merge(&[a, &spp, c]);
    assert!(e.contains("`spp` (2 vs 3)"), "{e}");
    // A shard of a run in another number of shards.
    let four = d.join("four.lfshard");
    let mut x = vec!["-q", "build-slabs", s(&cornell), "--shard", "2/4", "-o", s(&four)];
    x.extend(SMALL);
    ok(LF, &x);
    let e = merge(&[a, &four, c]);
    assert!(e.contains("not of one sharded run"), "{e}");
    // An image shard among light-field shards.
    let img = d.join("img.lfshard");
    ok(
        LF,
        &[
            "-q",
            "render",
            s(&cornell),
            "--camera",
            s(&data("cornell-box.camera.json")),
            "--size",
            "8x8",
            "--spp",
            "1",
            "--shard",
            "1/1",
            "-o",
            s(&img),
        ],
    );
    let e = merge(&[a, &img]);
    assert!(e.contains("different jobs"), "{e}");

    // A shard named as an output is refused before any work.
    let e = fails(&["build-slabs", s(&cornell), "--shard", "1/3", "-o", s(&d.join("x.lf"))]);
    assert!(e.contains("names the shard file"), "{e}");
    assert!(!d.join("x.lf").exists());

    // Truncated and corrupted shards name the file.
    let bytes = std::fs::read(b).unwrap();
    let cut = d.join("cut.lfshard");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    let e = merge(&[a, &cut, c]);
    assert!(e.contains("cut.lfshard") && e.contains("truncated"), "{e}");
    let mut flipped = bytes.clone();
    let k = flipped.len() - 50;
    flipped[k] ^= 0x40;
    let bad = d.join("bad.lfshard");
    std::fs::write(&bad, &flipped).unwrap();
    let e = merge(&[a, &bad, c]);
    assert!(e.contains("bad.lfshard") && e.contains("checksum"), "{e}");
    let e = fails(&["info", s(&bad)]);
    assert!(e.contains("bad.lfshard") && e.contains("checksum"), "{e}");
    let e = merge(&[a, &d.join("absent.lfshard"), c]);
    assert!(e.contains("absent.lfshard"), "{e}");
    let text = d.join("notes.txt");
    std::fs::write(&text, "not a shard").unwrap();
    let e = merge(&[&text]);
    assert!(e.contains("notes.txt") && e.contains("not a shard file"), "{e}");

    // Shard numbers that are not I/N with 1 <= I <= N.
    for bad in ["5/4", "0/0", "0/3", "x/4", "2", "1/5000"] {
        let e = fails(&[
            "build-slabs",
            s(&cornell),
            "--shard",
            bad,
            "-o",
            s(&d.join("n.lfshard")),
        ]);
        assert!(e.contains(&format!("`{bad}`")), "{bad}: {e}");
    }
    // More shards than units of work (one slab of one st row).
    let e = fails(&[
        "build-slabs",
        s(&cornell),
        "--st",
        "1",
        "--uv",
        "4",
        "--slabs",
        "+z",
        "--shard",
        "1/2",
        "-o",
        s(&d.join("n.lfshard")),
    ]);
    assert!(e.contains("use at most 1 shards"), "{e}");
    assert!(!d.join("n.lfshard").exists());

    // A merge into an existing directory that is not a light field, or
    // over one of its own inputs, is refused and leaves it as it was.
    let keep = d.join("keep");
    std::fs::create_dir(&keep).unwrap();
    std::fs::write(keep.join("thesis.tex"), "precious").unwrap();
    let e = fails(&["merge", s(a), s(b), s(c), "-o", s(&keep)]);
    assert!(e.contains("keep"), "{e}");
    assert_eq!(std::fs::read_to_string(keep.join("thesis.tex")).unwrap(), "precious");
    let e = fails(&["merge", s(a), s(b), s(c), "-o", s(a)]);
    assert!(e.contains("input"), "{e}");
    assert!(lightfield::core::container::is_format(
        a,
        &lightfield::core::shard::SHARD_FORMAT
    ));
    // A shard over a file that is not a shard is refused; over an earlier
    // shard (a retried task) it is replaced.
    let e = fails(&["build-slabs", s(&cornell), "--shard", "1/3", "-o", s(&text)]);
    assert!(e.contains("notes.txt"), "{e}");
    assert_eq!(std::fs::read_to_string(&text).unwrap(), "not a shard");
    let mut x = vec!["-q", "build-slabs", s(&cornell), "--shard", "1/3", "-o", s(a)];
    x.extend(SMALL);
    ok(LF, &x);
}
