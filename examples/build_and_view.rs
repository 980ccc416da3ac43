//! Build a light field from an OBJ scene and write a novel view of it.
//!
//! ```text
//! cargo run --release --example build_and_view -- [SCENE.obj] [CAMERA.json] [OUT.png] [ST] [UV] [SPP]
//! ```
//!
//! Defaults: the bundled Cornell box and its camera, `build_and_view.png`,
//! and a small front slab (st 8, uv 64, 2 paths per sample: a second or two).
//! The light field is also saved beside the image (`OUT.lf`), as
//! `lf build-slabs` would write it.

use std::path::{Path, PathBuf};

use lightfield::core::fsio::{Output, IMAGE};
use lightfield::core::{Camera, CameraSpec, Filter, NoProgress, ViewOptions};
use lightfield::scene::Scene;
use lightfield::slab::{build_light_field, SlabId, SlabParams, LIGHT_FIELD};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let arg = |i: usize, default: PathBuf| args.get(i).map(PathBuf::from).unwrap_or(default);
    let scene_path = arg(0, data.join("cornell-box.obj"));
    let camera_path = arg(1, data.join("cornell-box.camera.json"));
    let out = arg(2, PathBuf::from("build_and_view.png"));
    let num = |i: usize, default: u32| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(default);

    // Check the outputs before the work: nothing is replaced but a previous
    // output of the same kind, and no input ever.
    let image = Output::prepare(&out, IMAGE, &[&scene_path, &camera_path], false)?;
    let field_out = Output::prepare(&out.with_extension("lf"), LIGHT_FIELD, &[&scene_path], false)?;

    let scene = Scene::load(&scene_path)?;
    for w in &scene.report.warnings {
        eprintln!("warning: {w}");
    }
    let params = SlabParams {
        st: num(3, 8),
        uv: num(4, 64),
        spp: num(5, 2),
        slabs: vec![SlabId::parse("+z").expect("a slab name")],
        ..SlabParams::default()
    };
    let (field, stats) = build_light_field(&scene, &params, &NoProgress)?;
    field.save(&field_out, &scene_path.display().to_string())?;

    let camera = Camera::new(&CameraSpec::from_file(&camera_path)?.resolve()?);
    let view = ViewOptions {
        filter: Filter::DepthCorrected,
        ..ViewOptions::default()
    };
    let film = lightfield::core::render_field(&field, &camera, &view);
    film.write(&image, 1.0)?;
    println!(
        "{} paths traced; light field {} and view {} written",
        stats.paths,
        field_out.path().display(),
        image.path().display()
    );
    Ok(())
}
