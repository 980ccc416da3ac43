//! The virtual light field (docs/METHOD.md §3): no separate renderer. A scene is
//! rendered into a discrete space of rays — n×n parallel rays in each of
//! D(m) directions on the hemisphere — keeping every intersection of every
//! ray (the T-intersections); light is then propagated along those rays to
//! equilibrium, diffusely and specularly, and views are formed from
//! anywhere, inside the scene too, by looking rays up.
//!
//! * [`VlfSpace`] — the ray space: index ↔ ray, and the constant-time
//!   nearest discrete ray of any real ray ([`lf_core::RaySpace`]).
//! * [`scan_convert`] — triangles scan-converted into every subfield with a
//!   watertight (top-left) fill rule, into a compact [`TStore`].
//! * [`solve`] — scan conversion, surface elements, emission and the
//!   propagation cycles, with a convergence log ([`CycleLog`]).
//! * [`VirtualLightField`] — the solved field: a
//!   [`lf_core::RadianceField`] (exact visibility against the scene it
//!   keeps, [`ExactOptions`]; nearest and interpolated lookups) that
//!   `lf_core::render_field`, camera paths and the slab export all use;
//!   saved and loaded as `.vlf` files.
//!
//! # Example
//!
//! The furnace: a closed room whose walls all emit Le = 1 and reflect
//! ρ = 0.5 converges to Le/(1 − ρ) = 2 everywhere, and a camera inside sees
//! exactly that.
//!
//! ```
//! use glam::Vec3;
//! use lf_core::{Camera, CameraSpec, Filter, NoProgress, ViewOptions, render_field};
//! use lf_scene::{Material, Scene};
//! use lf_vlf::{solve, SolveParams};
//!
//! // A cube with inward-facing walls (two triangles per face).
//! let p = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
//! let c = [p(-1., -1., -1.), p(1., -1., -1.), p(1., 1., -1.), p(-1., 1., -1.),
//!          p(-1., -1., 1.), p(1., -1., 1.), p(1., 1., 1.), p(-1., 1., 1.)];
//! let faces = [[0, 1, 2, 3], [4, 7, 6, 5], [0, 4, 5, 1], [2, 6, 7, 3], [1, 5, 6, 2], [0, 3, 7, 4]];
//! let tris: Vec<[Vec3; 3]> = faces.iter()
//!     .flat_map(|f| [[c[f[0]], c[f[1]], c[f[2]]], [c[f[0]], c[f[2]], c[f[3]]]])
//!     .collect();
//! let glow = Material { kd: Vec3::splat(0.5), ke: Vec3::ONE, ..Material::default() };
//! let scene = Scene::from_triangles(tris, vec![0; 12], vec![glow]).unwrap();
//!
//! let params = SolveParams { n: 16, m: 3, tolerance: 1e-4, ..SolveParams::default() };
//! let vlf = solve(&scene, "room", &params, &NoProgress, &mut |_| {}).unwrap();
//! assert!(vlf.info.converged);
//!
//! let spec: CameraSpec = serde_json::from_str(
//!     r#"{"eye": [0.2, 0.1, 0.3], "target": [1, 0, 0], "up": [0, 1, 0],
//!         "vfov_deg": 60, "width": 8, "height": 8}"#).unwrap();
//! // The constant-time lookup and the exact-visibility view (each ray traced
//! // against the scene the field keeps) agree.
//! for filter in [Filter::Nearest, Filter::Exact] {
//!     let film = render_field(&vlf, &Camera::new(&spec.resolve().unwrap()),
//!         &ViewOptions { filter, ..Default::default() });
//!     for y in 0..8 {
//!         for x in 0..8 {
//!             assert!((film.pixel(x, y).x - 2.0).abs() < 0.03, "{}", film.pixel(x, y));
//!         }
//!     }
//! }
//! ```

#![warn(missing_docs)]

mod directions;
mod exact;
mod field;
mod io;
mod records;
mod scan;
mod solve;
mod space;

use std::path::PathBuf;

pub use directions::{direction_count, ring_spacing, Directions, M_RANGE};
pub use exact::{ExactOptions, DEFAULT_SMOOTH, MAX_GATHER, MAX_MIRROR_DEPTH, MAX_SMOOTH, SAME_SURFACE_DEG};
pub use field::VirtualLightField;
pub use io::{VLF, VLF_OUTPUT};
pub use records::{CycleLog, NormalizeMode, ObjectInfo, VlfInfo, VLF_FORMAT, VLF_MAGIC, VLF_VERSION};
pub use scan::{
    estimate_tints, scan_convert, scan_triangle, TStore, BUILD_BYTES_PER_TINT, FIRST, LAST, RIGHT, TRIANGLE,
};
pub use solve::{
    estimate, normalization_for, solve, solve_memory, SolveEstimate, SolveParams, FIT_MARGIN, MAX_CYCLES,
    SOLVE_BYTES_PER_TINT, SPECULAR_BYTES_PER_TINT,
};
pub use space::{Located, VlfRay, VlfSpace, N_RANGE};

/// Errors of the virtual light field. Each names what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum VlfError {
    /// A parameter is out of range.
    #[error("--{name}: {message}")]
    Param {
        /// The parameter (as the command line spells it).
        name: &'static str,
        /// What is wrong, with the accepted range.
        message: String,
    },
    /// The request exceeds what the format or the machine can hold.
    #[error("too large: {0}")]
    TooLarge(String),
    /// The scene (as given, or as a file carries it) is not usable.
    #[error("the scene: {0}")]
    Scene(String),
    /// Out of memory, or another core error.
    #[error(transparent)]
    Core(#[from] lf_core::CoreError),
    /// A file could not be read.
    #[error("cannot read {path}: {message}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A file could not be written.
    #[error("cannot write {path}: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A `.vlf` file is damaged or not one.
    #[error("{path}: {message}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A `.vlf` file of another format version.
    #[error("{path}: format version {found}, but this build reads versions 2 and {VLF_VERSION}")]
    Version {
        /// The file.
        path: PathBuf,
        /// The version found.
        found: String,
    },
}
