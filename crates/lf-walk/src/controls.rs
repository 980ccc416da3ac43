//! Input → camera: the walk viewer's controls, free of any window system so
//! that they can be driven (and tested) by plain events.

use glam::{Quat, Vec3};
use lf_core::{Filter, ResolvedCamera};

/// The keys the viewer reacts to, by their position on a US keyboard (the
/// window layer maps physical key codes onto these, so WASD stays WASD on
/// other layouts).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Key {
    /// W: move forward.
    W,
    /// A: move left.
    A,
    /// S: move back.
    S,
    /// D: move right.
    D,
    /// Q: move down.
    Q,
    /// E: move up.
    E,
    /// Arrow up: move forward.
    ArrowUp,
    /// Arrow down: move back.
    ArrowDown,
    /// Arrow left: move left.
    ArrowLeft,
    /// Arrow right: move right.
    ArrowRight,
    /// Page up: move up.
    PageUp,
    /// Page down: move down.
    PageDown,
    /// Shift (either): move faster.
    Shift,
    /// Control (either): move slower.
    Control,
    /// 1: nearest reconstruction.
    Digit1,
    /// 2: quadrilinear (interpolated) reconstruction.
    Digit2,
    /// 3: depth-corrected reconstruction.
    Digit3,
    /// 4: exact-visibility reconstruction.
    Digit4,
    /// `[`: smaller aperture.
    BracketLeft,
    /// `]`: larger aperture.
    BracketRight,
    /// `,`: focus nearer.
    Comma,
    /// `.`: focus farther.
    Period,
    /// F: focus on what the centre of the view sees.
    F,
    /// R: reset the camera.
    R,
    /// P: save a screenshot (and its camera).
    P,
    /// C: save the camera.
    C,
    /// H: show or hide the help.
    H,
    /// F1: show or hide the help.
    F1,
    /// Escape: quit.
    Escape,
}

impl Key {
    /// Whether the key acts while held (movement and the speed modifiers)
    /// rather than once per press.
    pub fn is_held(self) -> bool {
        use Key::*;
        matches!(
            self,
            W | A | S | D | Q | E | ArrowUp | ArrowDown | ArrowLeft | ArrowRight | PageUp | PageDown | Shift | Control
        )
    }
}

/// One-shot requests that the controls hand back to the viewer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Save a PNG of the current view at full resolution, with its camera.
    Screenshot,
    /// Save the current camera as a camera file.
    SaveCamera,
    /// Focus on the surface under the centre of the view.
    AutoFocus,
    /// Show or hide the on-screen help.
    ToggleHelp,
    /// Close the viewer.
    Quit,
}

/// The controls as the help screen and `--help` list them.
pub const HELP: &[(&str, &str)] = &[
    ("drag (left button)", "look around"),
    ("W A S D / arrows", "move forward, left, back, right"),
    ("E Q / PgUp PgDn", "move up, down"),
    ("Shift / Ctrl (held)", "move 4x faster / 4x slower"),
    ("scroll wheel", "zoom (field of view)"),
    ("1 2 3 4", "nearest / quadrilinear / depth-corrected / exact"),
    ("[ ]", "aperture smaller / larger (0 = pinhole)"),
    (", .", "focus nearer / farther"),
    ("F", "focus on the centre of the view"),
    ("R", "reset the camera"),
    ("P", "screenshot PNG + its camera JSON"),
    ("C", "save the camera JSON"),
    ("H / F1", "show / hide this help"),
    ("Esc", "quit"),
];

/// The controls for a field that offers the filters `supported` (nearest,
/// linear, depth-corrected, exact, as [`crate::WalkField::supported`] gives
/// them): [`HELP`] with the filter keys it does not offer left out.
pub fn help_for(supported: [bool; 4]) -> Vec<(String, String)> {
    const NAMES: [&str; 4] = ["nearest", "quadrilinear", "depth-corrected", "exact"];
    HELP.iter()
        .map(|&(k, what)| {
            if k != "1 2 3 4" {
                return (k.to_string(), what.to_string());
            }
            let offered: Vec<usize> = (0..4).filter(|&i| supported[i]).collect();
            let keys: Vec<String> = offered.iter().map(|i| (i + 1).to_string()).collect();
            let names: Vec<&str> = offered.iter().map(|&i| NAMES[i]).collect();
            (keys.join(" "), names.join(" / "))
        })
        .collect()
}

/// Seconds after the last wheel step or drag during which the view still
/// counts as moving (so that the reduced resolution does not flicker
/// between events).
pub const SETTLE_SECONDS: f32 = 0.15;

/// Field of view limits for the wheel, degrees.
pub const FOV_RANGE: (f32, f32) = (5.0, 120.0);

/// The camera being walked and the state of the keys and mouse.
///
/// Everything is in scene units. Movement is a fly camera: W/S along the
/// view direction, A/D along the camera's right, E/Q along the world up of
/// the starting camera; looking turns about that world up (yaw) and the
/// camera's right (pitch), never closer than 1° to straight up or down.
#[derive(Debug, Clone)]
pub struct Controller {
    start: ResolvedCamera,
    camera: ResolvedCamera,
    world_up: Vec3,
    /// Base speed, scene units per second.
    speed: f32,
    /// Radians of turn per pixel of drag.
    look_per_pixel: f32,
    /// The smallest non-zero aperture the `]` key steps to.
    aperture_step: f32,
    filter: Filter,
    supported: [bool; 4],
    held: Held,
    settle: f32,
}

#[derive(Debug, Clone, Copy, Default)]
struct Held {
    forward: bool,
    back: bool,
    left: bool,
    right: bool,
    up: bool,
    down: bool,
    fast: bool,
    slow: bool,
}

/// What a key press did, for the viewer to show.
#[derive(Debug, Clone, PartialEq)]
pub enum Response {
    /// Nothing to report (movement keys, releases, unknown keys).
    None,
    /// The view changed; the message says how ("aperture 0.012").
    Changed(String),
    /// The key was refused; the message says why.
    Refused(String),
    /// A request for the viewer.
    Command(Command),
}

fn filter_index(f: Filter) -> usize {
    match f {
        Filter::Nearest => 0,
        Filter::Linear => 1,
        Filter::DepthCorrected => 2,
        Filter::Exact => 3,
    }
}

impl Controller {
    /// Controls starting at `camera`, for a scene whose bounding box has the
    /// diagonal `scene_size` (it sets the walking speed, a fifth of the
    /// diagonal per second, and the first aperture step), showing `filter`
    /// among the `supported` filters (nearest, linear, depth-corrected,
    /// exact: [`Filter::ALL`]).
    pub fn new(camera: ResolvedCamera, scene_size: f32, filter: Filter, supported: [bool; 4]) -> Controller {
        let size = if scene_size.is_finite() && scene_size > 0.0 {
            scene_size
        } else {
            1.0
        };
        Controller {
            start: camera,
            camera,
            world_up: camera.up.normalize(),
            speed: 0.2 * size,
            look_per_pixel: 0.2f32.to_radians(),
            aperture_step: 0.002 * size,
            filter,
            supported,
            held: Held::default(),
            settle: 0.0,
        }
    }

    /// The camera as it stands now; its size is the view's.
    pub fn camera(&self) -> ResolvedCamera {
        self.camera
    }

    /// The reconstruction filter chosen.
    pub fn filter(&self) -> Filter {
        self.filter
    }

    /// Sets the size of the view in pixels (the window's), keeping the rest.
    pub fn set_size(&mut self, width: u32, height: u32) {
        self.camera.width = width;
        self.camera.height = height;
    }

    /// Sets the focus distance (clamped to be positive).
    pub fn set_focus(&mut self, distance: f32) -> Response {
        if !(distance.is_finite() && distance > 0.0) {
            return Response::Refused("nothing under the centre of the view to focus on".into());
        }
        self.camera.focus_distance = distance;
        Response::Changed(format!("focus {}", short(distance)))
    }

    /// Whether the camera is moving: a movement key held, or a drag or wheel
    /// step within the last [`SETTLE_SECONDS`].
    pub fn is_moving(&self) -> bool {
        self.is_walking() || self.settle > 0.0
    }

    /// Whether a movement key is held (the camera moves with time).
    pub fn is_walking(&self) -> bool {
        let h = self.held;
        h.forward || h.back || h.left || h.right || h.up || h.down
    }

    /// Seconds until a drag or wheel step stops counting as motion (0 when
    /// it does not).
    pub fn settle_left(&self) -> f32 {
        self.settle
    }

    /// A key went down (`pressed`) or up. Movement keys act while held
    /// (through [`Controller::update`]); the others act once, on press.
    pub fn key(&mut self, key: Key, pressed: bool) -> Response {
        let h = &mut self.held;
        match key {
            Key::W | Key::ArrowUp => h.forward = pressed,
            Key::S | Key::ArrowDown => h.back = pressed,
            Key::A | Key::ArrowLeft => h.left = pressed,
            Key::D | Key::ArrowRight => h.right = pressed,
            Key::E | Key::PageUp => h.up = pressed,
            Key::Q | Key::PageDown => h.down = pressed,
            Key::Shift => h.fast = pressed,
            Key::Control => h.slow = pressed,
            _ if !pressed => {}
            Key::Digit1 => return self.choose(Filter::Nearest),
            Key::Digit2 => return self.choose(Filter::Linear),
            Key::Digit3 => return self.choose(Filter::DepthCorrected),
            Key::Digit4 => return self.choose(Filter::Exact),
            Key::BracketRight => {
                let a = self.camera.aperture;
                self.camera.aperture = if a < self.aperture_step {
                    self.aperture_step
                } else {
                    a * 1.5
                };
                return self.aperture_changed();
            }
            Key::BracketLeft => {
                let a = self.camera.aperture / 1.5;
                self.camera.aperture = if a < self.aperture_step * 0.999 { 0.0 } else { a };
                return self.aperture_changed();
            }
            Key::Comma => return self.set_focus(self.camera.focus_distance / 1.1),
            Key::Period => return self.set_focus(self.camera.focus_distance * 1.1),
            Key::R => {
                let (w, h) = (self.camera.width, self.camera.height);
                self.camera = self.start;
                self.set_size(w, h);
                return Response::Changed("camera reset".into());
            }
            Key::F => return Response::Command(Command::AutoFocus),
            Key::P => return Response::Command(Command::Screenshot),
            Key::C => return Response::Command(Command::SaveCamera),
            Key::H | Key::F1 => return Response::Command(Command::ToggleHelp),
            Key::Escape => return Response::Command(Command::Quit),
        }
        Response::None
    }

    fn choose(&mut self, filter: Filter) -> Response {
        if !self.supported[filter_index(filter)] {
            let why = match filter {
                Filter::DepthCorrected => "this field stores no depth",
                Filter::Exact => "this field carries no geometry",
                _ => "this field does not offer it",
            };
            return Response::Refused(format!("{} reconstruction is not available: {why}", filter.name()));
        }
        self.filter = filter;
        Response::Changed(format!("reconstruction: {}", filter.name()))
    }

    fn aperture_changed(&self) -> Response {
        Response::Changed(if self.camera.aperture == 0.0 {
            "aperture 0 (pinhole)".into()
        } else {
            format!(
                "aperture {} (focus {})",
                short(self.camera.aperture),
                short(self.camera.focus_distance)
            )
        })
    }

    /// A drag by (dx, dy) pixels, x to the right and y down: the view turns
    /// the way the mouse moves.
    pub fn look(&mut self, dx: f32, dy: f32) {
        if !(dx.is_finite() && dy.is_finite()) || (dx == 0.0 && dy == 0.0) {
            return;
        }
        let c = &mut self.camera;
        let offset = c.target - c.eye;
        let dist = offset.length();
        let forward = offset / dist;
        let yaw = Quat::from_axis_angle(self.world_up, -dx * self.look_per_pixel);
        let mut f = yaw * forward;
        let right = f.cross(self.world_up);
        if right.length() > 1e-6 {
            // Pitch, stopping 1° short of the world up and down.
            let limit = 89f32.to_radians();
            let now = f.dot(self.world_up).clamp(-1.0, 1.0).asin();
            let want = (now - dy * self.look_per_pixel).clamp(-limit, limit);
            f = Quat::from_axis_angle(right.normalize(), want - now) * f;
        }
        c.target = c.eye + f.normalize() * dist;
        self.settle = SETTLE_SECONDS;
    }

    /// A wheel turn of `lines` notches (positive: away from the user, which
    /// zooms in).
    pub fn scroll(&mut self, lines: f32) -> Response {
        if !lines.is_finite() || lines == 0.0 {
            return Response::None;
        }
        let fov = (self.camera.vfov_deg * 1.1f32.powf(-lines)).clamp(FOV_RANGE.0, FOV_RANGE.1);
        self.camera.vfov_deg = fov;
        self.settle = SETTLE_SECONDS;
        Response::Changed(format!("field of view {fov:.1}°"))
    }

    /// Advances time by `dt` seconds: held keys move the camera. Returns
    /// whether the camera changed.
    pub fn update(&mut self, dt: f32) -> bool {
        let dt = if dt.is_finite() { dt.clamp(0.0, 0.25) } else { 0.0 };
        self.settle = (self.settle - dt).max(0.0);
        let h = self.held;
        let axis = |plus: bool, minus: bool| plus as i32 as f32 - minus as i32 as f32;
        let c = &mut self.camera;
        let forward = (c.target - c.eye).normalize();
        let right = forward.cross(self.world_up).normalize_or_zero();
        let dir =
            axis(h.forward, h.back) * forward + axis(h.right, h.left) * right + axis(h.up, h.down) * self.world_up;
        if dir == Vec3::ZERO || dt == 0.0 {
            return false;
        }
        let mut speed = self.speed;
        if h.fast {
            speed *= 4.0;
        }
        if h.slow {
            speed *= 0.25;
        }
        let step = dir.normalize() * speed * dt;
        c.eye += step;
        c.target += step;
        true
    }
}

/// A number in four significant digits, for messages.
fn short(x: f32) -> String {
    format!("{}", (x as f64 * 1e4).round() / 1e4)
        .trim_end_matches('0')
        .trim_end_matches('.')
        .to_string()
}

/// Chooses how much to reduce the resolution while the view moves, from the
/// measured cost of recent frames, so that a moving frame fits a time budget.
#[derive(Debug, Clone)]
pub struct Governor {
    budget: f64,
    per_pixel: Option<f64>,
    key: (Filter, bool),
}

/// The largest reduction: one rendered pixel for 8×8 shown.
pub const MAX_REDUCTION: u32 = 8;

impl Governor {
    /// A governor that aims at `budget_seconds` per moving frame.
    pub fn new(budget_seconds: f64) -> Governor {
        Governor {
            budget: budget_seconds,
            per_pixel: None,
            key: (Filter::Nearest, false),
        }
    }

    /// Records a frame of `pixels` rendered pixels that took `seconds` with
    /// `filter`, through a lens or not. A change of filter or lens forgets
    /// the old costs, which no longer apply.
    pub fn record(&mut self, filter: Filter, lens: bool, pixels: u64, seconds: f64) {
        if pixels == 0 || !seconds.is_finite() {
            return;
        }
        let cost = seconds / pixels as f64;
        if self.key != (filter, lens) {
            self.key = (filter, lens);
            self.per_pixel = None;
        }
        self.per_pixel = Some(match self.per_pixel {
            None => cost,
            Some(old) => 0.7 * old + 0.3 * cost,
        });
    }

    /// The reduction factor s (render (w/s)×(h/s), each pixel shown as s×s)
    /// for a moving frame of width×height with `filter`: the smallest s whose
    /// predicted time fits the budget, 1 while nothing is known.
    pub fn reduction(&self, filter: Filter, lens: bool, width: u32, height: u32) -> u32 {
        let Some(cost) = self.per_pixel.filter(|_| self.key == (filter, lens)) else {
            return 1;
        };
        let full = cost * width as f64 * height as f64;
        (1..=MAX_REDUCTION)
            .find(|s| full / (s * s) as f64 <= self.budget)
            .unwrap_or(MAX_REDUCTION)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> ResolvedCamera {
        lf_core::CameraSpec {
            eye: Some([0.0, 1.0, 5.0]),
            target: Some([0.0, 1.0, 0.0]),
            width: Some(640),
            height: Some(480),
            ..Default::default()
        }
        .resolve()
        .unwrap()
    }

    fn ctl() -> Controller {
        Controller::new(cam(), 10.0, Filter::Linear, [true, true, false, false])
    }

    fn forward(c: &ResolvedCamera) -> Vec3 {
        (c.target - c.eye).normalize()
    }

    #[test]
    fn holding_w_for_one_second_moves_a_fifth_of_the_scene_forward() {
        let mut c = ctl();
        assert!(!c.is_moving());
        c.key(Key::W, true);
        assert!(c.is_moving());
        for _ in 0..10 {
            assert!(c.update(0.1));
        }
        let moved = c.camera().eye - cam().eye;
        assert!((moved - Vec3::new(0.0, 0.0, -2.0)).length() < 1e-4, "{moved}");
        // The view direction and distance to the target do not change.
        assert!((forward(&c.camera()) - forward(&cam())).length() < 1e-6);
        c.key(Key::W, false);
        assert!(!c.is_moving());
        assert!(!c.update(0.1));
    }

    /// Advances in steps of 0.05 s (a single update clamps long stalls).
    fn run(c: &mut Controller, seconds: f32) -> bool {
        let mut moved = false;
        for _ in 0..(seconds / 0.05).round() as usize {
            moved |= c.update(0.05);
        }
        moved
    }

    #[test]
    fn strafing_climbing_and_the_speed_modifiers() {
        let mut c = ctl();
        c.key(Key::D, true);
        c.key(Key::Shift, true);
        run(&mut c, 0.5);
        // Right of a camera looking down -z with +y up is +x; 4 × 2 × 0.5.
        assert!((c.camera().eye - Vec3::new(4.0, 1.0, 5.0)).length() < 1e-4);
        c.key(Key::D, false);
        c.key(Key::Shift, false);
        c.key(Key::E, true);
        c.key(Key::Control, true);
        run(&mut c, 1.0);
        assert!((c.camera().eye - Vec3::new(4.0, 1.5, 5.0)).length() < 1e-4);
        // Opposite keys cancel.
        c.key(Key::Q, true);
        assert!(!run(&mut c, 1.0));
        // Arrows are the same as WASD; diagonals are not faster.
        let mut c = ctl();
        c.key(Key::ArrowUp, true);
        c.key(Key::ArrowLeft, true);
        run(&mut c, 1.0);
        let moved = c.camera().eye - cam().eye;
        assert!((moved.length() - 2.0).abs() < 1e-4);
        assert!((moved.normalize() - Vec3::new(-1.0, 0.0, -1.0).normalize()).length() < 1e-5);
    }

    #[test]
    fn a_stall_does_not_throw_the_camera_across_the_scene() {
        let mut c = ctl();
        c.key(Key::W, true);
        c.update(30.0);
        assert!((c.camera().eye - cam().eye).length() <= 0.5 + 1e-5);
        c.update(f32::NAN);
        assert!(c.camera().eye.is_finite());
    }

    #[test]
    fn dragging_turns_the_view_the_way_the_mouse_moves_and_stops_short_of_the_pole() {
        let mut c = ctl();
        // 0.2° per pixel: 450 pixels to the right turns 90° to the right.
        c.look(450.0, 0.0);
        assert!(
            (forward(&c.camera()) - Vec3::X).length() < 1e-4,
            "{}",
            forward(&c.camera())
        );
        assert!(c.is_moving(), "a drag counts as motion until it settles");
        assert!(!c.is_walking());
        assert_eq!(c.settle_left(), SETTLE_SECONDS);
        c.update(SETTLE_SECONDS + 0.01);
        assert_eq!(c.settle_left(), 0.0);
        assert!(!c.is_moving());
        // Dragging up looks up; far enough stops 1° short of straight up.
        c.look(0.0, -100.0);
        let f = forward(&c.camera());
        assert!((f.y - 20f32.to_radians().sin()).abs() < 1e-4);
        c.look(0.0, -10_000.0);
        let f = forward(&c.camera());
        assert!(
            (f.y.asin().to_degrees() - 89.0).abs() < 1e-2,
            "{}",
            f.y.asin().to_degrees()
        );
        // The eye stays put, the target keeps its distance.
        assert_eq!(c.camera().eye, cam().eye);
        assert!(((c.camera().target - c.camera().eye).length() - 5.0).abs() < 1e-4);
        // The camera stays valid for a camera file.
        c.camera().to_spec().resolve().unwrap();
    }

    #[test]
    fn the_wheel_zooms_within_limits() {
        let mut c = ctl();
        let fov = c.camera().vfov_deg;
        assert!(matches!(c.scroll(1.0), Response::Changed(_)));
        assert!((c.camera().vfov_deg - fov / 1.1).abs() < 1e-4);
        c.scroll(-100.0);
        assert_eq!(c.camera().vfov_deg, FOV_RANGE.1);
        c.scroll(100.0);
        assert_eq!(c.camera().vfov_deg, FOV_RANGE.0);
        assert_eq!(c.scroll(0.0), Response::None);
    }

    #[test]
    fn filters_switch_only_to_what_the_field_offers() {
        let mut c = ctl();
        assert!(matches!(c.key(Key::Digit1, true), Response::Changed(_)));
        assert_eq!(c.filter(), Filter::Nearest);
        match c.key(Key::Digit3, true) {
            Response::Refused(m) => assert!(m.contains("depth"), "{m}"),
            r => panic!("{r:?}"),
        }
        match c.key(Key::Digit4, true) {
            Response::Refused(m) => assert!(m.contains("exact") && m.contains("geometry"), "{m}"),
            r => panic!("{r:?}"),
        }
        assert_eq!(c.filter(), Filter::Nearest);
        c.key(Key::Digit2, true);
        assert_eq!(c.filter(), Filter::Linear);
        // Releases do nothing.
        assert_eq!(c.key(Key::Digit1, false), Response::None);
        assert_eq!(c.filter(), Filter::Linear);
    }

    #[test]
    fn aperture_steps_up_from_a_pinhole_and_back_to_it() {
        let mut c = ctl();
        assert_eq!(c.camera().aperture, 0.0);
        c.key(Key::BracketRight, true);
        assert!((c.camera().aperture - 0.02).abs() < 1e-6);
        c.key(Key::BracketRight, true);
        assert!((c.camera().aperture - 0.03).abs() < 1e-6);
        c.key(Key::BracketLeft, true);
        c.key(Key::BracketLeft, true);
        assert_eq!(c.camera().aperture, 0.0);
        c.key(Key::BracketLeft, true);
        assert_eq!(c.camera().aperture, 0.0);
        // Focus steps by 10 %; an impossible focus is refused.
        let f = c.camera().focus_distance;
        c.key(Key::Period, true);
        assert!((c.camera().focus_distance - f * 1.1).abs() < 1e-5);
        assert!(matches!(c.set_focus(f32::INFINITY), Response::Refused(_)));
        assert!(matches!(c.set_focus(0.0), Response::Refused(_)));
        assert!((c.camera().focus_distance - f * 1.1).abs() < 1e-5);
    }

    #[test]
    fn reset_restores_the_start_but_keeps_the_window_size() {
        let mut c = ctl();
        c.key(Key::W, true);
        c.update(0.2);
        c.look(30.0, 20.0);
        c.scroll(2.0);
        c.key(Key::BracketRight, true);
        c.set_size(800, 600);
        c.key(Key::W, false);
        c.key(Key::R, true);
        let want = ResolvedCamera {
            width: 800,
            height: 600,
            ..cam()
        };
        assert_eq!(c.camera(), want);
    }

    #[test]
    fn held_keys_are_exactly_those_that_act_through_update() {
        use Key::*;
        let all = [
            W,
            A,
            S,
            D,
            Q,
            E,
            ArrowUp,
            ArrowDown,
            ArrowLeft,
            ArrowRight,
            PageUp,
            PageDown,
            Shift,
            Control,
            Digit1,
            Digit2,
            Digit3,
            Digit4,
            BracketLeft,
            BracketRight,
            Comma,
            Period,
            F,
            R,
            P,
            C,
            H,
            F1,
            Escape,
        ];
        for k in all {
            let mut c = ctl();
            let r = c.key(k, true);
            // A held key answers nothing on press and moves (or changes the
            // speed of) the camera through `update`; a one-shot key acts at once.
            assert_eq!(k.is_held(), r == Response::None, "{k:?}: {r:?}");
        }
    }

    #[test]
    fn one_shot_keys_are_commands() {
        let mut c = ctl();
        for (k, cmd) in [
            (Key::P, Command::Screenshot),
            (Key::C, Command::SaveCamera),
            (Key::F, Command::AutoFocus),
            (Key::H, Command::ToggleHelp),
            (Key::F1, Command::ToggleHelp),
            (Key::Escape, Command::Quit),
        ] {
            assert_eq!(c.key(k, true), Response::Command(cmd));
            assert_eq!(c.key(k, false), Response::None);
        }
        assert_eq!(c.camera(), cam());
    }

    #[test]
    fn the_untouched_camera_is_the_one_given() {
        let c = ctl();
        assert_eq!(c.camera(), cam());
    }

    #[test]
    fn the_governor_reduces_just_enough_to_fit_the_budget() {
        let mut g = Governor::new(0.025);
        assert_eq!(g.reduction(Filter::Linear, false, 1280, 720), 1);
        // 1280×720 in 0.1 s: a quarter of the pixels takes 0.025 s.
        g.record(Filter::Linear, false, 1280 * 720, 0.1);
        assert_eq!(g.reduction(Filter::Linear, false, 1280, 720), 2);
        assert_eq!(g.reduction(Filter::Linear, false, 640, 360), 1);
        // Costs measured with another filter or lens do not apply.
        assert_eq!(g.reduction(Filter::Nearest, false, 1280, 720), 1);
        assert_eq!(g.reduction(Filter::Linear, true, 1280, 720), 1);
        // Hopelessly slow frames stop at the largest reduction.
        g.record(Filter::Linear, false, 100, 10.0);
        assert_eq!(g.reduction(Filter::Linear, false, 1280, 720), MAX_REDUCTION);
        // A change of filter starts the estimate afresh.
        g.record(Filter::Nearest, false, 1280 * 720, 0.01);
        assert_eq!(g.reduction(Filter::Nearest, false, 1280, 720), 1);
    }
}
