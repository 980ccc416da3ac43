use std::io::BufReader;
use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::{Material, Scene, Triangle};

/// Errors while loading or building a scene. Each names the file (and line,
/// for OBJ syntax errors).
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The scene file could not be read.
    #[error("cannot read scene {path}: {source}")]
    Read {
        /// The scene file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// An OBJ line could not be parsed.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The OBJ or MTL file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The file parses but tobj rejects it, or an MTL file is malformed.
    #[error("{path}: {message}")]
    Format {
        /// The file at fault.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The geometry is unusable (no triangles, non-finite coordinates…).
    #[error("invalid scene: {0}")]
    Invalid(String),
}

/// What loading noticed: warnings for people, and counts.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoadReport {
    /// Human-readable warnings (missing MTL, clamped materials, no emitters…).
    pub warnings: Vec<String>,
    /// Degenerate (zero-area) triangles skipped.
    pub degenerate_skipped: usize,
    /// Triangles kept.
    pub triangles: usize,
}

/// Checks the OBJ syntax that tobj accepts too leniently or reports without a
/// line number: vertex coordinates (finite numbers), and face indices
/// (integers that refer to existing vertices).
fn validate_obj(path: &Path, text: &str) -> Result<(), SceneError> {
    let err = |line: usize, message: String| SceneError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut vertices: i64 = 0;
    let mut forward_refs: Vec<(usize, i64)> = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let l = raw.split('#').next().unwrap_or("").trim();
        let mut tok = l.split_whitespace();
        match tok.next() {
            Some(kw @ ("v" | "vn" | "vt")) => {
                let need = if kw == "vt" { 1 } else { 3 };
                let vals: Vec<&str> = tok.collect();
                if vals.len() < need {
                    return Err(err(
                        line,
                        format!("`{kw}` needs at least {need} numbers, found {}", vals.len()),
                    ));
                }
                for v in vals.iter().take(if kw == "v" { 3 } else { vals.len() }) {
                    match v.parse::<f32>() {
                        Ok(x) if x.is_finite() => {}
                        Ok(_) => return Err(err(line, format!("coordinate `{v}` is not finite (NaN or infinite)"))),
                        Err(_) => return Err(err(line, format!("`{v}` is not a number"))),
                    }
                }
                if kw == "v" {
                    vertices += 1;
                }
            }
            Some("f") => {
                let verts: Vec<&str> = tok.collect();
                if verts.len() < 3 {
                    return Err(err(
                        line,
                        format!("a face needs at least 3 vertices, found {}", verts.len()),
                    ));
                }
                for v in verts {
                    let first = v.split('/').next().unwrap_or("");
                    let idx: i64 = first
                        .parse()
                        .map_err(|_| err(line, format!("face vertex `{v}` is not an index")))?;
                    if idx == 0 {
                        return Err(err(line, "face index 0 (OBJ indices start at 1)".into()));
                    }
                    if idx < 0 && -idx > vertices {
                        return Err(err(
                            line,
                            format!("relative face index {idx} refers before the first vertex"),
                        ));
                    }
                    if idx > 0 {
                        forward_refs.push((line, idx));
                    }
                }
            }
            _ => {}
        }
    }
    if let Some(&(line, idx)) = forward_refs.iter().find(|(_, i)| *i > vertices) {
        return Err(err(
            line,
            format!("face index {idx} is out of range: the file has {vertices} vertices"),
        ));
    }
    Ok(())
}

fn convert_material(m: &tobj::Material) -> Material {
    let v = |a: Option<[f32; 3]>| a.map(Vec3::from_array).unwrap_or(Vec3::ZERO);
    let two_sided = m
        .unknown_param
        .get("two_sided")
        .map(|s| matches!(s.trim(), "1" | "true" | "on"))
        .unwrap_or(false);
    Material {
        name: m.name.clone(),
        kd: v(m.diffuse),
        ks: v(m.specular),
        ke: v(m.emissive),
        two_sided,
    }
}

impl Scene {
    /// Loads a Wavefront OBJ file and the MTL files it names (paths relative
    /// to the OBJ's directory). A missing MTL is a warning: its faces get the
    /// default grey diffuse material. Syntax errors name the file and line.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        validate_obj(path, &text)?;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let mut report = LoadReport::default();
        let mtl_error: std::cell::RefCell<Option<SceneError>> = Default::default();
        let mtl_warnings: std::cell::RefCell<Vec<String>> = Default::default();
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        };
        let (models, materials) = tobj::load_obj_buf(&mut text.as_bytes(), &opts, |p| {
            let full = dir.join(p);
            match std::fs::File::open(&full) {
                Ok(f) => {
                    let r = tobj::load_mtl_buf(&mut BufReader::new(f));
                    if let Err(e) = &r {
                        *mtl_error.borrow_mut() = Some(SceneError::Format { path: full.clone(), message: format!("malformed MTL file ({e})") });
                    }
                    r
                }
                Err(e) => {
                    mtl_warnings.borrow_mut().push(format!(
                        "material file {} cannot be read ({e}); its faces use the default grey diffuse material (Kd 0.5)",
                        full.display()
                    ));
                    Err(tobj::LoadError::OpenFileFailed)
                }
            }
        })
        .map_err(|e| SceneError::Format { path: path.to_path_buf(), message: format!("not a valid OBJ file ({e})") })?;
        report.warnings.extend(mtl_warnings.into_inner());
        if let Some(e) = mtl_error.into_inner() {
            return Err(e);
        }
        let mut mats: Vec<Material> = materials.unwrap_or_default().iter().map(convert_material).collect();
        let default_id = mats.len() as u32;
        let mut used_default = false;
        let mut geometry = crate::scene::Geometry {
            triangles: Vec::new(),
            corners: Vec::new(),
            objects: Vec::new(),
            object_names: Vec::new(),
        };
        // tobj splits an object at every material change: models with the
        // same name are one object again.
        let mut by_name = std::collections::HashMap::new();
        for model in &models {
            let name = if model.name.is_empty() {
                "unnamed".to_string()
            } else {
                model.name.clone()
            };
            let next = geometry.object_names.len() as u32;
            let object = *by_name.entry(name.clone()).or_insert_with(|| {
                geometry.object_names.push(name);
                next
            });
            let mesh = &model.mesh;
            let mat = match mesh.material_id {
                Some(id) if id < default_id as usize => id as u32,
                _ => {
                    used_default = true;
                    default_id
                }
            };
            let pos = |i: u32| {
                let i = i as usize * 3;
                Vec3::new(mesh.positions[i], mesh.positions[i + 1], mesh.positions[i + 2])
            };
            for f in mesh.indices.chunks_exact(3) {
                let c = [pos(f[0]), pos(f[1]), pos(f[2])];
                match Triangle::new(c[0], c[1], c[2], mat) {
                    Some(t) => {
                        geometry.triangles.push(t);
                        geometry.corners.push(c);
                        geometry.objects.push(object);
                    }
                    None => report.degenerate_skipped += 1,
                }
            }
        }
        if used_default {
            mats.push(Material::default());
        }
        if report.degenerate_skipped > 0 {
            report.warnings.push(format!(
                "{} degenerate (zero-area) triangles skipped",
                report.degenerate_skipped
            ));
        }
        Scene::build(geometry, mats, report).map_err(|e| match e {
            SceneError::Invalid(m) => SceneError::Invalid(format!("{}: {m}", path.display())),
            e => e,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    const QUAD: &str = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n";

    #[test]
    fn loads_materials_and_triangulates() {
        let d = tempfile::tempdir().unwrap();
        write(
            d.path(),
            "m.mtl",
            "newmtl light\nKd 0.1 0.2 0.3\nKe 4 4 4\ntwo_sided 1\nnewmtl mirror\nKs 0.9 0.9 0.9\n",
        );
        let p = write(
            d.path(),
            "s.obj",
            &format!("mtllib m.mtl\n{QUAD}usemtl light\nf 1 2 3 4\n"),
        );
        let s = Scene::load(&p).unwrap();
        assert_eq!(s.triangles().len(), 2);
        let m = &s.materials()[s.triangles()[0].material as usize];
        assert_eq!(m.ke, Vec3::splat(4.0));
        assert_eq!(m.kd, Vec3::new(0.1, 0.2, 0.3));
        assert!(m.two_sided);
        assert!(s.report.warnings.is_empty(), "{:?}", s.report.warnings);
    }

    #[test]
    fn missing_mtl_is_a_warning_naming_it() {
        let d = tempfile::tempdir().unwrap();
        let p = write(
            d.path(),
            "s.obj",
            &format!("mtllib nothere.mtl\n{QUAD}usemtl x\nf 1 2 3\n"),
        );
        let s = Scene::load(&p).unwrap();
        assert!(
            s.report.warnings.iter().any(|w| w.contains("nothere.mtl")),
            "{:?}",
            s.report.warnings
        );
        assert_eq!(s.materials()[s.triangles()[0].material as usize], Material::default());
    }

    #[test]
    fn syntax_errors_name_file_and_line() {
        let d = tempfile::tempdir().unwrap();
        for (body, line, what) in [
            ("v 0 0 0\nv 1 0 x\n", 2, "not a number"),
            ("v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n", 2, "not finite"),
            ("v 0 0 0\nv inf 0 0\n", 2, "not finite"),
            (&format!("{QUAD}f 1 2 9\n"), 5, "out of range"),
            (&format!("{QUAD}f 1 2\n"), 5, "at least 3"),
            (&format!("{QUAD}\n\nf 1 a 3\n"), 7, "not an index"),
        ] {
            let p = write(d.path(), "bad.obj", body);
            let e = Scene::load(&p).unwrap_err().to_string();
            assert!(e.contains(&format!("bad.obj:{line}:")) && e.contains(what), "{e}");
        }
    }

    #[test]
    fn missing_file_and_empty_scene_are_errors() {
        let d = tempfile::tempdir().unwrap();
        let e = Scene::load(&d.path().join("none.obj")).unwrap_err().to_string();
        assert!(e.contains("none.obj"), "{e}");
        let p = write(d.path(), "empty.obj", "# nothing\n");
        let e = Scene::load(&p).unwrap_err().to_string();
        assert!(e.contains("no (non-degenerate) triangles"), "{e}");
    }

    #[test]
    fn energy_creating_material_is_clamped_with_warning() {
        let d = tempfile::tempdir().unwrap();
        write(d.path(), "m.mtl", "newmtl hot\nKd 0.8 0.8 0.8\nKs 0.6 0 0\nKe 1 1 1\n");
        let p = write(d.path(), "s.obj", &format!("mtllib m.mtl\n{QUAD}usemtl hot\nf 1 2 3\n"));
        let s = Scene::load(&p).unwrap();
        let m = &s.materials()[0];
        assert!((m.kd + m.ks).max_element() <= 1.0 + 1e-6);
        assert!(s.report.warnings.iter().any(|w| w.contains("hot")));
    }
}
