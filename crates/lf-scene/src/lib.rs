//! Scenes for the toolkit: Wavefront OBJ/MTL loading with the project's
//! material meaning, triangles, a BVH (by `obvhs`) with nearest-hit and
//! occlusion queries, emitter sampling, bounds and the normalisation into the
//! unit ball.
//!
//! * [`Scene`] — triangles (with vertex normals and texture coordinates
//!   where the file has them), [`Material`]s, the BVH and the emitter table.
//! * [`Material`], [`Surface`] — the MTL illumination models: diffuse,
//!   Phong glossy, mirror, Fresnel mirror, glass; textures ([`Texture`],
//!   [`TextureMap`]) and cut-outs.
//! * [`Bsdf`] — a material's scattering at one point, evaluated and
//!   importance-sampled for the path tracer and exact views.
//! * [`MirrorPlane`] — the scene's planar mirrors ([`Scene::mirror_planes`]),
//!   which the path tracer samples light through.
//! * [`Hit`] — the nearest intersection of a ray.
//! * [`Bounds`], [`Normalization`] — the scene's box and the similarity
//!   transform that fits it into the unit ball.
//! * [`LoadReport`] — warnings collected while loading (missing MTL, clamped
//!   materials, skipped degenerate triangles, no emitters).
//!
//! # Example
//!
//! ```
//! use glam::Vec3;
//! use lf_core::Ray;
//! use lf_scene::{Material, Scene};
//!
//! // One emitting triangle facing +z.
//! let light = Material { ke: Vec3::ONE, ..Material::default() };
//! let scene = Scene::from_triangles(
//!     vec![[Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)]],
//!     vec![0],
//!     vec![light],
//! ).unwrap();
//! let hit = scene.intersect(&Ray::new(Vec3::new(0.0, 0.0, 5.0), -Vec3::Z), f32::INFINITY).unwrap();
//! assert!((hit.t - 5.0).abs() < 1e-5);
//! assert_eq!(scene.material_of(&hit).ke, Vec3::ONE);
//! ```

#![warn(missing_docs)]

pub mod bsdf;
pub mod embed;
mod load;
mod material;
pub mod mirrors;
mod scene;
mod simplify;
pub mod texture;
mod traverse;

pub use bsdf::Bsdf;
pub use load::{LoadReport, SceneError};
pub use load::{MAX_MTL_BYTES, MAX_OBJ_BYTES};
pub use material::{Material, Surface};
pub use mirrors::MirrorPlane;
pub use scene::{Bounds, EmitterSample, Hit, Mesh, Normalization, Scene, SurfacePoint, Triangle, MAX_COORD};
pub use texture::{Texture, TextureMap};
#[cfg(target_arch = "x86_64")]
pub use traverse::has_avx2;
