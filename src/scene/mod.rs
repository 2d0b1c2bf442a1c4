//! Scene input: triangles with Lambertian albedo, lights, an optional camera.
//!
//! Loaded programmatically ([`Scene::new`]), from OBJ + MTL ([`Scene::from_obj`]) or
//! from the scene JSON of `../shared/scenes/FORMAT.md` ([`Scene::from_json`]).
//! Every constructor validates: non-finite data is an error naming where it is,
//! zero-area triangles are skipped and counted in [`LoadReport`].

use crate::error::{Error, Result};
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Albedo used for triangles without a material (FORMAT.md).
pub const DEFAULT_ALBEDO: Vec3 = Vec3::splat(0.5);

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

impl Scene {
    /// Builds a scene from triangles and lights, validating both: a non-finite vertex
    /// or albedo is [`Error::InvalidTriangle`] (with its index), a bad light is
    /// [`Error::InvalidLight`], zero-area triangles are skipped and counted, and a scene
    /// with no triangle left is [`Error::EmptyScene`].
    pub fn new(triangles: Vec<Triangle>, lights: Vec<Light>) -> Result<Scene> {
        let _ = (triangles, lights);
        todo!("scene validation: being written")
    }

    /// Loads an OBJ (+ its MTL, `Kd` as albedo, [`DEFAULT_ALBEDO`] without material).
    pub fn from_obj(path: &Path, lights: Vec<Light>) -> Result<Scene> {
        let _ = (path, lights);
        todo!("OBJ loading: being written")
    }

    /// Loads a scene JSON (FORMAT.md): mesh path relative to the JSON file, lights, camera.
    pub fn from_json(path: &Path) -> Result<Scene> {
        let _ = path;
        todo!("scene JSON loading: being written")
    }

    /// Axis-aligned bounds `(min, max)` of all triangles.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for t in &self.triangles {
            for v in t.v {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        (lo, hi)
    }
}

