//! OBJ + MTL loading through `tobj`, behind pre-scans that turn what tobj accepts
//! silently or mishandles into errors (or warnings) with 1-based line numbers:
//!
//! - `v` lines: tobj parses `nan`/`inf` (and overflowing literals such as `1e39`) as
//!   ordinary floats; we reject any non-finite or unparsable value.
//! - face (`f`/`l`) indices: tobj computes `index * 2 + 1` for texcoords and
//!   `index * 3 + 2` for normals without overflow checks, so a 0, huge or too negative
//!   index panics in builds with overflow checks; we reject them first.
//! - MTL `Ka`/`Kd`/`Ks`/`Ke` lines with fewer than 3 values make tobj panic (`unwrap` on
//!   a short array); we expand the one-value form (`Kd r` means `Kd r r r` in the MTL
//!   spec) and treat 0 or 2 values as a failed MTL (warning, default albedo).
//!
//! A `catch_unwind` around the tobj call is the last resort for panics the pre-scans
//! do not foresee: it becomes [`Error::Obj`] with "tobj panicked" in the message.

use super::{Triangle, DEFAULT_ALBEDO};
use crate::error::{Error, Result};
use glam::Vec3;
use std::cell::RefCell;
use std::panic::AssertUnwindSafe;
use std::path::Path;

/// Triangles of an OBJ in file order, with the material each came from.
pub(super) struct ObjMesh {
    /// Triangles in file order (polygons fan-triangulated by tobj), not yet validated.
    pub triangles: Vec<Triangle>,
    /// Per triangle: index into `material_names`, `None` without a (loaded) material.
    pub material: Vec<Option<usize>>,
    /// Names of the loaded materials.
    pub material_names: Vec<String>,
    /// Warnings (already printed to stderr).
    pub warnings: Vec<String>,
}

/// Records a warning and prints it to stderr.
fn warn(warnings: &RefCell<Vec<String>>, msg: String) {
    eprintln!("warning: {msg}");
    warnings.borrow_mut().push(msg);
}

/// Reads, pre-scans and loads the OBJ at `path` (and its MTL libraries).
pub(super) fn load(path: &Path) -> Result<ObjMesh> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io { path: path.to_owned(), source })?;
    let usemtl = prescan_obj(path, &bytes)?;

    let warnings = RefCell::new(Vec::new());
    let dir = path.parent().unwrap_or(Path::new(""));
    let loader = |mtl: &Path| load_mtl(&dir.join(mtl), &warnings);
    let options = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let obj_err = |msg: String| Error::Obj { path: path.to_owned(), msg };
    let loaded = std::panic::catch_unwind(AssertUnwindSafe(|| tobj::load_obj_buf(&mut &bytes[..], &options, loader)));
    let (models, materials) = match loaded {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => return Err(obj_err(e.to_string())),
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            return Err(obj_err(format!("tobj panicked: {what}")));
        }
    };
    let mtl_failed = !warnings.borrow().is_empty();
    let materials = match materials {
        Ok(m) => m,
        Err(e) => {
            if !mtl_failed {
                warn(
                    &warnings,
                    format!(
                        "{}: material libraries failed to load ({e}); using the default albedo 0.5",
                        path.display()
                    ),
                );
            }
            Vec::new()
        }
    };
    if !mtl_failed {
        // Only when every library loaded: otherwise each usemtl would repeat the warning.
        let mut seen: Vec<&str> = Vec::new();
        for (line, name) in &usemtl {
            if !materials.iter().any(|m| &m.name == name) && !seen.contains(&name.as_str()) {
                seen.push(name);
                warn(
                    &warnings,
                    format!(
                        "{}:{line}: usemtl '{name}' names no loaded material; its triangles use the default albedo 0.5",
                        path.display()
                    ),
                );
            }
        }
    }

    let mut triangles = Vec::new();
    let mut material = Vec::new();
    for model in &models {
        let mesh = &model.mesh;
        let mat = mesh.material_id.filter(|&id| id < materials.len());
        let albedo = mat.and_then(|id| materials[id].diffuse).map(Vec3::from).unwrap_or(DEFAULT_ALBEDO);
        for tri in mesh.indices.chunks_exact(3) {
            let mut v = [Vec3::ZERO; 3];
            for (k, &i) in tri.iter().enumerate() {
                let i = i as usize * 3;
                let p = mesh
                    .positions
                    .get(i..i + 3)
                    .ok_or_else(|| obj_err(format!("tobj returned vertex index {} outside its positions", i / 3)))?;
                v[k] = Vec3::new(p[0], p[1], p[2]);
            }
            triangles.push(Triangle { v, albedo });
            material.push(mat);
        }
    }
    Ok(ObjMesh {
        triangles,
        material,
        material_names: materials.into_iter().map(|m| m.name).collect(),
        warnings: warnings.into_inner(),
    })
}

/// Checks UTF-8, every `v` line and every face index; returns the `usemtl` names with
/// their lines (named as tobj reads them).
fn prescan_obj(path: &Path, bytes: &[u8]) -> Result<Vec<(usize, String)>> {
    let err = |line: usize, msg: String| Error::Parse { path: path.to_owned(), line, msg };
    let mut lines = Vec::new();
    for (i, raw) in bytes.split(|&b| b == b'\n').enumerate() {
        let line = std::str::from_utf8(raw)
            .map_err(|e| err(i + 1, format!("not valid UTF-8 (bad byte at column {})", e.valid_up_to() + 1)))?;
        lines.push(line);
    }
    // Totals, so that positive (absolute) indices can be checked in the same pass.
    let mut total = [0usize; 3];
    for line in &lines {
        match line.split_whitespace().next() {
            Some("v") => total[0] += 1,
            Some("vt") => total[1] += 1,
            Some("vn") => total[2] += 1,
            _ => {}
        }
    }
    let mut so_far = [0usize; 3];
    let mut usemtl = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let n = i + 1;
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                check_vertex(words.collect()).map_err(|m| err(n, m))?;
                so_far[0] += 1;
            }
            Some("vt") => so_far[1] += 1,
            Some("vn") => so_far[2] += 1,
            Some("f") | Some("l") => {
                for corner in words {
                    check_corner(corner, so_far, total).map_err(|m| err(n, m))?;
                }
            }
            Some("usemtl") => {
                // tobj's own reading of the name.
                let name = line.split_once(' ').unwrap_or_default().1.trim();
                if !name.is_empty() {
                    usemtl.push((n, name.to_owned()));
                }
            }
            _ => {}
        }
    }
    Ok(usemtl)
}

/// Checks the values of one `v` line: `x y z`, `x y z w` or `x y z r g b`, all finite.
fn check_vertex(vals: Vec<&str>) -> std::result::Result<(), String> {
    let names: &[&str] = match vals.len() {
        3 => &["x", "y", "z"],
        4 => &["x", "y", "z", "w"],
        6 => &["x", "y", "z", "r", "g", "b"],
        n => return Err(format!("vertex line needs 3 coordinates (optionally w, or r g b), found {n} values")),
    };
    let mut parsed = [0f32; 6];
    for ((name, text), out) in names.iter().zip(&vals).zip(&mut parsed) {
        match text.parse::<f32>() {
            Ok(x) if x.is_finite() => *out = x,
            Ok(_) => return Err(format!("vertex {name} '{text}' is not finite")),
            Err(_) => return Err(format!("vertex {name} '{text}' is not a number")),
        }
    }
    if vals.len() == 4 {
        let w = parsed[3];
        if w == 0.0 {
            return Err("vertex w is 0".to_owned());
        }
        if parsed[..3].iter().any(|c| !(c / w).is_finite()) {
            return Err(format!("vertex divided by w = {w} is not finite"));
        }
    }
    Ok(())
}

/// Checks one face corner `v`, `v/vt`, `v//vn` or `v/vt/vn`: every index an integer,
/// not 0, and in range (positive: 1..=total in the file; negative: relative to the
/// elements defined so far). Texcoord or normal indices are only range-checked when the
/// file has texcoords or normals (tobj ignores them otherwise).
fn check_corner(corner: &str, so_far: [usize; 3], total: [usize; 3]) -> std::result::Result<(), String> {
    const KIND: [&str; 3] = ["vertex", "texcoord", "normal"];
    let parts: Vec<&str> = corner.split('/').collect();
    if parts.len() > 3 {
        return Err(format!("face corner '{corner}' has more than 3 '/'-separated indices"));
    }
    if parts[0].is_empty() {
        return Err(format!("face corner '{corner}' has no vertex index"));
    }
    for (k, part) in parts.iter().enumerate() {
        if part.is_empty() {
            continue;
        }
        let x: isize = part
            .parse()
            .map_err(|_| format!("face corner '{corner}': {} index '{part}' is not an integer", KIND[k]))?;
        if k > 0 && total[k] == 0 {
            continue;
        }
        let ok = match x {
            0 => false,
            x if x > 0 => x.unsigned_abs() <= total[k],
            x => x.unsigned_abs() <= so_far[k],
        };
        if !ok {
            return Err(format!(
                "face {} index {x} is out of range ({} defined so far, {} in the file; \
                 indices are 1-based, negative ones relative)",
                KIND[k], so_far[k], total[k]
            ));
        }
    }
    Ok(())
}

/// tobj's material loader: reads and sanitises the MTL at `path`; any failure is a
/// warning (the OBJ still loads, with the default albedo).
fn load_mtl(path: &Path, warnings: &RefCell<Vec<String>>) -> tobj::MTLLoadResult {
    let fail = |reason: String, e: tobj::LoadError| {
        warn(
            warnings,
            format!(
                "material library {}: {reason}; its materials are ignored and triangles use \
                 the default albedo 0.5",
                path.display()
            ),
        );
        Err(e)
    };
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) => return fail(format!("cannot be read ({e})"), tobj::LoadError::OpenFileFailed),
    };
    let mut text = String::with_capacity(bytes.len() + 64);
    for (i, raw) in bytes.split(|&b| b == b'\n').enumerate() {
        let Ok(line) = std::str::from_utf8(raw) else {
            return fail(format!("line {} is not valid UTF-8", i + 1), tobj::LoadError::ReadError);
        };
        let mut words = line.split_whitespace();
        match words.next() {
            Some(key @ ("Ka" | "Kd" | "Ks" | "Ke")) => {
                let vals: Vec<&str> = words.collect();
                match vals.len() {
                    // MTL spec: `Kd r` means g = b = r (tobj would panic on it).
                    1 => text.push_str(&format!("{key} {0} {0} {0}", vals[0])),
                    n if n >= 3 => text.push_str(line),
                    n => {
                        return fail(
                            format!("line {}: '{key}' needs 3 values (or 1), found {n}", i + 1),
                            tobj::LoadError::MaterialParseError,
                        )
                    }
                }
            }
            _ => text.push_str(line),
        }
        text.push('\n');
    }
    match tobj::load_mtl_buf(&mut text.as_bytes()) {
        Ok(r) => Ok(r),
        Err(e) => fail(format!("tobj rejected it ({e})"), e),
    }
}
