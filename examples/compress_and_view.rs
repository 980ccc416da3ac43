//! Compress a light field by vector quantisation and view it straight from
//! the `.lfz` file, against the raw light field's view.
//!
//! ```text
//! cargo run --release --example compress_and_view -- [SCENE.obj] [OUT_DIR]
//! ```
//!
//! Defaults: the bundled Cornell box and the current directory. Writes
//! `OUT_DIR/compressed.lfz`, `OUT_DIR/raw.png` and `OUT_DIR/compressed.png`,
//! and prints the compression ratio and the PSNR of the compressed view.

use std::path::{Path, PathBuf};

use lightfield::core::fsio::{Output, IMAGE};
use lightfield::core::{render_field, Camera, CameraSpec, NoProgress, ViewOptions};
use lightfield::scene::Scene;
use lightfield::slab::{build_light_field, SlabId, SlabParams};
use lightfield::vq::{compress, CompressedLightField, VqParams, LFZ_OUTPUT};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let scene_path = args.first().map(PathBuf::from).unwrap_or(data.join("cornell-box.obj"));
    let dir = args.get(1).map(PathBuf::from).unwrap_or(".".into());
    let lfz = Output::prepare(&dir.join("compressed.lfz"), LFZ_OUTPUT, &[&scene_path], false)?;
    let raw_png = Output::prepare(&dir.join("raw.png"), IMAGE, &[&scene_path], false)?;
    let vq_png = Output::prepare(&dir.join("compressed.png"), IMAGE, &[&scene_path], false)?;

    let scene = Scene::load(&scene_path)?;
    let params = SlabParams {
        st: 8,
        uv: 64,
        spp: 2,
        slabs: vec![SlabId::parse("+z").expect("a slab name")],
        ..SlabParams::default()
    };
    let (raw, _) = build_light_field(&scene, &params, &NoProgress)?;
    let vq = VqParams {
        codebook: 256,
        ..VqParams::default()
    };
    let result = compress(&raw, &vq, &scene_path.display().to_string(), &NoProgress)?;
    result.encoded.save(&lfz)?;
    // Read it back, as `lf view scene.lfz` does: views decode inside the
    // reconstruction, without decompressing the whole light field.
    let loaded = CompressedLightField::load(lfz.path())?;

    let camera = Camera::new(&CameraSpec::from_file(&data.join("cornell-box.camera.json"))?.resolve()?);
    let view = ViewOptions::default();
    let a = render_field(&raw, &camera, &view);
    let b = render_field(&loaded, &camera, &view);
    a.write(&raw_png, 1.0)?;
    b.write(&vq_png, 1.0)?;
    println!(
        "{:.1}:1 against raw 24-bit RGB; compressed view {:.2} dB PSNR against the raw one",
        result.stats.ratio_rgb24,
        b.psnr(&a)
    );
    Ok(())
}
