//! `lf`: the classic light field from the shell. Argument parsing, progress
//! display and error reporting only; every capability is a library call.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

#[path = "common.rs"]
mod common;
use common::*;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use lf_core::{Filter, ImageFormat, RadianceField, ViewOptions};
use lf_slab::{LightField, SlabId, SlabParams};
use lf_trace::{PathTracer, RenderParams, TraceParams};
use lf_vq::{AnyLightField, CompressedLightField};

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
lf view cornell.lf --camera data/cornell-box.camera.json --aperture 0.3 --focus 2.0 -o dof.png\n  \
lf view cornell.lf --path data/cornell-box.path.json -o walk/\n  \
lf compress cornell.lf -o cornell.lfz && lf view cornell.lfz --camera data/cornell-box.camera.json -o vq.png\n  \
lf render data/cornell-box.obj --camera data/cornell-box.camera.json -o truth.png\n  \
lf walk cornell.lf --camera data/cornell-box.camera.json"
)]
struct Cli {
    #[command(flatten)]
    global: GlobalArgs,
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
    /// Synthesise a novel view (or a camera-path walkthrough) from a light field.
    View(ViewArgs),
    /// Render a focal stack: one view per focus distance, through a synthetic aperture.
    Refocus(RefocusArgs),
    /// Export the sub-aperture views of a light field as an HCI-benchmark view grid (input_CamNNN images, parameters.cfg, depth and disparity PFM).
    #[command(
        long_about = "Export the sub-aperture views of a light field in the layout of the HCI 4D Light Field Benchmark: \
    an odd N×N rig of parallel cameras around the given camera (column j to its right, row i down, one baseline \
    apart; camera i·N + j written as input_CamNNN), each frustum shifted so that the plane at the camera's focus \
    distance has zero disparity; parameters.cfg with the benchmark's [intrinsics], [extrinsics] and [meta] keys; \
    and the centre view's depth (along the optical axis) and disparity (pixels per view step) as PFM. \
    docs/FORMAT.md gives every convention."
    )]
    Export(ExportArgs),
    /// Import a view grid (HCI benchmark or Stanford archive layout) as a light field.
    #[command(
        long_about = "Import a grid of views as a light field of one plane slab: the camera plane as st, the \
    views' common plane of zero disparity as uv, one sample per pixel of every view. Every command that reads \
    a light field then works on it: `lf view` (every filter; depth-corrected where depth is known), `lf refocus`, \
    `lf compress`, `lf walk`, `lf export`.\n\n\
    HCI 4D Light Field Benchmark layout: parameters.cfg (its [intrinsics] and [extrinsics] keys place the rig, \
    in metres), input_Cam000 … input_CamNNN as PNG (sRGB) or EXR (linear), row by row from the top-left \
    camera; depth (metres along the optical axis) or disparity (pixels per view step) from \
    gt_depth_lowres_CamNNN.pfm or gt_disp_lowres_CamNNN.pfm for every view, else from the centre view's \
    gt_depth_lowres.pfm or gt_disp_lowres.pfm carried to every view by its disparity.\n\n\
    Stanford (New) Light Field Archive layout: out_RR_CC_Y_X.png for row RR and column CC of the grid, with the \
    camera's position (Y, X) in the name; columns run to the cameras' right and rows down. The archive records \
    no intrinsics, so --fov and --plane-distance place the views (in the unit of the positions), and \
    --focus D gives every sample the depth of the plane of disparity D (pixels per view step) so that \
    depth-corrected views and refocusing have a plane to work with.\n\n\
    docs/FORMAT.md gives every convention and its source."
    )]
    Import(ImportArgs),
    /// Join the shard files of a sharded `build-slabs`, `render` or `vlf export-slabs` into its output.
    #[command(
        long_about = "Join the shard files of a sharded run (`lf build-slabs --shard I/N`, `lf render --shard I/N`, \
    `vlf export-slabs --shard I/N`) into the light field or image the unsharded command writes, byte for byte.\n\n\
    The shards are checked first: all of one job (same scene checksum, parameters, seed and program build), \
    every shard 1..N present exactly once, none truncated or damaged; otherwise the error names the shards \
    missing or the fields that differ, and nothing is written. A light field is denoised here (denoising looks \
    across st rows, so shards cannot do it)."
    )]
    Merge(MergeArgs),
    /// Vector-quantise a light field into one .lfz file (views render straight from it).
    Compress(CompressArgs),
    /// Restore the raw light field (a directory of slabs) from a .lfz file.
    Decompress(DecompressArgs),
    /// Walk through a light field in real time, in a window (or replay a camera path).
    #[command(
        long_about = "Walk through a light field in real time: a window that images the field at its own size on \
    every core, a lookup per pixel. While the view moves the resolution drops until a frame fits 1/40 s; \
    when it stops, the full-resolution frame follows. A light field holds only the views from outside the \
    scene's box; inside it, the window says so instead of showing garbage.\n\n\
    Without --camera the view starts outside the scene, looking at its centre, at 1280x720; the camera \
    flags (--eye, --fov, --size, ...) adjust that start.\n\n\
    With --script the viewer takes no input: it replays a camera path (or a camera) for --frames frames and \
    exits, saving the last one with --screenshot; --headless does it without a window."
    )]
    Walk(WalkCmd),
}

#[derive(Args)]
#[command(
    after_help = "Every tile of SxTxUxV samples becomes the index of its nearest codeword; the index \
stream is zstd-coded, with the light field's geometry proxy (or, where it has none, 12-bit depth codes \
per sample). `lf view`, `lf refocus` and `lf info` read the .lfz directly.\n\n\
Example: lf compress cornell.lf -o cornell.lfz --codebook 4096 --tile 1x2x2x2"
)]
struct CompressArgs {
    /// Raw light field directory (from `lf build-slabs`).
    light_field: PathBuf,
    /// Output file (.lfz).
    #[arg(short, long)]
    output: PathBuf,
    /// Codewords K (1..=65536).
    #[arg(long, default_value_t = 1024)]
    codebook: usize,
    /// Tile shape in samples along s, t, u, v.
    #[arg(long, default_value = "1x1x2x2", value_parser = parse_tile)]
    tile: lf_vq::TileShape,
    /// Training tiles, drawn at random (seeded) from all slabs; more (up to 16×) where they hold fewer than K distinct tiles.
    #[arg(long, default_value_t = lf_vq::DEFAULT_TRAIN)]
    train: usize,
    /// Seed of the training draw.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Most k-means (Lloyd) iterations.
    #[arg(long, default_value_t = 20)]
    iterations: u64,
    /// Stop when codewords move less than this (RMS per coordinate).
    #[arg(long, default_value_t = 1e-4)]
    tolerance: f32,
    /// Drop what depth correction needs (the geometry proxy, or the
    /// per-sample depth where there is none): a smaller file, but views
    /// without depth correction.
    #[arg(long)]
    no_depth: bool,
}

#[derive(Args)]
#[command(
    after_help = "Example, four shards run by any runner (or a Slurm job array, scripts/slurm/):\n  \
for i in 1 2 3 4; do lf build-slabs data/cornell-box.obj --shard $i/4 -o shards/cornell-$i.lfshard & done; wait\n  \
lf merge shards/cornell-*.lfshard -o cornell.lf"
)]
struct MergeArgs {
    /// Shard files, in any order (every shard of the run, once each).
    #[arg(required = true)]
    shards: Vec<PathBuf>,
    /// Output: a light field directory for light-field shards; a .png or .exr image for render shards.
    #[arg(short, long)]
    output: PathBuf,
}

#[derive(Args)]
struct DecompressArgs {
    /// Compressed light field (.lfz).
    compressed: PathBuf,
    /// Output light field directory.
    #[arg(short, long)]
    output: PathBuf,
}

fn parse_tile(s: &str) -> Result<lf_vq::TileShape, String> {
    lf_vq::TileShape::parse(s)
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
    /// Exposure multiplier for PNG output (finite and > 0).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    exposure: f32,
    /// Render only shard I of N (1 <= I <= N): a band of the image's rows,
    /// balanced by estimated cost, written to the shard file -o; `lf merge`
    /// joins the N shards into the image, identical to the unsharded render.
    #[arg(long, value_name = "I/N", value_parser = parse_shard, conflicts_with = "quilt")]
    shard: Option<lf_core::shard::ShardSpec>,
    #[command(flatten)]
    quilt: QuiltArgs,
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

impl TraceArgs {
    /// The path tracer's settings these flags give.
    fn params(&self) -> TraceParams {
        TraceParams {
            max_depth: self.max_depth,
            ..TraceParams::default()
        }
    }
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
    /// Paths per sample, from the st node through points jittered over the uv
    /// cell (denoising across views then averages about 8 samples of every
    /// diffuse point; docs/benchmarks.md has quality against time).
    #[arg(long, default_value_t = 4)]
    spp: u32,
    /// Slabs to build: a comma-separated list of +x,-x,+y,-y,+z,-z, or `all`.
    #[arg(long, default_value = "all", value_parser = parse_slabs)]
    slabs: SlabList,
    /// Denoising once each slab is traced, in up to two steps joined by `+`.
    /// `views:R` averages every sample of a diffuse (or emitting) surface
    /// with the samples of the st images within R st nodes that see the same
    /// surface point (found by its depth, confirmed by material, plane and
    /// normal): exact and linear, over the (2R+1)² st images around it
    /// (about 8 views of each point at R = 1, 18 at R = 2); `views` is
    /// `views:1`. `image` then smooths each st image with an edge-aware
    /// 5×5 filter on the light falling on the surface (radiance / albedo,
    /// so texture stays sharp), stopped by material, plane, normal and
    /// luminance edges (so shadows stay). Samples seen through glossy or
    /// partly mirror surfaces keep their own value in both. `none` keeps
    /// every sample's own path-traced mean. docs/benchmarks.md has quality
    /// against time for each.
    #[arg(long, default_value_t = lf_slab::Denoise::default(), value_parser = lf_slab::Denoise::parse)]
    denoise: lf_slab::Denoise,
    /// Geometry proxy kept in the light field (the Lumigraph's): `exact`
    /// stores the scene's triangles and materials, and depth-corrected views
    /// find each ray's surface point by one ray cast against them, with
    /// occlusion and mirror images derived from them, so no per-sample depth
    /// is stored; `simplified:N` stores the scene simplified to about N
    /// triangles (for big scenes; views are then as exact as the proxy);
    /// `none` stores per-sample depth instead (a file several times larger).
    #[arg(long, default_value = "exact", value_parser = lf_slab::ProxyChoice::parse)]
    proxy: lf_slab::ProxyChoice,
    /// Also store the per-sample depth and surfaces when there is a proxy.
    #[arg(long)]
    keep_depth: bool,
    /// Build only shard I of N (1 <= I <= N): a run of the slabs' st rows,
    /// balanced by estimated cost, written to the shard file -o; `lf merge`
    /// joins the N shards into the light field, identical to the unsharded
    /// build (README, "Scaling out").
    #[arg(long, value_name = "I/N", value_parser = parse_shard)]
    shard: Option<lf_core::shard::ShardSpec>,
    #[command(flatten)]
    trace: TraceArgs,
}

#[derive(Args)]
struct InfoArgs {
    /// Light field: a directory or a .lfz file (or a shard file of a sharded run).
    light_field: PathBuf,
    /// Print JSON for scripts.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Interp {
    /// The nearest stored sample.
    Nearest,
    /// Quadrilinear over the 16 neighbouring samples in (s, t, u, v).
    Quadrilinear,
    /// Depth-corrected (the lumigraph): each st sample looks up the uv of its
    /// own line through the surface point, found by one ray cast against the
    /// geometry proxy (or, without one, from the stored depth).
    Depth,
}

impl Interp {
    fn filter(self) -> Filter {
        match self {
            Interp::Nearest => Filter::Nearest,
            Interp::Quadrilinear => Filter::Linear,
            Interp::Depth => Filter::DepthCorrected,
        }
    }
}

#[derive(Args)]
#[command(
    after_help = "Filters: `depth` (the default where the light field has depth) is the sharpest; \
`quadrilinear` blends 16 samples and ghosts objects far from the uv plane; `nearest` is blocky.\n\n\
Depth of field: --aperture R (lens radius, scene units) and --focus D (distance of the plane in focus) \
integrate over the st samples the aperture covers; the focal plane stays sharp, the rest blurs.\n\n\
Walkthroughs: --path path.json -o frames/ renders every frame of a keyframed camera path \
(docs/FORMAT.md) to frames/frame-00000.png... plus frames/preview.gif."
)]
struct ViewArgs {
    /// Light field: a directory (from `lf build-slabs`) or a .lfz file (from `lf compress`).
    light_field: PathBuf,
    #[command(flatten)]
    camera: CameraArgs,
    /// Camera path (JSON keyframes) to render as a frame sequence instead of one view.
    #[arg(long, conflicts_with_all = ["camera", "eye", "target", "up", "fov", "aperture", "focus", "shift", "quilt"])]
    path: Option<PathBuf>,
    /// Output: an image (.exr linear RGB + Z, or .png 8-bit sRGB); with --path, a directory.
    #[arg(short, long)]
    output: PathBuf,
    /// Reconstruction filter [default: depth where the light field has depth, else quadrilinear].
    #[arg(long, value_enum)]
    interp: Option<Interp>,
    /// Exposure multiplier for PNG output (finite and > 0).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    exposure: f32,
    /// Rays per pixel: S×S sub-pixel positions averaged (a box filter, as `lf render` uses), which removes the staircase along edges at S² times the cost [default: 4 for an image, 2 for a quilt, 1 for a camera path].
    #[arg(long)]
    supersample: Option<u32>,
    #[command(flatten)]
    quilt: QuiltArgs,
}

#[derive(Args)]
#[command(
    after_help = "Examples: a 9×9 grid 0.02 scene units apart around the bundled camera, and a quilt for a Looking Glass Portrait:\n  \
lf export cornell.lf --views cornell-views/ --camera data/cornell-box.camera.json --grid 9 --baseline 0.02\n  \
lf export cornell.lf --quilt portrait -o cornell.png --camera data/cornell-box.camera.json"
)]
#[command(group(clap::ArgGroup::new("what").required(true).args(["views", "quilt"])))]
struct ExportArgs {
    /// Light field: a directory (from `lf build-slabs`, `lf import`) or a .lfz file (from `lf compress`).
    light_field: PathBuf,
    /// Output directory of the view grid.
    #[arg(long)]
    views: Option<PathBuf>,
    /// Output image of the quilt (with --quilt PRESET).
    #[arg(short, long, requires = "quilt", conflicts_with = "views")]
    output: Option<PathBuf>,
    #[command(flatten)]
    quilt: QuiltArgs,
    #[command(flatten)]
    camera: CameraArgs,
    /// Cameras per side of the rig (odd).
    #[arg(long, default_value_t = 9)]
    grid: u32,
    /// Distance between neighbouring cameras, scene units [default: 1/500 of the focus distance].
    #[arg(long, allow_negative_numbers = true)]
    baseline: Option<f32>,
    /// Metres per scene unit, for parameters.cfg (millimetres and metres).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    unit_m: f32,
    /// Image format of the views.
    #[arg(long, value_enum, default_value_t = StackFormat::Png)]
    format: StackFormat,
    /// Reconstruction filter [default: depth where the light field has depth, else quadrilinear].
    #[arg(long, value_enum)]
    interp: Option<Interp>,
    /// Exposure multiplier for PNG output (finite and > 0).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    exposure: f32,
}

#[derive(Args)]
#[command(
    after_help = "Examples:\n  lf import boxes/ boxes.lf --camera-out boxes.camera.json\n  \
lf view boxes.lf --camera boxes.camera.json --interp depth -o boxes.png\n  \
lf import lego-knights/rectified/ lego.lf --focus 0"
)]
struct ImportArgs {
    /// Directory of views (HCI or Stanford layout).
    views: PathBuf,
    /// Output light-field directory.
    output: PathBuf,
    /// Layout of the views [default: HCI where parameters.cfg exists, else Stanford].
    #[arg(long, value_parser = parse_layout)]
    layout: Option<lf_slab::import::Layout>,
    /// Ignore the layout's depth and disparity maps.
    #[arg(long)]
    no_depth: bool,
    /// Disparity (pixels per view step) of a plane to take as every sample's depth where no map gives depth; 0 is the plane of zero disparity.
    #[arg(long, allow_negative_numbers = true)]
    focus: Option<f32>,
    /// Stanford: horizontal field of view of the views, degrees (the archive does not record it).
    #[arg(long, default_value_t = lf_slab::import::DEFAULT_FOV_DEG, allow_negative_numbers = true)]
    fov: f32,
    /// Stanford: distance of the plane of zero disparity from the cameras, in the unit of the positions in the names [default: 3 × the rig's larger extent].
    #[arg(long, allow_negative_numbers = true)]
    plane_distance: Option<f32>,
    /// Also write the camera of the grid's centre as a camera file.
    #[arg(long)]
    camera_out: Option<PathBuf>,
}

fn parse_layout(s: &str) -> Result<lf_slab::import::Layout, String> {
    lf_slab::import::Layout::parse(s)
}

#[derive(Args)]
#[command(after_help = "Example: a stack of 8 images focused from 1.6 to 2.9 scene units:\n  \
lf refocus cornell.lf --camera data/cornell-box.camera.json --aperture 0.1 --focus-sweep 1.6:2.9:8 -o stack/")]
struct RefocusArgs {
    /// Light field: a directory (from `lf build-slabs`) or a .lfz file (from `lf compress`).
    light_field: PathBuf,
    #[command(flatten)]
    camera: CameraArgs,
    /// Focus distances NEAR:FAR:COUNT, evenly spaced, inclusive.
    #[arg(long, value_parser = parse_sweep)]
    focus_sweep: (f32, f32, usize),
    /// Output directory: focus-000.png... and stack.json (focus distance of each image).
    #[arg(short, long)]
    output: PathBuf,
    /// Image format of the stack.
    #[arg(long, value_enum, default_value = "png")]
    format: StackFormat,
    /// uv lookup of each st sample: nearest or bilinear (quadrilinear and depth both mean bilinear here).
    #[arg(long, value_enum, default_value = "quadrilinear")]
    interp: Interp,
    /// Exposure multiplier for PNG output (finite and > 0).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    exposure: f32,
}

#[derive(Clone, Copy, ValueEnum)]
enum StackFormat {
    /// 8-bit sRGB.
    Png,
    /// Linear RGB + Z.
    Exr,
}

fn parse_sweep(s: &str) -> Result<(f32, f32, usize), String> {
    let bad = || format!("`{s}` is not NEAR:FAR:COUNT (for example 1.5:3:8)");
    let parts: Vec<&str> = s.split(':').collect();
    let [a, b, k] = parts.as_slice() else { return Err(bad()) };
    let a: f32 = a.trim().parse().map_err(|_| bad())?;
    let b: f32 = b.trim().parse().map_err(|_| bad())?;
    let k: usize = k.trim().parse().map_err(|_| bad())?;
    if !(a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0) {
        return Err(format!("`{s}`: focus distances must be finite and > 0"));
    }
    if k == 0 || k > lf_core::MAX_STACK {
        return Err(format!("`{s}`: COUNT must be 1..={}", lf_core::MAX_STACK));
    }
    Ok((a, b, k))
}

/// A list of slabs, parsed as one argument.
#[derive(Clone)]
struct SlabList(Vec<SlabId>);

fn parse_slabs(s: &str) -> Result<SlabList, String> {
    SlabId::parse_list(s).map(SlabList)
}

fn render_shard(ctx: &Ctx, a: &RenderArgs, spec: lf_core::shard::ShardSpec) -> Result<()> {
    check_shard_name(&a.output)?;
    let out = ctx.output(&a.output, lf_core::shard::SHARD_OUTPUT, &[&a.scene])?;
    lf_core::check_exposure(a.exposure)?;
    let camera = resolve_camera_spec(&a.camera)?;
    lf_core::check_image_memory(camera.width, camera.height, "this image")?;
    let scene = load_scene(&a.scene, &[&out])?;
    let tracer = PathTracer::new(&scene, a.trace.params());
    let job = lf_trace::shard::ShardedRender {
        tracer: &tracer,
        camera: &camera,
        params: RenderParams {
            spp: a.spp,
            seed: a.trace.seed,
        },
        name: a.scene.display().to_string(),
        checksum: lf_scene::embed::checksum(&scene),
        producer: producer(),
        exposure: a.exposure,
    };
    let r = lf_trace::shard::render_shard(&job, spec, &out, &Bar::new(ctx.quiet))
        .with_context(|| format!("writing {}", a.output.display()))?;
    ctx.note(shard_note(spec, &r, "image rows", &a.output));
    Ok(())
}

fn render(ctx: &Ctx, a: &RenderArgs) -> Result<()> {
    if let Some(spec) = a.shard {
        return render_shard(ctx, a, spec);
    }
    if let Some(layout) = a.quilt.layout()? {
        let base = resolve_camera_spec(&a.camera)?;
        let final_path = layout.file_name(&a.output);
        let probe = image_output(ctx, &final_path, &[&a.scene])?;
        let scene = load_scene(&a.scene, &[&probe])?;
        drop(probe);
        let tracer = PathTracer::new(&scene, a.trace.params());
        let params = RenderParams {
            spp: a.spp,
            seed: a.trace.seed,
        };
        let mut inputs: Vec<&Path> = scene.report.files.iter().map(PathBuf::as_path).collect();
        inputs.extend(a.camera.camera.as_deref());
        write_quilt(ctx, &layout, &base, &a.output, &inputs, a.exposure, &|cam| {
            lf_trace::render(&tracer, cam, &params, &lf_core::NoProgress).0
        })?;
        return Ok(());
    }
    let out = image_output(ctx, &a.output, &[&a.scene])?;
    lf_core::check_exposure(a.exposure)?;
    let camera = resolve_camera(&a.camera)?;
    lf_core::check_image_memory(camera.width, camera.height, "this image")?;
    let scene = load_scene(&a.scene, &[&out])?;
    let tracer = PathTracer::new(&scene, a.trace.params());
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
    film.write(&out, a.exposure)?;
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
        trace: a.trace.params(),
        slabs: a.slabs.0.clone(),
        denoise: a.denoise,
        // With a proxy, views know every ray's surface: edge samples hold
        // their own surface's radiance (docs/METHOD.md §2).
        own_surface: a.proxy != lf_slab::ProxyChoice::None,
    };
    params.validate().map_err(as_flag)?;
    if let Some(spec) = a.shard {
        return build_shard(ctx, a, params, spec);
    }
    let out = ctx.output(&a.output, lf_slab::LIGHT_FIELD, &[&a.scene])?;
    let scene = load_scene(&a.scene, &[&out])?;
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
    let (mut field, stats) = lf_slab::build_light_field(&scene, &params, &Bar::new(ctx.quiet))?;
    let secs = start.elapsed().as_secs_f64();
    let triangles = field.keep_proxy_of(&scene, a.proxy, a.keep_depth)?;
    match a.proxy {
        lf_slab::ProxyChoice::None => ctx.note("no geometry proxy: per-sample depth stored"),
        choice => ctx.note(format!(
            "geometry proxy {choice}: {triangles} triangles (the scene has {}){}",
            scene.triangles().len(),
            if a.keep_depth {
                ", per-sample depth also stored"
            } else {
                ""
            }
        )),
    }
    field
        .save(&out, &a.scene.display().to_string())
        .with_context(|| format!("writing {}", a.output.display()))?;
    let trace_secs = secs - stats.denoise_seconds;
    ctx.note(format!(
        "built in {:.2} s ({:.2} M paths/s, {:.2} M rays/s) -> {}",
        secs,
        stats.paths as f64 / trace_secs / 1e6,
        stats.rays as f64 / trace_secs / 1e6,
        a.output.display()
    ));
    if !params.denoise.is_none() {
        ctx.note(denoise_note(params.denoise, &stats.denoise, stats.denoise_seconds));
    }
    Ok(())
}

/// What the denoising of a build did, in one line.
fn denoise_note(mode: lf_slab::Denoise, d: &lf_slab::DenoiseStats, secs: f64) -> String {
    let mut parts = Vec::new();
    if mode.radius > 0 {
        parts.push(format!(
            "{:.1} % of the samples across views, each over {:.1} views on average",
            100.0 * d.views_fraction(),
            d.mean_views()
        ));
    }
    if mode.image {
        parts.push(format!("{:.1} % within their st image", 100.0 * d.image_fraction()));
    }
    format!(
        "denoised ({mode}) in {secs:.2} s: {} (the rest is view-dependent, sees nothing or lies on an edge)",
        parts.join("; ")
    )
}

fn build_shard(ctx: &Ctx, a: &BuildArgs, params: SlabParams, spec: lf_core::shard::ShardSpec) -> Result<()> {
    check_shard_name(&a.output)?;
    let out = ctx.output(&a.output, lf_core::shard::SHARD_OUTPUT, &[&a.scene])?;
    let scene = load_scene(&a.scene, &[&out])?;
    let build = lf_slab::shard::ShardedBuild {
        source: lf_slab::shard::ShardSource::Scene(&scene),
        name: a.scene.display().to_string(),
        checksum: lf_scene::embed::checksum(&scene),
        producer: producer(),
        params,
        proxy: (a.proxy != lf_slab::ProxyChoice::None).then_some((&scene, a.proxy, a.keep_depth)),
    };
    let r = lf_slab::shard::build_shard(&build, spec, &out, &Bar::new(ctx.quiet))
        .with_context(|| format!("writing {}", a.output.display()))?;
    ctx.note(shard_note(spec, &r, "slab st rows", &a.output));
    Ok(())
}

fn merge(ctx: &Ctx, a: &MergeArgs) -> Result<()> {
    let inputs: Vec<&Path> = a.shards.iter().map(PathBuf::as_path).collect();
    let kind = lf_core::shard::job_kind(&a.shards[0])?;
    let start = Instant::now();
    let bar = Bar::new(ctx.quiet);
    let (shards, stats) = match kind.as_str() {
        lf_slab::shard::LIGHT_FIELD_KIND => {
            let out = ctx.output(&a.output, lf_slab::LIGHT_FIELD, &inputs)?;
            let m = lf_slab::shard::merge_shards(&a.shards, &bar)?;
            m.field
                .save(&out, &m.name)
                .with_context(|| format!("writing {}", a.output.display()))?;
            ctx.note(format!(
                "read and assembled {} of samples in {:.2} s ({:.0} MiB/s){}",
                lf_core::human_bytes(m.sample_bytes),
                m.read_seconds,
                m.sample_bytes as f64 / m.read_seconds.max(1e-9) / (1 << 20) as f64,
                if m.build.denoise_seconds > 0.0 {
                    format!(
                        "; denoised ({}) in {:.2} s",
                        m.field.params.denoise, m.build.denoise_seconds
                    )
                } else {
                    String::new()
                }
            ));
            (m.shards, m.shard_stats)
        }
        lf_trace::shard::IMAGE_KIND => {
            let out = image_output(ctx, &a.output, &inputs)?;
            let m = lf_trace::shard::merge_image_shards(&a.shards, &bar)?;
            m.film.write(&out, m.exposure)?;
            (m.shards, m.shard_stats)
        }
        other => bail!(
            "{}: shards of an unknown kind of job `{other}` (written by a newer program?)",
            a.shards[0].display()
        ),
    };
    let secs = start.elapsed().as_secs_f64();
    ctx.note(format!(
        "merged {} shards ({}, {:.1} MiB/s) in {:.2} s; the shards took {:.2} s in all ({:.2} s of it pilots), {} paths -> {}",
        shards.0,
        lf_core::human_bytes(shards.1),
        shards.1 as f64 / secs / (1 << 20) as f64,
        secs,
        stats.seconds,
        stats.pilot_seconds,
        stats.paths,
        a.output.display()
    ));
    Ok(())
}

fn info_lfz(a: &InfoArgs) -> Result<()> {
    let mut o = Stdout::open()?;
    let i = CompressedLightField::info(&a.light_field)?;
    if a.json {
        outln!(o, "{}", serde_json::to_string_pretty(&i)?);
        return o.finish();
    }
    let hb = lf_core::human_bytes;
    outln!(o, "light field   {}", a.light_field.display());
    outln!(o, "format        lf-vq version {} (vector-quantised)", i.version);
    for line in origin_lines(&i.scene, i.st, i.uv, i.import.as_ref(), &i.slabs, &i.grids) {
        outln!(o, "{line}");
    }
    outln!(o, "denoise       {}", i.denoise);
    outln!(o, "slabs         {}", i.slabs.join(" "));
    outln!(o, "tile          {}", i.tile);
    outln!(o, "codebook      {} codewords", i.codebook_size);
    outln!(
        o,
        "depth         {}",
        depth_line(i.proxy.as_deref(), i.proxy_triangles, i.stores_depth, "12-bit codes")
    );
    outln!(o, "on disk       {}", hb(i.file_bytes));
    outln!(o, "in memory     {}", hb(i.memory_bytes));
    outln!(
        o,
        "raw RGB24     {} ({:.1}:1 compression)",
        hb(i.raw_rgb24_bytes),
        i.ratio_rgb24
    );
    if let Some(q) = &i.quality {
        outln!(o, "distortion    {:.2} dB PSNR of the samples", q.psnr_db);
        outln!(
            o,
            "training      {} tiles, {:.1} s; encoding {:.1} s{}",
            q.train_vectors,
            q.train_seconds,
            q.encode_seconds,
            if q.padded { "; edge tiles padded" } else { "" }
        );
    }
    o.finish()
}

fn info_shard(a: &InfoArgs) -> Result<()> {
    let mut o = Stdout::open()?;
    let i = lf_core::shard::info(&a.light_field)?;
    if a.json {
        outln!(o, "{}", serde_json::to_string_pretty(&i)?);
        return o.finish();
    }
    let text = |k: &str| {
        i.job
            .get(k)
            .map_or("?".to_string(), |v| v.as_str().map_or(v.to_string(), str::to_string))
    };
    outln!(o, "shard file    {}", a.light_field.display());
    outln!(o, "format        lf-shard version {}", lf_core::shard::SHARD_VERSION);
    outln!(o, "shard         {}/{} of a `{}` job", i.shard, i.count, i.kind);
    outln!(
        o,
        "source        {} (checksum {})",
        text("source"),
        text("source_checksum")
    );
    outln!(o, "program       {}", text("producer"));
    outln!(
        o,
        "units         {}..{} of {} ({})",
        i.units[0],
        i.units[1],
        i.units[2],
        if i.kind == lf_trace::shard::IMAGE_KIND {
            "image rows"
        } else {
            "slab st rows"
        }
    );
    outln!(
        o,
        "work          {} paths, {} rays in {:.2} s (pilot {:.3} s)",
        i.stats.paths,
        i.stats.rays,
        i.stats.seconds,
        i.stats.pilot_seconds
    );
    outln!(
        o,
        "on disk       {} (every section checked)",
        lf_core::human_bytes(i.file_bytes)
    );
    outln!(o, "merge with    lf merge <all {} shards> -o OUTPUT", i.count);
    o.finish()
}

fn info(a: &InfoArgs) -> Result<()> {
    if CompressedLightField::is_lfz(&a.light_field) {
        return info_lfz(a);
    }
    if lf_core::container::is_format(&a.light_field, &lf_core::shard::SHARD_FORMAT) {
        return info_shard(a);
    }
    let mut o = Stdout::open()?;
    let i = LightField::info(&a.light_field)?;
    if a.json {
        outln!(o, "{}", serde_json::to_string_pretty(&i)?);
        return o.finish();
    }
    let hb = lf_core::human_bytes;
    outln!(o, "light field   {}", a.light_field.display());
    outln!(o, "format        lf-slabs version {}", i.version);
    for line in origin_lines(&i.scene, i.st, i.uv, i.import.as_ref(), &i.slabs, &i.grids) {
        outln!(o, "{line}");
    }
    if i.import.is_none() {
        outln!(
            o,
            "paths/sample  {} (seed {}, max depth {})",
            i.spp,
            i.seed,
            i.max_depth
        );
        outln!(
            o,
            "edge samples  {}",
            if i.own_surface {
                "their own surface's paths only"
            } else {
                "mean over the uv cell"
            }
        );
    }
    outln!(o, "denoise       {}", i.denoise);
    outln!(
        o,
        "depth         {}",
        depth_line(i.proxy.as_deref(), i.proxy_triangles, i.stores_depth, "per sample (Z)")
    );
    outln!(o, "slabs         {}", i.slabs.join(" "));
    outln!(o, "samples       {}", i.samples);
    for (s, b) in i.slabs.iter().zip(&i.slab_file_bytes) {
        outln!(o, "  slab {s:<3}    {}", hb(*b));
    }
    outln!(o, "on disk       {}", hb(i.total_file_bytes));
    outln!(o, "in memory     {}", hb(i.memory_bytes));
    outln!(
        o,
        "raw RGB24     {} ({:.2}:1 on disk)",
        hb(i.raw_rgb24_bytes),
        i.raw_rgb24_bytes as f64 / i.total_file_bytes.max(1) as f64
    );
    outln!(o, "scene box     {}", show_box(i.box_min, i.box_max));
    o.finish()
}

/// What `lf info` says of where a light field came from (its scene and
/// resolutions, or the import and its centre camera) and of each slab's
/// grids where they are not the square `st` × `uv`.
fn origin_lines(
    scene: &str,
    st: u32,
    uv: u32,
    import: Option<&lf_slab::ImportRecord>,
    slabs: &[String],
    grids: &[[u32; 4]],
) -> Vec<String> {
    let mut out = match import {
        None => vec![format!("scene         {scene}"), format!("st × uv       {st}² × {uv}²")],
        Some(r) => vec![
            format!("imported      {} layout from {} (unit: {})", r.layout, r.source, r.unit),
            format!("depth from    {}", r.depth),
            format!(
                "centre camera {}",
                serde_json::to_string(&r.camera).expect("a camera serialises")
            ),
        ],
    };
    for (s, g) in slabs.iter().zip(grids) {
        if g[0] != g[1] || g[2] != g[3] || import.is_some() {
            out.push(format!("grid {s:<8} st {}×{} × uv {}×{}", g[0], g[1], g[2], g[3]));
        }
    }
    out
}

/// What `lf info` says about a light field's depth: its proxy and whether
/// per-sample depth is stored (`stored`: how).
fn depth_line(proxy: Option<&str>, triangles: u64, stores: bool, stored: &str) -> String {
    match (proxy, stores) {
        (Some(k), false) => format!("geometry proxy ({k}, {triangles} triangles)"),
        (Some(k), true) => format!("geometry proxy ({k}, {triangles} triangles) and {stored}"),
        (None, true) => stored.to_string(),
        (None, false) => "none (depth-corrected views unavailable)".to_string(),
    }
}

/// A light field in either form: a raw directory or a compressed `.lfz`.
fn load_light_field(path: &Path) -> Result<AnyLightField> {
    Ok(AnyLightField::open(path)?)
}

/// The filter asked for, or the best one the light field offers.
fn choose_filter(ctx: &Ctx, field: &AnyLightField, asked: Option<Interp>, path: &Path) -> Result<Filter> {
    match asked {
        Some(Interp::Depth) if !field.has_depth() => bail!(
            "{} carries neither a geometry proxy nor per-sample depth, so --interp depth is not available; use --interp quadrilinear or nearest",
            path.display()
        ),
        Some(i) => Ok(i.filter()),
        None if field.has_depth() => Ok(Filter::DepthCorrected),
        None => {
            ctx.note(format!(
                "{} carries neither a geometry proxy nor depth: using quadrilinear reconstruction",
                path.display()
            ));
            Ok(Filter::Linear)
        }
    }
}

fn warn_inside(field: &AnyLightField, eye: glam::Vec3) {
    if !field.represents_viewpoint(eye) {
        let b = field.bounds();
        warn(format!(
            "the camera eye {eye} is inside the scene's box {}: a light field only represents views from outside the scene's convex hull, so this view is not valid",
            show_box(b.min, b.max)
        ));
    }
}

fn compress(ctx: &Ctx, a: &CompressArgs) -> Result<()> {
    if CompressedLightField::is_lfz(&a.light_field) {
        bail!(
            "{} is already compressed (.lfz); compress the raw light field it came from, or `lf decompress` it first",
            a.light_field.display()
        );
    }
    let out = ctx.output(&a.output, lf_vq::LFZ_OUTPUT, &[&a.light_field])?;
    let params = lf_vq::VqParams {
        codebook: a.codebook,
        tile: a.tile,
        train: a.train,
        seed: a.seed,
        iterations: a.iterations,
        tolerance: a.tolerance,
        keep_depth: !a.no_depth,
    };
    let field = LightField::load(&a.light_field)?;
    lf_vq::validate(&field, &params)?;
    let scene = LightField::read_manifest(&a.light_field)?.scene;
    let grids: Vec<lf_vq::TileGrid> = field
        .slabs
        .iter()
        .map(|s| lf_vq::TileGrid::new(a.tile, s.geometry.m, s.geometry.n))
        .collect();
    if let Some(g) = grids.iter().find(|g| !g.divides()) {
        warn(format!(
            "tile {} does not divide st {}×{} × uv {}×{}: edge tiles are padded by repeating their last sample",
            a.tile.name(),
            g.m.x,
            g.m.y,
            g.n.x,
            g.n.y
        ));
    }
    let tiles: usize = grids.iter().map(lf_vq::TileGrid::len).sum();
    ctx.note(format!(
        "compressing {} slab(s): {} tiles of {} into {} codewords (training on {})",
        field.slabs.len(),
        tiles,
        a.tile.name(),
        a.codebook,
        a.train.min(tiles)
    ));
    let result = lf_vq::compress(&field, &params, &scene, &Bar::new(ctx.quiet))?;
    drop(field);
    result
        .encoded
        .save(&out)
        .with_context(|| format!("writing {}", a.output.display()))?;
    let (s, q) = (&result.stats, &result.stats.quality);
    ctx.note(format!(
        "trained in {:.1} s, encoded in {:.1} s; {} -> {} ({:.1}:1 against raw 24-bit RGB), samples at {:.2} dB PSNR -> {}",
        q.train_seconds,
        q.encode_seconds,
        lf_core::human_bytes(s.raw_rgb24_bytes),
        lf_core::human_bytes(s.file_bytes),
        s.ratio_rgb24,
        q.psnr_db,
        a.output.display()
    ));
    Ok(())
}

fn decompress(ctx: &Ctx, a: &DecompressArgs) -> Result<()> {
    let out = ctx.output(&a.output, lf_slab::LIGHT_FIELD, &[&a.compressed])?;
    let vq = CompressedLightField::load(&a.compressed)?;
    let field = vq.decompress();
    field
        .save(&out, &vq.scene)
        .with_context(|| format!("writing {}", a.output.display()))?;
    ctx.note(format!("decompressed -> {}", a.output.display()));
    Ok(())
}

/// The default `--supersample` of `lf view --quilt`: a quilt holds dozens
/// of views, and 2×2 rays per pixel keep most of what 4×4 gain on a still
/// (the still life: 27.3 dB at 1, 28.6 at 2, 28.8 at 4) at a quarter of
/// the time (a `go` quilt of the quick-start light field: 96 s at 4×4).
const QUILT_SUPERSAMPLE: u32 = 2;

fn view(ctx: &Ctx, a: &ViewArgs) -> Result<()> {
    if let Some(path_file) = &a.path {
        return view_path(ctx, a, path_file, check_supersample(a.supersample.unwrap_or(1))?);
    }
    let mut inputs = vec![a.light_field.as_path()];
    inputs.extend(a.camera.camera.as_deref());
    let home = home_camera(&a.light_field);
    if let Some(layout) = a.quilt.layout()? {
        let supersample = check_supersample(a.supersample.unwrap_or(QUILT_SUPERSAMPLE))?;
        let base = resolve_camera_or(&a.camera, home.as_ref())?;
        let field = load_light_field(&a.light_field)?;
        warn_inside(&field, base.eye);
        let filter = choose_filter(ctx, &field, a.interp, &a.light_field)?;
        let opts = ViewOptions {
            filter,
            pixel_samples: supersample,
            ..ViewOptions::default()
        };
        write_quilt(ctx, &layout, &base, &a.output, &inputs, a.exposure, &|cam| {
            lf_core::render_field(&field, cam, &opts)
        })?;
        return Ok(());
    }
    let supersample = check_supersample(a.supersample.unwrap_or(lf_core::STILL_PIXEL_SAMPLES))?;
    let out = image_output(ctx, &a.output, &inputs)?;
    lf_core::check_exposure(a.exposure)?;
    let camera = lf_core::Camera::new(&resolve_camera_or(&a.camera, home.as_ref())?);
    lf_core::check_image_memory(camera.width, camera.height, "this image")?;
    let field = load_light_field(&a.light_field)?;
    warn_inside(&field, camera.eye);
    let filter = choose_filter(ctx, &field, a.interp, &a.light_field)?;
    let start = Instant::now();
    let film = lf_core::render_field(
        &field,
        &camera,
        &ViewOptions {
            filter,
            pixel_samples: supersample,
            ..ViewOptions::default()
        },
    );
    let secs = start.elapsed().as_secs_f64();
    film.write(&out, a.exposure)?;
    let lens = if camera.is_thin_lens() {
        format!(", aperture {} focused at {}", camera.aperture, camera.focus_distance)
    } else {
        String::new()
    };
    let rays = if supersample > 1 {
        format!(", {supersample}x{supersample} rays per pixel")
    } else {
        String::new()
    };
    ctx.note(format!(
        "view {}x{} ({}{lens}{rays}) in {:.1} ms -> {}",
        camera.width,
        camera.height,
        filter.name(),
        secs * 1e3,
        a.output.display()
    ));
    Ok(())
}

fn view_path(ctx: &Ctx, a: &ViewArgs, path_file: &Path, supersample: u32) -> Result<()> {
    let out = ctx.output(&a.output, lf_core::fsio::FRAMES, &[&a.light_field, path_file])?;
    lf_core::check_exposure(a.exposure)?;
    let mut path = lf_core::CameraPath::from_file(path_file)?;
    if let Some((w, h)) = a.camera.size {
        path = path.with_size(w, h)?;
    }
    let first = path.keyframes[0].camera;
    lf_core::check_image_memory(first.width, first.height, "these frames")?;
    let field = load_light_field(&a.light_field)?;
    if let Some((t, c)) = path.frames().find(|(_, c)| !field.represents_viewpoint(c.eye)) {
        warn(format!(
            "the camera path enters the scene's box (first at t = {t:.3} s, eye {}): a light field only represents views from outside it",
            c.eye
        ));
    }
    let filter = choose_filter(ctx, &field, a.interp, &a.light_field)?;
    ctx.note(format!(
        "rendering {} frames of {}x{} ({}, {} s at {} frames/s)",
        path.frame_count(),
        first.width,
        first.height,
        filter.name(),
        path.duration(),
        path.fps
    ));
    let stats = lf_core::render_path(
        &field,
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
        "{} frames in {:.2} s: {:.1} frames/s synthesised, {:.1} frames/s with PNG and GIF encoding -> {}",
        stats.frames,
        stats.total_seconds,
        stats.render_fps(),
        stats.overall_fps(),
        a.output.display()
    ));
    Ok(())
}

#[derive(Args)]
#[command(
    after_help = walk_help(&[
        "lf walk cornell.lf --camera data/cornell-box.camera.json --size 1280x720",
        "lf walk cornell.lf --script data/cornell-box.path.json --frames 48 --screenshot last.png --headless",
    ], [true, true, true, false])
)]
struct WalkCmd {
    /// Light field: a directory (from `lf build-slabs`) or a .lfz file (from `lf compress`).
    light_field: PathBuf,
    #[command(flatten)]
    walk: WalkArgs,
    /// Reconstruction filter to start with (1 2 3 switch in the window) [default: depth where the light field has depth, else quadrilinear].
    #[arg(long, value_enum)]
    interp: Option<Interp>,
}

fn walk(ctx: &Ctx, a: &WalkCmd) -> Result<()> {
    let shot = check_walk_args(ctx, &a.walk, &a.light_field)?;
    let field = load_light_field(&a.light_field)?;
    let filter = choose_filter(ctx, &field, a.interp, &a.light_field)?;
    let label = a.light_field.display().to_string();
    let walk_field = lf_walk::WalkField {
        field: &field,
        label: &label,
        bounds: field.bounds(),
    };
    let home = home_camera(&a.light_field);
    common::walk(ctx, &a.walk, shot.as_ref(), &walk_field, filter, home.as_ref())
}

/// The camera an imported light field records (the centre of its grid),
/// which commands start from where no --camera is given; `None` for other
/// light fields and for files that cannot be read (their own load then
/// says why).
fn home_camera(path: &Path) -> Option<lf_core::CameraSpec> {
    if path.is_dir() {
        LightField::read_manifest(path).ok()?.import.map(|r| r.camera)
    } else {
        CompressedLightField::header(path).ok()?.import.map(|r| r.camera)
    }
}

fn import(ctx: &Ctx, a: &ImportArgs) -> Result<()> {
    let out = ctx.output(&a.output, lf_slab::LIGHT_FIELD, &[&a.views])?;
    let camera_out = match &a.camera_out {
        Some(p) => Some(ctx.output(p, lf_core::fsio::CAMERA_FILE, &[&a.views, &a.output])?),
        None => None,
    };
    let opts = lf_slab::import::ImportOptions {
        layout: a.layout,
        depth: !a.no_depth,
        focus: a.focus,
        fov_deg: a.fov,
        plane_distance: a.plane_distance,
    };
    let start = Instant::now();
    let imported = lf_slab::import::import_views(&a.views, &opts, &Bar::new(ctx.quiet))?;
    for w in &imported.warnings {
        warn(w.clone());
    }
    let field = &imported.field;
    let record = field.import.as_ref().expect("an imported light field has its record");
    let g = &field.slabs[0].geometry;
    field
        .save(&out, &a.views.display().to_string())
        .with_context(|| format!("writing {}", a.output.display()))?;
    if let Some(c) = &camera_out {
        let text = serde_json::to_string_pretty(&record.camera).expect("a camera serialises") + "\n";
        lf_core::fsio::write_atomic(c, |w| {
            std::io::Write::write_all(w, text.as_bytes()).map_err(|e| e.to_string())
        })?;
    }
    ctx.note(format!(
        "{} layout: {}×{} views of {}×{}, depth {} ({}), in {:.1} s -> {}",
        record.layout,
        g.m.x,
        g.m.y,
        g.n.x,
        g.n.y,
        record.depth,
        if field.has_depth() {
            "depth-corrected views available"
        } else {
            "no depth: nearest and quadrilinear views; give --focus for a plane"
        },
        start.elapsed().as_secs_f64(),
        a.output.display()
    ));
    if let Some(p) = &a.camera_out {
        ctx.note(format!("centre camera -> {}", p.display()));
    }
    Ok(())
}

fn export(ctx: &Ctx, a: &ExportArgs) -> Result<()> {
    let mut inputs = vec![a.light_field.as_path()];
    inputs.extend(a.camera.camera.as_deref());
    if let Some(layout) = a.quilt.layout()? {
        let output = a
            .output
            .as_ref()
            .ok_or_else(|| anyhow::anyhow!("--quilt needs -o/--output, the quilt image to write"))?;
        let base = resolve_camera_or(&a.camera, home_camera(&a.light_field).as_ref())?;
        let field = load_light_field(&a.light_field)?;
        warn_inside(&field, base.eye);
        let filter = choose_filter(ctx, &field, a.interp, &a.light_field)?;
        let opts = ViewOptions {
            filter,
            ..ViewOptions::default()
        };
        write_quilt(ctx, &layout, &base, output, &inputs, a.exposure, &|cam| {
            lf_core::render_field(&field, cam, &opts)
        })?;
        return Ok(());
    }
    let views = a.views.as_ref().expect("clap requires --views or --quilt");
    let out = ctx.output(views, lf_core::views::VIEWS, &inputs)?;
    let camera = resolve_camera_or(&a.camera, home_camera(&a.light_field).as_ref())?;
    let grid = lf_core::ViewGrid {
        n: a.grid,
        baseline: a.baseline.unwrap_or(camera.focus_distance / 500.0),
        unit_m: a.unit_m,
    };
    grid.validate()
        .map_err(|m| anyhow::anyhow!("--grid/--baseline/--unit-m: {m}"))?;
    lf_core::check_exposure(a.exposure)?;
    lf_core::check_image_memory(camera.width, camera.height, "these views")?;
    let field = load_light_field(&a.light_field)?;
    let cams = grid.cameras(&camera);
    if let Some(c) = cams.iter().find(|c| !field.represents_viewpoint(c.eye)) {
        warn(format!(
            "a camera of the rig (eye {}) is inside the scene's box: a light field only represents views from outside it",
            c.eye
        ));
    }
    let filter = choose_filter(ctx, &field, a.interp, &a.light_field)?;
    let start = Instant::now();
    let stats = lf_core::export_views(
        &field,
        &grid,
        &camera,
        &ViewOptions {
            filter,
            ..ViewOptions::default()
        },
        &lf_core::ViewsOutput {
            dir: &out,
            exr: matches!(a.format, StackFormat::Exr),
            exposure: a.exposure,
            meta: &lf_core::ViewsMeta {
                scene: a
                    .light_field
                    .file_stem()
                    .map_or("light field".into(), |s| s.to_string_lossy().to_string()),
                date: lf_core::views::today(),
                version: producer(),
            },
        },
        &Bar::new(ctx.quiet),
    )
    .with_context(|| format!("writing {}", views.display()))?;
    ctx.note(format!(
        "{} views of {}x{} ({}×{} rig, baseline {}, disparity {:.2} to {:.2} px per step) in {:.1} s -> {}",
        stats.views,
        camera.width,
        camera.height,
        grid.n,
        grid.n,
        grid.baseline,
        stats.disparity.0,
        stats.disparity.1,
        start.elapsed().as_secs_f64(),
        views.display()
    ));
    Ok(())
}

fn refocus(ctx: &Ctx, a: &RefocusArgs) -> Result<()> {
    let mut inputs = vec![a.light_field.as_path()];
    inputs.extend(a.camera.camera.as_deref());
    let out = ctx.output(&a.output, lf_core::fsio::FOCAL_STACK, &inputs)?;
    lf_core::check_exposure(a.exposure)?;
    let camera = resolve_camera_or(&a.camera, home_camera(&a.light_field).as_ref())?;
    if camera.aperture <= 0.0 {
        bail!("a focal stack needs a lens: give --aperture R (lens radius, scene units, > 0) or `aperture` in the camera file");
    }
    lf_core::check_image_memory(camera.width, camera.height, "these images")?;
    let field = load_light_field(&a.light_field)?;
    warn_inside(&field, camera.eye);
    let (near, far, count) = a.focus_sweep;
    let focus = lf_core::focus_sweep(near, far, count);
    let stats = lf_core::render_focal_stack(
        &field,
        &camera,
        &focus,
        &ViewOptions {
            filter: a.interp.filter(),
            ..ViewOptions::default()
        },
        &lf_core::StackOutput {
            dir: &out,
            format: match a.format {
                StackFormat::Png => ImageFormat::Png,
                StackFormat::Exr => ImageFormat::Exr,
            },
            exposure: a.exposure,
        },
        &Bar::new(ctx.quiet),
    )
    .with_context(|| format!("writing {}", a.output.display()))?;
    ctx.note(format!(
        "{} images focused from {near} to {far}, aperture {}, in {:.2} s ({:.1} views/s) -> {}",
        stats.frames,
        camera.aperture,
        stats.total_seconds,
        stats.render_fps(),
        a.output.display()
    ));
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    run(&cli.global, |ctx| match &cli.command {
        Command::Render(a) => render(ctx, a),
        Command::BuildSlabs(a) => build_slabs(ctx, a),
        Command::Info(a) => info(a),
        Command::View(a) => view(ctx, a),
        Command::Refocus(a) => refocus(ctx, a),
        Command::Export(a) => export(ctx, a),
        Command::Import(a) => import(ctx, a),
        Command::Merge(a) => merge(ctx, a),
        Command::Compress(a) => compress(ctx, a),
        Command::Decompress(a) => decompress(ctx, a),
        Command::Walk(a) => walk(ctx, a),
    })
}
