//! Mutation tests of every input format: thousands of damaged variants of a
//! valid file per format (OBJ + MTL, camera and camera-path JSON, the slab
//! manifest, an EXR slab, `.lfz`, `.vlf`), each of which must load or fail
//! with a clean error — never panic, never allocate without bound, never
//! take long. Mutations are byte-level (flip, insert, delete, truncate,
//! duplicate a span), token-level for the text formats (numbers such as NaN,
//! 1e39 and -1, keywords, separators, line endings), and format-aware for
//! the checksummed binaries: a mutated header or section gets its checksum
//! recomputed, so that the validation behind the checksum is reached too.
//!
//! `LF_FUZZ_CASES` sets the cases per format (default 3000); the outcome
//! counts are printed (`cargo test --release --test fuzz -- --nocapture`).
//! Proptest keeps any failing case in `tests/fuzz.proptest-regressions`,
//! which is replayed first on every run.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use lightfield::core::{CameraPath, CameraSpec, NoProgress};
use lightfield::scene::{Material, Scene};
use lightfield::slab::{LightField, SlabId, SlabParams};
use proptest::prelude::*;

/// Counts live heap bytes and their peak, so that a case that allocates
/// without bound is caught (the machine would otherwise swap or abort).
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, only counting.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(l) };
        if !p.is_null() {
            let now = LIVE.fetch_add(l.size(), Ordering::Relaxed) + l.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) };
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Most heap a single case may add, bytes (every valid seed file here is a
/// few KiB; 256 MiB means a length or count was trusted).
const MAX_CASE_HEAP: usize = 256 << 20;
/// Longest a single case may take.
const MAX_CASE_TIME: Duration = Duration::from_secs(3);

fn cases() -> u32 {
    std::env::var("LF_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000)
}

#[derive(Default, Debug)]
struct Tally {
    ok: u64,
    error: u64,
    slowest: Duration,
    most_heap: usize,
}

/// Tests of one binary share the allocator counters: one case at a time.
static SERIAL: Mutex<()> = Mutex::new(());

/// Runs one case: `load` must return (Ok or Err) without panicking, within
/// the time and heap bounds. Returns a message for proptest on failure.
fn check<T, E: std::fmt::Display>(tally: &mut Tally, load: impl FnOnce() -> Result<T, E>) -> Result<(), String> {
    let base = LIVE.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let start = Instant::now();
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(load));
    let took = start.elapsed();
    let heap = PEAK.load(Ordering::Relaxed).saturating_sub(base);
    tally.slowest = tally.slowest.max(took);
    tally.most_heap = tally.most_heap.max(heap);
    match r {
        Err(_) => return Err("panicked".into()),
        Ok(Ok(_)) => tally.ok += 1,
        Ok(Err(e)) => {
            let m = e.to_string();
            if m.is_empty() || m.contains("panicked") {
                return Err(format!("unclear error: {m:?}"));
            }
            tally.error += 1
        }
    }
    if heap > MAX_CASE_HEAP {
        return Err(format!("allocated {heap} bytes"));
    }
    if took > MAX_CASE_TIME {
        return Err(format!("took {took:?}"));
    }
    Ok(())
}

/// One change to a file.
#[derive(Debug, Clone)]
enum Mutation {
    Flip { at: usize, bit: u8 },
    Set { at: usize, byte: u8 },
    Insert { at: usize, bytes: Vec<u8> },
    Delete { at: usize, len: usize },
    Truncate { at: usize },
    Duplicate { at: usize, len: usize },
    Token { at: usize, token: usize },
}

/// Tokens that break text formats in interesting ways.
const TOKENS: &[&str] = &[
    " nan",
    " NaN",
    " inf",
    " -inf",
    " 1e39",
    " -1",
    " 0",
    " 1e-45",
    " 3e38",
    " 99999999999",
    " -0",
    "/",
    "//",
    " 0/0",
    "\n",
    "\r",
    "\r\n",
    "\u{feff}",
    " f",
    "\nf 1 2 3\n",
    "\nv ",
    "\nvt ",
    "\nvn ",
    " Kd",
    " Ke",
    "\nKd 0.5\n",
    "\nnewmtl\n",
    "\nusemtl x\n",
    "\nmtllib /dev/zero\n",
    "\nmtllib ../../../../etc/passwd\n",
    "\nillum 9\n",
    "\"",
    "{",
    "}",
    "[",
    "]",
    ",",
    ":",
    "null",
    "true",
    "1e400",
    "-2",
    "4294967296",
    "18446744073709551616",
    "\"keyframes\"",
    "\"eye\"",
    "\"time\"",
    "\"width\": 0",
    "\"extra\": 1,",
    "\"version\": 99",
];

fn mutation() -> impl Strategy<Value = Mutation> {
    let at = any::<usize>();
    prop_oneof![
        (at, 0u8..8).prop_map(|(at, bit)| Mutation::Flip { at, bit }),
        (at, any::<u8>()).prop_map(|(at, byte)| Mutation::Set { at, byte }),
        (at, proptest::collection::vec(any::<u8>(), 1..8)).prop_map(|(at, bytes)| Mutation::Insert { at, bytes }),
        (at, 1usize..64).prop_map(|(at, len)| Mutation::Delete { at, len }),
        at.prop_map(|at| Mutation::Truncate { at }),
        (at, 1usize..64).prop_map(|(at, len)| Mutation::Duplicate { at, len }),
        (at, 0..TOKENS.len()).prop_map(|(at, token)| Mutation::Token { at, token }),
    ]
}

fn mutations() -> impl Strategy<Value = Vec<Mutation>> {
    proptest::collection::vec(mutation(), 1..4)
}

fn apply(bytes: &[u8], ms: &[Mutation]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for m in ms {
        let n = b.len();
        let pos = |at: usize| if n == 0 { 0 } else { at % (n + 1) };
        match m {
            Mutation::Flip { at, bit } if n > 0 => b[at % n] ^= 1 << bit,
            Mutation::Set { at, byte } if n > 0 => b[at % n] = *byte,
            Mutation::Insert { at, bytes } => {
                let p = pos(*at);
                b.splice(p..p, bytes.iter().copied());
            }
            Mutation::Delete { at, len } => {
                let p = pos(*at);
                let e = (p + len).min(n);
                b.drain(p..e);
            }
            Mutation::Truncate { at } => b.truncate(pos(*at)),
            Mutation::Duplicate { at, len } => {
                let p = pos(*at);
                let e = (p + len).min(n);
                let span: Vec<u8> = b[p..e].to_vec();
                b.splice(p..p, span);
            }
            Mutation::Token { at, token } => {
                let p = pos(*at);
                b.splice(p..p, TOKENS[*token].bytes());
            }
            _ => {}
        }
    }
    b
}

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: cases(),
        max_shrink_iters: 2000,
        // tests/fuzz.proptest-regressions: failing cases, replayed first.
        failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::WithSource(
            "proptest-regressions",
        ))),
        source_file: Some(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fuzz.rs")),
        ..ProptestConfig::default()
    }
}

fn report(format: &str, t: &Tally) {
    eprintln!(
        "fuzz {format:<10} {:>6} mutated inputs: {:>6} loaded, {:>6} clean errors, 0 panics, 0 hangs; slowest {:.1} ms, most heap {} KiB",
        t.ok + t.error,
        t.ok,
        t.error,
        t.slowest.as_secs_f64() * 1e3,
        t.most_heap / 1024
    );
}

/// Runs `cases()` mutations of `seed` through `load` and reports the tally.
fn fuzz(format: &str, seed: &[u8], mut load: impl FnMut(&[u8]) -> Result<(), String>) {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // The unmutated seed must load: otherwise the mutations test nothing.
    load(seed).unwrap_or_else(|e| panic!("the {format} seed does not load: {e}"));
    let tally = std::cell::RefCell::new(Tally::default());
    let load = std::cell::RefCell::new(load);
    let mut runner = proptest::test_runner::TestRunner::new(config());
    let r = runner.run(&mutations(), |ms| {
        let bytes = apply(seed, &ms);
        check(&mut tally.borrow_mut(), || (load.borrow_mut())(&bytes)).map_err(TestCaseError::fail)
    });
    if let Err(e) = r {
        panic!("{format}: {e}");
    }
    report(format, &tally.borrow());
}

const OBJ: &str = "# a lit quad over a floor
mtllib s.mtl
o floor
v -1 0 -1
v 1 0 -1
v 1 0 1
v -1 0 1
vt 0 0
vt 1 0
vt 1 1
vn 0 1 0
usemtl white
f 1/1/1 2/2/1 3/3/1 4/3/1
o lamp
v -0.2 1 -0.2
v 0.2 1 -0.2
v 0.2 1 0.2
usemtl light
f 5 7 6
";

const MTL: &str = "newmtl white
Kd 0.8 0.8 0.8
Ks 0 0 0
newmtl light
Kd 0
Ke 4 4 4
two_sided 1
illum 1
";

#[test]
fn obj_files() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.mtl"), MTL).unwrap();
    let p = dir.path().join("s.obj");
    fuzz("obj", OBJ.as_bytes(), |b| {
        std::fs::write(&p, b).unwrap();
        Scene::load(&p).map(|_| ()).map_err(|e| e.to_string())
    });
}

#[test]
fn mtl_files() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("s.obj");
    std::fs::write(&p, OBJ).unwrap();
    let m = dir.path().join("s.mtl");
    fuzz("mtl", MTL.as_bytes(), |b| {
        std::fs::write(&m, b).unwrap();
        Scene::load(&p).map(|_| ()).map_err(|e| e.to_string())
    });
}

#[test]
fn camera_files() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.json");
    let seed = std::fs::read(data("cornell-box.camera.json")).unwrap();
    fuzz("camera", &seed, |b| {
        std::fs::write(&p, b).unwrap();
        CameraSpec::from_file(&p)
            .and_then(|c| c.resolve())
            .map(|c| {
                // A resolved camera must give finite rays.
                let cam = lightfield::core::Camera::new(&c);
                assert!(cam.forward.is_finite() && cam.right.is_finite() && cam.up.is_finite());
            })
            .map_err(|e| e.to_string())
    });
}

#[test]
fn camera_path_files() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("p.json");
    let seed = std::fs::read(data("cornell-box.path.json")).unwrap();
    fuzz("path", &seed, |b| {
        std::fs::write(&p, b).unwrap();
        CameraPath::from_file(&p).map(|_| ()).map_err(|e| e.to_string())
    });
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(name)
}

/// A tiny scene: a square and a smaller glowing one above it.
fn tiny_scene() -> Scene {
    let q = |z: f32, h: f32| {
        let (a, b, c, d) = (
            glam::Vec3::new(-h, -h, z),
            glam::Vec3::new(h, -h, z),
            glam::Vec3::new(h, h, z),
            glam::Vec3::new(-h, h, z),
        );
        vec![[a, b, c], [a, c, d]]
    };
    let mut tris = q(0.0, 1.0);
    tris.extend(q(0.4, 0.3));
    let light = Material {
        ke: glam::Vec3::new(2.0, 1.0, 0.5),
        ..Material::default()
    };
    Scene::from_triangles(tris, vec![0, 0, 1, 1], vec![Material::default(), light]).unwrap()
}

/// The tiny scene's light field, written to `dir/s.lf`.
fn tiny_light_field(dir: &Path) -> PathBuf {
    let scene = tiny_scene();
    let params = SlabParams {
        st: 2,
        uv: 4,
        spp: 1,
        slabs: vec![SlabId::parse("+z").unwrap()],
        ..SlabParams::default()
    };
    let (field, _) = lightfield::slab::build_light_field(&scene, &params, &NoProgress).unwrap();
    let p = dir.join("s.lf");
    field
        .save(
            &lightfield::core::fsio::Output::new(&p, lightfield::slab::LIGHT_FIELD).unwrap(),
            "tiny",
        )
        .unwrap();
    p
}

#[test]
fn slab_manifests() {
    let dir = tempfile::tempdir().unwrap();
    let lfp = tiny_light_field(dir.path());
    let m = lfp.join("manifest.json");
    let seed = std::fs::read(&m).unwrap();
    fuzz("manifest", &seed, |b| {
        std::fs::write(&m, b).unwrap();
        LightField::load(&lfp).map(|_| ()).map_err(|e| e.to_string())
    });
    // The same mutations with the manifest's checksum made right, so that
    // the field-by-field validation behind it is what answers.
    fuzz("manifest+", &seed, |b| {
        let fixed = match serde_json::from_slice::<lightfield::slab::Manifest>(b) {
            Ok(mut man) => {
                man.crc32 = Some(man.checksum());
                serde_json::to_vec(&man).unwrap()
            }
            Err(_) => b.to_vec(),
        };
        std::fs::write(&m, fixed).unwrap();
        LightField::load(&lfp).map(|_| ()).map_err(|e| e.to_string())
    });
}

#[test]
fn exr_slabs() {
    let dir = tempfile::tempdir().unwrap();
    let lfp = tiny_light_field(dir.path());
    let slab = lfp.join("slab+z.exr");
    let mpath = lfp.join("manifest.json");
    let man: lightfield::slab::Manifest = serde_json::from_slice(&std::fs::read(&mpath).unwrap()).unwrap();
    let seed = std::fs::read(&slab).unwrap();
    // The manifest is made to agree with the mutated file (size and CRC),
    // so that the EXR decoder and the sample checks see every mutation.
    fuzz("exr", &seed, |b| {
        std::fs::write(&slab, b).unwrap();
        let mut m = man.clone();
        m.slabs[0].bytes = b.len() as u64;
        m.slabs[0].crc32 = crc32fast::hash(b);
        m.crc32 = Some(m.checksum());
        std::fs::write(&mpath, serde_json::to_vec(&m).unwrap()).unwrap();
        LightField::load(&lfp).map(|_| ()).map_err(|e| e.to_string())
    });
}

/// A container file with its header's JSON and CRC, for format-aware
/// mutations.
fn split_container(b: &[u8]) -> (Vec<u8>, Vec<u8>) {
    let n = u64::from_le_bytes(b[8..16].try_into().unwrap()) as usize;
    (b[20..20 + n].to_vec(), b[20 + n..].to_vec())
}

fn join_container(magic: &[u8], header: &[u8], data: &[u8]) -> Vec<u8> {
    let mut out = magic.to_vec();
    out.extend((header.len() as u64).to_le_bytes());
    out.extend(crc32fast::hash(header).to_le_bytes());
    out.extend(header);
    out.extend(data);
    out
}

/// Makes every section CRC in a container header agree with the (mutated)
/// data, wherever the header still parses.
fn fix_section_crcs(header: &[u8], data: &[u8]) -> Vec<u8> {
    fn walk(v: &mut serde_json::Value, data: &[u8]) {
        match v {
            serde_json::Value::Object(o) => {
                let (off, len) = (
                    o.get("offset").and_then(|x| x.as_u64()),
                    o.get("bytes").and_then(|x| x.as_u64()),
                );
                if let (Some(off), Some(len), true) = (off, len, o.contains_key("crc32")) {
                    let (a, b) = (off as usize, off.saturating_add(len) as usize);
                    if a <= b && b <= data.len() {
                        o.insert("crc32".into(), crc32fast::hash(&data[a..b]).into());
                    }
                }
                for x in o.values_mut() {
                    walk(x, data);
                }
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(|x| walk(x, data)),
            _ => {}
        }
    }
    match serde_json::from_slice::<serde_json::Value>(header) {
        Ok(mut v) => {
            walk(&mut v, data);
            serde_json::to_vec_pretty(&v).unwrap()
        }
        Err(_) => header.to_vec(),
    }
}

/// Three passes over a container format: raw bytes; the header mutated
/// with its CRC made right; the data mutated with the section CRCs made
/// right.
fn fuzz_container(name: &str, seed: &[u8], load: impl Fn(&[u8]) -> Result<(), String>) {
    let magic = seed[..8].to_vec();
    let (header, data) = split_container(seed);
    fuzz(name, seed, &load);
    fuzz(&format!("{name}+hdr"), &header, |h| {
        load(&join_container(&magic, h, &data))
    });
    fuzz(&format!("{name}+data"), &data, |d| {
        load(&join_container(&magic, &fix_section_crcs(&header, d), d))
    });
}

#[test]
fn lfz_files() {
    let dir = tempfile::tempdir().unwrap();
    let lfp = tiny_light_field(dir.path());
    let field = LightField::load(&lfp).unwrap();
    let params = lightfield::vq::VqParams {
        codebook: 4,
        train: 64,
        ..lightfield::vq::VqParams::default()
    };
    let c = lightfield::vq::compress(&field, &params, "tiny", &NoProgress).unwrap();
    let p = dir.path().join("s.lfz");
    fuzz_container("lfz", &c.encoded.bytes, |b| {
        std::fs::write(&p, b).unwrap();
        lightfield::vq::CompressedLightField::load(&p)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}

#[test]
fn vlf_files() {
    let dir = tempfile::tempdir().unwrap();
    let scene = Scene::load(&data("cornell-box.obj")).unwrap();
    let params = lightfield::vlf::SolveParams {
        n: 4,
        m: 1,
        ..lightfield::vlf::SolveParams::default()
    };
    let v = lightfield::vlf::solve(&scene, "cornell", &params, &NoProgress, &mut |_| {}).unwrap();
    let p = dir.path().join("s.vlf");
    v.save(&lightfield::core::fsio::Output::new(&p, lightfield::vlf::VLF_OUTPUT).unwrap())
        .unwrap();
    let seed = std::fs::read(&p).unwrap();
    fuzz_container("vlf", &seed, |b| {
        std::fs::write(&p, b).unwrap();
        lightfield::vlf::VirtualLightField::load(&p)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}

#[test]
fn geometry_proxies() {
    let dir = tempfile::tempdir().unwrap();
    let lfp = tiny_light_field(dir.path());
    let mut field = LightField::load(&lfp).unwrap();
    // The tiny scene again, as the field's proxy.
    let scene = tiny_scene();
    field
        .keep_proxy_of(&scene, lightfield::slab::ProxyChoice::Exact, false)
        .unwrap();
    let p = dir.path().join("p.lf");
    field
        .save(
            &lightfield::core::fsio::Output::new(&p, lightfield::slab::LIGHT_FIELD).unwrap(),
            "tiny",
        )
        .unwrap();
    let proxy = p.join(lightfield::slab::PROXY_FILE);
    let mpath = p.join("manifest.json");
    let man: lightfield::slab::Manifest = serde_json::from_slice(&std::fs::read(&mpath).unwrap()).unwrap();
    let seed = std::fs::read(&proxy).unwrap();
    // The manifest is made to agree with the mutated proxy file, so that
    // the container and the proxy's own checks see every mutation.
    fuzz_container("proxy", &seed, |b| {
        std::fs::write(&proxy, b).unwrap();
        let mut m = man.clone();
        let e = m.proxy.as_mut().unwrap();
        e.bytes = b.len() as u64;
        e.crc32 = crc32fast::hash(b);
        m.crc32 = Some(m.checksum());
        std::fs::write(&mpath, serde_json::to_vec(&m).unwrap()).unwrap();
        LightField::load(&p).map(|_| ()).map_err(|e| e.to_string())
    });
    // And inside a compressed light field.
    let params = lightfield::vq::VqParams {
        codebook: 4,
        train: 64,
        ..lightfield::vq::VqParams::default()
    };
    let c = lightfield::vq::compress(&field, &params, "tiny", &NoProgress).unwrap();
    let z = dir.path().join("p.lfz");
    fuzz_container("lfz+proxy", &c.encoded.bytes, |b| {
        std::fs::write(&z, b).unwrap();
        lightfield::vq::CompressedLightField::load(&z)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}
