//! `lf`: the classic light field from the shell. Argument parsing, progress
//! display and error reporting only; every capability is a library call.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use lf_core::{Camera, CameraSpec, Filter, ImageFormat, Progress, ViewOptions};
use lf_scene::Scene;
use lf_slab::{LightField, SlabId, SlabParams};
use lf_trace::{PathTracer, RenderParams, TraceParams};

#[derive(Parser)]
#[command(
    name = "lf",
    version,
    about = "Light fields: render scenes, build two-plane light slabs, synthesise novel views"
)]
#[command(
    long_about = "Light fields: render scenes, build two-plane light slabs, synthesise novel views.\n\n\
Typical use on the bundled Cornell box:\n  \
lf build-slabs data/cornell-box.obj -o cornell.lf\n  \
lf view cornell.lf --camera data/cornell-box.camera.json -o view.png\n  \
lf render data/cornell-box.obj --camera data/cornell-box.camera.json -o truth.png"
)]
struct Cli {
    /// Print no progress or summaries (errors and warnings still go to stderr).
    #[arg(long, short, global = true)]
    quiet: bool,
    /// Worker threads (default: all cores).
    #[arg(long, global = true, value_parser = clap::value_parser!(u32).range(1..=1024))]
    threads: Option<u32>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Path-trace a view of a scene directly (the ground truth for light-field views).
    Render(RenderArgs),
    /// Ray-trace a scene into a light field of up to six two-plane slabs.
    BuildSlabs(BuildArgs),
    /// Print a light field's parameters, file sizes and memory need.
    Info(InfoArgs),
    /// Synthesise a novel view from a light field.
    View(ViewArgs),
}

/// A camera from a file and/or flags (flags override the file).
#[derive(Args, Clone)]
struct CameraArgs {
    /// Camera file (JSON: eye, target, up, vfov_deg, width, height, aperture, focus_distance).
    #[arg(long)]
    camera: Option<PathBuf>,
    /// Eye position, x,y,z (scene units).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    eye: Option<[f32; 3]>,
    /// Point looked at, x,y,z.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    target: Option<[f32; 3]>,
    /// Up vector, x,y,z (default 0,1,0).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    up: Option<[f32; 3]>,
    /// Vertical field of view in degrees (default 39.3).
    #[arg(long)]
    fov: Option<f32>,
    /// Image size WIDTHxHEIGHT (default 512x512).
    #[arg(long, value_parser = parse_size)]
    size: Option<(u32, u32)>,
    /// Lens radius for depth of field (0: pinhole).
    #[arg(long)]
    aperture: Option<f32>,
    /// Distance of the plane in focus (default: eye to target).
    #[arg(long)]
    focus: Option<f32>,
}

#[derive(Args)]
struct RenderArgs {
    /// Scene (Wavefront OBJ with its MTL).
    scene: PathBuf,
    #[command(flatten)]
    camera: CameraArgs,
    /// Output image: .exr (linear RGB + Z) or .png (8-bit sRGB).
    #[arg(short, long)]
    output: PathBuf,
    /// Paths per pixel.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=lf_trace::MAX_SPP as i64))]
    spp: u32,
    #[command(flatten)]
    trace: TraceArgs,
    /// Exposure multiplier for PNG output.
    #[arg(long, default_value_t = 1.0)]
    exposure: f32,
}

#[derive(Args)]
struct TraceArgs {
    /// Random seed; the output is a function of the inputs and the seed alone.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Maximum bounces per path.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(0..=lf_slab::MAX_DEPTH as i64))]
    max_depth: u32,
}

#[derive(Args)]
struct BuildArgs {
    /// Scene (Wavefront OBJ with its MTL).
    scene: PathBuf,
    /// Output light field (a directory: manifest.json + one EXR per slab).
    #[arg(short, long)]
    output: PathBuf,
    /// st grid resolution M (camera positions per side of each slab).
    #[arg(long, default_value_t = 16)]
    st: u32,
    /// uv grid resolution N (pixels per side of each st image).
    #[arg(long, default_value_t = 128)]
    uv: u32,
    /// Paths per sample, jittered over the sample's 4D footprint.
    #[arg(long, default_value_t = 8)]
    spp: u32,
    /// Slabs to build: a comma-separated list of +x,-x,+y,-y,+z,-z, or `all`.
    #[arg(long, default_value = "all", value_parser = parse_slabs)]
    slabs: SlabList,
    #[command(flatten)]
    trace: TraceArgs,
}

#[derive(Args)]
struct InfoArgs {
    /// Light field directory.
    light_field: PathBuf,
    /// Print JSON for scripts.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum Interp {
    /// The nearest stored sample.
    Nearest,
    /// Quadrilinear over the 16 neighbouring samples in (s, t, u, v).
    Quadrilinear,
}

#[derive(Args)]
struct ViewArgs {
    /// Light field directory (from `lf build-slabs`).
    light_field: PathBuf,
    #[command(flatten)]
    camera: CameraArgs,
    /// Output image: .exr (linear RGB + Z) or .png (8-bit sRGB).
    #[arg(short, long)]
    output: PathBuf,
    /// Reconstruction filter.
    #[arg(long, value_enum, default_value = "quadrilinear")]
    interp: Interp,
    /// Lens samples per pixel when the camera has an aperture.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..=4096))]
    lens_samples: u32,
    /// Exposure multiplier for PNG output.
    #[arg(long, default_value_t = 1.0)]
    exposure: f32,
}

fn parse_vec3(s: &str) -> Result<[f32; 3], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("`{s}` is not three comma-separated numbers (x,y,z)"))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([*x, *y, *z]),
        _ => Err(format!("`{s}` is not three finite comma-separated numbers (x,y,z)")),
    }
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT"))?;
    let p = |x: &str| {
        x.trim()
            .parse::<u32>()
            .map_err(|_| format!("`{s}` is not WIDTHxHEIGHT"))
    };
    Ok((p(w)?, p(h)?))
}

/// A list of slabs, parsed as one argument.
#[derive(Clone)]
struct SlabList(Vec<SlabId>);

fn parse_slabs(s: &str) -> Result<SlabList, String> {
    SlabId::parse_list(s).map(SlabList)
}

/// A terminal progress bar with ETA, as a library [`Progress`].
struct Bar(ProgressBar);

impl Bar {
    fn new(quiet: bool) -> Bar {
        let pb = ProgressBar::with_draw_target(
            None,
            if quiet {
                ProgressDrawTarget::hidden()
            } else {
                ProgressDrawTarget::stderr()
            },
        );
        Bar(pb)
    }
}

impl Progress for Bar {
    fn start(&self, phase: &str, total: u64) {
        self.0.set_style(
            ProgressStyle::with_template("{prefix:>8} [{bar:40}] {pos}/{len} {percent}% {elapsed_precise} ETA {eta}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        self.0.set_prefix(phase.to_string());
        self.0.set_length(total);
        self.0.set_position(0);
        self.0.reset_eta();
    }
    fn advance(&self, n: u64) {
        self.0.inc(n);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

struct Ctx {
    quiet: bool,
}

impl Ctx {
    fn note(&self, msg: impl std::fmt::Display) {
        if !self.quiet {
            eprintln!("{msg}");
        }
    }
}

fn warn(msg: impl std::fmt::Display) {
    eprintln!("lf: warning: {msg}");
}

/// Fails early, before long work, if `path` cannot be an output: its
/// directory must exist.
fn check_output_dir(path: &Path) -> Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        bail!(
            "cannot write {}: directory {} does not exist",
            path.display(),
            dir.display()
        );
    }
    Ok(())
}

fn resolve_camera(args: &CameraArgs) -> Result<Camera> {
    let base = match &args.camera {
        Some(p) => CameraSpec::from_file(p)?,
        None => CameraSpec::default(),
    };
    let flags = CameraSpec {
        eye: args.eye,
        target: args.target,
        up: args.up,
        vfov_deg: args.fov,
        width: args.size.map(|s| s.0),
        height: args.size.map(|s| s.1),
        aperture: args.aperture,
        focus_distance: args.focus,
    };
    let spec = base.overridden_by(&flags);
    if spec.eye.is_none() && args.camera.is_none() {
        bail!("no camera: give --camera FILE, or at least --eye X,Y,Z and --target X,Y,Z");
    }
    Ok(Camera::new(&spec.resolve()?))
}

fn load_scene(path: &Path) -> Result<Scene> {
    let scene = Scene::load(path)?;
    for w in &scene.report.warnings {
        warn(format!("{}: {w}", path.display()));
    }
    Ok(scene)
}

fn render(ctx: &Ctx, a: &RenderArgs) -> Result<()> {
    ImageFormat::from_path(&a.output)?;
    check_output_dir(&a.output)?;
    let camera = resolve_camera(&a.camera)?;
    // Film and per-row buffers: radiance and depth, twice.
    lf_core::check_memory(camera.width as u64 * camera.height as u64 * 32, "this image")?;
    let scene = load_scene(&a.scene)?;
    let tracer = PathTracer::new(
        &scene,
        TraceParams {
            max_depth: a.trace.max_depth,
            ..TraceParams::default()
        },
    );
    let start = Instant::now();
    let (film, stats) = lf_trace::render(
        &tracer,
        &camera,
        &RenderParams {
            spp: a.spp,
            seed: a.trace.seed,
        },
        &Bar::new(ctx.quiet),
    );
    let secs = start.elapsed().as_secs_f64();
    film.write(&a.output, a.exposure)?;
    ctx.note(format!(
        "rendered {}x{} at {} spp in {:.2} s ({:.2} M paths/s, {:.2} M rays/s) -> {}",
        camera.width,
        camera.height,
        a.spp,
        secs,
        stats.paths as f64 / secs / 1e6,
        stats.rays as f64 / secs / 1e6,
        a.output.display()
    ));
    Ok(())
}

fn build_slabs(ctx: &Ctx, a: &BuildArgs) -> Result<()> {
    let params = SlabParams {
        st: a.st,
        uv: a.uv,
        spp: a.spp,
        seed: a.trace.seed,
        trace: TraceParams {
            max_depth: a.trace.max_depth,
            ..TraceParams::default()
        },
        slabs: a.slabs.0.clone(),
    };
    params.validate()?;
    check_output_dir(&a.output)?;
    let scene = load_scene(&a.scene)?;
    ctx.note(format!(
        "building {} slab(s) of st {}² × uv {}² at {} spp: {} samples, {} in memory",
        params.slabs.len(),
        params.st,
        params.uv,
        params.spp,
        params.samples_per_slab() * params.slabs.len() as u64,
        lf_core::human_bytes(params.memory_bytes())
    ));
    let start = Instant::now();
    let (field, stats) = lf_slab::build_light_field(&scene, &params, &Bar::new(ctx.quiet))?;
    let secs = start.elapsed().as_secs_f64();
    field
        .save(&a.output, &a.scene.display().to_string())
        .with_context(|| format!("writing {}", a.output.display()))?;
    ctx.note(format!(
        "built in {:.2} s ({:.2} M paths/s, {:.2} M rays/s) -> {}",
        secs,
        stats.paths as f64 / secs / 1e6,
        stats.rays as f64 / secs / 1e6,
        a.output.display()
    ));
    Ok(())
}

fn info(a: &InfoArgs) -> Result<()> {
    let i = LightField::info(&a.light_field)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&i)?);
        return Ok(());
    }
    let hb = lf_core::human_bytes;
    println!("light field   {}", a.light_field.display());
    println!("format        lf-slabs version {}", i.version);
    println!("scene         {}", i.scene);
    println!("st × uv       {}² × {}²", i.st, i.uv);
    println!("paths/sample  {} (seed {}, max depth {})", i.spp, i.seed, i.max_depth);
    println!("slabs         {}", i.slabs.join(" "));
    println!("samples       {}", i.samples);
    for (s, b) in i.slabs.iter().zip(&i.slab_file_bytes) {
        println!("  slab {s:<3}    {}", hb(*b));
    }
    println!("on disk       {}", hb(i.total_file_bytes));
    println!("in memory     {}", hb(i.memory_bytes));
    println!(
        "raw RGB24     {} ({:.2}:1 on disk)",
        hb(i.raw_rgb24_bytes),
        i.raw_rgb24_bytes as f64 / i.total_file_bytes.max(1) as f64
    );
    println!("scene box     {:?} .. {:?}", i.box_min, i.box_max);
    Ok(())
}

fn view(ctx: &Ctx, a: &ViewArgs) -> Result<()> {
    ImageFormat::from_path(&a.output)?;
    check_output_dir(&a.output)?;
    let camera = resolve_camera(&a.camera)?;
    lf_core::check_memory(camera.width as u64 * camera.height as u64 * 16, "this image")?;
    let field = LightField::load(&a.light_field)?;
    if !field.represents_viewpoint(camera.eye) {
        warn(format!(
            "the camera eye {} is inside the scene's box {:?}..{:?}: a light field only represents views from outside the scene's convex hull, so this view is not valid",
            camera.eye, field.bounds.min, field.bounds.max
        ));
    }
    let filter = match a.interp {
        Interp::Nearest => Filter::Nearest,
        Interp::Quadrilinear => Filter::Linear,
    };
    let start = Instant::now();
    let film = lf_core::render_field(
        &field,
        &camera,
        &ViewOptions {
            filter,
            lens_samples: a.lens_samples,
            ..ViewOptions::default()
        },
    );
    let secs = start.elapsed().as_secs_f64();
    film.write(&a.output, a.exposure)?;
    ctx.note(format!(
        "view {}x{} ({}) in {:.1} ms -> {}",
        camera.width,
        camera.height,
        filter.name(),
        secs * 1e3,
        a.output.display()
    ));
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Some(n) = cli.threads {
        if let Err(e) = rayon::ThreadPoolBuilder::new().num_threads(n as usize).build_global() {
            eprintln!("lf: error: cannot start {n} threads: {e}");
            return ExitCode::FAILURE;
        }
    }
    let ctx = Ctx { quiet: cli.quiet };
    let r = match &cli.command {
        Command::Render(a) => render(&ctx, a),
        Command::BuildSlabs(a) => build_slabs(&ctx, a),
        Command::Info(a) => info(a),
        Command::View(a) => view(&ctx, a),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lf: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
