//! The window: winit's event loop, a softbuffer surface, and the glue from
//! events to the [`Controller`] and from frames to the screen.

use std::io::Write;
use std::num::NonZeroU32;
use std::path::PathBuf;
use std::rc::Rc;
use std::time::{Duration, Instant};

use lf_core::fsio::Output;
use lf_core::{Filter, Ray, ResolvedCamera};
use winit::application::ApplicationHandler;
use winit::dpi::{PhysicalPosition, PhysicalSize};
use winit::event::{ElementState, KeyEvent, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{KeyCode, PhysicalKey};
use winit::window::{Window, WindowId};

use crate::overlay::{Canvas, AMBER, WHITE};
use crate::{
    help_for, next_free_name, render_frame, save_camera, save_frame, Command, Controller, Frame, Governor, Key,
    ReplayStats, Response, Script, WalkError, WalkField, WalkOptions,
};

/// Whether a display to open windows on is configured (on X11 systems:
/// `DISPLAY` is set); `Err` says why not. Opening it may still fail (see [`run_window`]).
pub fn display_available() -> Result<(), WalkError> {
    // Elsewhere than X11 systems winit finds the platform's own window system.
    if cfg!(any(
        not(unix),
        target_os = "macos",
        target_os = "ios",
        target_os = "android"
    )) {
        return Ok(());
    }
    let set = |v: &str| std::env::var_os(v).is_some_and(|s| !s.is_empty());
    if set("DISPLAY") {
        Ok(())
    } else if set("WAYLAND_DISPLAY") {
        Err(WalkError::NoDisplay {
            reason: "WAYLAND_DISPLAY is set but DISPLAY is not (is XWayland running?)".into(),
        })
    } else {
        Err(WalkError::NoDisplay {
            reason: "DISPLAY is not set".into(),
        })
    }
}

fn event_loop() -> Result<EventLoop<()>, WalkError> {
    display_available()?;
    EventLoop::new().map_err(|e| WalkError::NoDisplay {
        reason: format!(
            "cannot connect to the display {:?}: {e}",
            std::env::var("DISPLAY").unwrap_or_default()
        ),
    })
}

/// Maps a physical key to the viewer's keys.
pub fn map_key(code: KeyCode) -> Option<Key> {
    Some(match code {
        KeyCode::KeyW => Key::W,
        KeyCode::KeyA => Key::A,
        KeyCode::KeyS => Key::S,
        KeyCode::KeyD => Key::D,
        KeyCode::KeyQ => Key::Q,
        KeyCode::KeyE => Key::E,
        KeyCode::ArrowUp => Key::ArrowUp,
        KeyCode::ArrowDown => Key::ArrowDown,
        KeyCode::ArrowLeft => Key::ArrowLeft,
        KeyCode::ArrowRight => Key::ArrowRight,
        KeyCode::PageUp => Key::PageUp,
        KeyCode::PageDown => Key::PageDown,
        KeyCode::Digit1 | KeyCode::Numpad1 => Key::Digit1,
        KeyCode::Digit2 | KeyCode::Numpad2 => Key::Digit2,
        KeyCode::Digit3 | KeyCode::Numpad3 => Key::Digit3,
        KeyCode::Digit4 | KeyCode::Numpad4 => Key::Digit4,
        KeyCode::BracketLeft => Key::BracketLeft,
        KeyCode::BracketRight => Key::BracketRight,
        KeyCode::Comma => Key::Comma,
        KeyCode::Period => Key::Period,
        KeyCode::KeyF => Key::F,
        KeyCode::KeyR => Key::R,
        KeyCode::KeyP => Key::P,
        KeyCode::KeyC => Key::C,
        KeyCode::KeyH => Key::H,
        KeyCode::F1 => Key::F1,
        KeyCode::Escape => Key::Escape,
        _ => return None,
    })
}

struct Gfx {
    window: Rc<Window>,
    surface: softbuffer::Surface<Rc<Window>, Rc<Window>>,
    // The surface needs its context alive.
    _context: softbuffer::Context<Rc<Window>>,
    size: (u32, u32),
}

impl Gfx {
    fn open(event_loop: &ActiveEventLoop, title: &str, width: u32, height: u32) -> Result<Gfx, WalkError> {
        let attrs = Window::default_attributes()
            .with_title(title)
            .with_inner_size(PhysicalSize::new(width, height));
        let window = Rc::new(
            event_loop
                .create_window(attrs)
                .map_err(|e| WalkError::Window(format!("cannot open a window: {e}")))?,
        );
        let context = softbuffer::Context::new(window.clone())
            .map_err(|e| WalkError::Window(format!("cannot draw to the display: {e}")))?;
        let surface = softbuffer::Surface::new(&context, window.clone())
            .map_err(|e| WalkError::Window(format!("cannot create a drawing surface: {e}")))?;
        let size = window.inner_size();
        let mut gfx = Gfx {
            window,
            surface,
            _context: context,
            size: (0, 0),
        };
        gfx.resize(size.width, size.height)?;
        Ok(gfx)
    }

    /// Follows the window's size; a zero size (minimised) is kept and
    /// nothing is drawn until it grows.
    fn resize(&mut self, width: u32, height: u32) -> Result<(), WalkError> {
        if let (Some(w), Some(h)) = (NonZeroU32::new(width), NonZeroU32::new(height)) {
            self.surface
                .resize(w, h)
                .map_err(|e| WalkError::Window(format!("cannot resize the drawing surface: {e}")))?;
        }
        self.size = (width, height);
        Ok(())
    }

    /// Shows `frame` (cropped or padded with black to the window's size)
    /// with `decorate` drawing the overlay over it.
    fn present(&mut self, frame: &Frame, decorate: impl FnOnce(&mut Canvas)) -> Result<(), WalkError> {
        let (w, h) = self.size;
        if w == 0 || h == 0 {
            return Ok(());
        }
        let mut buffer = self
            .surface
            .buffer_mut()
            .map_err(|e| WalkError::Window(format!("cannot get the window's pixels: {e}")))?;
        if buffer.len() != (w * h) as usize {
            // The surface has not caught up with a resize yet.
            return Ok(());
        }
        if (frame.width, frame.height) == (w, h) {
            buffer.copy_from_slice(&frame.pixels);
        } else {
            let cw = w.min(frame.width) as usize;
            for (y, row) in buffer.chunks_mut(w as usize).enumerate() {
                if y < frame.height as usize && cw > 0 {
                    let src = &frame.pixels[y * frame.width as usize..][..cw];
                    row[..cw].copy_from_slice(src);
                    row[cw..].fill(0);
                } else {
                    row.fill(0);
                }
            }
        }
        decorate(&mut Canvas {
            pixels: &mut buffer,
            width: w,
            height: h,
        });
        buffer
            .present()
            .map_err(|e| WalkError::Window(format!("cannot show the frame: {e}")))
    }
}

/// What is on screen, to know when a new frame is needed.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Shown {
    camera: ResolvedCamera,
    filter: Filter,
    reduction: u32,
}

struct Message {
    text: String,
    colour: u32,
    until: Instant,
}

/// How long a message stays on screen.
const MESSAGE_SECONDS: f64 = 3.0;

struct Interactive<'a> {
    field: &'a WalkField<'a>,
    opts: &'a WalkOptions,
    gfx: Option<Gfx>,
    controller: Controller,
    governor: Governor,
    frame: Frame,
    shown: Option<Shown>,
    inside: bool,
    help: bool,
    message: Option<Message>,
    overlay_dirty: bool,
    dragging: bool,
    cursor: Option<PhysicalPosition<f64>>,
    last_tick: Instant,
    /// Seconds the last overlay and present took (added to the render
    /// time for the frames/s shown).
    present_seconds: f64,
    title_at: Instant,
    error: Option<WalkError>,
}

/// Opens a window and walks `field` from `opts.camera` until the window is
/// closed or Esc is pressed. The field is loaded before: nothing here reads
/// files. Errors: no display ([`WalkError::NoDisplay`], which suggests the
/// headless replay), or a window system failure.
pub fn run_window(field: &WalkField, opts: &WalkOptions) -> Result<(), WalkError> {
    let event_loop = event_loop()?;
    let mut app = Interactive {
        field,
        opts,
        gfx: None,
        controller: Controller::new(opts.camera, field.scene_size(), opts.filter, field.supported()),
        governor: Governor::new(opts.moving_budget),
        frame: Frame::default(),
        shown: None,
        inside: false,
        help: false,
        message: None,
        overlay_dirty: true,
        dragging: false,
        cursor: None,
        last_tick: Instant::now(),
        present_seconds: 0.0,
        title_at: Instant::now(),
        error: None,
    };
    event_loop
        .run_app(&mut app)
        .map_err(|e| WalkError::Window(e.to_string()))?;
    match app.error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

impl Interactive<'_> {
    fn say(&mut self, text: impl Into<String>, colour: u32) {
        self.message = Some(Message {
            text: text.into(),
            colour,
            until: Instant::now() + Duration::from_secs_f64(MESSAGE_SECONDS),
        });
        self.overlay_dirty = true;
    }

    fn respond(&mut self, r: Response, event_loop: &ActiveEventLoop) {
        match r {
            Response::None => {}
            Response::Changed(m) => self.say(m, WHITE),
            Response::Refused(m) => self.say(m, AMBER),
            Response::Command(Command::Quit) => event_loop.exit(),
            Response::Command(Command::ToggleHelp) => {
                self.help = !self.help;
                self.overlay_dirty = true;
            }
            Response::Command(Command::AutoFocus) => {
                // The depth-corrected lookup finds the surface on the ray
                // itself; the nearest sample's depth belongs to its own line.
                let c = self.controller.camera();
                let field = self.field.field;
                let filter = if field.supports(Filter::DepthCorrected) {
                    Filter::DepthCorrected
                } else {
                    Filter::Nearest
                };
                let depth = field
                    .radiance(&Ray::new(c.eye, c.target - c.eye), filter)
                    .map_or(f32::INFINITY, |s| s.depth);
                let r = self.controller.set_focus(depth);
                self.respond(r, event_loop);
            }
            Response::Command(Command::Screenshot) => {
                let r = self.screenshot();
                self.report(r);
            }
            Response::Command(Command::SaveCamera) => {
                let path = next_free_name(&self.opts.out_dir, "camera", &["json"]).with_extension("json");
                let r = save_camera(&self.controller.camera(), &path).map(|_| format!("saved {}", path.display()));
                self.report(r);
            }
        }
    }

    fn report(&mut self, r: Result<String, WalkError>) {
        match r {
            Ok(m) => {
                if !self.opts.quiet {
                    // The window shows it too: a failed write to stderr
                    // (closed or full) must not end the walk.
                    let _ = writeln!(std::io::stderr(), "{}: {m}", self.opts.title);
                }
                self.say(m, WHITE);
            }
            Err(e) => {
                let _ = writeln!(std::io::stderr(), "{}: {e}", self.opts.title);
                self.say(e.to_string(), AMBER);
            }
        }
    }

    /// Saves the view at full resolution, without the overlay, and its
    /// camera beside it.
    fn screenshot(&mut self) -> Result<String, WalkError> {
        let camera = self.controller.camera();
        let filter = self.controller.filter();
        let full = Shown {
            camera,
            filter,
            reduction: 1,
        };
        let mut fresh = Frame::default();
        let frame = if self.shown == Some(full) && !self.inside {
            &self.frame
        } else {
            let view = self.opts.view_options(filter);
            render_frame(self.field.field, &camera, &view, self.opts.exposure, 1, &mut fresh);
            &fresh
        };
        let stem: PathBuf = next_free_name(&self.opts.out_dir, "walk", &["png", "camera.json"]);
        let png = stem.with_extension("png");
        let out = Output::new(&png, lf_core::fsio::IMAGE).map_err(|source| WalkError::Save {
            path: png.clone(),
            source,
        })?;
        save_frame(frame, &out)?;
        let cam = stem.with_extension("camera.json");
        save_camera(&camera, &cam)?;
        let mut note = format!("saved {} and {}", png.display(), cam.display());
        if !self.field.represents(camera.eye) {
            note.push_str(" (from inside the scene's box: not a valid light field view)");
        }
        Ok(note)
    }

    fn redraw(&mut self) -> Result<(), WalkError> {
        let Some(gfx) = self.gfx.as_mut() else { return Ok(()) };
        let (w, h) = gfx.size;
        if w == 0 || h == 0 {
            return Ok(());
        }
        let start = Instant::now();
        self.controller.set_size(w, h);
        let camera = self.controller.camera();
        let filter = self.controller.filter();
        let lens = camera.aperture > 0.0;
        let reduction = if self.controller.is_moving() {
            self.governor.reduction(filter, lens, w, h)
        } else {
            1
        };
        self.inside = !self.field.represents(camera.eye);
        if self.inside {
            self.frame.width = w;
            self.frame.height = h;
            self.frame.pixels.clear();
            self.frame.pixels.resize((w * h) as usize, 0x0018_1818);
            self.frame.reduction = 1;
            self.frame.seconds = 0.0;
        } else {
            let view = self.opts.view_options(filter);
            render_frame(
                self.field.field,
                &camera,
                &view,
                self.opts.exposure,
                reduction,
                &mut self.frame,
            );
            let pixels = (w as u64).div_ceil(reduction as u64) * (h as u64).div_ceil(reduction as u64);
            self.governor.record(filter, lens, pixels, self.frame.seconds);
        }
        self.shown = Some(Shown {
            camera,
            filter,
            reduction,
        });
        if self.message.as_ref().is_some_and(|m| Instant::now() >= m.until) {
            self.message = None;
        }
        let timing = if self.inside {
            "no image".to_string()
        } else {
            let ms = 1e3 * (self.frame.seconds + self.present_seconds);
            format!("{ms:.1} ms ({:.0} fps)", 1e3 / ms.max(1e-3))
        };
        let reduced = if reduction > 1 {
            format!(" at 1/{reduction}")
        } else {
            String::new()
        };
        let status = format!("{}  {w}x{h}{reduced}  {timing}  H: help", filter.name());
        let (inside, help, message) = (self.inside, self.help, &self.message);
        let b = self.field.bounds;
        gfx.present(&self.frame, |c| {
            if inside {
                c.panel(
                    &[
                        ("The camera is inside the scene's box.".to_string(), AMBER),
                        (String::new(), WHITE),
                        ("A light field only holds the views from outside".to_string(), WHITE),
                        ("the scene's convex hull, so there is nothing".to_string(), WHITE),
                        ("valid to show here.".to_string(), WHITE),
                        (String::new(), WHITE),
                        (
                            format!(
                                "box [{:.2}, {:.2}, {:.2}] .. [{:.2}, {:.2}, {:.2}]",
                                b.min.x, b.min.y, b.min.z, b.max.x, b.max.y, b.max.z
                            ),
                            WHITE,
                        ),
                        ("Move back out (S) or reset the camera (R).".to_string(), WHITE),
                    ],
                    (0.5, 0.5),
                );
            }
            if help {
                let mut lines = vec![("Controls".to_string(), AMBER)];
                let keys = help_for(self.field.supported());
                lines.extend(keys.iter().map(|(k, what)| (format!("{k:<20} {what}"), WHITE)));
                c.panel(&lines, (0.5, 0.5));
            }
            if let Some(m) = message {
                c.panel(&[(m.text.clone(), m.colour)], (0.0, 0.0));
            }
            c.panel(&[(status, WHITE)], (0.0, 1.0));
        })?;
        self.overlay_dirty = false;
        let ms = start.elapsed().as_secs_f64() * 1e3;
        self.present_seconds = (ms * 1e-3 - self.frame.seconds).max(0.0);
        if self.title_at.elapsed() > Duration::from_millis(250) || reduction == 1 {
            self.title_at = Instant::now();
            gfx.window.set_title(&format!(
                "{}: {}  |  {}  |  {:.1} ms, {:.0} fps",
                self.opts.title,
                self.field.label,
                filter.name(),
                ms,
                1e3 / ms.max(1e-3)
            ));
        }
        Ok(())
    }

    fn wanted(&self) -> Option<Shown> {
        let (w, h) = self.gfx.as_ref()?.size;
        if w == 0 || h == 0 {
            return None;
        }
        let mut camera = self.controller.camera();
        camera.width = w;
        camera.height = h;
        let filter = self.controller.filter();
        let reduction = if self.controller.is_moving() {
            self.governor.reduction(filter, camera.aperture > 0.0, w, h)
        } else {
            1
        };
        Some(Shown {
            camera,
            filter,
            reduction,
        })
    }

    fn fail(&mut self, e: WalkError, event_loop: &ActiveEventLoop) {
        self.error.get_or_insert(e);
        event_loop.exit();
    }
}

impl ApplicationHandler for Interactive<'_> {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.gfx.is_some() {
            return;
        }
        let c = self.opts.camera;
        let title = format!("{}: {}", self.opts.title, self.field.label);
        match Gfx::open(event_loop, &title, c.width, c.height) {
            Ok(g) => {
                g.window.request_redraw();
                self.gfx = Some(g);
                self.say("H: help   drag: look   WASD: move   Esc: quit", WHITE);
            }
            Err(e) => self.fail(e, event_loop),
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                if let Some(g) = self.gfx.as_mut() {
                    if let Err(e) = g.resize(size.width, size.height) {
                        self.fail(e, event_loop);
                    }
                }
                if size.width > 0 && size.height > 0 {
                    // A screenshot or camera saved before the next frame
                    // already has the new size.
                    self.controller.set_size(size.width, size.height);
                }
            }
            WindowEvent::Focused(false) => {
                // Keys released while another window has focus never reach us.
                for k in [Key::W, Key::A, Key::S, Key::D, Key::Q, Key::E, Key::Shift, Key::Control] {
                    self.controller.key(k, false);
                }
                self.dragging = false;
            }
            WindowEvent::ModifiersChanged(m) => {
                self.controller.key(Key::Shift, m.state().shift_key());
                self.controller.key(Key::Control, m.state().control_key());
            }
            WindowEvent::KeyboardInput {
                event:
                    KeyEvent {
                        physical_key: PhysicalKey::Code(code),
                        state,
                        repeat,
                        ..
                    },
                is_synthetic,
                ..
            } => {
                let pressed = state == ElementState::Pressed;
                match map_key(code) {
                    // winit replays the keys held when the window gains
                    // focus: a held W walks on, but a P held while clicking
                    // into the window is no new screenshot.
                    Some(key) if is_synthetic && pressed && !key.is_held() => {}
                    Some(key) => {
                        let r = self.controller.key(key, pressed);
                        if !(repeat && matches!(r, Response::Command(_))) {
                            self.respond(r, event_loop);
                        }
                    }
                    None => {}
                }
            }
            WindowEvent::MouseInput {
                state,
                button: MouseButton::Left,
                ..
            } => {
                self.dragging = state == ElementState::Pressed;
            }
            WindowEvent::CursorMoved { position, .. } => {
                if let (true, Some(p)) = (self.dragging, self.cursor) {
                    self.controller
                        .look((position.x - p.x) as f32, (position.y - p.y) as f32);
                }
                self.cursor = Some(position);
            }
            WindowEvent::CursorLeft { .. } => self.cursor = None,
            WindowEvent::MouseWheel { delta, .. } => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => (p.y / 40.0) as f32,
                };
                let r = self.controller.scroll(lines);
                self.respond(r, event_loop);
            }
            WindowEvent::RedrawRequested => {
                if let Err(e) = self.redraw() {
                    self.fail(e, event_loop);
                }
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        let now = Instant::now();
        let dt = (now - self.last_tick).as_secs_f32();
        self.last_tick = now;
        self.controller.update(dt);
        let expired = self.message.as_ref().is_some_and(|m| now >= m.until);
        let stale = self.wanted().is_some_and(|w| Some(w) != self.shown);
        if let Some(g) = &self.gfx {
            if stale || expired || self.overlay_dirty {
                g.window.request_redraw();
            }
        }
        // Spin only while held keys move the camera; otherwise sleep until
        // the next event, the end of a drag's settling time (for the full-
        // resolution frame) or a message's expiry.
        let settle = self.controller.settle_left();
        let wake = [
            (settle > 0.0).then(|| now + Duration::from_secs_f32(settle)),
            self.message.as_ref().map(|m| m.until.max(now)),
        ]
        .into_iter()
        .flatten()
        .min();
        let flow = match wake {
            _ if self.controller.is_walking() => ControlFlow::Poll,
            Some(t) => ControlFlow::WaitUntil(t),
            None => ControlFlow::Wait,
        };
        event_loop.set_control_flow(flow);
    }
}

struct Replayer<'a> {
    field: &'a WalkField<'a>,
    opts: &'a WalkOptions,
    script: &'a Script,
    frames: usize,
    gfx: Option<Gfx>,
    frame: Frame,
    next: usize,
    stats: ReplayStats,
    started: Option<Instant>,
    error: Option<WalkError>,
}

/// [`crate::replay`] in a window: each redraw renders and shows the next
/// frame, until `frames` have been shown.
pub(crate) fn replay_in_window(
    field: &WalkField,
    opts: &WalkOptions,
    script: &Script,
    frames: usize,
    screenshot: Option<&Output>,
) -> Result<ReplayStats, WalkError> {
    let event_loop = event_loop()?;
    let mut app = Replayer {
        field,
        opts,
        script,
        frames,
        gfx: None,
        frame: Frame::default(),
        next: 0,
        stats: ReplayStats {
            windowed: true,
            ..Default::default()
        },
        started: None,
        error: None,
    };
    event_loop
        .run_app(&mut app)
        .map_err(|e| WalkError::Window(e.to_string()))?;
    if let Some(e) = app.error {
        return Err(e);
    }
    let mut stats = app.stats;
    stats.frames = app.next;
    if let Some(path) = screenshot {
        if stats.frames > 0 {
            save_frame(&app.frame, path)?;
        }
    }
    stats.last_frame = (stats.frames > 0).then_some(app.frame);
    Ok(stats)
}

impl Replayer<'_> {
    fn step(&mut self) -> Result<bool, WalkError> {
        if self.next >= self.frames {
            return Ok(false);
        }
        let Some(gfx) = self.gfx.as_mut() else { return Ok(true) };
        let camera = self.script.camera(self.next)?;
        let started = *self.started.get_or_insert_with(Instant::now);
        let view = self.opts.view_options(self.opts.filter);
        render_frame(self.field.field, &camera, &view, self.opts.exposure, 1, &mut self.frame);
        let t = Instant::now();
        let status = format!(
            "replay {}/{}  {}  {}x{}  {:.1} ms",
            self.next + 1,
            self.frames,
            self.opts.filter.name(),
            camera.width,
            camera.height,
            self.frame.seconds * 1e3
        );
        gfx.present(&self.frame, |c| c.panel(&[(status, WHITE)], (0.0, 1.0)))?;
        self.stats.render_seconds.push(self.frame.seconds);
        self.stats.present_seconds.push(t.elapsed().as_secs_f64());
        (self.stats.width, self.stats.height) = (camera.width, camera.height);
        self.next += 1;
        self.stats.total_seconds = started.elapsed().as_secs_f64();
        Ok(self.next < self.frames)
    }
}

impl ApplicationHandler for Replayer<'_> {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.gfx.is_some() {
            return;
        }
        let size = match self.script.camera(0) {
            Ok(c) => (c.width, c.height),
            Err(e) => {
                self.error = Some(e.into());
                return event_loop.exit();
            }
        };
        let title = format!("{}: {} (replay)", self.opts.title, self.field.label);
        match Gfx::open(event_loop, &title, size.0, size.1) {
            Ok(g) => {
                g.window.request_redraw();
                self.gfx = Some(g);
            }
            Err(e) => {
                self.error = Some(e);
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                if let Some(g) = self.gfx.as_mut() {
                    if let Err(e) = g.resize(size.width, size.height) {
                        self.error = Some(e);
                        event_loop.exit();
                    }
                }
            }
            WindowEvent::RedrawRequested => match self.step() {
                Ok(true) => {
                    if let Some(g) = &self.gfx {
                        g.window.request_redraw();
                    }
                }
                Ok(false) => event_loop.exit(),
                Err(e) => {
                    self.error = Some(e);
                    event_loop.exit();
                }
            },
            _ => {}
        }
    }

    fn about_to_wait(&mut self, _: &ActiveEventLoop) {
        // Keep going even where the window system sends no redraw of its own.
        if let Some(g) = &self.gfx {
            if self.next < self.frames {
                g.window.request_redraw();
            }
        }
    }
}
