//! Solve a virtual light field and view it from inside the scene.
//!
//! ```text
//! cargo run --release --example vlf_inside -- [SCENE.obj] [OUT.png] [N] [M]
//! ```
//!
//! Defaults: the bundled Cornell box, `vlf_inside.png`, n = 64, m = 5 (a
//! second or two). The camera stands inside the box, just behind its open
//! front and above the blocks, looking at the back wall: a view no classic
//! light field holds.

use std::path::{Path, PathBuf};

use lightfield::core::fsio::{Output, IMAGE};
use lightfield::core::{Camera, CameraSpec, Filter, NoProgress, RadianceField, ViewOptions};
use lightfield::scene::Scene;
use lightfield::vlf::{solve, SolveParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let scene_path = args.first().map(PathBuf::from).unwrap_or(data.join("cornell-box.obj"));
    let out = args.get(1).map(PathBuf::from).unwrap_or("vlf_inside.png".into());
    let num = |i: usize, default: u32| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(default);
    let image = Output::prepare(&out, IMAGE, &[&scene_path], false)?;

    let scene = Scene::load(&scene_path)?;
    let params = SolveParams {
        n: num(2, 64),
        m: num(3, 5),
        ..SolveParams::default()
    };
    let vlf = solve(&scene, "scene", &params, &NoProgress, &mut |c| {
        eprintln!("cycle {}: unshot {:.4} %", c.cycle, 100.0 * c.unshot);
    })?;

    // Inside the scene's box, just behind its front face and above the
    // middle, looking at the centre of the back wall.
    let b = scene.bounds();
    let (c, size) = (b.center(), b.max - b.min);
    let eye = lightfield::glam::Vec3::new(c.x, c.y + 0.2 * size.y, b.max.z - 0.08 * size.z);
    let spec = CameraSpec {
        eye: Some(eye.to_array()),
        target: Some([c.x, c.y, b.min.z]),
        vfov_deg: Some(70.0),
        width: Some(256),
        height: Some(256),
        ..CameraSpec::default()
    };
    let camera = Camera::new(&spec.resolve()?);
    assert!(
        vlf.represents_viewpoint(camera.eye),
        "a virtual light field holds views from anywhere"
    );
    let view = ViewOptions {
        filter: Filter::Linear,
        ..ViewOptions::default()
    };
    lightfield::core::render_field(&vlf, &camera, &view).write(&image, 1.0)?;
    println!(
        "{} rays, {} T-intersections; view from inside {} written",
        vlf.info.rays,
        vlf.info.t_intersections,
        image.path().display()
    );
    Ok(())
}
