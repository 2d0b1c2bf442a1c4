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
// The CPU twin indexes arrays the way the kernels do, to stay mirror images of them.
#![allow(clippy::needless_range_loop)]

pub mod bench;
mod cl;
pub mod config;
pub mod cpu;
pub mod error;
mod frame;
pub mod grid;
pub mod inject;
pub mod output;
pub mod propagate;
pub mod rsm;
pub mod scene;
pub mod sh;
pub mod stability;

pub use config::{Config, Device, EnergyPolicy, GridPlacement};
pub use error::{Error, Result};
pub use frame::{ClPipeline, Stage};
pub use grid::{GridSpec, ShGrid, Stats};
pub use propagate::PropagateParams;
pub use scene::{Camera, Light, LoadReport, Scene, Triangle};

use std::time::Instant;

enum Backend {
    OpenCl(Box<ClPipeline>),
    Cpu,
}

/// [`Error::NoDevice`] at once when the OpenCL ICD loader reports no platform.
///
/// `ClPipeline::new` lists platforms with `ocl::Platform::list`, which retries
/// `CL_PLATFORM_NOT_FOUND_KHR` for 10 s (ocl-core: 5 × 2 s, against an ICD wake-up race)
/// and then panics (caught): measured, `Device::Auto` took 10.2 s to fall back with no
/// platform installed. This asks `clGetPlatformIDs` directly, up to 5 times 100 ms apart
/// (serialised), and only answers "no platform" when every answer was.
fn no_platform_fast() -> Result<()> {
    static PROBE: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = PROBE.lock().unwrap_or_else(|e| e.into_inner());
    for attempt in 0..5 {
        let mut n: ocl::core::ffi::cl_uint = 0;
        // SAFETY: the count-only form of clGetPlatformIDs: no output array, one valid out-pointer.
        let err = unsafe { ocl::core::ffi::clGetPlatformIDs(0, std::ptr::null_mut(), &mut n) };
        if err == ocl::core::ffi::CL_SUCCESS && n > 0 {
            return Ok(());
        }
        if err != ocl::core::ffi::CL_PLATFORM_NOT_FOUND_KHR && err != ocl::core::ffi::CL_SUCCESS {
            return Ok(()); // another failure: let ClPipeline::new report it
        }
        if attempt < 4 {
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
    }
    Err(Error::NoDevice("the OpenCL ICD loader found no platform".into()))
}

/// Largest value any grid coefficient may reach in a frame. Finalize computes
/// `|c₁|² = c₁² + c₂² + c₃²` of the accumulated radiance; above ~1e19 that square is
/// `inf` and the band-1 coefficients silently become 0 (measured: a 1e30 W/sr spot on the
/// Cornell box kept 5 019 of 20 019 non-zero coefficients, all finite). Checked before the
/// frame from an upper bound on the lights' flux ([`flux_upper_bound`]).
pub const MAX_GRID_VALUE: f64 = 1e18;

/// Upper bound (W, largest colour channel) on the flux light `l` can put into a scene
/// whose bounds have diagonal `diag`: spot `I·2π(1 − cos θ)`, point `4π·I`, directional
/// `E·diag²` (albedo ≤ 1).
pub fn flux_upper_bound(l: &Light, diag: f64) -> f64 {
    use std::f64::consts::PI;
    match *l {
        Light::Spot { cutoff_deg, intensity, .. } => {
            intensity.max_element() as f64 * 2.0 * PI * (1.0 - (cutoff_deg as f64).to_radians().cos())
        }
        Light::Point { intensity, .. } => intensity.max_element() as f64 * 4.0 * PI,
        Light::Directional { irradiance, .. } => irradiance.max_element() as f64 * diag * diag,
    }
}

/// Bytes a frame allocates (OpenCL buffers; the CPU twin holds about as much).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryEstimate {
    /// RSM texels of all views.
    pub rsm_texels: u64,
    /// Largest single buffer (bytes).
    pub largest_buffer: u64,
    /// All buffers together (bytes).
    pub total: u64,
}

/// What a frame of `scene` on `spec` with `config` allocates: RSM (3 float4 per texel and
/// a 64-bit depth per texel of one face), injection (2 private grids and the geometry
/// volume), propagation (2 ping-pong grids of 15 planes, accumulation, GV faces, output).
pub fn memory_estimate(config: &Config, scene: &Scene, spec: &GridSpec) -> MemoryEstimate {
    let views: u64 = scene.lights.iter().map(|l| if matches!(l, Light::Point { .. }) { 6 } else { 1 }).sum();
    let res = config.rsm_resolution as u64;
    let texels = views * res * res;
    let cells = spec.cell_count() as u64;
    let gv = inject::gv_cells(spec) as u64;
    let pad = propagate::Padded::new(spec);
    let pc = pad.pc as u64;
    let wi = pad.work_items() as u64;
    let f = 4u64;
    let bufs = [
        scene.triangles.len().max(1) as u64 * rsm::TRI_FLOATS as u64 * f,
        texels * 4 * f, // pos_area
        texels * 4 * f, // nrm_flag
        texels * 4 * f, // flux
        res * res * 8,  // depth
        inject::INJECT_GRIDS as u64 * cells * 12 * f,
        inject::INJECT_GRIDS as u64 * gv * 4 * f,
        gv * 4 * f,
        pc * 15 * f,
        pc * 15 * f,
        pc * 12 * f, // acc
        pc * 12 * f, // gv faces
        (config.steps as u64 + 1) * wi * 3 * f,
        cells * 12 * f, // out
    ];
    MemoryEstimate { rsm_texels: texels, largest_buffer: bufs.iter().copied().max().unwrap_or(0), total: bufs.iter().sum() }
}

/// Memory a backend may use: `(total, largest single allocation, whose)` in bytes.
fn memory_limits(backend: &Backend) -> Option<(u64, u64, &'static str)> {
    match backend {
        Backend::OpenCl(_) => opencl_memory_limits().map(|(g, a)| (g, a, "the OpenCL device has")),
        Backend::Cpu => {
            // The host's physical memory (MemTotal); no per-allocation limit.
            let text = std::fs::read_to_string("/proc/meminfo").ok()?;
            let kb: u64 = text.lines().find(|l| l.starts_with("MemTotal:"))?.split_whitespace().nth(1)?.parse().ok()?;
            Some((kb * 1024, kb * 1024, "this host has (MemTotal, for the CPU twin)"))
        }
    }
}

/// CL_DEVICE_GLOBAL_MEM_SIZE and CL_DEVICE_MAX_MEM_ALLOC_SIZE of the device the pipeline
/// opens (the first device of the first platform that has one, as `ClPipeline::new`).
fn opencl_memory_limits() -> Option<(u64, u64)> {
    use ocl::enums::{DeviceInfo, DeviceInfoResult};
    // ocl::core::get_platform_ids returns an error where Platform::list panics.
    let platforms = ocl::core::get_platform_ids().ok()?;
    for p in platforms.into_iter().map(ocl::Platform::new) {
        if let Ok(devs) = ocl::Device::list_all(p) {
            if let Some(d) = devs.first() {
                let global = match d.info(DeviceInfo::GlobalMemSize).ok()? {
                    DeviceInfoResult::GlobalMemSize(v) => v,
                    _ => return None,
                };
                let alloc = match d.info(DeviceInfo::MaxMemAllocSize).ok()? {
                    DeviceInfoResult::MaxMemAllocSize(v) => v,
                    _ => return None,
                };
                return Some((global, alloc));
            }
        }
    }
    None
}

fn gib(b: u64) -> String {
    format!("{:.2} GiB", b as f64 / (1u64 << 30) as f64)
}

/// Checks what the stages cannot handle, before any of them runs: coordinates beyond
/// [`grid::MAX_COORD`], a flux bound that would overflow f32 ([`MAX_GRID_VALUE`]), and a
/// frame larger than the memory `limits` allow.
fn check_coords(scene: &Scene) -> Result<()> {
    for (i, t) in scene.triangles.iter().enumerate() {
        for (k, v) in t.v.iter().enumerate() {
            if !v.is_finite() || v.abs().max_element() > grid::MAX_COORD {
                return Err(Error::InvalidTriangle {
                    index: i,
                    msg: format!("vertex {k} {v} has a coordinate beyond ±{:e}, the pipeline's f32 range", grid::MAX_COORD),
                });
            }
        }
    }
    for (i, l) in scene.lights.iter().enumerate() {
        if let Light::Spot { position, .. } | Light::Point { position, .. } = *l {
            if !position.is_finite() || position.abs().max_element() > grid::MAX_COORD {
                return Err(Error::InvalidLight {
                    index: i,
                    msg: format!("position {position} has a coordinate beyond ±{:e}", grid::MAX_COORD),
                });
            }
        }
    }
    Ok(())
}

/// See [`check_coords`]; the flux bound and the memory estimate.
fn check_frame(scene: &Scene, spec: &GridSpec, c: &Config, limits: Option<(u64, u64, &str)>) -> Result<()> {
    let (lo, hi) = scene.bounds();
    let diag = (hi - lo).as_dvec3().length();
    let s2 = (spec.cell_size as f64).powi(2);
    let grow = (c.steps as f64 + 1.0) / s2;
    let total: f64 = scene.lights.iter().map(|l| flux_upper_bound(l, diag)).sum();
    if total * grow > MAX_GRID_VALUE {
        let (i, worst) = scene
            .lights
            .iter()
            .enumerate()
            .map(|(i, l)| (i, flux_upper_bound(l, diag)))
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        return Err(Error::Overflow(format!(
            "the lights can inject up to {total:.3e} W (light {i}: {worst:.3e} W); accumulated over {} grids \
             and divided by the cell area {s2:.3e} that is {:.3e}, above the f32-safe {MAX_GRID_VALUE:e} \
             (lower the intensity or use fewer steps or larger cells)",
            c.steps + 1,
            total * grow
        )));
    }
    let est = memory_estimate(c, scene, spec);
    if let Some((global, alloc, whose)) = limits {
        if est.total > global || est.largest_buffer > alloc {
            return Err(Error::OutOfMemory(format!(
                "the frame needs {} in all ({} RSM texels, largest buffer {}) for grid {:?} and RSM {}²; \
                 {whose} {} ({} per allocation)",
                gib(est.total),
                est.rsm_texels,
                gib(est.largest_buffer),
                spec.dims,
                c.rsm_resolution,
                gib(global),
                gib(alloc)
            )));
        }
    }
    Ok(())
}

/// The first non-finite value of a frame's output, as an error.
fn check_finite(data: &[f32], spec: &GridSpec, per_step: &[[f64; 3]]) -> Result<()> {
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        let cell = i / 12;
        let (nx, ny) = (spec.dims[0] as usize, spec.dims[1] as usize);
        return Err(Error::Overflow(format!(
            "non-finite value {} in the output grid at cell ({}, {}, {}), coefficient {}",
            data[i],
            cell % nx,
            (cell / nx) % ny,
            cell / (nx * ny),
            i % 12
        )));
    }
    if let Some(k) = per_step.iter().position(|f| f.iter().any(|v| !v.is_finite())) {
        return Err(Error::Overflow(format!("non-finite flux after propagation step {}", k + 1)));
    }
    Ok(())
}

/// The pipeline: built once (OpenCL programs compiled, buffers reused), then
/// [`Lpv::compute`] once per frame.
pub struct Lpv {
    config: Config,
    backend: Backend,
    /// `(total, per allocation, whose)` bytes the backend may use, when known.
    limits: Option<(u64, u64, &'static str)>,
}

impl Lpv {
    /// Creates the pipeline for `config` (validated) on the device it names. With
    /// [`Device::Auto`] and no OpenCL device, falls back to the CPU twin and says so on
    /// stderr; every other OpenCL failure (e.g. a kernel build error) is returned.
    pub fn new(config: Config) -> Result<Lpv> {
        config.validate()?;
        let backend = match config.device {
            Device::Cpu => Backend::Cpu,
            Device::OpenCl => {
                no_platform_fast()?;
                Backend::OpenCl(Box::new(ClPipeline::new()?))
            }
            Device::Auto => match no_platform_fast().and_then(|()| ClPipeline::new()) {
                Ok(p) => Backend::OpenCl(Box::new(p)),
                Err(Error::NoDevice(why)) => {
                    eprintln!("warning: no OpenCL device ({why}); computing on the CPU twin (rayon)");
                    Backend::Cpu
                }
                Err(e) => return Err(e),
            },
        };
        let limits = memory_limits(&backend);
        Ok(Lpv { config, backend, limits })
    }

    /// The configuration in use.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Human-readable name of the device computing frames.
    pub fn device_name(&self) -> String {
        match &self.backend {
            Backend::OpenCl(p) => format!("OpenCL: {}", p.device_name()),
            Backend::Cpu => format!("CPU twin (rayon, {} threads)", rayon::current_num_threads()),
        }
    }

    /// Computes one frame: RSMs of all lights → VPL and GV injection → propagation →
    /// the accumulated radiance SH grid with its [`Stats`].
    ///
    /// Before any stage runs it rejects: a vertex or light position beyond
    /// ±[`grid::MAX_COORD`] ([`Error::InvalidTriangle`] / [`Error::InvalidLight`] with the
    /// index), a grid the scene bounds cannot give ([`Error::Config`]), lights bright
    /// enough to overflow f32 ([`Error::Overflow`], see [`MAX_GRID_VALUE`]) and a frame
    /// larger than the device's (or, for the CPU twin, the host's) memory
    /// ([`Error::OutOfMemory`], see [`memory_estimate`]). A non-finite value in the result is
    /// [`Error::Overflow`] naming the cell, never a returned grid.
    pub fn compute(&mut self, scene: &Scene) -> Result<ShGrid> {
        let t0 = Instant::now();
        let c = self.config;
        let bounds = scene.bounds();
        check_coords(scene)?;
        let spec = c.grid_spec(bounds.0, bounds.1)?;
        check_frame(scene, &spec, &c, self.limits)?;
        let views = rsm::views_for_lights(&scene.lights, bounds);
        let res = c.rsm_resolution as usize;
        let params = PropagateParams::from_config(&c);
        let (data, counts, partials, timings_ms) = match &mut self.backend {
            Backend::OpenCl(p) => {
                let f = p.frame(&scene.triangles, &views, res, &spec, &params)?;
                (f.out, f.counts, f.stats, f.timings)
            }
            Backend::Cpu => {
                let mut t = Vec::new();
                let mut lap = Instant::now();
                let mut stage = |name: &str, lap: &mut Instant| {
                    t.push((name.to_string(), lap.elapsed().as_secs_f64() * 1e3));
                    *lap = Instant::now();
                };
                let texels = cpu::rsm::render(&scene.triangles, &views, res);
                stage("rsm", &mut lap);
                let inj = cpu::inject::inject(&texels, &spec, &propagate::Padded::new(&spec));
                stage("inject", &mut lap);
                let prop = cpu::propagate::run(&spec, &inj, &params);
                stage("propagate", &mut lap);
                (prop.out, inj.counts, prop.stats, t)
            }
        };
        let (vpl_count, vpls_outside, rsm_flux, injected_flux) = counts.totals();
        let per_grid = partial_sums(&partials, c.steps as usize + 1);
        check_finite(&data, &spec, &per_grid)?;
        Ok(ShGrid {
            spec,
            data,
            stats: Stats {
                vpl_count,
                vpls_outside,
                rsm_flux,
                injected_flux,
                flux_per_step: per_grid[1..].to_vec(),
                timings_ms,
                total_ms: t0.elapsed().as_secs_f64() * 1e3,
            },
        })
    }
}

/// Sums the kernels' per-work-item flux partials (3 per work-item) of each of `grids`
/// grids, in work-item order, in f64.
fn partial_sums(partials: &[f32], grids: usize) -> Vec<[f64; 3]> {
    let per = partials.len() / grids.max(1);
    (0..grids)
        .map(|g| {
            let mut f = [0f64; 3];
            for p in partials[g * per..(g + 1) * per].chunks_exact(3) {
                for ch in 0..3 {
                    f[ch] += p[ch] as f64;
                }
            }
            f
        })
        .collect()
}
