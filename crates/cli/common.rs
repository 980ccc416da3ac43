//! What the `lf` and `vlf` binaries share: camera flags, progress bars,
//! messages, outputs, and the way a run ends.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use lf_core::fsio::{Output, OutputKind};
use lf_core::{Camera, CameraSpec, Progress};
use lf_scene::Scene;

/// A camera from a file and/or flags (flags override the file).
#[derive(Args, Clone)]
pub(crate) struct CameraArgs {
    /// Camera file (JSON: eye, target, up, vfov_deg, width, height, aperture, focus_distance, shift).
    #[arg(long)]
    pub(crate) camera: Option<PathBuf>,
    /// Eye position, x,y,z (scene units).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub(crate) eye: Option<[f32; 3]>,
    /// Point looked at, x,y,z.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub(crate) target: Option<[f32; 3]>,
    /// Up vector, x,y,z (default 0,1,0).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub(crate) up: Option<[f32; 3]>,
    /// Vertical field of view in degrees (default 39.3).
    #[arg(long)]
    pub(crate) fov: Option<f32>,
    /// Image size WIDTHxHEIGHT (default 512x512; walk without --camera: 1280x720).
    #[arg(long, value_parser = parse_size)]
    pub(crate) size: Option<(u32, u32)>,
    /// Lens radius for depth of field, scene units (0: pinhole).
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) aperture: Option<f32>,
    /// Distance of the plane in focus, along the view direction (default: eye to target).
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) focus: Option<f32>,
    /// Principal-point (lens) shift x,y in half-widths and half-heights of the image: an off-axis, sheared frustum (default 0,0).
    #[arg(long, value_parser = parse_vec2, allow_hyphen_values = true)]
    pub(crate) shift: Option<[f32; 2]>,
}

/// Looking Glass quilt options, shared by `lf render`, `lf view` and
/// `vlf view`.
#[derive(Args)]
pub(crate) struct QuiltArgs {
    /// Write a Looking Glass quilt instead of one view: the display's views, off-axis cameras on a horizontal line over the view cone converging on the camera's focal plane (its focus distance), as one image of cols×rows tiles, view 0 (the leftmost) at the bottom left. PRESET is go (11×6, 4092²), portrait (8×6, 3360²), 16-landscape (7×7, 5999²), 32-landscape (7×7, 8190²) or 65 (8×9, 8192²); the output's name gets the `_qs{cols}x{rows}a{aspect}` suffix the display software reads, where it lacks one.
    #[arg(long, value_name = "PRESET")]
    pub(crate) quilt: Option<String>,
    /// Quilt tiles across (overrides the preset).
    #[arg(long, requires = "quilt")]
    pub(crate) cols: Option<u32>,
    /// Quilt tiles down (overrides the preset).
    #[arg(long, requires = "quilt")]
    pub(crate) rows: Option<u32>,
    /// Width over height of one view as the display shows it (overrides the preset).
    #[arg(long, requires = "quilt")]
    pub(crate) aspect: Option<f32>,
    /// Size of the quilt image WIDTHxHEIGHT (overrides the preset).
    #[arg(long, value_parser = parse_size, requires = "quilt")]
    pub(crate) quilt_size: Option<(u32, u32)>,
    /// Angle the line of cameras spans, seen from the focal plane's centre, degrees [default: 40].
    #[arg(long, requires = "quilt", allow_negative_numbers = true)]
    pub(crate) view_cone: Option<f32>,
}

impl QuiltArgs {
    /// The layout asked for, checked; `None` without `--quilt`.
    pub(crate) fn layout(&self) -> Result<Option<lf_core::QuiltLayout>> {
        let Some(name) = &self.quilt else {
            return Ok(None);
        };
        let mut l = lf_core::QuiltLayout::preset(name).map_err(|m| anyhow::anyhow!("--quilt: {m}"))?;
        l.cols = self.cols.unwrap_or(l.cols);
        l.rows = self.rows.unwrap_or(l.rows);
        l.aspect = self.aspect.unwrap_or(l.aspect);
        if let Some((w, h)) = self.quilt_size {
            (l.width, l.height) = (w, h);
        }
        l.view_cone_deg = self.view_cone.unwrap_or(l.view_cone_deg);
        l.validate().map_err(|m| anyhow::anyhow!("--quilt: {m}"))?;
        Ok(Some(l))
    }
}

/// Renders the quilt of `layout` around camera `base` (each view by
/// `render`) and writes it to `output` with the layout's name suffix;
/// returns the path written.
pub(crate) fn write_quilt(
    ctx: &Ctx,
    layout: &lf_core::QuiltLayout,
    base: &lf_core::ResolvedCamera,
    output: &Path,
    inputs: &[&Path],
    exposure: f32,
    render: &dyn Fn(&Camera) -> lf_core::Film,
) -> Result<PathBuf> {
    let path = layout.file_name(output);
    let out = image_output(ctx, &path, inputs)?;
    lf_core::check_exposure(exposure)?;
    let (vw, vh) = layout.view_size();
    lf_core::check_image_memory(layout.width, layout.height.saturating_add(vh), "this quilt")?;
    let start = Instant::now();
    let bar = Bar::new(ctx.quiet);
    bar.start("views", layout.views() as u64);
    // View by view into the quilt: one view in memory beside it.
    let mut quilt = lf_core::Film::new(layout.width, layout.height);
    for (i, c) in layout.cameras(base).iter().enumerate() {
        layout.place(&mut quilt, i as u32, &render(&Camera::new(c)));
        bar.advance(1);
    }
    bar.finish();
    quilt.write(&out, exposure)?;
    ctx.note(format!(
        "quilt of {} views ({}×{} tiles, views {vw}x{vh}, view cone {}°) in {:.1} s -> {}",
        layout.views(),
        layout.cols,
        layout.rows,
        layout.view_cone_deg,
        start.elapsed().as_secs_f64(),
        path.display()
    ));
    Ok(path)
}

pub(crate) fn parse_vec2(s: &str) -> Result<[f32; 2], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("`{s}` is not two comma-separated numbers (x,y)"))?;
    match v.as_slice() {
        [x, y] if v.iter().all(|c| c.is_finite()) => Ok([*x, *y]),
        _ => Err(format!("`{s}` is not two finite comma-separated numbers (x,y)")),
    }
}

pub(crate) fn parse_vec3(s: &str) -> Result<[f32; 3], String> {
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

pub(crate) fn parse_size(s: &str) -> Result<(u32, u32), String> {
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

/// A terminal progress bar with ETA, as a library [`Progress`].
pub(crate) struct Bar(pub(crate) ProgressBar);

impl Bar {
    pub(crate) fn new(quiet: bool) -> Bar {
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

pub(crate) struct Ctx {
    pub(crate) quiet: bool,
    /// `--force`: outputs may replace what is not a previous output of
    /// their kind (never an input).
    pub(crate) force: bool,
}

impl Ctx {
    pub(crate) fn note(&self, msg: impl std::fmt::Display) {
        if !self.quiet {
            to_stderr(msg);
        }
    }

    /// Checks `path` as an output of `kind` before any work
    /// ([`Output::prepare`]): its directory exists and is writable, what is
    /// there now is a previous output of the kind (or `--force`), and it is
    /// none of `inputs`.
    pub(crate) fn output(&self, path: &Path, kind: OutputKind, inputs: &[&Path]) -> Result<Output> {
        Ok(Output::prepare(path, kind, inputs, self.force)?)
    }
}

/// Writes a line to stderr. Where stderr cannot be written (closed, or a
/// full disk) the run cannot report anything: it removes its temporaries
/// and ends with status 1 instead of panicking.
pub(crate) fn to_stderr(msg: impl std::fmt::Display) {
    if writeln!(std::io::stderr().lock(), "{msg}").is_err() {
        lf_core::fsio::remove_temporaries();
        std::process::exit(1);
    }
}

pub(crate) fn warn(msg: impl std::fmt::Display) {
    to_stderr(format_args!("{}: warning: {msg}", env!("CARGO_BIN_NAME")));
}

/// Set by [`detect_closed_stdout`].
static STDOUT_CLOSED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether standard output was closed when the program started (`>&-`).
/// The Rust runtime opens /dev/null read-write on a standard descriptor it
/// finds closed (so that no file opened later takes its number); a shell
/// redirection to /dev/null opens it write-only. So a read-write /dev/null on
/// descriptor 1 is a closed stdout, and a report to it is an error, not lost.
#[cfg(unix)]
fn detect_closed_stdout() {
    // SAFETY: fstat, stat and fcntl only fill in the structs they are given.
    unsafe {
        let (mut out, mut null): (libc::stat, libc::stat) = (std::mem::zeroed(), std::mem::zeroed());
        if libc::fstat(1, &mut out) != 0 || libc::stat(c"/dev/null".as_ptr(), &mut null) != 0 {
            return;
        }
        let is_null = (out.st_mode & libc::S_IFMT) == libc::S_IFCHR && out.st_rdev == null.st_rdev;
        let rw = libc::fcntl(1, libc::F_GETFL) & libc::O_ACCMODE == libc::O_RDWR;
        if is_null && rw {
            STDOUT_CLOSED.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    }
}

/// Standard output for reports (`info`): a closed stdout is an error, and
/// so is any failed write (a full disk), instead of a panic or silence.
pub(crate) struct Stdout(std::io::StdoutLock<'static>);

impl Stdout {
    pub(crate) fn open() -> Result<Stdout> {
        if STDOUT_CLOSED.load(std::sync::atomic::Ordering::Relaxed) {
            bail!("standard output is closed: nothing to write the report to");
        }
        Ok(Stdout(std::io::stdout().lock()))
    }

    pub(crate) fn line(&mut self, s: impl std::fmt::Display) -> Result<()> {
        writeln!(self.0, "{s}").map_err(stdout_error)
    }

    pub(crate) fn finish(mut self) -> Result<()> {
        self.0.flush().map_err(stdout_error)
    }
}

fn stdout_error(e: std::io::Error) -> anyhow::Error {
    anyhow::anyhow!("cannot write to standard output: {}", lf_core::fsio::io_text(&e))
}

/// `outln!(out, "...", args)`: a line of a report to [`Stdout`].
macro_rules! outln {
    ($out:expr, $($arg:tt)*) => {
        $out.line(format_args!($($arg)*))?
    };
}
pub(crate) use outln;

/// A library parameter error as the command line names it (`st` → `--st`,
/// `max_depth` → `--max-depth`); other errors unchanged.
pub(crate) fn as_flag(e: lf_slab::SlabError) -> anyhow::Error {
    match e {
        lf_slab::SlabError::Param { name, message } => anyhow::anyhow!("--{}: {message}", name.replace('_', "-")),
        e => e.into(),
    }
}

/// An image output (`.png` or `.exr`), checked before any work.
pub(crate) fn image_output(ctx: &Ctx, path: &Path, inputs: &[&Path]) -> Result<Output> {
    lf_core::ImageFormat::from_path(path)?;
    ctx.output(path, lf_core::fsio::IMAGE, inputs)
}

/// A bounding box for people: `[x, y, z] .. [x, y, z]`.
pub(crate) fn show_box(min: impl Into<glam::Vec3>, max: impl Into<glam::Vec3>) -> String {
    let (a, b) = (min.into(), max.into());
    format!("[{}, {}, {}] .. [{}, {}, {}]", a.x, a.y, a.z, b.x, b.y, b.z)
}

pub(crate) fn resolve_camera(args: &CameraArgs) -> Result<Camera> {
    Ok(Camera::new(&resolve_camera_spec(args)?))
}

/// The camera fields the flags set.
fn camera_flags(args: &CameraArgs) -> CameraSpec {
    CameraSpec {
        eye: args.eye,
        target: args.target,
        up: args.up,
        vfov_deg: args.fov,
        width: args.size.map(|s| s.0),
        height: args.size.map(|s| s.1),
        aperture: args.aperture,
        focus_distance: args.focus,
        shift: args.shift,
    }
}

pub(crate) fn resolve_camera_spec(args: &CameraArgs) -> Result<lf_core::ResolvedCamera> {
    resolve_camera_or(args, None)
}

/// The camera of the flags over `--camera`, or where there is none over
/// `home` (an imported light field's centre camera), or over nothing.
pub(crate) fn resolve_camera_or(args: &CameraArgs, home: Option<&CameraSpec>) -> Result<lf_core::ResolvedCamera> {
    let base = match (&args.camera, home) {
        (Some(p), _) => CameraSpec::from_file(p)?,
        (None, Some(h)) => h.clone(),
        (None, None) => CameraSpec::default(),
    };
    let spec = base.overridden_by(&camera_flags(args));
    if spec.eye.is_none() && args.camera.is_none() {
        bail!("no camera: give --camera FILE, or at least --eye X,Y,Z and --target X,Y,Z");
    }
    Ok(spec.resolve()?)
}

/// Loads a scene, prints its warnings, and refuses outputs that would
/// replace one of the files it read (its MTLs are known only now).
pub(crate) fn load_scene(path: &Path, outputs: &[&Output]) -> Result<Scene> {
    let scene = Scene::load(path)?;
    // Every warning names its file (the scene's, or a material file's and
    // line).
    for w in &scene.report.warnings {
        warn(w.clone());
    }
    let files: Vec<&Path> = scene.report.files.iter().map(PathBuf::as_path).collect();
    for out in outputs {
        out.check_inputs(&files)?;
    }
    Ok(scene)
}

/// The options every subcommand of both binaries takes.
#[derive(Args)]
pub(crate) struct GlobalArgs {
    /// Print no progress or summaries (errors and warnings still go to stderr).
    #[arg(long, short, global = true)]
    pub(crate) quiet: bool,
    /// Worker threads (default: all cores).
    #[arg(long, global = true, value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub(crate) threads: Option<u32>,
    /// Replace an existing output even if it is not a previous output of the same kind (a light field,
    /// .lfz, .vlf, image, frame, stack or view-grid directory). Inputs are never replaced.
    #[arg(long, global = true)]
    pub(crate) force: bool,
}

/// Sets up the worker threads, runs the subcommand and turns its result
/// into the exit status, printing the error chain on failure.
pub(crate) fn run(global: &GlobalArgs, command: impl FnOnce(&Ctx) -> Result<()>) -> std::process::ExitCode {
    // Output piped into a program that stops reading (`lf info x | head`)
    // ends this one quietly, as for any Unix tool, instead of a panic in
    // println!: Rust starts programs with SIGPIPE ignored.
    #[cfg(unix)]
    // SAFETY: called first thing, before any other thread exists; restoring
    // the default disposition of a signal has no other effect.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    #[cfg(unix)]
    detect_closed_stdout();
    // SIGINT, SIGTERM and SIGHUP remove the run's temporaries, then end the
    // process as the signal would have: no partial output survives.
    #[cfg(unix)]
    {
        use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
        if let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) {
            std::thread::spawn(move || {
                if let Some(sig) = signals.forever().next() {
                    lf_core::fsio::remove_temporaries();
                    let _ = signal_hook::low_level::emulate_default_handler(sig);
                    std::process::exit(128 + sig);
                }
            });
        }
    }
    let (threads, quiet, force) = (global.threads, global.quiet, global.force);
    let bin = env!("CARGO_BIN_NAME");
    if let Some(n) = threads {
        if let Err(e) = rayon::ThreadPoolBuilder::new().num_threads(n as usize).build_global() {
            to_stderr(format_args!("{bin}: error: cannot start {n} threads: {e}"));
            return std::process::ExitCode::FAILURE;
        }
    }
    match command(&Ctx { quiet, force }) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            to_stderr(format_args!("{bin}: error: {}", error_text(&e)));
            std::process::ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line, leaving out a cause whose text the
/// line already holds (a library error that quotes its source).
pub(crate) fn error_text(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !text.contains(&c) {
            text.push_str(": ");
            text.push_str(&c);
        }
    }
    text
}

/// The end of `walk --help`: examples and the controls of a field that
/// offers the filters `supported` (nearest, linear, depth-corrected, exact).
pub(crate) fn walk_help(examples: &[&str], supported: [bool; 4]) -> String {
    let mut s = String::from("Examples:\n");
    for e in examples {
        s.push_str(&format!("  {e}\n"));
    }
    s.push_str("\nControls (also on screen with H):\n");
    for (k, what) in lf_walk::help_for(supported) {
        s.push_str(&format!("  {k:<22} {what}\n"));
    }
    s
}

/// The options of `lf walk` and `vlf walk` besides the field and filter.
#[derive(Args)]
pub(crate) struct WalkArgs {
    #[command(flatten)]
    pub(crate) camera: CameraArgs,
    /// Exposure multiplier (as for PNG output; finite and > 0).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub(crate) exposure: f32,
    /// Replay a camera path (or camera) file instead of taking input, then exit.
    #[arg(long, conflicts_with_all = ["camera", "eye", "target", "up", "fov", "aperture", "focus"])]
    pub(crate) script: Option<PathBuf>,
    /// Frames to replay, each at full resolution [default: the path's frames; a longer replay wraps around].
    #[arg(long, requires = "script", value_parser = clap::value_parser!(u64).range(1..=lf_core::MAX_FRAMES as u64))]
    pub(crate) frames: Option<u64>,
    /// Save the last replayed frame as a PNG (bit for bit what `view` writes for its camera at one ray per pixel: `lf view --supersample 1`, `vlf view --supersample 1`).
    #[arg(long, requires = "script")]
    pub(crate) screenshot: Option<PathBuf>,
    /// Replay without opening a window (no display needed).
    #[arg(long, requires = "script")]
    pub(crate) headless: bool,
    /// Directory for screenshots (P: walk-001.png + walk-001.camera.json) and cameras (C: camera-001.json).
    #[arg(long, default_value = ".")]
    pub(crate) out_dir: PathBuf,
}

/// Checks `walk`'s arguments before anything is loaded: the outputs can be
/// written (the screenshot's, returned) and, unless replaying headless, that
/// there is a display.
pub(crate) fn check_walk_args(ctx: &Ctx, a: &WalkArgs, field: &Path) -> Result<Option<Output>> {
    lf_core::check_exposure(a.exposure)?;
    let mut shot_out = None;
    if let Some(shot) = &a.screenshot {
        if lf_core::ImageFormat::from_path(shot)? != lf_core::ImageFormat::Png {
            bail!(
                "cannot write {}: screenshots are PNG (end the name in .png)",
                shot.display()
            );
        }
        let inputs: Vec<&Path> = std::iter::once(field).chain(a.script.as_deref()).collect();
        shot_out = Some(ctx.output(shot, lf_core::fsio::IMAGE, &inputs)?);
    }
    if a.script.is_none() && !a.out_dir.is_dir() {
        bail!(
            "--out-dir {}: no such directory (screenshots and cameras are saved there)",
            a.out_dir.display()
        );
    }
    if !(a.script.is_some() && a.headless) {
        lf_walk::display_available()?;
    }
    Ok(shot_out)
}

/// Runs `walk` on a loaded field: the window, or the scripted replay.
pub(crate) fn walk(
    ctx: &Ctx,
    a: &WalkArgs,
    shot: Option<&Output>,
    field: &lf_walk::WalkField,
    filter: lf_core::Filter,
    home: Option<&CameraSpec>,
) -> Result<()> {
    let bin = env!("CARGO_BIN_NAME");
    // Without a camera file the base that camera flags adjust is `home`
    // (an imported light field's centre camera) or the default view
    // (outside the scene, looking at its centre, 1280x720).
    let start = if a.camera.camera.is_some() {
        resolve_camera_spec(&a.camera)?
    } else if let Some(home) = home {
        resolve_camera_or(&a.camera, Some(home))?
    } else {
        let base = CameraSpec {
            focus_distance: None,
            ..field.default_camera(1280, 720).to_spec()
        };
        base.overridden_by(&camera_flags(&a.camera)).resolve()?
    };
    let mut opts = lf_walk::WalkOptions::new(start, filter);
    opts.exposure = a.exposure;
    opts.out_dir = a.out_dir.clone();
    opts.title = format!("{bin} walk");
    opts.quiet = ctx.quiet;
    let Some(script_file) = &a.script else {
        lf_core::check_memory(
            lf_walk::frame_memory_bytes(start.width, start.height),
            "the window's frames",
        )?;
        if !field.represents(start.eye) {
            warn(format!(
                "the camera eye {} is inside the scene's box: a light field only represents views from outside it (the window says so until you move out)",
                start.eye
            ));
        }
        ctx.note(format!(
            "walking {} ({}); H shows the controls, Esc quits",
            field.label,
            filter.name()
        ));
        return Ok(lf_walk::run_window(field, &opts)?);
    };
    let mut script = lf_walk::Script::from_file(script_file)?;
    if let Some((w, h)) = a.camera.size {
        script = script.with_size(w, h)?;
    }
    let frames = a.frames.map_or(script.len(), |n| n as usize);
    let first = script.camera(0)?;
    lf_core::check_memory(lf_walk::frame_memory_bytes(first.width, first.height), "these frames")?;
    if let Some((i, c)) = script.first_invalid(field, frames)? {
        warn(format!(
            "the script enters the scene's box (first at frame {i}, eye {}): a light field only represents views from outside it",
            c.eye
        ));
    }
    let stats = lf_walk::replay(field, &opts, &script, frames, shot, !a.headless)?;
    ctx.note(format!(
        "replayed {} frames of {}x{} ({}{}) in {:.2} s: median {:.2} ms render + {:.2} ms present, {:.1} frames/s{}",
        stats.frames,
        stats.width,
        stats.height,
        filter.name(),
        if stats.windowed { ", in a window" } else { ", headless" },
        stats.total_seconds,
        1e3 * lf_walk::median(&stats.render_seconds),
        1e3 * lf_walk::median(&stats.present_seconds),
        stats.fps(),
        a.screenshot
            .as_ref()
            .map(|p| format!(" -> {}", p.display()))
            .unwrap_or_default()
    ));
    Ok(())
}

/// `--supersample S`, checked: 1 to [`lf_core::MAX_PIXEL_SAMPLES`].
pub(crate) fn check_supersample(s: u32) -> Result<u32> {
    if !(1..=lf_core::MAX_PIXEL_SAMPLES).contains(&s) {
        anyhow::bail!(
            "--supersample: {s} is outside 1..={} (S×S rays per pixel)",
            lf_core::MAX_PIXEL_SAMPLES
        );
    }
    Ok(s)
}

/// `--shard I/N`, parsed.
pub(crate) fn parse_shard(s: &str) -> Result<lf_core::shard::ShardSpec, String> {
    s.parse()
}

/// The program and its build, as shard files record it: the version and
/// the executable's build id (the GNU build-id the linker writes, which
/// changes with any object linked in; else a CRC-32 of the executable), so
/// that shards traced by different builds (which may trace differently)
/// are never merged.
pub(crate) fn producer() -> String {
    let bin = env!("CARGO_BIN_NAME");
    let version = env!("CARGO_PKG_VERSION");
    if let Some(id) = buildid::build_id().filter(|id| !id.is_empty()) {
        let hex: String = id.iter().map(|b| format!("{b:02x}")).collect();
        return format!("{bin} {version} (build id {hex})");
    }
    match std::env::current_exe().and_then(std::fs::read) {
        Ok(bytes) => format!("{bin} {version} (executable crc32 {:08x})", crc32fast::hash(&bytes)),
        Err(_) => format!("{bin} {version}"),
    }
}

/// Refuses a shard file written to a name that says it is an image, a
/// light field, a `.lfz` or a `.vlf`: with `--shard`, `-o` names the shard
/// file, and `lf merge` writes the output.
pub(crate) fn check_shard_name(path: &Path) -> Result<()> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if let Some(e) = ext.filter(|e| ["png", "exr", "lf", "lfz", "vlf"].contains(&e.as_str())) {
        bail!(
            "with --shard, -o names the shard file (for example part-1.lfshard), not the .{e} output, which `lf merge` writes: {} would be a shard file under an output's name",
            path.display()
        );
    }
    Ok(())
}

/// The summary line of a finished shard.
pub(crate) fn shard_note(
    spec: lf_core::shard::ShardSpec,
    r: &lf_core::shard::ShardReport,
    what: &str,
    out: &Path,
) -> String {
    format!(
        "shard {spec}: {} of {} {what} in {:.2} s (pilot {:.2} s), {} paths, {} -> {}",
        r.units.0,
        r.units.1,
        r.stats.seconds,
        r.stats.pilot_seconds,
        r.stats.paths,
        lf_core::human_bytes(r.file_bytes),
        out.display()
    )
}
