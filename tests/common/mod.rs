//! Shared helpers of the integration tests.
#![allow(dead_code)]

pub mod reference_flux;
pub mod tolerances;

use glam::Vec3;
use lpv::{ClPipeline, Light, Scene, Triangle};

/// The OpenCL pipeline. Tests that call it need a device: they are declared
/// `#[cfg_attr(lpv_no_opencl, ignore = "...")]` (the build found no OpenCL platform:
/// build/opencl_probe.rs), so that a machine without one reports them as ignored; where they
/// run, a missing device fails them.
pub fn opencl() -> ClPipeline {
    ClPipeline::new().unwrap_or_else(|e| panic!("this test needs an OpenCL device: {e}"))
}

/// Declares a test that runs on each implementation as two tests, `NAME::twin` (the CPU
/// twin) and `NAME::opencl` (ignored, and reported so in the summary, where the build
/// found no OpenCL platform): `on_each_device! { fn name(device: Device) { … } }`.
#[macro_export]
macro_rules! on_each_device {
    ($(#[$meta:meta])* fn $name:ident($device:ident: Device) $body:block) => {
        $(#[$meta])*
        mod $name {
            #[allow(unused_imports)]
            use super::*;

            fn run($device: lpv::Device) $body

            #[test]
            fn twin() {
                run(lpv::Device::Cpu)
            }

            #[test]
            #[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
            fn opencl() {
                run(lpv::Device::OpenCl)
            }
        }
    };
}

/// The workspace root (the directory holding `kernels/` and `scenes/`), from whichever of
/// its packages' tests this is compiled into.
pub fn repo() -> std::path::PathBuf {
    let here = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    here.ancestors()
        .find(|a| a.join("kernels").is_dir() && a.join("scenes").is_dir())
        .expect("the workspace root")
        .to_path_buf()
}

/// The repository's Cornell box scene (`scenes/cornell_spot.json`).
pub fn cornell() -> Scene {
    let p = repo().join("scenes/cornell_spot.json");
    Scene::from_json(&p).expect("scenes/cornell_spot.json loads")
}

/// Two triangles spanning an axis-aligned rectangle, and a closed box of 12 (the
/// library's own helpers, shared with `lpv stability`).
#[allow(unused_imports)]
pub use lpv::scene::shapes::{closed_box, quad};

/// Tiny deterministic generator (64-bit LCG) for seeded random scenes.
pub struct Lcg(pub u64);

impl Lcg {
    /// Uniform in [0, 1).
    pub fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) / (1u64 << 24) as f32
    }
    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next()
    }
}

/// `n` random triangles in the unit cube (seeded), random albedo, lit by a point and
/// a spot light and a directional light.
pub fn random_scene(seed: u64, n: usize) -> Scene {
    let mut r = Lcg(seed);
    let mut tris = Vec::new();
    for _ in 0..n {
        let c = Vec3::new(r.next(), r.next(), r.next());
        let mut v = [c; 3];
        for p in v.iter_mut() {
            *p = c + Vec3::new(r.range(-0.2, 0.2), r.range(-0.2, 0.2), r.range(-0.2, 0.2));
        }
        tris.push(Triangle { v, albedo: Vec3::new(r.next(), r.next(), r.next()) });
    }
    let lights = vec![
        Light::Point { position: Vec3::new(0.5, 0.55, 0.45), intensity: Vec3::new(1.0, 2.0, 3.0) },
        Light::Spot {
            position: Vec3::new(0.5, 1.4, 0.5),
            direction: Vec3::new(0.1, -1.0, 0.05),
            cutoff_deg: 35.0,
            intensity: Vec3::splat(4.0),
        },
        Light::Directional { direction: Vec3::new(0.3, -1.0, 0.2), irradiance: Vec3::new(2.0, 1.0, 0.5) },
    ];
    Scene::new(tris, lights).expect("random scene is valid")
}

/// A fresh, empty directory in the system temp folder (name prefix `lpv-NAME-`), removed
/// with everything in it when the value drops: at the end of the test, passed or failed
/// (a failing assertion unwinds through the drop). Derefs to its [`std::path::Path`].
pub struct Scratch(tempfile::TempDir);

impl Scratch {
    /// Creates the directory.
    pub fn new(name: &str) -> Scratch {
        Scratch(tempfile::Builder::new().prefix(&format!("lpv-{name}-")).tempdir().expect("temp dir"))
    }
}

impl std::ops::Deref for Scratch {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        self.0.path()
    }
}

impl AsRef<std::path::Path> for Scratch {
    fn as_ref(&self) -> &std::path::Path {
        self.0.path()
    }
}

impl AsRef<std::ffi::OsStr> for Scratch {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.path().as_os_str()
    }
}

/// How many values of `a` and `b` differ in their bits (OpenCL against the twin, or two
/// settings of one stage).
pub fn differing_bits(a: &[f32], b: &[f32]) -> usize {
    a.iter().zip(b).filter(|(u, v)| u.to_bits() != v.to_bits()).count()
}

/// Every flicker sequence of `stability.json`, in the order `lpv_eval::stability::flicker`
/// returns them.
pub const FLICKER_KEYS: [&str; 26] = [
    "flicker_ratio",
    "flicker_ratio_spot_grid_follows_light_unsnapped",
    "flicker_ratio_spot_grid_follows_light_snapped",
    "flicker_ratio_spot_rsm_texel_snapped",
    "flicker_ratio_directional",
    "flicker_ratio_directional_rsm_texel_snapped",
    "flicker_ratio_spot_rotating",
    "flicker_ratio_animated",
    "flicker_ratio_animated_directional",
    "flicker_ratio_animated_spot_rotating",
    "flicker_ratio_animated_fast",
    "flicker_ratio_animated_fast_directional",
    "flicker_ratio_animated_fast_spot_rotating",
    "flicker_ratio_bounces_spot",
    "flicker_ratio_animated_bounces_spot",
    "flicker_ratio_bounces_directional",
    "flicker_ratio_animated_bounces_directional",
    "flicker_ratio_bounces_spot_rotating",
    "flicker_ratio_animated_bounces_spot_rotating",
    "flicker_ratio_point",
    "flicker_ratio_point_rsm_blend_off",
    "flicker_ratio_rsm_blend_off",
    "flicker_ratio_directional_rsm_blend_off",
    "flicker_ratio_spot_rotating_rsm_blend_off",
    "flicker_ratio_camera_moving",
    "flicker_ratio_camera_moving_fitted_grid",
];

/// A grid of seeded pseudo-random coefficients (positive band 0).
pub fn random_grid(spec: lpv::GridSpec, seed: u64) -> lpv::ShGrid {
    let mut r = Lcg(seed);
    let mut g = lpv::ShGrid::zeros(spec);
    for (j, v) in g.data.iter_mut().enumerate() {
        *v = if j % 4 == 0 { r.range(0.5, 2.0) } else { r.range(-0.5, 0.5) };
    }
    g
}

/// `g` with every coefficient times `k`.
pub fn scaled(g: &lpv::ShGrid, k: f32) -> lpv::ShGrid {
    lpv::ShGrid { data: g.data.iter().map(|v| v * k).collect(), ..g.clone() }
}

/// `scene` with its spot lights moved by `dx` along x (the other lights as they are).
pub fn moved(scene: &Scene, dx: f32) -> Scene {
    let lights = scene
        .lights
        .iter()
        .map(|l| match *l {
            Light::Spot { position, direction, cutoff_deg, intensity } => {
                Light::Spot { position: position + Vec3::X * dx, direction, cutoff_deg, intensity }
            }
            other => other,
        })
        .collect();
    let mut s = Scene::new(scene.triangles.clone(), lights).unwrap();
    s.camera = scene.camera;
    s
}
