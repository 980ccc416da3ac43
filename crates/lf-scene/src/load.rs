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
    /// Human-readable warnings (missing MTL, clamped materials, no emitters…),
    /// each naming its file: the scene's, or a material file's and line.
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
                let need = if kw == "vt" { 2 } else { 3 };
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

/// Statements known from the MTL specification (or common extensions)
/// that this toolkit does not use, with why, for their warning.
const UNSUPPORTED: &[(&str, &str)] = &[
    ("map_Ks", "specular colour textures are not supported"),
    ("map_Ns", "exponent textures are not supported"),
    ("map_Ka", "ambient textures mean nothing under global illumination"),
    ("map_Bump", "bump mapping is not supported"),
    ("map_bump", "bump mapping is not supported"),
    ("bump", "bump mapping is not supported"),
    ("norm", "normal maps are not supported"),
    ("map_Kn", "normal maps are not supported"),
    ("disp", "displacement is not supported"),
    ("decal", "decals are not supported"),
    ("refl", "reflection maps are not used: reflections are ray traced"),
    ("sharpness", "reflection-map sharpness is not used"),
    ("map_aat", "texture antialiasing switches are not used"),
    ("Pr", "the PBR extension (roughness) is not supported; Ns is read"),
    ("Pm", "the PBR extension (metallic) is not supported"),
    ("Ps", "the PBR extension (sheen) is not supported"),
    ("Pc", "the PBR extension (clearcoat) is not supported"),
    ("Pcr", "the PBR extension (clearcoat roughness) is not supported"),
    ("aniso", "the PBR extension (anisotropy) is not supported"),
    ("anisor", "the PBR extension (anisotropy rotation) is not supported"),
    ("map_Pr", "the PBR extension (roughness texture) is not supported"),
    ("map_Pm", "the PBR extension (metallic texture) is not supported"),
    ("map_Ps", "the PBR extension (sheen texture) is not supported"),
    ("map_Pc", "the PBR extension (clearcoat texture) is not supported"),
];

/// How many warnings one statement keyword gets per file before the rest
/// are counted in one line.
const WARNINGS_PER_STATEMENT: usize = 3;

/// One material while its MTL block is read.
#[derive(Default)]
struct MtlBlock {
    name: String,
    line: usize,
    kd: Option<Vec3>,
    ks: Option<Vec3>,
    ke: Option<Vec3>,
    tf: Option<Vec3>,
    ns: Option<f32>,
    ni: Option<f32>,
    d: Option<(f32, usize)>,
    illum: Option<(u32, usize)>,
    two_sided: bool,
    map_kd: Option<crate::TextureMap>,
    map_ke: Option<crate::TextureMap>,
    map_d: Option<crate::TextureMap>,
}

/// What an MTL file gave: its materials in order, and warnings.
struct MtlFile {
    materials: Vec<Material>,
    warnings: Vec<String>,
    /// The texture files read.
    textures: Vec<PathBuf>,
}

/// Textures already read, by path, shared between statements and files.
type TextureCache = std::collections::HashMap<PathBuf, std::sync::Arc<crate::Texture>>;

/// Reads an MTL file's statements (docs/FORMAT.md gives the mapping):
/// colour statements (`Kd`, `Ks`, `Ke`, `Tf`, `Ka`) hold one or three
/// finite numbers ≥ 0 — one means grey, as the MTL specification has it —
/// `Ns`, `Ni`, `d`, `Tr` one finite number in range, `illum` an MTL
/// illumination model (0–10), texture statements their options and a file
/// (relative to the MTL's directory). Errors name the file and line;
/// statements not used here each get a warning naming them.
fn parse_mtl(path: &Path, text: &str, cache: &mut TextureCache) -> Result<MtlFile, SceneError> {
    let err = |line: usize, message: String| SceneError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut out = MtlFile {
        materials: Vec::new(),
        warnings: Vec::new(),
        textures: Vec::new(),
    };
    let mut warned: std::collections::BTreeMap<String, usize> = Default::default();
    let mut warn = |out: &mut MtlFile, line: usize, keyword: &str, message: String| {
        let seen = warned.entry(keyword.to_string()).or_default();
        *seen += 1;
        if *seen <= WARNINGS_PER_STATEMENT {
            out.warnings.push(format!("{}:{line}: {message}", path.display()));
        }
    };
    let mut block: Option<MtlBlock> = None;
    let finish = |block: Option<MtlBlock>, out: &mut MtlFile| {
        if let Some(b) = block {
            let (m, w) = material_of_block(path, b);
            out.warnings.extend(w);
            out.materials.push(m);
        }
    };
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let l = raw.split('#').next().unwrap_or("").trim();
        let Some((kw, rest)) = l
            .split_once(char::is_whitespace)
            .or(if l.is_empty() { None } else { Some((l, "")) })
        else {
            continue;
        };
        let rest = rest.trim();
        let vals: Vec<&str> = rest.split_whitespace().collect();
        let number = |v: &str| -> Result<f32, SceneError> {
            match v.parse::<f32>() {
                Ok(x) if x.is_finite() => Ok(x),
                Ok(_) => Err(err(line, format!("`{v}` is not finite (NaN or infinite)"))),
                Err(_) => Err(err(line, format!("`{v}` is not a number"))),
            }
        };
        if kw == "newmtl" {
            if rest.is_empty() {
                return Err(err(line, "`newmtl` needs a material name".into()));
            }
            finish(block.take(), &mut out);
            block = Some(MtlBlock {
                name: rest.to_string(),
                line,
                ..MtlBlock::default()
            });
            continue;
        }
        let Some(b) = block.as_mut() else {
            return Err(err(
                line,
                format!("`{kw}` before any `newmtl`: it belongs to no material"),
            ));
        };
        match kw {
            "Ka" | "Kd" | "Ks" | "Ke" | "Tf" => {
                if matches!(vals.first(), Some(&("spectral" | "xyz"))) {
                    return Err(err(
                        line,
                        format!("`{kw} {}` colours are not supported; give `{kw} r g b`", vals[0]),
                    ));
                }
                let rgb = match vals.len() {
                    1 => [vals[0]; 3],
                    3 => [vals[0], vals[1], vals[2]],
                    c => {
                        return Err(err(
                            line,
                            format!("`{kw}` needs 3 numbers (r g b), or 1 for grey; found {c}"),
                        ))
                    }
                };
                let mut c = [0.0f32; 3];
                for (k, v) in rgb.iter().enumerate() {
                    c[k] = number(v)?;
                    if c[k] < 0.0 {
                        return Err(err(line, format!("`{kw}` value {v} is negative; colours are ≥ 0")));
                    }
                }
                let c = Some(Vec3::from_array(c));
                match kw {
                    "Kd" => b.kd = c,
                    "Ks" => b.ks = c,
                    "Ke" => b.ke = c,
                    "Tf" => b.tf = c,
                    // Ambient light is what global illumination computes.
                    _ => {}
                }
            }
            "Ns" | "Ni" | "d" | "Tr" => {
                if vals.len() != 1 {
                    return Err(err(line, format!("`{kw}` needs one number, found {}", vals.len())));
                }
                let x = number(vals[0])?;
                match kw {
                    "Ns" => {
                        if x < 0.0 {
                            return Err(err(line, format!("`Ns {x}`: the exponent must be ≥ 0")));
                        }
                        let max = Material::MAX_EXPONENT;
                        if x > max {
                            warn(
                                &mut out,
                                line,
                                kw,
                                format!("`Ns {x}` is above {max:e}; read as {max:e} (a mirror in all but name)"),
                            );
                        }
                        b.ns = Some(x.min(max));
                    }
                    "Ni" => {
                        let (lo, hi) = Material::IOR_RANGE;
                        if !(lo..=hi).contains(&x) {
                            return Err(err(
                                line,
                                format!("`Ni {x}`: the index of refraction must lie in [{lo}, {hi}]"),
                            ));
                        }
                        b.ni = Some(x);
                    }
                    _ => {
                        let d = if kw == "Tr" { 1.0 - x } else { x };
                        if !(0.0..=1.0).contains(&d) {
                            return Err(err(line, format!("`{kw} {x}` must lie in [0, 1]")));
                        }
                        b.d = Some((d, line));
                    }
                }
            }
            "illum" => {
                let model = match vals.as_slice() {
                    [v] => v.parse::<u32>().ok(),
                    _ => None,
                };
                match model {
                    Some(i @ 0..=10) => b.illum = Some((i, line)),
                    _ => {
                        return Err(err(
                            line,
                            format!("`illum {rest}` is not an MTL illumination model (an integer 0 to 10)"),
                        ))
                    }
                }
            }
            "two_sided" => b.two_sided = matches!(rest, "1" | "true" | "on"),
            "map_Kd" | "map_Ke" | "map_d" => {
                let map = texture_statement(path, &dir, line, kw, rest, cache, &mut out)?;
                match kw {
                    "map_Kd" => b.map_kd = map,
                    "map_Ke" => b.map_ke = map,
                    _ => b.map_d = map,
                }
            }
            _ => {
                let why = UNSUPPORTED
                    .iter()
                    .find(|(k, _)| *k == kw)
                    .map_or("it is not an MTL statement this toolkit knows", |(_, w)| w);
                warn(&mut out, line, kw, format!("`{kw}` ignored: {why}"));
            }
        }
    }
    finish(block.take(), &mut out);
    for (kw, count) in warned {
        if count > WARNINGS_PER_STATEMENT {
            out.warnings.push(format!(
                "{}: {} more `{kw}` statements ignored as above",
                path.display(),
                count - WARNINGS_PER_STATEMENT
            ));
        }
    }
    Ok(out)
}

/// The next word of `after`, which moves past it.
fn take<'s>(after: &mut &'s str) -> Option<&'s str> {
    let (a, b) = after.split_once(char::is_whitespace).unwrap_or((after, ""));
    if a.is_empty() {
        return None;
    }
    *after = b.trim_start();
    Some(a)
}

/// Up to three numbers (u [v [w]]) from the start of `after`.
fn numbers(after: &mut &str) -> Vec<f32> {
    let mut v = Vec::new();
    while v.len() < 3 {
        let (a, b) = after.split_once(char::is_whitespace).unwrap_or((after, ""));
        match a.parse::<f32>() {
            Ok(x) if x.is_finite() => {
                v.push(x);
                *after = b.trim_start();
            }
            _ => break,
        }
    }
    v
}

/// A texture statement's options and file: the texture map, or `None`
/// (with a warning) where the file does not exist. `-clamp`, `-o` and `-s`
/// are applied; the other options of the specification are skipped with a
/// warning; an image that exists but cannot be decoded is an error.
fn texture_statement(
    path: &Path,
    dir: &Path,
    line: usize,
    kw: &str,
    rest: &str,
    cache: &mut TextureCache,
    out: &mut MtlFile,
) -> Result<Option<crate::TextureMap>, SceneError> {
    let err = |message: String| SceneError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let (mut clamp, mut offset, mut scale) = (false, glam::Vec2::ZERO, glam::Vec2::ONE);
    let mut rest = rest.trim_start();
    // Options come first, each `-name` and its arguments; the file name is
    // the remainder (it may hold spaces).
    while rest.starts_with('-') {
        let (opt, after) = rest.split_once(char::is_whitespace).unwrap_or((rest, ""));
        let mut after = after.trim_start();
        match opt {
            "-clamp" => match take(&mut after) {
                Some("on") => clamp = true,
                Some("off") => clamp = false,
                other => return Err(err(format!("`-clamp` needs on or off, found {other:?}"))),
            },
            "-o" | "-s" => {
                let v = numbers(&mut after);
                if v.is_empty() {
                    return Err(err(format!("`{opt}` needs 1 to 3 numbers (u v w)")));
                }
                let uv = glam::Vec2::new(v[0], v.get(1).copied().unwrap_or(if opt == "-s" { 1.0 } else { 0.0 }));
                if opt == "-o" {
                    offset = uv;
                } else {
                    scale = uv;
                }
                if v.len() == 3 && v[2] != if opt == "-s" { 1.0 } else { 0.0 } {
                    out.warnings.push(format!(
                        "{}:{line}: `{kw} {opt}`: the third (w) coordinate is ignored",
                        path.display()
                    ));
                }
            }
            "-blendu" | "-blendv" | "-cc" | "-imfchan" | "-bm" | "-boost" | "-texres" => {
                take(&mut after);
                out.warnings.push(format!(
                    "{}:{line}: `{kw} {opt}` is not supported; ignored",
                    path.display()
                ));
            }
            "-mm" | "-t" => {
                numbers(&mut after);
                out.warnings.push(format!(
                    "{}:{line}: `{kw} {opt}` is not supported; ignored",
                    path.display()
                ));
            }
            other => return Err(err(format!("`{kw}`: unknown texture option `{other}`"))),
        }
        rest = after;
    }
    let name = rest.trim();
    if name.is_empty() {
        return Err(err(format!("`{kw}` needs a texture file name")));
    }
    // Files written on Windows name directories with backslashes.
    let file = dir.join(if cfg!(windows) {
        name.to_string()
    } else {
        name.replace('\\', "/")
    });
    let texture = match cache.get(&file) {
        Some(t) => t.clone(),
        None => {
            if std::fs::metadata(&file).is_err() {
                out.warnings.push(format!(
                    "{}:{line}: texture {} does not exist; `{kw}` ignored (the material's {} alone is used)",
                    path.display(),
                    file.display(),
                    match kw {
                        "map_Kd" => "Kd",
                        "map_Ke" => "Ke",
                        _ => "d",
                    }
                ));
                return Ok(None);
            }
            let t = crate::Texture::load(&file)
                .map_err(|m| err(format!("texture {} cannot be read: {m}", file.display())))?;
            let t = std::sync::Arc::new(t);
            cache.insert(file.clone(), t.clone());
            out.textures.push(file);
            t
        }
    };
    Ok(Some(crate::TextureMap {
        texture,
        clamp,
        offset,
        scale,
    }))
}

/// The material an MTL block describes, by its illumination model
/// (docs/FORMAT.md), with warnings for what it cannot honour.
fn material_of_block(path: &Path, b: MtlBlock) -> (Material, Vec<String>) {
    use crate::Surface;
    let mut warnings = Vec::new();
    let at = |line: usize| format!("{}:{line}", path.display());
    let ks = b.ks.unwrap_or(Vec3::ZERO);
    let surface = match b.illum {
        Some((0 | 1, _)) => Surface::Diffuse,
        Some((2, line)) => {
            if b.ns.is_none() && ks != Vec3::ZERO {
                warnings.push(format!(
                    "{}: material `{}`: illum 2 without Ns; the Phong exponent is 1",
                    at(line),
                    b.name
                ));
            }
            Surface::Glossy {
                exponent: b.ns.unwrap_or(1.0),
            }
        }
        Some((3 | 8, _)) => Surface::Mirror,
        Some((5, _)) => Surface::FresnelMirror,
        Some((4 | 6 | 7 | 9, _)) => Surface::Glass {
            ior: b.ni.unwrap_or(1.5),
        },
        Some((i, line)) => {
            warnings.push(format!(
                "{}: material `{}`: illum {i} (shadows on invisible surfaces) is not supported; read as diffuse",
                at(line),
                b.name
            ));
            Surface::Diffuse
        }
        // No illumination model: a specular colour with an exponent asks
        // for a highlight, one without for a mirror.
        None if ks == Vec3::ZERO => Surface::Diffuse,
        None => match b.ns {
            Some(exponent) => Surface::Glossy { exponent },
            None => {
                warnings.push(format!(
                    "{}: material `{}` has Ks but neither illum nor Ns: read as a mirror (illum 3); write `illum 3` or `illum 2` with `Ns` to say which",
                    at(b.line),
                    b.name
                ));
                Surface::Mirror
            }
        },
    };
    if let (Surface::Glass { .. }, None) = (surface, b.ni) {
        warnings.push(format!(
            "{}: material `{}` is glass without Ni; its index of refraction is 1.5",
            at(b.line),
            b.name
        ));
    }
    let mut opacity = 1.0;
    if let Some((d, line)) = b.d {
        if matches!(surface, Surface::Glass { .. }) {
            if d < 1.0 {
                warnings.push(format!(
                    "{}: material `{}`: `d` is ignored on glass, which transmits by Tf",
                    at(line),
                    b.name
                ));
            }
        } else {
            opacity = d;
        }
    }
    let map_d = if matches!(surface, Surface::Glass { .. }) {
        if b.map_d.is_some() {
            warnings.push(format!(
                "{}: material `{}`: `map_d` is ignored on glass",
                at(b.line),
                b.name
            ));
        }
        None
    } else {
        b.map_d
    };
    (
        Material {
            name: b.name,
            surface,
            kd: b.kd.unwrap_or(Vec3::ZERO),
            ks,
            ke: b.ke.unwrap_or(Vec3::ZERO),
            tf: b.tf.unwrap_or(Vec3::ONE),
            opacity,
            two_sided: b.two_sided,
            map_kd: b.map_kd,
            map_ke: b.map_ke,
            map_d,
        },
        warnings,
    )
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
        // Materials in the order tobj numbers them (file after file).
        let mtl_materials: std::cell::RefCell<Vec<Material>> = Default::default();
        let textures: std::cell::RefCell<TextureCache> = Default::default();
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
                    let file = match parse_mtl(&full, &text, &mut textures.borrow_mut()) {
                        Ok(f) => f,
                        Err(e) => {
                            *mtl_error.borrow_mut() = Some(e);
                            return Err(tobj::LoadError::MaterialParseError);
                        }
                    };
                    mtl_warnings.borrow_mut().extend(file.warnings);
                    mtl_files.borrow_mut().extend(file.textures);
                    // tobj needs the names (to number `usemtl`); the
                    // materials themselves are ours.
                    let names = file
                        .materials
                        .iter()
                        .enumerate()
                        .map(|(k, m)| (m.name.clone(), k))
                        .collect();
                    let placeholders = file
                        .materials
                        .iter()
                        .map(|m| tobj::Material {
                            name: m.name.clone(),
                            ..Default::default()
                        })
                        .collect();
                    mtl_materials.borrow_mut().extend(file.materials);
                    Ok((placeholders, names))
                }
                Err(e) => {
                    let why = match e {
                        SceneError::Format { message, .. } => message,
                        e => e.to_string(),
                    };
                    mtl_warnings.borrow_mut().push(format!(
                        "{}: material file {} cannot be read ({why}); its faces use the default grey diffuse material (Kd 0.5)",
                        path.display(),
                        full.display()
                    ));
                    Err(tobj::LoadError::OpenFileFailed)
                }
            }
        });
        report.warnings.extend(mtl_warnings.into_inner());
        // The material files' warnings name their file and line; the rest,
        // about the scene as a whole, get the scene's name below.
        let located = report.warnings.len();
        report.files.extend(mtl_files.into_inner());
        if let Some(e) = mtl_error.into_inner() {
            return Err(e);
        }
        let (models, materials) = loaded.map_err(|e| SceneError::Format {
            path: path.to_path_buf(),
            message: format!("not a valid OBJ file ({e})"),
        })?;
        let loaded_count = materials.map_or(0, |m| m.len());
        let mut mats: Vec<Material> = mtl_materials.into_inner();
        debug_assert_eq!(mats.len(), loaded_count);
        let default_id = mats.len() as u32;
        let mut used_default = false;
        let mut geometry = crate::scene::Geometry {
            triangles: Vec::new(),
            corners: Vec::new(),
            objects: Vec::new(),
            object_names: Vec::new(),
            normals: Vec::new(),
            uvs: Vec::new(),
        };
        let any_normals = models.iter().any(|m| !m.mesh.normals.is_empty());
        let any_uvs = models.iter().any(|m| !m.mesh.texcoords.is_empty());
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
            let normal = |i: u32, ng: Vec3| {
                let i = i as usize * 3;
                match mesh.normals.get(i..i + 3) {
                    Some(n) => {
                        let n = Vec3::new(n[0], n[1], n[2]).normalize_or_zero();
                        if n == Vec3::ZERO {
                            ng
                        } else {
                            n
                        }
                    }
                    None => ng,
                }
            };
            let uv = |i: u32| {
                let i = i as usize * 2;
                match mesh.texcoords.get(i..i + 2) {
                    Some(t) => glam::Vec2::new(t[0], t[1]),
                    None => glam::Vec2::ZERO,
                }
            };
            for f in mesh.indices.chunks_exact(3) {
                let c = [pos(f[0]), pos(f[1]), pos(f[2])];
                match Triangle::new(c[0], c[1], c[2], mat) {
                    Some(t) => {
                        if any_normals {
                            geometry.normals.push([f[0], f[1], f[2]].map(|i| normal(i, t.normal)));
                        }
                        if any_uvs {
                            geometry.uvs.push([f[0], f[1], f[2]].map(uv));
                        }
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
        let textured: Vec<&str> = mats
            .iter()
            .filter(|m| m.map_kd.is_some() || m.map_ke.is_some() || m.map_d.is_some())
            .map(|m| m.name.as_str())
            .collect();
        if !textured.is_empty() && !any_uvs {
            report.warnings.push(format!(
                "materials {} have textures but the scene has no texture coordinates (vt): every point reads the texture at (0, 0)",
                textured.join(", ")
            ));
        }
        if report.degenerate_skipped > 0 {
            report.warnings.push(format!(
                "{} degenerate (zero-area) triangles skipped",
                report.degenerate_skipped
            ));
        }
        let mut scene = Scene::build(geometry, mats, report).map_err(|e| match e {
            SceneError::Invalid(m) => SceneError::Invalid(format!("{}: {m}", path.display())),
            e => e,
        })?;
        for w in scene.report.warnings.iter_mut().skip(located) {
            *w = format!("{}: {w}", path.display());
        }
        Ok(scene)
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
            "newmtl light\nKd 0.1 0.2 0.3\nKe 4 4 4\ntwo_sided 1\nnewmtl mirror\nKs 0.9 0.9 0.9\nillum 3\n",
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

    fn material(dir: &Path, mtl: &str) -> (Material, Vec<String>) {
        write(dir, "m.mtl", mtl);
        let p = write(
            dir,
            "s.obj",
            &format!("mtllib m.mtl\n{QUAD}vt 0 0\nvt 1 0\nvt 1 1\nusemtl a\nf 1/1 2/2 3/3\n"),
        );
        let s = Scene::load(&p).unwrap();
        let warnings = s
            .report
            .warnings
            .iter()
            .filter(|w| !w.contains("no emitters"))
            .cloned()
            .collect();
        (s.materials()[s.triangles()[0].material as usize].clone(), warnings)
    }

    #[test]
    fn illumination_models_map_as_the_specification_says() {
        use crate::Surface;
        let d = tempfile::tempdir().unwrap();
        // What Blender writes for a plain white material: diffuse with a
        // highlight, not a half-mirror.
        let (m, w) = material(
            d.path(),
            "newmtl a\nNs 250\nKa 1 1 1\nKd 0.8 0.8 0.8\nKs 0.5 0.5 0.5\nKe 0 0 0\nNi 1.45\nd 1\nillum 2\n",
        );
        assert_eq!(m.surface, Surface::Glossy { exponent: 250.0 });
        assert!(!m.has_delta() && m.view_dependent(), "{m:?}");
        // Kd + Ks = 1.3 would create energy: scaled to sum to 1, said once.
        assert!((m.kd.x + m.ks.x - 1.0).abs() < 1e-6 && m.ks.x > 0.3, "{m:?}");
        assert!(w.len() == 1 && w[0].contains("Kd + Ks exceeds 1"), "{w:?}");
        for (illum, want) in [
            ("0", Surface::Diffuse),
            ("1", Surface::Diffuse),
            ("3", Surface::Mirror),
            ("5", Surface::FresnelMirror),
            ("4", Surface::Glass { ior: 1.45 }),
            ("6", Surface::Glass { ior: 1.45 }),
            ("7", Surface::Glass { ior: 1.45 }),
        ] {
            let (m, _) = material(
                d.path(),
                &format!("newmtl a\nKd 0.2 0.2 0.2\nKs 0.5 0.5 0.5\nNi 1.45\nillum {illum}\n"),
            );
            assert_eq!(m.surface, want, "illum {illum}");
        }
        // No illum: Ks with Ns is glossy; Ks alone a mirror, with a warning.
        let (m, w) = material(d.path(), "newmtl a\nKs 0.5 0.5 0.5\nNs 40\n");
        assert_eq!((m.surface, w.len()), (Surface::Glossy { exponent: 40.0 }, 0));
        let (m, w) = material(d.path(), "newmtl a\nKs 0.5 0.5 0.5\n");
        assert_eq!(m.surface, Surface::Mirror);
        assert!(
            w.iter().any(|w| w.contains("m.mtl:1") && w.contains("illum 3")),
            "{w:?}"
        );
    }

    #[test]
    fn bad_material_statements_name_file_and_line() {
        let d = tempfile::tempdir().unwrap();
        for (mtl, line, what) in [
            ("newmtl a\nNs -1\n", 2, "must be ≥ 0"),
            ("newmtl a\n\nNi 20\n", 3, "index of refraction"),
            ("newmtl a\nillum 12\n", 2, "illumination model"),
            ("newmtl a\nd 1.5\n", 2, "[0, 1]"),
            ("Kd 1 1 1\n", 1, "before any `newmtl`"),
            ("newmtl a\nmap_Kd -clamp maybe t.png\n", 2, "-clamp"),
            ("newmtl a\nmap_Kd -zz 1 t.png\n", 2, "unknown texture option"),
        ] {
            write(d.path(), "m.mtl", mtl);
            let p = write(d.path(), "s.obj", &format!("mtllib m.mtl\n{QUAD}usemtl a\nf 1 2 3\n"));
            let e = Scene::load(&p).unwrap_err().to_string();
            assert!(e.contains(&format!("m.mtl:{line}:")) && e.contains(what), "{mtl}: {e}");
        }
        // Unsupported statements and missing textures are warnings, each
        // with its line.
        let (m, w) = material(
            d.path(),
            "newmtl a\nKd 0.5 0.5 0.5\nmap_Bump n.png\nPr 0.4\nfoo 1\nmap_Kd missing.png\n",
        );
        assert!(m.map_kd.is_none() && m.kd == Vec3::splat(0.5));
        for (line, what) in [(3, "map_Bump"), (4, "Pr"), (5, "foo"), (6, "missing.png")] {
            assert!(
                w.iter()
                    .any(|x| x.contains(&format!("m.mtl:{line}:")) && x.contains(what)),
                "{what}: {w:?}"
            );
        }
        // An image that exists but is not one is an error.
        write(d.path(), "broken.png", "not a png");
        write(d.path(), "m.mtl", "newmtl a\nmap_Kd broken.png\n");
        let p = write(d.path(), "s.obj", &format!("mtllib m.mtl\n{QUAD}usemtl a\nf 1 2 3\n"));
        let e = Scene::load(&p).unwrap_err().to_string();
        assert!(e.contains("m.mtl:2:") && e.contains("broken.png"), "{e}");
    }

    #[test]
    fn textures_and_vertex_normals_are_read() {
        let d = tempfile::tempdir().unwrap();
        // A 2×1 PNG: left texel sRGB 255 (linear 1), right sRGB 0.
        let img = image::RgbaImage::from_raw(2, 1, vec![255, 255, 255, 255, 0, 0, 0, 255]).unwrap();
        img.save(d.path().join("t.png")).unwrap();
        let (m, w) = material(d.path(), "newmtl a\nKd 0.5 0.5 0.5\nmap_Kd -clamp on t.png\n");
        assert!(w.is_empty(), "{w:?}");
        let map = m.map_kd.as_ref().unwrap();
        assert!(map.clamp);
        assert_eq!(m.kd_at(glam::Vec2::new(0.1, 0.5)), Vec3::splat(0.5));
        assert_eq!(m.kd_at(glam::Vec2::new(0.9, 0.5)), Vec3::ZERO);
        // Vertex normals: interpolated, normalised, on the front side.
        let p = write(
            d.path(),
            "n.obj",
            &format!("{QUAD}vn 0 0 1\nvn 1 0 1\nvn 0 1 1\nf 1//1 2//2 3//3\n"),
        );
        let s = Scene::load(&p).unwrap();
        let hit = s
            .intersect(&lf_core::Ray::new(Vec3::new(0.5, -0.5, 2.0), -Vec3::Z), f32::INFINITY)
            .unwrap();
        let n = s.surface(&hit).normal;
        assert!((n.length() - 1.0).abs() < 1e-5 && n.x > 0.1 && n.z > 0.5, "{n}");
    }
}
