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
    /// The files read: the OBJ, then each MTL (inputs no output may replace).
    pub files: Vec<PathBuf>,
}

/// Largest accepted OBJ file, bytes.
pub const MAX_OBJ_BYTES: u64 = 4 << 30;
/// Largest accepted MTL file, bytes.
pub const MAX_MTL_BYTES: u64 = 64 << 20;

/// The text of an OBJ or MTL file as tobj must see it: without a UTF-8
/// byte-order mark, and with CR-only (classic Mac) or CRLF line endings
/// turned into LF, so that line numbers count the lines a text editor shows.
fn normalise_text(text: String) -> String {
    let text = match text.strip_prefix('\u{feff}') {
        Some(t) => t.to_string(),
        None => text,
    };
    if text.contains('\r') {
        text.replace("\r\n", "\n").replace('\r', "\n")
    } else {
        text
    }
}

fn read_text(path: &Path, limit: u64, what: &str) -> Result<String, SceneError> {
    let text = lf_core::fsio::read_input_text(path, limit, what).map_err(|e| SceneError::Format {
        path: path.to_path_buf(),
        message: match e {
            lf_core::CoreError::Read { message, .. } => message,
            e => e.to_string(),
        },
    })?;
    Ok(normalise_text(text))
}

/// A finite number no larger than [`MAX_COORD`](crate::MAX_COORD) in
/// magnitude, or the message saying why not.
fn coordinate(v: &str) -> Result<f32, String> {
    match v.parse::<f32>() {
        Ok(x) if !x.is_finite() => Err(format!("coordinate `{v}` is not finite (NaN or infinite)")),
        Ok(x) if x.abs() > crate::MAX_COORD => Err(format!(
            "coordinate `{v}` is beyond ±{:e}, where single-precision ray arithmetic overflows; scale the scene down",
            crate::MAX_COORD
        )),
        Ok(x) => Ok(x),
        Err(_) => Err(format!("`{v}` is not a number")),
    }
}

/// Checks the OBJ syntax that tobj accepts too leniently or reports without a
/// line number: vertex data (finite numbers in range, every value of the
/// line), and face indices (integers that refer to existing vertices, texture
/// coordinates and normals).
fn validate_obj(path: &Path, text: &str) -> Result<(), SceneError> {
    let err = |line: usize, message: String| SceneError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    // Counts of v, vt, vn so far, and positive references to check at the end.
    let mut counts = [0i64; 3];
    let mut forward_refs: Vec<(usize, usize, i64)> = Vec::new();
    const KINDS: [&str; 3] = ["vertex", "texture coordinate", "normal"];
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
                for v in &vals {
                    coordinate(v).map_err(|m| err(line, m))?;
                }
                counts[match kw {
                    "v" => 0,
                    "vt" => 1,
                    _ => 2,
                }] += 1;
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
                    let parts: Vec<&str> = v.split('/').collect();
                    if parts.len() > 3 {
                        return Err(err(line, format!("face vertex `{v}` has more than v/vt/vn")));
                    }
                    for (kind, part) in parts.iter().enumerate() {
                        if kind > 0 && part.is_empty() {
                            continue;
                        }
                        let idx: i64 = part
                            .parse()
                            .map_err(|_| err(line, format!("face vertex `{v}` is not an index")))?;
                        let what = KINDS[kind];
                        if idx == 0 {
                            return Err(err(line, format!("{what} index 0 in `{v}` (OBJ indices start at 1)")));
                        }
                        if idx < 0 && -idx > counts[kind] {
                            return Err(err(
                                line,
                                format!("relative {what} index {idx} refers before the first {what}"),
                            ));
                        }
                        if idx > 0 {
                            forward_refs.push((line, kind, idx));
                        }
                    }
                }
            }
            _ => {}
        }
    }
    if let Some(&(line, kind, idx)) = forward_refs.iter().find(|(_, k, i)| *i > counts[*k]) {
        return Err(err(
            line,
            format!(
                "{} index {idx} is out of range: the file has {} {}s",
                KINDS[kind], counts[kind], KINDS[kind]
            ),
        ));
    }
    Ok(())
}

/// Checks the MTL statements that tobj would mis-read or panic on, with
/// file:line errors, and returns the text tobj should read: colour
/// statements (`Ka`, `Kd`, `Ks`, `Ke`, `Tf`) hold one or three finite
/// numbers ≥ 0 — one means grey, as the MTL specification has it, and is
/// written out as three — and `Ns`, `Ni`, `d`, `Tr` one finite number,
/// `illum` an integer, `newmtl` a name. The spectral and CIEXYZ colour forms
/// are refused by name.
fn validate_mtl(path: &Path, text: &str) -> Result<String, SceneError> {
    let err = |line: usize, message: String| SceneError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut out = String::with_capacity(text.len());
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let l = raw.split('#').next().unwrap_or("").trim();
        let mut tok = l.split_whitespace();
        let kw = tok.next();
        let vals: Vec<&str> = tok.collect();
        let number = |v: &str| -> Result<f32, SceneError> {
            match v.parse::<f32>() {
                Ok(x) if x.is_finite() => Ok(x),
                Ok(_) => Err(err(line, format!("`{v}` is not finite (NaN or infinite)"))),
                Err(_) => Err(err(line, format!("`{v}` is not a number"))),
            }
        };
        match kw {
            Some(k @ ("Ka" | "Kd" | "Ks" | "Ke" | "Tf")) => {
                if matches!(vals.first(), Some(&("spectral" | "xyz"))) {
                    return Err(err(
                        line,
                        format!("`{k} {}` colours are not supported; give `{k} r g b`", vals[0]),
                    ));
                }
                let rgb = match vals.len() {
                    1 => [vals[0]; 3],
                    3 => [vals[0], vals[1], vals[2]],
                    c => {
                        return Err(err(
                            line,
                            format!("`{k}` needs 3 numbers (r g b), or 1 for grey; found {c}"),
                        ))
                    }
                };
                for v in rgb {
                    if number(v)? < 0.0 {
                        return Err(err(line, format!("`{k}` value {v} is negative; colours are ≥ 0")));
                    }
                }
                out.push_str(&format!("{k} {} {} {}\n", rgb[0], rgb[1], rgb[2]));
                continue;
            }
            Some(k @ ("Ns" | "Ni" | "d" | "Tr")) => {
                if vals.len() != 1 {
                    return Err(err(line, format!("`{k}` needs one number, found {}", vals.len())));
                }
                number(vals[0])?;
            }
            Some("illum") if vals.len() != 1 || vals[0].parse::<u32>().is_err() => {
                return Err(err(line, "`illum` needs one non-negative integer".into()));
            }
            Some("newmtl") if vals.is_empty() => {
                return Err(err(line, "`newmtl` needs a material name".into()));
            }
            _ => {}
        }
        out.push_str(raw);
        out.push('\n');
    }
    Ok(out)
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
        let text = read_text(path, MAX_OBJ_BYTES, "scene")?;
        validate_obj(path, &text)?;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let mut report = LoadReport {
            files: vec![path.to_path_buf()],
            ..LoadReport::default()
        };
        let mtl_files: std::cell::RefCell<Vec<PathBuf>> = Default::default();
        let mtl_error: std::cell::RefCell<Option<SceneError>> = Default::default();
        let mtl_warnings: std::cell::RefCell<Vec<String>> = Default::default();
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        };
        let loaded = tobj::load_obj_buf(&mut text.as_bytes(), &opts, |p| {
            let full = dir.join(p);
            match read_text(&full, MAX_MTL_BYTES, "material file") {
                Ok(text) => {
                    mtl_files.borrow_mut().push(full.clone());
                    let checked = match validate_mtl(&full, &text) {
                        Ok(t) => t,
                        Err(e) => {
                            *mtl_error.borrow_mut() = Some(e);
                            return Err(tobj::LoadError::MaterialParseError);
                        }
                    };
                    let r = tobj::load_mtl_buf(&mut checked.as_bytes());
                    if let Err(e) = &r {
                        *mtl_error.borrow_mut() = Some(SceneError::Format {
                            path: full.clone(),
                            message: format!("malformed MTL file ({e})"),
                        });
                    }
                    r
                }
                Err(e) => {
                    let why = match e {
                        SceneError::Format { message, .. } => message,
                        e => e.to_string(),
                    };
                    mtl_warnings.borrow_mut().push(format!(
                        "material file {} cannot be read ({why}); its faces use the default grey diffuse material (Kd 0.5)",
                        full.display()
                    ));
                    Err(tobj::LoadError::OpenFileFailed)
                }
            }
        });
        report.warnings.extend(mtl_warnings.into_inner());
        report.files.extend(mtl_files.into_inner());
        if let Some(e) = mtl_error.into_inner() {
            return Err(e);
        }
        let (models, materials) = loaded.map_err(|e| SceneError::Format {
            path: path.to_path_buf(),
            message: format!("not a valid OBJ file ({e})"),
        })?;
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
