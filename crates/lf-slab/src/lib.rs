//! Two-plane light slabs (Levoy & Hanrahan; Gortler et al.): placing six
//! slabs around a scene so that every line through its box is represented,
//! filling them with the path tracer, storing them on disk as EXR images
//! with a manifest, and reconstructing novel views from them.
//!
//! * [`SlabGeometry`], [`SlabId`] — the planes, grids and line ↔ (s,t,u,v) maps.
//! * [`LightSlab`], [`LightField`] — sample data; a [`LightField`] is a
//!   [`lf_core::RadianceField`] and a [`lf_core::RaySpace`].
//! * [`denoise`], [`Denoise`] — denoising a slab across its views and
//!   within its st images
//!   (on by default in [`SlabParams`]); [`pack_surface`] — the per-sample
//!   surfaces that keep edges in depth-corrected views.
//! * [`build_light_field`] — rendering the slabs; [`LightField::save`] and
//!   [`LightField::load`] — the on-disk format (docs/FORMAT.md).
//! * [`import::import_views`] — light fields from view grids on disk (the
//!   HCI benchmark's and the Stanford archive's layouts), as one plane slab
//!   ([`SlabGeometry::plane`]).
//! * [`Proxy`], [`LightField::keep_proxy_of`] — the geometry proxy (the
//!   scene kept beside the samples): depth correction casts each ray
//!   against it, and per-sample depth need not be stored.
//!
//! # Example
//!
//! A light field of one uniformly emitting square, viewed from in front:
//!
//! ```
//! use glam::Vec3;
//! use lf_core::{Camera, CameraSpec, Filter, NoProgress, ViewOptions, render_field};
//! use lf_scene::{Material, Scene};
//! use lf_slab::{build_light_field, SlabId, SlabParams};
//!
//! let (a, b, c, d) = (Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(1.0, 1.0, 0.0), Vec3::new(-1.0, 1.0, 0.0));
//! let glow = Material { kd: Vec3::ZERO, ke: Vec3::new(1.0, 0.5, 0.25), ..Material::default() };
//! let scene = Scene::from_triangles(vec![[a, b, c], [a, c, d]], vec![0, 0], vec![glow]).unwrap();
//! let params = SlabParams { st: 4, uv: 16, spp: 1, slabs: vec![SlabId::parse("+z").unwrap()], ..SlabParams::default() };
//! let (field, _stats) = build_light_field(&scene, &params, &NoProgress).unwrap();
//!
//! let spec = CameraSpec { eye: Some([0.1, 0.0, 3.0]), target: Some([0.0, 0.0, 0.0]), width: Some(16), height: Some(16), vfov_deg: Some(20.0), ..CameraSpec::default() };
//! let camera = Camera::new(&spec.resolve().unwrap());
//! let film = render_field(&field, &camera, &ViewOptions { filter: Filter::Linear, ..ViewOptions::default() });
//! assert!((film.pixel(8, 8) - Vec3::new(1.0, 0.5, 0.25)).abs().max_element() < 1e-5);
//!
//! // Keep the scene as the geometry proxy instead of per-sample depth:
//! // depth-corrected views then find each ray's surface point by one cast.
//! let mut field = field;
//! field.keep_proxy_of(&scene, lf_slab::ProxyChoice::Exact, false).unwrap();
//! assert!(!field.stores_depth() && field.has_depth());
//! let sharp = render_field(&field, &camera, &ViewOptions { filter: Filter::DepthCorrected, ..ViewOptions::default() });
//! assert!((sharp.pixel(8, 8) - Vec3::new(1.0, 0.5, 0.25)).abs().max_element() < 1e-5);
//! ```

#![warn(missing_docs)]

mod build;
mod denoise;
mod geometry;
pub mod import;
mod io;
mod packet;
mod proxy;
pub mod shard;
mod slab;

pub use build::{
    build_light_field, fill_light_field, sample_light_field, unfolded_depth, unfolded_surface, BuildStats,
    SampleEstimator, SampleSurface, SlabParams, BYTES_PER_SAMPLE, MAX_DEPTH, MAX_SPP, MAX_ST, MAX_UNFOLDED_MIRRORS,
    MAX_UV,
};
pub use denoise::{
    denoise, Denoise, DenoiseStats, DEFAULT_DENOISE_RADIUS, DENOISE_BYTES_PER_SAMPLE, DENOISE_NORMAL_COS,
    MAX_DENOISE_RADIUS,
};
pub use geometry::{
    padded_box, GridCoords, SlabGeometry, SlabId, SlabKind, BLEND_SLOPE, BOX_PADDING, DEPTH_TOLERANCE, ST_DISTANCE,
};
pub use io::{
    slab_file, to_half_precision, ImportRecord, LightFieldInfo, Manifest, PlaneRecord, ProxyEntry, SlabEntry,
    FORMAT_NAME, FORMAT_VERSION, LIGHT_FIELD, MANIFEST, PROXY_FILE, PROXY_FORMAT,
};
pub use proxy::{
    Proxy, ProxyChoice, ProxyRecord, ProxySurfaces, RaySurface, SeenSurface, EDGE_WEIGHT, MAX_PROXY_TRIANGLES,
    MIN_SIMPLIFIED,
};
pub use slab::{
    blend_aperture, blend_radiance, blend_radiance_many, pack_surface, surfaces_agree, LightField, LightSlab, SlabRay,
    SlabSamples, SURFACE_NORMAL_STEPS,
};

use std::path::PathBuf;

/// Errors of the light-slab crate: bad parameters, unreadable or corrupted
/// light-field files, output failures. Each names the parameter or file.
#[derive(Debug, thiserror::Error)]
pub enum SlabError {
    /// A parameter is out of range.
    #[error("{name}: {message}")]
    Param {
        /// The parameter (as named in [`SlabParams`] and the manifest).
        name: &'static str,
        /// What is wrong and what is accepted.
        message: String,
    },
    /// A light-field file is missing, truncated, corrupted or of another version.
    #[error("light field {path}: {message}")]
    Corrupt {
        /// The file at fault.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An input that is not a light field of ours (a view grid being
    /// imported) is missing, unreadable or inconsistent.
    #[error("{path}: {message}")]
    Input {
        /// The file or directory at fault.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An error from the core (memory, image I/O).
    #[error(transparent)]
    Core(#[from] lf_core::CoreError),
}
