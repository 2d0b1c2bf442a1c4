//! # lpv — Light Propagation Volumes on OpenCL
//!
//! One-bounce diffuse indirect illumination stored as 2-band spherical-harmonics grids:
//! reflective shadow maps are rasterized for every light, their texels injected as
//! virtual point lights (VPLs) and as a geometry volume (GV), and the light is propagated
//! cell to cell with occlusion. Every stage is an OpenCL kernel (`kernels/<stage>.cl`)
//! with a host module (`src/<stage>.rs`) and a rayon CPU twin (`src/cpu/<stage>.rs`).
//!
//! ```no_run
//! use lpv::{Config, Lpv, Scene};
//! let scene = Scene::from_json("scenes/cornell_spot.json".as_ref())?;
//! let mut lpv = Lpv::new(Config::default())?;
//! let grid = lpv.compute(&scene)?;
//! let e = grid.irradiance(glam::Vec3::new(0.0, 0.01, 0.0), glam::Vec3::Y);
//! println!("floor irradiance {e} W/m², {} VPLs", grid.stats.vpl_count);
//! # Ok::<(), lpv::Error>(())
//! ```

#![warn(missing_docs)]

pub mod config;
pub mod error;
pub mod grid;
pub mod output;
pub mod scene;
pub mod sh;

pub use config::{Config, Device, EnergyPolicy, GridPlacement};
pub use error::{Error, Result};
pub use grid::{GridSpec, ShGrid, Stats};
pub use scene::{Camera, Light, LoadReport, Scene, Triangle};

/// The pipeline: built once (OpenCL programs compiled, buffers reused), then
/// [`Lpv::compute`] once per frame.
pub struct Lpv {
    config: Config,
}

impl Lpv {
    /// Creates the pipeline for `config` (validated); picks the device.
    pub fn new(config: Config) -> Result<Lpv> {
        config.validate()?;
        Ok(Lpv { config })
    }

    /// The configuration in use.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Human-readable name of the device computing frames ("cpu (rayon, N threads)" or
    /// the OpenCL device name).
    pub fn device_name(&self) -> String {
        todo!("device selection: being written")
    }

    /// Computes one frame: RSMs of all lights → VPL and GV injection → propagation →
    /// the accumulated radiance SH grid with its [`Stats`].
    pub fn compute(&mut self, scene: &Scene) -> Result<ShGrid> {
        let _ = scene;
        todo!("pipeline: being written")
    }
}
