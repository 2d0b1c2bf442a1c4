//! # lpv — Light Propagation Volumes on OpenCL
//!
//! One-bounce diffuse indirect illumination stored as spherical-harmonics grids (2 bands,
//! and band 2 too on the default's finer grids, [`Config::bands_for`]):
//! reflective shadow maps are rasterized for every light, their texels injected as
//! virtual point lights (VPLs) and as occluders, and the light is transported to every
//! cell: by default gathered along fixed directions through the injected grid
//! ([`Transport::Gather`], [`gather`]), or propagated cell to cell with occlusion as in
//! classic LPV ([`propagate`]). Every stage is an OpenCL kernel (`kernels/<stage>.cl`)
//! with a host module (`src/<stage>.rs`) and a rayon CPU twin (`src/cpu/<stage>.rs`).
//! The tools that measure it (path tracer, oracle, comparisons, sweep, stability, bench)
//! are the separate crate `lpv-eval` (`crates/lpv-eval`).
//!
//! ```no_run
//! use lpv::{Config, Lpv, Scene};
//! let scene = Scene::from_json("scenes/cornell_spot.json".as_ref())?;
//! let mut lpv = Lpv::new(Config::default())?;
//! let grid = lpv.compute(&scene)?;
//! // The ceiling's centre, read 0.75 cell below it (a surface's own cell holds its emission).
//! let (_, hi) = scene.bounds();
//! let p = glam::Vec3::new(0.0, hi.y - 0.75 * grid.spec.cell_size, 0.0);
//! let e = grid.irradiance(p, glam::Vec3::NEG_Y);
//! println!("ceiling irradiance {e} W/m², {} VPLs", grid.stats.vpl_count);
//! # Ok::<(), lpv::Error>(())
//! ```

#![warn(missing_docs)]
// The CPU twin indexes arrays the way the kernels do, to stay mirror images of them.
#![allow(clippy::needless_range_loop)]

pub mod bounce;
pub mod cascade;
mod cl;
pub mod config;
pub mod cpu;
pub mod error;
mod frame;
pub mod gather;
pub mod grid;
pub mod inject;
pub mod limits;
pub mod output;
pub mod propagate;
pub mod read;
pub mod rsm;
pub mod scene;
pub mod sh;
pub mod voxel;

pub use config::{Bounces, Config, Device, GridPlacement, Injection, KernelLayout, Quality, Transport, Tuning};
pub use error::{Error, Result};
pub use frame::{ClPipeline, FrameOutput, Peaks, Stage, TransportParams};
pub use gather::GatherParams;
pub use grid::{GridSpec, ShGrid, Sides, Stats};
pub use limits::{memory_estimate, MemoryEstimate, MAX_GRID_VALUE};
pub use propagate::{EnergyPolicy, PropagateParams, Propagation};
pub use read::Read;
pub use scene::{Camera, Light, LoadReport, Scene, Triangle};

use std::time::Instant;

enum Backend {
    OpenCl(Box<ClPipeline>),
    /// The twin, with what it keeps between frames (the animated mode).
    Cpu(Box<cpu::FrameState>),
}

/// The pipeline: built once (OpenCL programs compiled, buffers reused), then
/// [`Lpv::compute`] once per frame.
pub struct Lpv {
    config: Config,
    tuning: Tuning,
    backend: Backend,
    /// `(total, per allocation, whose)` bytes the backend may use, when known.
    limits: Option<limits::MemoryLimits>,
    /// Where the cascades last snapped (hysteresis between frames).
    anchors: cascade::Anchors,
}

impl Lpv {
    /// Creates the pipeline for `config` (validated) on the device it names. With
    /// [`Device::Auto`] and no OpenCL device, falls back to the CPU twin and says so on
    /// stderr; every other OpenCL failure (e.g. a kernel build error) is returned.
    pub fn new(config: Config) -> Result<Lpv> {
        Lpv::with_tuning(config, Tuning::default())
    }

    /// [`Lpv::new`] with the lab's settings `tuning` (validated with `config`).
    pub fn with_tuning(config: Config, tuning: Tuning) -> Result<Lpv> {
        config.validate()?;
        tuning.validate(&config)?;
        let mut backend = match config.device {
            Device::Cpu => Backend::Cpu(Default::default()),
            Device::OpenCl => Backend::OpenCl(Box::new(ClPipeline::new()?)),
            Device::Auto => match ClPipeline::new() {
                Ok(p) => Backend::OpenCl(Box::new(p)),
                Err(Error::NoDevice(why)) => {
                    eprintln!("warning: no OpenCL device ({why}); computing on the CPU twin (rayon)");
                    Backend::Cpu(Default::default())
                }
                Err(e) => return Err(e),
            },
        };
        if let Backend::OpenCl(p) = &mut backend {
            p.set_injection(tuning.injection)?;
            p.set_kernel_layout(tuning.kernel_layout);
        }
        let limits = limits::memory_limits(matches!(backend, Backend::Cpu(_)));
        Ok(Lpv { config, tuning, backend, limits, anchors: cascade::Anchors::default() })
    }

    /// The OpenCL pipeline computing the frames, when there is one: tools that run single
    /// stages (e.g. the camera G-buffer of `lpv render`) reuse its context and programs.
    pub fn opencl_pipeline(&mut self) -> Option<&mut ClPipeline> {
        match &mut self.backend {
            Backend::OpenCl(p) => Some(p),
            Backend::Cpu(_) => None,
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The lab's settings in use.
    pub fn tuning(&self) -> &Tuning {
        &self.tuning
    }

    /// Human-readable name of the device computing frames.
    pub fn device_name(&self) -> String {
        match &self.backend {
            Backend::OpenCl(p) => format!("OpenCL: {}", p.device_name()),
            Backend::Cpu(_) => format!("CPU twin (rayon, {} threads)", rayon::current_num_threads()),
        }
    }

    /// Computes one frame: RSMs of all lights → VPL and occluder injection → the transport
    /// (gather or propagation) → the radiance SH grid with its [`Stats`].
    ///
    /// Before any stage runs it rejects: a vertex or light position beyond
    /// ±[`grid::MAX_COORD`] ([`Error::InvalidTriangle`] / [`Error::InvalidLight`] with the
    /// index), a grid the scene bounds cannot give ([`Error::Config`]), lights bright
    /// enough to overflow f32 ([`Error::Overflow`], see [`MAX_GRID_VALUE`]) and a frame
    /// larger than the device's (or, for the CPU twin, the host's) memory
    /// ([`Error::OutOfMemory`], see [`memory_estimate`]). A non-finite value in the result
    /// is [`Error::Overflow`] naming the cell, never a returned grid.
    pub fn compute(&mut self, scene: &Scene) -> Result<ShGrid> {
        let t0 = Instant::now();
        let (c, t) = (self.config, self.tuning);
        let bounds = scene.bounds();
        limits::check_coords(scene, bounds)?;
        let specs = cascade::specs(&c, bounds, scene.camera.as_ref(), &mut self.anchors)?;
        for spec in &specs {
            limits::check_frame(scene, bounds, spec, &c, &t, self.limits)?;
        }
        let views = rsm::frame_views(&scene.lights, bounds, c.rsm_resolution, t.rsm_blend);
        let res = c.rsm_resolution as usize;
        let params = TransportParams::from_config(&c, &t, specs.last().expect("one grid at least"));
        let f = match &mut self.backend {
            Backend::OpenCl(p) => p.frame(&scene.triangles, &views, res, &specs, &params, c.reuse)?,
            // The twin mirrors the scatter the OpenCL pipeline would choose (`Auto`: the
            // privatised one, as on the CPU device it would run on).
            Backend::Cpu(state) => {
                cpu::frame(&scene.triangles, &views, res, &specs, &params, t.injection == Injection::Atomic, state)?
            }
        };
        let mut grid = grid_of_frame(&specs, &params, f)?;
        grid.stats.total_ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok(grid)
    }
}

/// The grid (cascade 0, holding the coarser ones) of a frame's raw results `f` on cascades
/// `specs` with transport `params`, with its [`Stats`] but `total_ms`. Errors: the atomic
/// injection's int64 overflow flag, and a non-finite coefficient or step flux, as
/// [`Error::Overflow`] naming the grid or cell.
fn grid_of_frame(specs: &[GridSpec], params: &TransportParams, f: FrameOutput) -> Result<ShGrid> {
    let mut grids = Vec::with_capacity(specs.len());
    let n = specs.len();
    let sides = f.sides.into_iter().chain(std::iter::repeat_with(Sides::default));
    for (k, (((((spec, mut data), mut band2), mut sides), counts), partials)) in
        specs.iter().zip(f.out).zip(f.band2).zip(sides).zip(&f.counts).zip(&f.stats).enumerate()
    {
        if counts.overflowed() {
            return Err(Error::Overflow(format!(
                "the atomic injection's int64 fixed-point sums overflowed in grid {:?} \
                 (a non-finite VPL flux or surfel area)",
                spec.dims
            )));
        }
        let (vpl_count, vpls_outside, rsm_flux, injected_flux) = counts.totals();
        let per_grid = propagate::flux_per_grid(partials, &propagate::Padded::new(spec));
        // The two-sided cells' rows follow the cells' ([`gather::side_rows`]).
        let cells = spec.cell_count();
        if !sides.is_empty() {
            sides.data = data.split_off(cells * 12);
            if !band2.is_empty() {
                sides.band2 = band2.split_off(cells * 15);
            }
        }
        limits::check_finite(&data, spec, &per_grid)?;
        limits::check_finite_band2(&band2, spec)?;
        limits::check_finite_sides(&sides, spec)?;
        let gather_directions = params.gather().map_or(0, |g| g.directions_of(k, n));
        let stats = Stats {
            vpl_count,
            vpls_outside,
            rsm_flux,
            injected_flux,
            flux_per_step: per_grid[1..].to_vec(),
            gather_directions,
            ..Stats::default()
        };
        grids.push(ShGrid { spec: *spec, data, band2, stats, coarser: Vec::new(), sides });
    }
    let mut grid = grids.remove(0);
    grid.coarser = grids;
    grid.stats.timings_ms = f.timings;
    grid.stats.bounces = f.bounces;
    Ok(grid)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame's raw results on a 2×2×2 grid with `data`, `band2` and injection counters
    /// `counters` (4 per private grid: VPLs, outside, GV texels outside, overflow flag).
    fn frame(data: Vec<f32>, band2: Vec<f32>, counters: Vec<u32>) -> (GridSpec, FrameOutput) {
        let spec = GridSpec::new([2, 2, 2], glam::Vec3::ZERO, 1.0).unwrap();
        let pad = propagate::Padded::new(&spec);
        let counts = inject::InjectCounts { counters, sums: vec![0.0; inject::INJECT_GRIDS * 8] };
        let f = FrameOutput {
            out: vec![data],
            band2: vec![band2],
            sides: Vec::new(),
            counts: vec![counts],
            stats: vec![vec![0.0; pad.work_items() * 3]],
            timings: vec![("gather".into(), 1.0)],
            bounces: Default::default(),
        };
        (spec, f)
    }

    fn gather() -> TransportParams {
        TransportParams::from_config(
            &Config::default(),
            &Tuning::default(),
            &GridSpec::new([2, 2, 2], glam::Vec3::ZERO, 1.0).unwrap(),
        )
    }

    #[test]
    fn a_frame_becomes_a_grid_unless_it_overflowed_or_holds_a_non_finite_value() {
        let ok = vec![0u32; inject::INJECT_GRIDS * 4];
        let (spec, f) = frame(vec![0.5; 8 * 12], Vec::new(), ok.clone());
        let g = grid_of_frame(&[spec], &gather(), f).unwrap();
        assert_eq!((g.data.len(), g.stats.timings_ms.len()), (8 * 12, 1));
        // The atomic injection's int64 overflow flag (counters[3] of private grid 0).
        let mut flagged = ok.clone();
        flagged[3] = 1;
        let (spec, f) = frame(vec![0.5; 8 * 12], Vec::new(), flagged);
        let e = grid_of_frame(&[spec], &gather(), f).unwrap_err();
        assert!(matches!(e, Error::Overflow(_)) && e.to_string().contains("int64 fixed-point sums overflowed"), "{e}");
        // A non-finite coefficient: cell (1, 0, 1), coefficient 5.
        let mut data = vec![0.5; 8 * 12];
        data[(4 + 1) * 12 + 5] = f32::INFINITY;
        let (spec, f) = frame(data, Vec::new(), ok.clone());
        let e = grid_of_frame(&[spec], &gather(), f).unwrap_err();
        assert!(matches!(e, Error::Overflow(_)) && e.to_string().contains("cell (1, 0, 1), coefficient 5"), "{e}");
        // …and in band 2 of a 3-band grid: cell (0, 1, 0), channel 1's coefficient 6.
        let mut band2 = vec![0.0; 8 * 15];
        band2[2 * 15 + 5 + 2] = f32::NAN;
        let (spec, f) = frame(vec![0.5; 8 * 12], band2, ok);
        let e = grid_of_frame(&[spec], &gather(), f).unwrap_err().to_string();
        assert!(e.contains("band 2 at cell (0, 1, 0), coefficient 6 of channel 1"), "{e}");
    }
}
