//! The records of a solve, shared by the solver, the solved field and the
//! `.vlf` file: what was asked, what was found and how it went. They depend
//! on nothing else in the crate.

use serde::{Deserialize, Serialize};

/// First eight bytes of every `.vlf` file.
pub const VLF_MAGIC: &[u8; 8] = b"VLF\0RS\r\n";
/// The header's `format`.
pub const VLF_FORMAT: &str = "vlf";
/// The version this build writes (version 3 embeds the scene; version 2,
/// still read, did not; version 1 had no header checksum).
pub const VLF_VERSION: u32 = 3;

/// How the scene is placed into the unit ball.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NormalizeMode {
    /// Scale and centre the scene into the unit ball.
    Fit,
    /// Take the scene as it is; it must already lie inside the unit ball.
    None,
}

/// One line of the convergence log. Powers are fractions of the emitted
/// power (luminance).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CycleLog {
    /// Cycle number, from 1; cycle 0 is the emission.
    pub cycle: u32,
    /// Objects that passed light on in this cycle.
    pub objects: u32,
    /// Unshot power left at the end of the cycle.
    pub unshot: f64,
    /// Power absorbed so far.
    pub absorbed: f64,
    /// Power that has left the ray space (through openings) so far.
    pub escaped: f64,
    /// Diffuse power received by surface elements in this cycle, weighted by
    /// the reflectance (what they must send out).
    pub diffuse_gathered: f64,
    /// Diffuse power the elements sent out in this cycle.
    pub diffuse_sent: f64,
    /// Seconds the cycle took.
    pub seconds: f64,
}

/// One object of the scene as the ray space sees it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectInfo {
    /// Its name in the scene file.
    pub name: String,
    /// Its triangles.
    pub triangles: u64,
    /// Its T-intersections.
    pub t_intersections: u64,
}

/// Everything recorded about a solve: parameters, counts, the normalisation,
/// timings and the convergence history. It is the `.vlf` file's header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VlfInfo {
    /// Always "vlf".
    pub format: String,
    /// Format version.
    pub version: u32,
    /// The scene file it was solved from.
    pub scene: String,
    /// Grid parameter.
    pub n: u32,
    /// Direction parameter.
    pub m: u32,
    /// D(m).
    pub directions: u64,
    /// n²·D(m).
    pub rays: u64,
    /// T-intersections in all.
    pub t_intersections: u64,
    /// Diffuse surface elements.
    pub elements: u64,
    /// T-intersections whose normal ray missed their object nearby (each is
    /// its own element).
    pub element_fallbacks: u64,
    /// Mirror T-intersections whose reflected ray found no T-intersection of
    /// the mirror to leave from (their reflection is absorbed).
    pub mirror_lost: u64,
    /// How the scene was placed into the unit ball.
    pub normalize: NormalizeMode,
    /// Scene point mapped to the origin.
    pub center: [f32; 3],
    /// Uniform scale, scene units → unit ball.
    pub scale: f32,
    /// The scene's bounds, in scene units.
    pub bounds_min: [f32; 3],
    /// The scene's bounds, in scene units.
    pub bounds_max: [f32; 3],
    /// Per object.
    pub objects: Vec<ObjectInfo>,
    /// The cycle limit asked for.
    pub cycles_limit: u32,
    /// The tolerance asked for.
    pub tolerance: f64,
    /// Whether the unshot power fell below the tolerance.
    pub converged: bool,
    /// One entry per cycle (cycle 0: after the emission).
    pub convergence: Vec<CycleLog>,
    /// Seconds spent scan-converting the scene into the ray space.
    pub scan_seconds: f64,
    /// Seconds spent finding the surface elements and mirror rays.
    pub element_seconds: f64,
    /// Seconds spent propagating.
    pub propagate_seconds: f64,
    /// Seconds for the whole solve.
    pub total_seconds: f64,
    /// Estimated peak memory of the solve, bytes.
    pub solve_memory_bytes: u64,
    /// Warnings from the solve.
    pub warnings: Vec<String>,
}

impl VlfInfo {
    /// Bytes the solved field holds in memory to be viewed: one offset per
    /// ray, and t (f32), RGB radiance (3 × f16) and, from version 3 on, the
    /// surface (u32) per T-intersection.
    pub fn view_memory_bytes(&self) -> u64 {
        let per = if self.version >= 3 { 14 } else { 10 };
        (self.rays + 1) * 4 + self.t_intersections * per
    }
}
