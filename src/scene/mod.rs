//! Scene input: triangles with Lambertian albedo, lights, an optional camera.
//!
//! Loaded programmatically ([`Scene::new`]), from OBJ + MTL ([`Scene::from_obj`]) or
//! from the scene JSON of `../shared/scenes/FORMAT.md` ([`Scene::from_json`]).
//! Every constructor validates: non-finite data is an error naming where it is,
//! zero-area triangles are skipped and counted in [`LoadReport`].

mod obj;
pub mod shapes;

use crate::error::{Error, Result};
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Albedo used for triangles without a material (FORMAT.md).
pub const DEFAULT_ALBEDO: Vec3 = Vec3::splat(0.5);

/// Shape threshold below which a triangle counts as degenerate and is skipped.
///
/// A triangle is skipped when `|e1 × e2| <= DEGENERATE_AREA_REL · e_max²` (computed in
/// f64; `e_max` its longest edge), i.e. when it is collinear to far below f32 precision
/// (smallest angle under ~1e-10 rad), and always when the cross product is exactly zero.
/// The test is per triangle and unit-free: small but well-shaped triangles are kept
/// however large the scene (a threshold relative to the scene's size dropped 68617 of
/// the conference room's 331179 real triangles).
pub const DEGENERATE_AREA_REL: f64 = 1e-10;

/// Largest accepted camera image width or height, pixels.
pub const MAX_IMAGE_SIZE: u32 = 16384;
/// One triangle with its Lambertian albedo (linear RGB, 0..1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    /// Vertex positions (scene units).
    pub v: [Vec3; 3],
    /// Diffuse reflectance per colour channel.
    pub albedo: Vec3,
}

/// A light source. Radiometric quantities are linear RGB.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Light {
    /// Point emitting radiant intensity `intensity` (W/sr) uniformly inside the cone of
    /// half-angle `cutoff_deg` (0 < θ < 90°) around `direction`; nothing outside.
    Spot {
        /// Position (scene units).
        position: Vec3,
        /// Cone axis (need not be normalised).
        direction: Vec3,
        /// Half-angle of the cone in degrees.
        cutoff_deg: f32,
        /// Radiant intensity inside the cone, W/sr.
        intensity: Vec3,
    },
    /// Isotropic point light of radiant intensity `intensity` (W/sr).
    Point {
        /// Position (scene units).
        position: Vec3,
        /// Radiant intensity, W/sr.
        intensity: Vec3,
    },
    /// Parallel light travelling along `direction` with irradiance `irradiance`
    /// (W/m²) on a plane perpendicular to it.
    Directional {
        /// Travel direction (need not be normalised).
        direction: Vec3,
        /// Irradiance perpendicular to the direction, W/m².
        irradiance: Vec3,
    },
}

/// Pinhole camera (FORMAT.md): row 0 at the top, column 0 at the left.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Eye position.
    pub position: Vec3,
    /// Point looked at.
    pub look_at: Vec3,
    /// Up vector (need not be orthogonal to the view direction).
    pub up: Vec3,
    /// Full vertical field of view, degrees.
    pub fov_y_deg: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

/// What loading skipped or warned about. Nothing is dropped without being counted here.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadReport {
    /// Zero-area (degenerate) triangles skipped.
    pub degenerate_skipped: usize,
    /// Human-readable warnings (e.g. a missing MTL file), also printed to stderr.
    pub warnings: Vec<String>,
}

/// A validated scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Triangles, all with finite vertices and non-zero area.
    pub triangles: Vec<Triangle>,
    /// Lights, all validated.
    pub lights: Vec<Light>,
    /// Camera, when the scene file gives one.
    pub camera: Option<Camera>,
    /// What loading skipped or warned about.
    pub report: LoadReport,
}

impl Light {
    /// Checks this light; `index` is only used in the error.
    ///
    /// Rejects (as [`Error::InvalidLight`]) non-finite values, a position beyond
    /// ±[`crate::grid::MAX_COORD`], a negative intensity or
    /// irradiance component, a zero (or non-normalisable) direction, and a spot cutoff
    /// outside the open interval (0°, 90°): a spot's reflective shadow map is a single
    /// perspective map of half-angle `cutoff_deg`, which cannot cover 90° or more.
    /// A zero intensity is allowed (it yields a zero grid).
    pub fn validate(&self, index: usize) -> Result<()> {
        let err = |msg: String| Err(Error::InvalidLight { index, msg });
        let (kind, position, direction, power) = match *self {
            Light::Spot { position, direction, intensity, .. } => {
                ("spot", Some(position), Some(direction), ("intensity", intensity))
            }
            Light::Point { position, intensity } => ("point", Some(position), None, ("intensity", intensity)),
            Light::Directional { direction, irradiance } => {
                ("directional", None, Some(direction), ("irradiance", irradiance))
            }
        };
        if let Some(p) = position {
            if !p.is_finite() {
                return err(format!("{kind} light position {} is not finite", fmt_v3(p)));
            }
            if p.abs().max_element() > crate::grid::MAX_COORD {
                return err(format!(
                    "{kind} light position {} has a coordinate beyond ±{:e}, the pipeline's f32 range",
                    fmt_v3(p),
                    crate::grid::MAX_COORD
                ));
            }
        }
        if let Some(d) = direction {
            if !d.is_finite() {
                return err(format!("{kind} light direction {} is not finite", fmt_v3(d)));
            }
            if d.normalize_or_zero() == Vec3::ZERO {
                return err(format!("{kind} light direction {} is zero (cannot be normalised)", fmt_v3(d)));
            }
        }
        let (what, v) = power;
        if !v.is_finite() {
            return err(format!("{kind} light {what} {} is not finite", fmt_v3(v)));
        }
        if v.min_element() < 0.0 {
            return err(format!("{kind} light {what} {} has a negative component (must be >= 0)", fmt_v3(v)));
        }
        if let Light::Spot { cutoff_deg, .. } = *self {
            if !(cutoff_deg > 0.0 && cutoff_deg < 90.0) {
                return err(format!(
                    "spot light cutoff_deg {cutoff_deg} must be in (0, 90) degrees exclusive: \
                     a spot's reflective shadow map is a single perspective map of \
                     half-angle cutoff_deg"
                ));
            }
        }
        Ok(())
    }
}

impl Camera {
    /// Checks the camera; the message says what is wrong.
    fn check(&self) -> std::result::Result<(), String> {
        for (name, v) in [("position", self.position), ("look_at", self.look_at), ("up", self.up)] {
            if !v.is_finite() {
                return Err(format!("camera {name} {} is not finite", fmt_v3(v)));
            }
        }
        if !(self.fov_y_deg > 0.0 && self.fov_y_deg < 180.0) {
            return Err(format!("camera fov_y_deg {} must be in (0, 180) degrees exclusive", self.fov_y_deg));
        }
        for (name, n) in [("width", self.width), ("height", self.height)] {
            if n == 0 || n > MAX_IMAGE_SIZE {
                return Err(format!("camera {name} {n} must be in 1..={MAX_IMAGE_SIZE} pixels"));
            }
        }
        let dir = (self.look_at - self.position).normalize_or_zero();
        if dir == Vec3::ZERO {
            return Err(format!("camera position and look_at are the same point {}", fmt_v3(self.position)));
        }
        if self.up.cross(dir).normalize_or_zero() == Vec3::ZERO {
            return Err(format!("camera up {} is zero or parallel to the view direction", fmt_v3(self.up)));
        }
        Ok(())
    }
}

/// The scene JSON file (FORMAT.md).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    /// OBJ path, relative to the JSON file's directory.
    mesh: PathBuf,
    lights: Vec<Light>,
    #[serde(default)]
    camera: Option<Camera>,
}

impl Scene {
    /// Builds a scene from triangles and lights, validating both: a non-finite vertex, a
    /// vertex coordinate beyond ±[`crate::grid::MAX_COORD`]
    /// or albedo, or an albedo component outside [0, 1], is [`Error::InvalidTriangle`]
    /// (with its index), a bad light is [`Error::InvalidLight`] (see [`Light::validate`]),
    /// zero-area triangles (see [`DEGENERATE_AREA_REL`]) are skipped and counted in
    /// [`LoadReport::degenerate_skipped`], and a scene with no triangle left is
    /// [`Error::EmptyScene`]. `camera` is `None`.
    pub fn new(triangles: Vec<Triangle>, lights: Vec<Light>) -> Result<Scene> {
        build(triangles, lights, "the given triangles", &|_| String::new())
    }

    /// Loads an OBJ (+ its MTL, `Kd` as albedo, [`DEFAULT_ALBEDO`] without material or
    /// without `Kd`) and validates it like [`Scene::new`]; triangle indices in errors are
    /// in file order (after triangulating polygons as a fan).
    ///
    /// Errors: unreadable OBJ → [`Error::Io`]; a malformed `v` line (unparsable or
    /// non-finite coordinate), a face index that is 0 or out of range, or a line that is
    /// not UTF-8 → [`Error::Parse`] with the 1-based line; anything else tobj rejects →
    /// [`Error::Obj`]. Loading is `tobj::load_obj_buf` on the pre-scanned bytes with the
    /// options of `tobj::load_obj` (`triangulate`, `single_index`) and our own MTL reader
    /// (for precise warnings and to avoid a tobj panic on short `Kd` lines).
    /// A missing or unloadable MTL is not an error: it is a warning in
    /// [`LoadReport::warnings`] (also printed to stderr) and the default albedo is used.
    pub fn from_obj(path: &Path, lights: Vec<Light>) -> Result<Scene> {
        let obj::ObjMesh { triangles, material, material_names, warnings } = obj::load(path)?;
        let origin = |i: usize| match material.get(i).copied().flatten() {
            Some(m) => format!(" (material '{}' of {})", material_names[m], path.display()),
            None => format!(" (of {})", path.display()),
        };
        let what = path.display().to_string();
        let mut scene = build(triangles, lights, &what, &origin)?;
        scene.report.warnings = warnings;
        Ok(scene)
    }

    /// Loads a scene JSON (FORMAT.md): mesh path relative to the JSON file, lights,
    /// optional camera.
    ///
    /// Errors: unreadable JSON → [`Error::Io`]; malformed JSON, unknown fields or light
    /// types, or an invalid camera (non-finite, `fov_y_deg` outside (0, 180), width or
    /// height outside 1..=[`MAX_IMAGE_SIZE`], `position == look_at`, `up` parallel to the
    /// view) → [`Error::SceneJson`]; bad lights → [`Error::InvalidLight`]; then
    /// everything [`Scene::from_obj`] reports for the mesh.
    pub fn from_json(path: &Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.to_owned(), source })?;
        let json_err = |msg: String| Error::SceneJson { path: path.to_owned(), msg };
        let file: SceneFile = serde_json::from_str(&text).map_err(|e| json_err(e.to_string()))?;
        if let Some(camera) = &file.camera {
            camera.check().map_err(json_err)?;
        }
        for (i, light) in file.lights.iter().enumerate() {
            light.validate(i)?;
        }
        let dir = path.parent().unwrap_or(Path::new(""));
        let mut scene = Scene::from_obj(&dir.join(&file.mesh), file.lights)?;
        scene.camera = file.camera;
        Ok(scene)
    }

    /// Axis-aligned bounds `(min, max)` of all triangles; NaN in both when a vertex is NaN
    /// (possible only in a scene built by hand, bypassing validation).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        let mut nan = false;
        for t in &self.triangles {
            for v in t.v {
                lo = lo.min(v);
                hi = hi.max(v);
                nan |= v.is_nan();
            }
        }
        if nan {
            return (Vec3::NAN, Vec3::NAN);
        }
        (lo, hi)
    }
}

/// Validates triangles and lights and builds the scene (shared by all constructors).
/// `what` names the input in an [`Error::EmptyScene`]; `origin(i)` is appended to a
/// triangle error (e.g. the material it came from).
fn build(triangles: Vec<Triangle>, lights: Vec<Light>, what: &str, origin: &dyn Fn(usize) -> String) -> Result<Scene> {
    let tri_err = |index: usize, msg: String| Error::InvalidTriangle { index, msg: format!("{msg}{}", origin(index)) };
    let mut lo = glam::DVec3::splat(f64::INFINITY);
    let mut hi = glam::DVec3::splat(f64::NEG_INFINITY);
    for (i, t) in triangles.iter().enumerate() {
        for (k, v) in t.v.iter().enumerate() {
            if !v.is_finite() {
                return Err(tri_err(i, format!("vertex {k} {} is not finite", fmt_v3(*v))));
            }
            if v.abs().max_element() > crate::grid::MAX_COORD {
                // Also keeps one huge triangle from making every other one "degenerate"
                // (the area threshold is relative to the scene's diagonal).
                return Err(tri_err(
                    i,
                    format!(
                        "vertex {k} {} has a coordinate beyond ±{:e}, the pipeline's f32 range",
                        fmt_v3(*v),
                        crate::grid::MAX_COORD
                    ),
                ));
            }
            lo = lo.min(v.as_dvec3());
            hi = hi.max(v.as_dvec3());
        }
        if !t.albedo.is_finite() {
            return Err(tri_err(i, format!("albedo {} is not finite", fmt_v3(t.albedo))));
        }
        if t.albedo.min_element() < 0.0 || t.albedo.max_element() > 1.0 {
            return Err(tri_err(i, format!("albedo {} is outside [0, 1] (Lambertian albedo)", fmt_v3(t.albedo))));
        }
    }
    for (i, light) in lights.iter().enumerate() {
        light.validate(i)?;
    }
    let total = triangles.len();
    let kept: Vec<Triangle> = triangles
        .into_iter()
        .filter(|t| {
            let [a, b, c] = t.v.map(|v| v.as_dvec3());
            let cross = (b - a).cross(c - a);
            let e2 = (b - a).length_squared().max((c - b).length_squared()).max((a - c).length_squared());
            cross != glam::DVec3::ZERO && cross.length() > DEGENERATE_AREA_REL * e2
        })
        .collect();
    let skipped = total - kept.len();
    if kept.is_empty() {
        return Err(Error::EmptyScene(if total == 0 {
            format!("{what}: no triangles")
        } else {
            format!("{what}: all {total} triangles have zero area and were skipped")
        }));
    }
    Ok(Scene {
        triangles: kept,
        lights,
        camera: None,
        report: LoadReport { degenerate_skipped: skipped, warnings: Vec::new() },
    })
}

/// Formats a vector as `[x, y, z]` for messages.
fn fmt_v3(v: Vec3) -> String {
    format!("[{}, {}, {}]", v.x, v.y, v.z)
}
