//! Render a camera path through a light field into numbered frames and an
//! animated preview, as `lf view --path` does.
//!
//! ```text
//! cargo run --release --example camera_path -- [PATH.json] [OUT_DIR] [WxH]
//! ```
//!
//! Defaults: the bundled Cornell box path, `camera_path_frames/`, 96x96
//! frames. The light field is a small one of the Cornell box's front slab.

use std::path::{Path, PathBuf};

use lightfield::core::fsio::{Output, FRAMES};
use lightfield::core::{render_path, CameraPath, NoProgress, RadianceField, ViewOptions};
use lightfield::scene::Scene;
use lightfield::slab::{build_light_field, SlabId, SlabParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let path_file = args
        .first()
        .map(PathBuf::from)
        .unwrap_or(data.join("cornell-box.path.json"));
    let dir = args.get(1).map(PathBuf::from).unwrap_or("camera_path_frames".into());
    let (w, h) = match args.get(2).and_then(|s| s.split_once('x')) {
        Some((w, h)) => (w.parse()?, h.parse()?),
        None => (96, 96),
    };
    let frames = Output::prepare(&dir, FRAMES, &[&path_file], false)?;

    let path = CameraPath::from_file(&path_file)?.with_size(w, h)?;
    let scene = Scene::load(&data.join("cornell-box.obj"))?;
    let params = SlabParams {
        st: 8,
        uv: 64,
        spp: 2,
        slabs: vec![SlabId::parse("+z").expect("a slab name")],
        ..SlabParams::default()
    };
    let (field, _) = build_light_field(&scene, &params, &NoProgress)?;
    if let Some((t, _)) = path.frames().find(|(_, c)| !field.represents_viewpoint(c.eye)) {
        eprintln!("warning: the path enters the scene's box at t = {t:.2} s; a light field holds no views there");
    }
    let stats = render_path(&field, &path, &ViewOptions::default(), 1.0, &frames, &NoProgress)?;
    println!(
        "{} frames of {w}x{h} in {:.2} s ({:.1} frames/s) -> {}",
        stats.frames,
        stats.total_seconds,
        stats.render_fps(),
        frames.path().display()
    );
    Ok(())
}
