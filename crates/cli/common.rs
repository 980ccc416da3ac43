//! What the `lf` and `vlf` binaries share: camera flags, progress bars,
//! messages and output checks.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use lf_core::{Camera, CameraSpec, Progress};
use lf_scene::Scene;

/// A camera from a file and/or flags (flags override the file).
#[derive(Args, Clone)]
pub(crate) struct CameraArgs {
    /// Camera file (JSON: eye, target, up, vfov_deg, width, height, aperture, focus_distance).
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
    /// Image size WIDTHxHEIGHT (default 512x512).
    #[arg(long, value_parser = parse_size)]
    pub(crate) size: Option<(u32, u32)>,
    /// Lens radius for depth of field, scene units (0: pinhole).
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) aperture: Option<f32>,
    /// Distance of the plane in focus, along the view direction (default: eye to target).
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) focus: Option<f32>,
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
}

impl Ctx {
    pub(crate) fn note(&self, msg: impl std::fmt::Display) {
        if !self.quiet {
            eprintln!("{msg}");
        }
    }
}

pub(crate) fn warn(msg: impl std::fmt::Display) {
    eprintln!("{}: warning: {msg}", env!("CARGO_BIN_NAME"));
}

/// Fails early, before long work, if `path` cannot be an output: its
/// directory must exist.
pub(crate) fn check_output_dir(path: &Path) -> Result<()> {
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
    }
}

pub(crate) fn resolve_camera_spec(args: &CameraArgs) -> Result<lf_core::ResolvedCamera> {
    let base = match &args.camera {
        Some(p) => CameraSpec::from_file(p)?,
        None => CameraSpec::default(),
    };
    let spec = base.overridden_by(&camera_flags(args));
    if spec.eye.is_none() && args.camera.is_none() {
        bail!("no camera: give --camera FILE, or at least --eye X,Y,Z and --target X,Y,Z");
    }
    Ok(spec.resolve()?)
}

pub(crate) fn load_scene(path: &Path) -> Result<Scene> {
    let scene = Scene::load(path)?;
    for w in &scene.report.warnings {
        warn(format!("{}: {w}", path.display()));
    }
    Ok(scene)
}

pub(crate) fn check_output_tree(dir: &Path, force: bool) -> Result<()> {
    if dir.exists() {
        if !dir.is_dir() {
            bail!("cannot write {}: it exists and is not a directory", dir.display());
        }
        let empty = std::fs::read_dir(dir)
            .with_context(|| format!("cannot read {}", dir.display()))?
            .next()
            .is_none();
        if !empty && !force {
            bail!(
                "{} exists and is not empty; choose another directory or give --force to replace it",
                dir.display()
            );
        }
    }
    check_output_dir(dir)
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
    let (threads, quiet) = (global.threads, global.quiet);
    let bin = env!("CARGO_BIN_NAME");
    if let Some(n) = threads {
        if let Err(e) = rayon::ThreadPoolBuilder::new().num_threads(n as usize).build_global() {
            eprintln!("{bin}: error: cannot start {n} threads: {e}");
            return std::process::ExitCode::FAILURE;
        }
    }
    match command(&Ctx { quiet }) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{bin}: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// The end of `walk --help`: examples and the controls.
pub(crate) fn walk_help(examples: &[&str]) -> String {
    let mut s = String::from("Examples:\n");
    for e in examples {
        s.push_str(&format!("  {e}\n"));
    }
    s.push_str("\nControls (also on screen with H):\n");
    for (k, what) in lf_walk::HELP {
        s.push_str(&format!("  {k:<22} {what}\n"));
    }
    s
}

/// The options of `lf walk` and `vlf walk` besides the field and filter.
#[derive(Args)]
pub(crate) struct WalkArgs {
    #[command(flatten)]
    pub(crate) camera: CameraArgs,
    /// Exposure multiplier (as for PNG output).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub(crate) exposure: f32,
    /// Replay a camera path (or camera) file instead of taking input, then exit.
    #[arg(long, conflicts_with_all = ["camera", "eye", "target", "up", "fov", "aperture", "focus"])]
    pub(crate) script: Option<PathBuf>,
    /// Frames to replay, each at full resolution [default: the path's frames; a longer replay wraps around].
    #[arg(long, requires = "script", value_parser = clap::value_parser!(u64).range(1..=lf_core::MAX_FRAMES as u64))]
    pub(crate) frames: Option<u64>,
    /// Save the last replayed frame as a PNG (bit for bit what `view` writes for its camera).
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
/// written and, unless replaying headless, that there is a display.
pub(crate) fn check_walk_args(a: &WalkArgs) -> Result<()> {
    if !(a.exposure.is_finite() && a.exposure > 0.0) {
        bail!("--exposure {} must be a finite number > 0", a.exposure);
    }
    if let Some(shot) = &a.screenshot {
        if lf_core::ImageFormat::from_path(shot)? != lf_core::ImageFormat::Png {
            bail!(
                "cannot write {}: screenshots are PNG (end the name in .png)",
                shot.display()
            );
        }
        check_output_dir(shot)?;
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
    Ok(())
}

/// Runs `walk` on a loaded field: the window, or the scripted replay.
pub(crate) fn walk(ctx: &Ctx, a: &WalkArgs, field: &lf_walk::WalkField, filter: lf_core::Filter) -> Result<()> {
    let bin = env!("CARGO_BIN_NAME");
    // Without a camera file the default view (outside the scene, looking at
    // its centre, 1280x720) is the base that camera flags adjust.
    let start = if a.camera.camera.is_some() {
        resolve_camera_spec(&a.camera)?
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
        lf_core::check_memory(start.width as u64 * start.height as u64 * 8, "the window's frames")?;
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
    lf_core::check_memory(first.width as u64 * first.height as u64 * 8, "these frames")?;
    if let Some((i, c)) = script.first_invalid(field, frames)? {
        warn(format!(
            "the script enters the scene's box (first at frame {i}, eye {}): a light field only represents views from outside it",
            c.eye
        ));
    }
    let stats = lf_walk::replay(field, &opts, &script, frames, a.screenshot.as_deref(), !a.headless)?;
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
