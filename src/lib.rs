//! The light field rendering toolkit: one facade over its crates.
//!
//! * [`core`] — rays, cameras, film, image output, and the [`core::RaySpace`]
//!   and [`core::RadianceField`] interfaces every method implements.
//! * [`scene`] — OBJ/MTL scenes, materials, the BVH.
//! * [`trace`] — the path tracer (ground truth, and the slab renderer).
//! * [`slab`] — two-plane light slabs: building, storage, reconstruction.
//! * [`vq`] — vector-quantised light fields (`.lfz`), viewed without decompressing.
//! * [`vlf`] — the virtual light field: light propagated in a discrete ray
//!   space, viewed from anywhere, inside the scene too (`.vlf`).
//! * [`walk`] — the real-time walk viewer (a window, or a headless replay)
//!   for any radiance field.
//!
//! # Example
//!
//! Build a small light field of the bundled Cornell box's front slab and
//! view it from the bundled camera, at low resolution:
//!
//! ```
//! use lightfield::{core, scene, slab};
//! use std::path::Path;
//!
//! let root = Path::new(env!("CARGO_MANIFEST_DIR"));
//! let scene = scene::Scene::load(&root.join("data/cornell-box.obj")).unwrap();
//! let params = slab::SlabParams { st: 4, uv: 16, spp: 1, slabs: vec![slab::SlabId::parse("+z").unwrap()], ..Default::default() };
//! let (field, _) = slab::build_light_field(&scene, &params, &core::NoProgress).unwrap();
//!
//! let spec = core::CameraSpec::from_file(&root.join("data/cornell-box.camera.json")).unwrap();
//! let small = spec.overridden_by(&core::CameraSpec { width: Some(32), height: Some(32), ..Default::default() });
//! let camera = core::Camera::new(&small.resolve().unwrap());
//! let film = core::render_field(&field, &camera, &core::ViewOptions::default());
//! assert_eq!(film.rgb.len(), 32 * 32);
//! ```

//! # Versions of the types in the API
//!
//! The public API takes [`glam`] vectors (`glam::Vec3` is also
//! [`core::Rgb`]) and, for half-float EXR channels, [`struct@f16`]. Both are
//! re-exported here: use `lightfield::glam::Vec3` and `lightfield::f16`, and
//! the versions always match the ones the API was built with (today glam
//! 0.34 and half 2). Until 1.0, a change of either is a minor version of
//! `lightfield` (0.1 → 0.2), as Cargo's rules for 0.x versions make it
//! breaking; patch versions never change them.

pub use lf_core::{f16, glam};

pub use lf_core as core;
pub use lf_scene as scene;
pub use lf_slab as slab;
pub use lf_trace as trace;
pub use lf_vlf as vlf;
pub use lf_vq as vq;
pub use lf_walk as walk;
