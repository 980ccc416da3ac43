//! `vlf`: the virtual light field from the command line — solve a scene in
//! ray space, view it from anywhere, inspect it, export it as light slabs.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

#[path = "common.rs"]
mod common;
use common::*;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use lf_core::{Filter, ViewOptions};
use lf_slab::{SlabId, SlabParams};
use lf_vlf::{NormalizeMode, SolveParams, VirtualLightField};

#[derive(Parser)]
#[command(
    name = "vlf",
    version,
    about = "Virtual light fields: global illumination computed in a discrete ray space, viewed from anywhere"
)]
#[command(
    long_about = "Virtual light fields: global illumination computed in a discrete ray space, viewed from anywhere.\n\n\
The scene is rendered into n×n parallel rays in each of D(m) = 1 + 3R(R+1)/2 directions (R = 2^(m-1)), \
light is propagated along those rays until it settles, and any view — inside the scene too — is formed from \
the solved field: by default each pixel's ray is traced against the scene the file embeds and the hit is \
shaded from the surface elements around it (--interp exact); --interp nearest and quadrilinear are lookups \
per pixel whose cost does not depend on the scene.\n\n\
Typical use on the bundled scenes:\n  \
vlf solve data/sphereman.obj -o sphereman.vlf\n  \
vlf view sphereman.vlf --camera data/sphereman.camera.json -o view.png\n  \
vlf view sphereman.vlf --camera data/sphereman.camera.json --aperture 0.2 -o dof.png\n  \
vlf walk sphereman.vlf --camera data/sphereman.camera.json\n  \
vlf info sphereman.vlf\n  \
vlf solve data/cornell-box.obj -n 128 -m 6 -o cornell.vlf --camera data/cornell-box.camera.json --image cornell.png\n  \
vlf export-slabs cornell.vlf -o cornell.lf && lf view cornell.lf --camera data/cornell-box.camera.json -o slabs.png"
)]
struct Cli {
    #[command(flatten)]
    global: GlobalArgs,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene into the ray space and propagate light to equilibrium.
    Solve(SolveArgs),
    /// Synthesise a view (or a camera path) from a solved virtual light field.
    View(ViewArgs),
    /// Describe a .vlf file: parameters, counts, memory, normalisation, convergence.
    Info(InfoArgs),
    /// Fill a two-plane light field from a solved virtual light field, for `lf view` and `lf compress`.
    ExportSlabs(ExportArgs),
    /// Walk through a solved virtual light field in real time, in a window (or replay a camera path).
    #[command(
        long_about = "Walk through a solved virtual light field in real time: a window that images the field at its \
    own size on every core, a lookup per pixel, from anywhere (inside the scene too). While the view moves the \
    resolution drops until a frame fits 1/40 s; when it stops, the full-resolution frame follows.\n\n\
    Without --camera the view starts outside the scene, looking at its centre, at 1280x720; the camera \
    flags (--eye, --fov, --size, ...) adjust that start.\n\n\
    With --script the viewer takes no input: it replays a camera path (or a camera) for --frames frames and \
    exits, saving the last one with --screenshot; --headless does it without a window."
    )]
    Walk(WalkCmd),
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Normalize {
    /// Scale and centre the scene into the unit ball.
    Fit,
    /// Take the scene as it is (it must lie inside the unit ball).
    None,
}

#[derive(Args)]
#[command(
    after_help = "Memory grows with n² and D(m): about 18 bytes per ray–surface intersection at the peak of a solve, 72 more on mirrors and glass \
(the tool reports its estimate and refuses what the machine cannot hold). The error of a view is dominated by m.\n\n\
Progress: counting and scan-converting subfields, finding surface elements, then one line per propagation cycle \
(unshot power left, absorbed and escaped power, time)."
)]
struct SolveArgs {
    /// Scene (Wavefront OBJ with its MTL).
    scene: PathBuf,
    /// Grid: n×n parallel rays per direction.
    #[arg(short, default_value_t = 160)]
    n: u32,
    /// Directions: D(m) = 1 + 3R(R+1)/2 with R = 2^(m-1) (m = 6: 1585).
    #[arg(short, default_value_t = 6)]
    m: u32,
    /// Output .vlf file.
    #[arg(short, long)]
    output: PathBuf,
    /// Most propagation cycles.
    #[arg(long, default_value_t = 100)]
    cycles: u32,
    /// Stop when the unshot power left is below this fraction of the emitted power.
    #[arg(long, default_value_t = 1e-3)]
    tolerance: f64,
    /// How the scene is placed into the unit ball.
    #[arg(long, value_enum, default_value_t = Normalize::Fit)]
    normalize: Normalize,
    #[command(flatten)]
    camera: CameraArgs,
    /// Also render this view straight away (.png or .exr; needs a camera), as `vlf view` renders an image (4×4 rays per pixel).
    #[arg(long)]
    image: Option<PathBuf>,
    /// Reconstruction for --image [default: exact].
    #[arg(long, value_enum)]
    interp: Option<Interp>,
    #[command(flatten)]
    exact: ExactArgs,
    /// Exposure multiplier for PNG output (finite and > 0).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    exposure: f32,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Interp {
    /// Trace each ray against the embedded scene; shade the exact hit from the surface elements around it (sharp edges, smooth shading).
    Exact,
    /// The nearest discrete ray (blocky; constant time whatever the scene).
    Nearest,
    /// Interpolate across the 16 neighbouring rays: 2 rings × 2 azimuths of direction, 2×2 grid rays each (soft; constant time).
    Quadrilinear,
}

impl Interp {
    fn filter(self) -> Filter {
        match self {
            Interp::Exact => Filter::Exact,
            Interp::Nearest => Filter::Nearest,
            Interp::Quadrilinear => Filter::Linear,
        }
    }
}

/// How exact-visibility views shade.
#[derive(Args, Clone, Copy)]
struct ExactArgs {
    /// For --interp exact: radius, in cells of the ray grid, of the filter over the surface elements that shade a hit (1: the four nearest rays; larger is smoother, softer at shadow edges).
    #[arg(long, default_value_t = lf_vlf::DEFAULT_SMOOTH)]
    smooth: u32,
    /// For --interp exact: final-gather rays per diffuse hit over its hemisphere, each shaded at its own exact hit (0: none; slow, and noisy below a few hundred).
    #[arg(long, default_value_t = 0)]
    gather: u32,
}

/// The filter asked for, or exact where the field carries its scene and
/// quadrilinear (with a note) where it does not; an explicit `exact` on a
/// field without a scene, or --gather with another filter, is refused.
fn choose_filter(
    ctx: &Ctx,
    vlf: &mut VirtualLightField,
    interp: Option<Interp>,
    exact: ExactArgs,
    path: &Path,
) -> Result<Filter> {
    let has_scene = vlf.scene().is_some();
    let filter = match interp {
        Some(Interp::Exact) | None if has_scene => Filter::Exact,
        Some(Interp::Exact) => bail!(
            "{}: --interp exact needs the scene, which this file (format version {}) does not carry; solve the scene again to embed it, or use --interp quadrilinear or nearest",
            path.display(),
            vlf.info.version
        ),
        None => {
            ctx.note(format!(
                "{}: format version {} carries no scene, so exact visibility is not available; using quadrilinear lookups (solve again to embed the scene)",
                path.display(),
                vlf.info.version
            ));
            Filter::Linear
        }
        Some(i) => i.filter(),
    };
    if exact.gather > 0 && filter != Filter::Exact {
        bail!("--gather applies to --interp exact only");
    }
    if exact.smooth != lf_vlf::DEFAULT_SMOOTH && filter != Filter::Exact {
        bail!("--smooth applies to --interp exact only");
    }
    vlf.set_exact_options(lf_vlf::ExactOptions {
        gather: exact.gather,
        radius: exact.smooth,
        ..vlf.exact_options()
    })?;
    if filter == Filter::Exact {
        let start = Instant::now();
        let bytes = vlf.prepare_exact();
        ctx.note(format!(
            "surface cache for exact visibility (smooth {}): {} in {:.2} s",
            exact.smooth,
            lf_core::human_bytes(bytes),
            start.elapsed().as_secs_f64()
        ));
    }
    Ok(filter)
}

#[derive(Args)]
#[command(
    after_help = "The camera may be anywhere, inside the scene too. Rays whose line misses the ray space \
get black. Lens settings (--aperture, --focus) change nothing in the solution: each view is a fresh lookup."
)]
struct ViewArgs {
    /// Solved virtual light field (.vlf, from `vlf solve`).
    vlf: PathBuf,
    #[command(flatten)]
    camera: CameraArgs,
    /// Camera path (JSON keyframes, docs/FORMAT.md) to render as frames instead of one view.
    #[arg(long, conflicts_with_all = ["camera", "eye", "target", "up", "fov", "aperture", "focus", "shift", "quilt"])]
    path: Option<PathBuf>,
    /// Output: an image (.exr linear RGB + Z, or .png 8-bit sRGB); with --path, a directory.
    #[arg(short, long)]
    output: PathBuf,
    /// Reconstruction [default: exact where the file carries its scene, else quadrilinear].
    #[arg(long, value_enum)]
    interp: Option<Interp>,
    #[command(flatten)]
    exact: ExactArgs,
    /// Exposure multiplier for PNG output (finite and > 0).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    exposure: f32,
    /// Rays per pixel: S×S sub-pixel positions averaged (a box filter, as `lf render` uses), which removes the staircase along edges at S² times the cost [default: 4 for an image, 1 for a camera path].
    #[arg(long)]
    supersample: Option<u32>,
    #[command(flatten)]
    quilt: QuiltArgs,
}

#[derive(Args)]
struct InfoArgs {
    /// A .vlf file.
    vlf: PathBuf,
    /// Print the whole header as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
#[command(
    after_help = "Each slab sample is the mean of --samples lookups of the virtual light field through its \
uv cell from its st node; depth is the distance to the surface seen along the node's line. The result is an \
ordinary light field directory: `lf view`, `lf refocus` and `lf compress` take it."
)]
struct ExportArgs {
    /// Solved virtual light field (.vlf).
    vlf: PathBuf,
    /// Output light field directory.
    #[arg(short, long)]
    output: PathBuf,
    /// st grid resolution (camera plane) per slab.
    #[arg(long, default_value_t = 16)]
    st: u32,
    /// uv grid resolution (image plane) per slab.
    #[arg(long, default_value_t = 128)]
    uv: u32,
    /// Lookups per sample, spread over its uv cell.
    #[arg(long, default_value_t = 4)]
    samples: u32,
    /// Slabs to fill, comma-separated, of +x,-x,+y,-y,+z,-z (default: all six).
    #[arg(long, value_parser = parse_slab_list)]
    slabs: Option<SlabList>,
    /// Reconstruction used for the lookups [default: exact where the file carries its scene, else quadrilinear].
    #[arg(long, value_enum)]
    interp: Option<Interp>,
    #[command(flatten)]
    exact: ExactArgs,
    /// Fill only shard I of N (1 <= I <= N): a run of the slabs' st rows,
    /// balanced by estimated cost, written to the shard file -o; `lf merge`
    /// joins the N shards into the light field, identical to the unsharded
    /// export.
    #[arg(long, value_name = "I/N", value_parser = parse_shard)]
    shard: Option<lf_core::shard::ShardSpec>,
}

#[derive(Clone)]
struct SlabList(Vec<SlabId>);

fn parse_slab_list(s: &str) -> Result<SlabList, String> {
    SlabId::parse_list(s).map(SlabList)
}

fn load_vlf(path: &Path) -> Result<VirtualLightField> {
    Ok(VirtualLightField::load(path)?)
}

fn solve(ctx: &Ctx, a: &SolveArgs) -> Result<()> {
    let out = ctx.output(&a.output, lf_vlf::VLF_OUTPUT, &[&a.scene])?;
    let camera = match &a.image {
        Some(img) => {
            let mut inputs = vec![a.scene.as_path()];
            inputs.extend(a.camera.camera.as_deref());
            let img_out = image_output(ctx, img, &inputs)?;
            img_out.check_distinct(&out)?;
            lf_core::check_exposure(a.exposure)?;
            Some((resolve_camera(&a.camera)?, img_out))
        }
        None => {
            if a.camera.camera.is_some() || a.camera.eye.is_some() {
                bail!("a camera was given without --image: add --image out.png to render it straight away");
            }
            None
        }
    };
    let mut outs = vec![&out];
    outs.extend(camera.as_ref().map(|c| &c.1));
    let scene = load_scene(&a.scene, &outs)?;
    let params = SolveParams {
        n: a.n,
        m: a.m,
        cycles: a.cycles,
        tolerance: a.tolerance,
        normalize: match a.normalize {
            Normalize::Fit => NormalizeMode::Fit,
            Normalize::None => NormalizeMode::None,
        },
    };
    if lf_vlf::N_RANGE.contains(&a.n) && lf_vlf::M_RANGE.contains(&a.m) {
        let est = lf_vlf::estimate(&scene, &params);
        ctx.note(format!(
            "solving {} ({} triangles) with n = {}, m = {}: {} directions, {} rays, about {} intersections, about {} of memory",
            a.scene.display(),
            scene.triangles().len(),
            a.n,
            a.m,
            est.directions,
            est.rays,
            est.tints,
            lf_core::human_bytes(est.memory_bytes)
        ));
    }
    let bar = Bar::new(ctx.quiet);
    let name = a
        .scene
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let quiet = ctx.quiet;
    let vlf = lf_vlf::solve(&scene, &name, &params, &bar, &mut |c| {
        if !quiet {
            bar.0.suspend(|| {
                to_stderr(format_args!(
                    "cycle {:>3}: {:>3} objects, unshot {:>9.5} %, absorbed {:>8.4} %, escaped {:>8.4} %, {:.2} s",
                    c.cycle,
                    c.objects,
                    100.0 * c.unshot,
                    100.0 * c.absorbed,
                    100.0 * c.escaped,
                    c.seconds
                ))
            });
        }
    })?;
    for w in &vlf.info.warnings {
        warn(w);
    }
    let i = &vlf.info;
    ctx.note(format!(
        "{} intersections, {} surface elements; scan {:.2} s, elements {:.2} s, propagation {:.2} s ({} cycles), total {:.2} s",
        i.t_intersections,
        i.elements,
        i.scan_seconds,
        i.element_seconds,
        i.propagate_seconds,
        i.convergence.len().saturating_sub(1),
        i.total_seconds
    ));
    let bytes = vlf
        .save(&out)
        .with_context(|| format!("writing {}", a.output.display()))?;
    ctx.note(format!("-> {} ({})", a.output.display(), lf_core::human_bytes(bytes)));
    if let Some((camera, img)) = &camera {
        let mut vlf = vlf;
        let filter = choose_filter(ctx, &mut vlf, a.interp, a.exact, &a.output)?;
        render_one(ctx, &vlf, camera, filter, IMAGE_SUPERSAMPLE, a.exposure, img)?;
    }
    Ok(())
}

fn render_one(
    ctx: &Ctx,
    vlf: &VirtualLightField,
    camera: &lf_core::Camera,
    filter: Filter,
    supersample: u32,
    exposure: f32,
    out: &lf_core::fsio::Output,
) -> Result<()> {
    lf_core::check_image_memory(camera.width, camera.height, "this image")?;
    let start = Instant::now();
    let film = lf_core::render_field(
        vlf,
        camera,
        &ViewOptions {
            filter,
            pixel_samples: supersample,
            ..ViewOptions::default()
        },
    );
    let secs = start.elapsed().as_secs_f64();
    film.write(out, exposure)?;
    let gather = vlf.exact_options().gather;
    ctx.note(format!(
        "view {}x{} ({}{}{}) in {:.1} ms -> {}",
        camera.width,
        camera.height,
        filter.name(),
        if filter == Filter::Exact && gather > 0 {
            format!(", gather {gather}")
        } else {
            String::new()
        },
        if supersample > 1 {
            format!(", {supersample}x{supersample} rays per pixel")
        } else {
            String::new()
        },
        secs * 1e3,
        out.path().display()
    ));
    Ok(())
}

/// The default `--supersample` of a still image.
const IMAGE_SUPERSAMPLE: u32 = lf_core::STILL_PIXEL_SAMPLES;

fn view(ctx: &Ctx, a: &ViewArgs) -> Result<()> {
    let supersample = check_supersample(
        a.supersample
            .unwrap_or(if a.path.is_some() { 1 } else { IMAGE_SUPERSAMPLE }),
    )?;
    if let Some(path_file) = &a.path {
        let out = ctx.output(&a.output, lf_core::fsio::FRAMES, &[&a.vlf, path_file])?;
        lf_core::check_exposure(a.exposure)?;
        let mut path = lf_core::CameraPath::from_file(path_file)?;
        if let Some((w, h)) = a.camera.size {
            path = path.with_size(w, h)?;
        }
        let mut vlf = load_vlf(&a.vlf)?;
        let filter = choose_filter(ctx, &mut vlf, a.interp, a.exact, &a.vlf)?;
        let stats = lf_core::render_path(
            &vlf,
            &path,
            &ViewOptions {
                filter,
                pixel_samples: supersample,
                ..ViewOptions::default()
            },
            a.exposure,
            &out,
            &Bar::new(ctx.quiet),
        )
        .with_context(|| format!("writing {}", a.output.display()))?;
        ctx.note(format!(
            "{} frames in {:.2} s: {:.1} frames/s synthesised -> {}",
            stats.frames,
            stats.total_seconds,
            stats.render_fps(),
            a.output.display()
        ));
        return Ok(());
    }
    let mut inputs = vec![a.vlf.as_path()];
    inputs.extend(a.camera.camera.as_deref());
    if let Some(layout) = a.quilt.layout()? {
        let base = resolve_camera_spec(&a.camera)?;
        let mut vlf = load_vlf(&a.vlf)?;
        let filter = choose_filter(ctx, &mut vlf, a.interp, a.exact, &a.vlf)?;
        let opts = ViewOptions {
            filter,
            pixel_samples: supersample,
            ..ViewOptions::default()
        };
        write_quilt(ctx, &layout, &base, &a.output, &inputs, a.exposure, &|cam| {
            lf_core::render_field(&vlf, cam, &opts)
        })?;
        return Ok(());
    }
    let out = image_output(ctx, &a.output, &inputs)?;
    lf_core::check_exposure(a.exposure)?;
    let camera = resolve_camera(&a.camera)?;
    let mut vlf = load_vlf(&a.vlf)?;
    let filter = choose_filter(ctx, &mut vlf, a.interp, a.exact, &a.vlf)?;
    render_one(ctx, &vlf, &camera, filter, supersample, a.exposure, &out)
}

#[derive(Args)]
#[command(
    after_help = walk_help(&[
        "vlf walk sphereman.vlf --camera data/sphereman.camera.json --size 1280x720",
        "vlf walk sphereman.vlf --script data/sphereman.camera.json --frames 100 --headless",
    ], [true, true, false, true])
)]
struct WalkCmd {
    /// Solved virtual light field (.vlf, from `vlf solve`).
    vlf: PathBuf,
    #[command(flatten)]
    walk: WalkArgs,
    /// Reconstruction to start with (1, 2 and 4 switch in the window) [default: exact where the file carries its scene, else quadrilinear].
    #[arg(long, value_enum)]
    interp: Option<Interp>,
    #[command(flatten)]
    exact: ExactArgs,
}

fn walk(ctx: &Ctx, a: &WalkCmd) -> Result<()> {
    let shot = check_walk_args(ctx, &a.walk, &a.vlf)?;
    let mut vlf = load_vlf(&a.vlf)?;
    let filter = choose_filter(ctx, &mut vlf, a.interp, a.exact, &a.vlf)?;
    let label = a.vlf.display().to_string();
    let walk_field = lf_walk::WalkField {
        field: &vlf,
        label: &label,
        bounds: vlf.bounds(),
    };
    common::walk(ctx, &a.walk, shot.as_ref(), &walk_field, filter, None)
}

fn info(a: &InfoArgs) -> Result<()> {
    let mut o = Stdout::open()?;
    let i = VirtualLightField::verify(&a.vlf)?;
    if a.json {
        outln!(o, "{}", serde_json::to_string_pretty(&i)?);
        return o.finish();
    }
    let field_bytes = i.view_memory_bytes();
    outln!(
        o,
        "{}: virtual light field of {} (format version {})",
        a.vlf.display(),
        i.scene,
        i.version
    );
    outln!(
        o,
        "  n {}, m {}: {} directions, {} rays, {} T-intersections ({:.2} per ray), {} surface elements",
        i.n,
        i.m,
        i.directions,
        i.rays,
        i.t_intersections,
        i.t_intersections as f64 / i.rays as f64,
        i.elements
    );
    outln!(
        o,
        "  memory: {} to view, about {} to solve",
        lf_core::human_bytes(field_bytes),
        lf_core::human_bytes(i.solve_memory_bytes)
    );
    outln!(
        o,
        "  views: {}",
        if i.version >= 3 {
            "exact visibility (the scene is embedded), nearest, quadrilinear"
        } else {
            "nearest, quadrilinear (no embedded scene: solve again for exact visibility)"
        }
    );
    outln!(
        o,
        "  normalisation ({}): p -> (p - [{}, {}, {}]) x {}; scene bounds {}",
        match i.normalize {
            NormalizeMode::Fit => "fit",
            NormalizeMode::None => "none",
        },
        i.center[0],
        i.center[1],
        i.center[2],
        i.scale,
        show_box(i.bounds_min, i.bounds_max)
    );
    outln!(o, "  objects:");
    for obj in &i.objects {
        outln!(
            o,
            "    {:<24} {:>7} triangles {:>12} T-intersections",
            obj.name,
            obj.triangles,
            obj.t_intersections
        );
    }
    outln!(
        o,
        "  solve: scan {:.2} s, elements {:.2} s, propagation {:.2} s, total {:.2} s; {} (tolerance {}, at most {} cycles)",
        i.scan_seconds,
        i.element_seconds,
        i.propagate_seconds,
        i.total_seconds,
        if i.converged { "converged" } else { "not converged" },
        i.tolerance,
        i.cycles_limit
    );
    outln!(o, "  cycle  objects      unshot    absorbed     escaped    seconds");
    for c in &i.convergence {
        outln!(
            o,
            "  {:>5} {:>8} {:>10.5}% {:>10.4}% {:>10.4}% {:>10.3}",
            c.cycle,
            c.objects,
            100.0 * c.unshot,
            100.0 * c.absorbed,
            100.0 * c.escaped,
            c.seconds
        );
    }
    for w in &i.warnings {
        outln!(o, "  warning: {w}");
    }
    o.finish()
}

fn export_slabs(ctx: &Ctx, a: &ExportArgs) -> Result<()> {
    let out = match a.shard {
        Some(_) => {
            check_shard_name(&a.output)?;
            ctx.output(&a.output, lf_core::shard::SHARD_OUTPUT, &[&a.vlf])?
        }
        None => ctx.output(&a.output, lf_slab::LIGHT_FIELD, &[&a.vlf])?,
    };
    let params = SlabParams {
        st: a.st,
        uv: a.uv,
        spp: a.samples,
        slabs: a.slabs.as_ref().map_or(SlabId::ALL.to_vec(), |s| s.0.clone()),
        ..SlabParams::default()
    };
    params.validate().map_err(|e| match e {
        lf_slab::SlabError::Param { name: "spp", message } => anyhow::anyhow!("--samples: {message}"),
        e => as_flag(e),
    })?;
    let mut vlf = load_vlf(&a.vlf)?;
    let filter = choose_filter(ctx, &mut vlf, a.interp, a.exact, &a.vlf)?;
    let name = format!("{} (from {})", vlf.info.scene, a.vlf.display());
    if let Some(spec) = a.shard {
        let build = lf_slab::shard::ShardedBuild {
            source: lf_slab::shard::ShardSource::Field {
                field: &vlf,
                bounds: vlf.bounds(),
                filter,
            },
            name,
            checksum: lf_core::shard::container_fingerprint(&a.vlf, &lf_vlf::VLF)?,
            producer: producer(),
            // As sample_light_field: lookups are not denoised.
            params: SlabParams {
                denoise: lf_slab::Denoise::NONE,
                own_surface: false,
                ..params
            },
            proxy: vlf.scene().map(|s| (s, lf_slab::ProxyChoice::Exact, false)),
        };
        let r = lf_slab::shard::build_shard(&build, spec, &out, &Bar::new(ctx.quiet))
            .with_context(|| format!("writing {}", a.output.display()))?;
        ctx.note(shard_note(spec, &r, "slab st rows", &a.output));
        return Ok(());
    }
    let start = Instant::now();
    let mut field = lf_slab::sample_light_field(&vlf, vlf.bounds(), filter, &params, &Bar::new(ctx.quiet))?;
    let secs = start.elapsed().as_secs_f64();
    // The embedded scene is the exact geometry proxy of the light field
    // (it is in the field's own units, as the slabs are).
    if let Some(scene) = vlf.scene() {
        let triangles = field.keep_proxy_of(scene, lf_slab::ProxyChoice::Exact, false)?;
        ctx.note(format!(
            "geometry proxy: the solved scene's {triangles} triangles (exact depth for depth-corrected views)"
        ));
    }
    field
        .save(&out, &name)
        .with_context(|| format!("writing {}", a.output.display()))?;
    ctx.note(format!(
        "{} slab(s) of st {} × uv {} filled in {:.2} s -> {}",
        field.slabs.len(),
        a.st,
        a.uv,
        secs,
        a.output.display()
    ));
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    run(&cli.global, |ctx| match &cli.command {
        Command::Solve(a) => solve(ctx, a),
        Command::View(a) => view(ctx, a),
        Command::Info(a) => info(a),
        Command::ExportSlabs(a) => export_slabs(ctx, a),
        Command::Walk(a) => walk(ctx, a),
    })
}
