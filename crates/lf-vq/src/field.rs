//! The compressed light field in memory: codeword indices per tile, the
//! decoded codebook, 16-bit depth, and reconstruction straight from them.

use std::path::Path;
use std::sync::Arc;

use glam::Vec2;
use lf_core::{Aperture, FieldSample, Filter, RadianceField, Ray, Rgb};
use lf_scene::Bounds;
use lf_slab::{
    blend_aperture, blend_radiance, blend_radiance_many, LightField, LightSlab, Proxy, ProxySurfaces, SlabGeometry,
    SlabParams, SlabSamples,
};
use serde::{Deserialize, Serialize};

use crate::{decode_value, Codebook, TileGrid, TileShape, Transform, VqError, DEPTH_INFINITY, DEPTH_LEVELS};

/// One slab of a compressed light field.
#[derive(Debug, Clone, PartialEq)]
pub struct CompressedSlab {
    /// Placement and resolution.
    pub geometry: SlabGeometry,
    /// Its tiling.
    pub grid: TileGrid,
    /// Codeword index of every tile, in [`TileGrid::locate`] order.
    pub indices: Vec<u16>,
    /// Quantised depth of every sample in [`SlabGeometry::index`] order
    /// (empty: no depth); [`DEPTH_INFINITY`] is infinity.
    pub depth: Vec<u16>,
    /// Depth of code [`DEPTH_LEVELS`].
    pub depth_max: f32,
    /// Packed surface of every sample ([`lf_slab::pack_surface`]), same
    /// order (empty: none), kept losslessly.
    pub surface: Vec<u32>,
    /// Depth and surfaces derived from the geometry proxy (set by
    /// [`CompressedLightField::set_proxy`]), used where none are stored.
    pub proxied: Option<Arc<ProxySurfaces>>,
    /// Decoded codewords: radiance of each sample of each codeword.
    words: Arc<Vec<Rgb>>,
}

impl CompressedSlab {
    /// Assembles a slab from its parts; `surface` is empty or one packed
    /// surface per sample; `words` holds the decoded codebook (K × samples
    /// per tile).
    pub fn new(
        geometry: SlabGeometry,
        grid: TileGrid,
        indices: Vec<u16>,
        depth: Vec<u16>,
        depth_max: f32,
        surface: Vec<u32>,
        words: Arc<Vec<Rgb>>,
    ) -> CompressedSlab {
        assert_eq!(indices.len(), grid.len(), "one index per tile");
        assert!(
            surface.is_empty() || surface.len() == geometry.sample_count(),
            "one surface per sample"
        );
        CompressedSlab {
            geometry,
            grid,
            indices,
            depth,
            depth_max,
            surface,
            proxied: None,
            words,
        }
    }
}

impl SlabSamples for CompressedSlab {
    #[inline(always)]
    fn geometry(&self) -> &SlabGeometry {
        &self.geometry
    }
    #[inline(always)]
    fn has_depth(&self) -> bool {
        !self.depth.is_empty() || self.proxied.is_some()
    }
    #[inline(always)]
    fn rgb_at(&self, i: u32, j: u32, k: u32, l: u32) -> Rgb {
        let (tile, offset) = self.grid.locate(i, j, k, l);
        self.words[self.indices[tile] as usize * self.grid.shape.samples() + offset]
    }
    #[inline(always)]
    fn has_surface(&self) -> bool {
        !self.surface.is_empty() || self.proxied.is_some()
    }
    #[inline(always)]
    fn proxied(&self) -> Option<&ProxySurfaces> {
        self.proxied.as_deref()
    }
    #[inline(always)]
    fn surface_at(&self, i: u32, j: u32, k: u32, l: u32) -> u32 {
        if let Some(&x) = self.surface.get(self.geometry.index(i, j, k, l)) {
            return x;
        }
        self.proxied.as_ref().map_or(0, |p| p.at(i, j, k, l).surface())
    }
    #[inline(always)]
    fn surface_block(&self, i: u32, j: u32, k: u32, l: u32) -> [u32; 4] {
        match &self.proxied {
            Some(p) if self.surface.is_empty() => p.block(i, j, k, l).map(|s| s.surface()),
            _ => {
                let n = self.geometry.n - 1;
                let (k1, l1) = ((k + 1).min(n.x), (l + 1).min(n.y));
                [
                    self.surface_at(i, j, k, l),
                    self.surface_at(i, j, k1, l),
                    self.surface_at(i, j, k, l1),
                    self.surface_at(i, j, k1, l1),
                ]
            }
        }
    }
    #[inline(always)]
    fn depth_block(&self, i: u32, j: u32, k: u32, l: u32) -> [f32; 4] {
        match &self.proxied {
            Some(p) if self.depth.is_empty() => p.block(i, j, k, l).map(|s| s.depth()),
            _ => {
                let n = self.geometry.n - 1;
                let (k1, l1) = ((k + 1).min(n.x), (l + 1).min(n.y));
                [
                    self.depth_at(i, j, k, l),
                    self.depth_at(i, j, k1, l),
                    self.depth_at(i, j, k, l1),
                    self.depth_at(i, j, k1, l1),
                ]
            }
        }
    }
    #[inline(always)]
    fn depth_at(&self, i: u32, j: u32, k: u32, l: u32) -> f32 {
        match self.depth.get(self.geometry.index(i, j, k, l)) {
            Some(&DEPTH_INFINITY) => f32::INFINITY,
            Some(&q) => q as f32 * (self.depth_max / DEPTH_LEVELS as f32),
            None => self
                .proxied
                .as_ref()
                .map_or(f32::INFINITY, |p| p.at(i, j, k, l).depth()),
        }
    }
}

/// What compression recorded about itself (kept in the file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quality {
    /// PSNR (dB) of the decoded samples against the originals, radiance
    /// clamped to [0, 1].
    pub psnr_db: f64,
    /// Training vectors used.
    pub train_vectors: usize,
    /// Seconds of training.
    pub train_seconds: f64,
    /// Seconds of encoding.
    pub encode_seconds: f64,
    /// Whether edge tiles were padded.
    pub padded: bool,
}

/// A vector-quantised light field: a [`RadianceField`] rendered straight
/// from codeword indices (decoding is a table lookup in the reconstruction
/// loop), with the same filters as the raw light field.
#[derive(Debug, Clone, PartialEq)]
pub struct CompressedLightField {
    /// The raw light field's build parameters.
    pub params: SlabParams,
    /// The padded scene box.
    pub bounds: Bounds,
    /// Tile shape.
    pub tile: TileShape,
    /// The codebook in the training space.
    pub codebook: Codebook,
    /// That training space.
    pub transform: Transform,
    /// Slabs, in the raw light field's order.
    pub slabs: Vec<CompressedSlab>,
    /// Scene it was built from.
    pub scene: String,
    /// Distortion and timings of the compression, where known.
    pub quality: Option<Quality>,
    /// The geometry proxy, where it has one (set with
    /// [`CompressedLightField::set_proxy`]).
    pub proxy: Option<Arc<Proxy>>,
    /// Where an imported light field came from; `None` for one built from
    /// a scene.
    pub import: Option<lf_slab::ImportRecord>,
}

impl CompressedLightField {
    /// Decodes a codebook of training space `transform` into radiance per
    /// sample per codeword, at the precision raw light fields keep.
    pub fn decode_codebook(codebook: &Codebook, transform: Transform, tile: TileShape) -> Arc<Vec<Rgb>> {
        let d = |y: f32| decode_value(transform, y);
        let words = codebook
            .words
            .chunks_exact(3)
            .map(|c| Rgb::new(d(c[0]), d(c[1]), d(c[2])))
            .collect::<Vec<_>>();
        debug_assert_eq!(words.len(), codebook.len() * tile.samples());
        Arc::new(words)
    }

    /// Whether every slab carries depth (stored, or derived from the proxy).
    pub fn has_depth(&self) -> bool {
        !self.slabs.is_empty() && self.slabs.iter().all(SlabSamples::has_depth)
    }

    /// Gives the light field a geometry proxy (or takes it away), as
    /// [`LightField::set_proxy`] does.
    pub fn set_proxy(&mut self, proxy: Option<Arc<Proxy>>) {
        for slab in &mut self.slabs {
            slab.proxied = ProxySurfaces::attach(proxy.as_ref(), slab.geometry);
        }
        self.proxy = proxy;
    }

    /// Bytes held in memory: indices, depth codes, surfaces and decoded
    /// codebook.
    pub fn memory_bytes(&self) -> u64 {
        let per_slab: u64 = self
            .slabs
            .iter()
            .map(|s| (s.indices.len() * 2 + s.depth.len() * 2 + s.surface.len() * 4) as u64)
            .sum();
        per_slab + (self.codebook.words.len() * 4 * 2) as u64
    }

    /// The raw light field these indices decode to.
    pub fn decompress(&self) -> LightField {
        let slabs = self
            .slabs
            .iter()
            .map(|s| {
                let g = s.geometry;
                let mut rgb = vec![[0.0f32; 3]; g.sample_count()];
                let mut depth = vec![0.0f32; if s.depth.is_empty() { 0 } else { g.sample_count() }];
                for j in 0..g.m.y {
                    for i in 0..g.m.x {
                        for l in 0..g.n.y {
                            for k in 0..g.n.x {
                                let idx = g.index(i, j, k, l);
                                rgb[idx] = s.rgb_at(i, j, k, l).to_array();
                                if let Some(d) = depth.get_mut(idx) {
                                    *d = s.depth_at(i, j, k, l);
                                }
                            }
                        }
                    }
                }
                LightSlab {
                    geometry: g,
                    rgb,
                    depth,
                    surface: s.surface.clone(),
                    proxied: None,
                }
            })
            .collect();
        let mut field = LightField {
            params: self.params.clone(),
            bounds: self.bounds,
            slabs,
            proxy: None,
            import: self.import.clone(),
        };
        field.set_proxy(self.proxy.clone());
        field
    }
}

impl RadianceField for CompressedLightField {
    /// Outside the scene's box, as for the raw light field.
    fn represents_viewpoint(&self, eye: glam::Vec3) -> bool {
        !self.bounds.contains(eye)
    }

    fn radiance(&self, ray: &Ray, filter: Filter) -> Option<FieldSample> {
        blend_radiance(&self.slabs, ray, filter)
    }

    fn radiance_many(&self, rays: &[Ray], filter: Filter, out: &mut [Option<FieldSample>]) {
        blend_radiance_many(&self.slabs, rays, filter, out)
    }

    fn supports(&self, filter: Filter) -> bool {
        match filter {
            Filter::Nearest | Filter::Linear => true,
            Filter::DepthCorrected => self.has_depth(),
            Filter::Exact => false,
        }
    }

    fn radiance_through_aperture(&self, a: &Aperture, filter: Filter, _lens: &[Vec2], _bg: Rgb) -> Option<FieldSample> {
        blend_aperture(&self.slabs, a, filter)
    }
}

/// A light field in either form, as every reader of light fields takes it:
/// a raw `lf-slabs` directory or a compressed `.lfz` file.
#[derive(Debug, Clone, PartialEq)]
pub enum AnyLightField {
    /// A raw light field.
    Raw(LightField),
    /// A vector-quantised one.
    Compressed(CompressedLightField),
}

impl AnyLightField {
    /// Opens `path`: a file is read as `.lfz`, a directory as raw slabs.
    pub fn open(path: &Path) -> Result<AnyLightField, VqError> {
        if path.is_file() {
            Ok(AnyLightField::Compressed(CompressedLightField::load(path)?))
        } else {
            Ok(AnyLightField::Raw(LightField::load(path)?))
        }
    }

    /// Whether depth-corrected reconstruction is available.
    pub fn has_depth(&self) -> bool {
        match self {
            AnyLightField::Raw(f) => f.has_depth(),
            AnyLightField::Compressed(f) => f.has_depth(),
        }
    }

    /// The padded scene box.
    pub fn bounds(&self) -> Bounds {
        match self {
            AnyLightField::Raw(f) => f.bounds,
            AnyLightField::Compressed(f) => f.bounds,
        }
    }
}

impl RadianceField for AnyLightField {
    fn represents_viewpoint(&self, eye: glam::Vec3) -> bool {
        match self {
            AnyLightField::Raw(f) => f.represents_viewpoint(eye),
            AnyLightField::Compressed(f) => f.represents_viewpoint(eye),
        }
    }

    fn radiance(&self, ray: &Ray, filter: Filter) -> Option<FieldSample> {
        match self {
            AnyLightField::Raw(f) => f.radiance(ray, filter),
            AnyLightField::Compressed(f) => f.radiance(ray, filter),
        }
    }
    fn radiance_many(&self, rays: &[Ray], filter: Filter, out: &mut [Option<FieldSample>]) {
        match self {
            AnyLightField::Raw(f) => f.radiance_many(rays, filter, out),
            AnyLightField::Compressed(f) => f.radiance_many(rays, filter, out),
        }
    }
    fn supports(&self, filter: Filter) -> bool {
        match self {
            AnyLightField::Raw(f) => f.supports(filter),
            AnyLightField::Compressed(f) => f.supports(filter),
        }
    }
    fn radiance_through_aperture(&self, a: &Aperture, filter: Filter, lens: &[Vec2], bg: Rgb) -> Option<FieldSample> {
        match self {
            AnyLightField::Raw(f) => f.radiance_through_aperture(a, filter, lens, bg),
            AnyLightField::Compressed(f) => f.radiance_through_aperture(a, filter, lens, bg),
        }
    }
}
