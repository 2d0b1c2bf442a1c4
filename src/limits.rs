//! Limits checked before a frame runs (coordinates, f32 overflow, memory) and after it
//! (non-finite output): clear errors instead of silent loss or a crash.

use crate::error::{Error, Result};
use crate::grid::{self, GridSpec};
use crate::{inject, propagate, rsm, Config, Light, Scene, Transport, Tuning};

/// Largest value any grid coefficient may reach in a frame (W/m²/sr). Finalize computes
/// `|c₁|² = c₁² + c₂² + c₃²` of the accumulated radiance; above ~1e19 that square is
/// `inf` and the band-1 coefficients would silently become 0 (decision 0018). Checked
/// before the frame from an upper bound on the lights' flux ([`flux_upper_bound`]).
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
/// volume), propagation (2 ping-pong grids of 15 planes, accumulation, GV faces, output),
/// the gather's records and, for cascades, their merged far field.
pub fn memory_estimate(config: &Config, scene: &Scene, spec: &GridSpec) -> MemoryEstimate {
    estimate(config, &Tuning::default(), scene, spec)
}

/// [`memory_estimate`] of a frame with the lab's `tuning`.
pub(crate) fn estimate(config: &Config, tuning: &Tuning, scene: &Scene, spec: &GridSpec) -> MemoryEstimate {
    let views =
        crate::rsm::frame_views(&scene.lights, scene.bounds(), config.rsm_resolution, tuning.rsm_blend).len() as u64;
    let gather = config.transport == Transport::Gather;
    let res = config.rsm_resolution as u64;
    let texels = views * res * res;
    let cells = spec.cell_count() as u64;
    let gv = inject::gv_cells(spec) as u64;
    let pad = propagate::Padded::new(spec);
    let pc = pad.pc as u64;
    let wi = pad.work_items() as u64;
    let f = 4u64;
    // The output's rows: the cells, and with two-sided cells up to two sites per cell.
    let rows = if config.two_sided(tuning) { 3 * cells } else { cells };
    let bufs = [
        scene.triangles.len().max(1) as u64 * rsm::TRI_FLOATS as u64 * f,
        texels * 4 * f, // pos_area
        texels * 4 * f, // nrm_flag
        texels * 4 * f, // flux
        res * res * 8,  // depth
        // RSM bins: band range per triangle and the lists' first capacity
        scene.triangles.len() as u64 * (2 + rsm::SNAP_INTS as u64) * f,
        (rsm::clip_slots(scene.triangles.len()) * rsm::CLIP_INTS) as u64 * f, // clipped polygons
        rsm::initial_bin_capacity(scene.triangles.len(), res as usize) as u64 * f,
        inject::INJECT_GRIDS as u64 * cells * 12 * f,
        inject::INJECT_GRIDS as u64 * gv * 4 * f,
        gv * 4 * f,
        pc * 15 * f,
        pc * 15 * f,
        pc * 12 * f, // acc
        pc * 12 * f, // gv faces
        (config.steps as u64 + 1) * wi * 3 * f,
        rows * 12 * f,                                                       // out
        inject::INJECT_GRIDS as u64 * cells * inject::OCC_FLOATS as u64 * f, // private occluders
        cells * inject::OCC_FLOATS as u64 * f,                               // occluders
        // The scene triangles' occluders (the gather with them only).
        if gather { cells * inject::OCC_FLOATS as u64 * f } else { 0 },
        // Band 2 of a 3-band grid.
        if config.bands_for(tuning) == 3 { rows * 15 * f } else { 0 },
        // The merged far field of cascades: its own far part and
        // the coarser cascade's at its cells, 3 floats per cell and direction each (counted
        // at the most directions any cascade takes).
        far_field_floats(config, spec) * f,
        far_field_floats(config, spec) * f,
        // The gather's record pyramid.
        if gather {
            crate::gather::level_offsets(spec.dims, tuning.gather_levels()).1 as u64
                * (crate::gather::RECORD_FLOATS + crate::gather::MARCH_WORDS) as u64
                * f
        } else {
            0
        },
    ];
    MemoryEstimate {
        rsm_texels: texels,
        largest_buffer: bufs.iter().copied().max().unwrap_or(0),
        total: bufs.iter().sum(),
    }
}

/// Floats of one merged far-field buffer of a cascade of `spec`'s cells (0 without the
/// merge): 3 per cell and direction, at the most directions any cascade of `config` takes.
fn far_field_floats(config: &Config, spec: &GridSpec) -> u64 {
    if config.transport != Transport::Gather || config.cascades < 2 {
        return 0;
    }
    let d = (config.directions_for(spec, false) * crate::config::CASCADE_OUTER_DIRECTIONS)
        .min(crate::config::MAX_GATHER_DIRECTIONS);
    spec.cell_count() as u64 * d as u64 * 3
}

/// `(total, largest single allocation, whose)` bytes a backend may use.
pub(crate) type MemoryLimits = (u64, u64, &'static str);

/// Memory the CPU twin (`cpu`) or the OpenCL device may use, when known.
pub(crate) fn memory_limits(cpu: bool) -> Option<MemoryLimits> {
    match cpu {
        false => opencl_memory_limits().map(|(g, a)| (g, a, "the OpenCL device has")),
        true => {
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
/// `bounds` are the scene's (`Scene::bounds`): when they are finite and within range, so is
/// every vertex, and only the lights are looked at (one pass over the triangles per frame
/// is the bounds computation itself).
pub(crate) fn check_coords(scene: &Scene, bounds: (glam::Vec3, glam::Vec3)) -> Result<()> {
    let inside = |v: glam::Vec3| v.is_finite() && v.abs().max_element() <= grid::MAX_COORD;
    let vertices_ok = inside(bounds.0) && inside(bounds.1); // NaN bounds when a vertex is NaN
    for (i, t) in scene.triangles.iter().enumerate().filter(|_| !vertices_ok) {
        for (k, v) in t.v.iter().enumerate() {
            if !v.is_finite() || v.abs().max_element() > grid::MAX_COORD {
                return Err(Error::InvalidTriangle {
                    index: i,
                    msg: format!(
                        "vertex {k} {v} has a coordinate beyond ±{:e}, the pipeline's f32 range",
                        grid::MAX_COORD
                    ),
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
pub(crate) fn check_frame(
    scene: &Scene,
    bounds: (glam::Vec3, glam::Vec3),
    spec: &GridSpec,
    c: &Config,
    t: &Tuning,
    limits: Option<MemoryLimits>,
) -> Result<()> {
    let (lo, hi) = bounds;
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
    let est = estimate(c, t, scene, spec);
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
pub(crate) fn check_finite(data: &[f32], spec: &GridSpec, per_step: &[[f64; 3]]) -> Result<()> {
    if let Some(at) = first_non_finite(data, 12, spec) {
        return Err(Error::Overflow(non_finite_message("the output grid", at)));
    }
    if let Some(k) = per_step.iter().position(|f| f.iter().any(|v| !v.is_finite())) {
        return Err(Error::Overflow(format!("non-finite flux after propagation step {}", k + 1)));
    }
    Ok(())
}

/// [`check_finite`] for a grid's band 2 (15 values per cell, [`crate::ShGrid::band2`]).
pub(crate) fn check_finite_band2(band2: &[f32], spec: &GridSpec) -> Result<()> {
    match first_non_finite(band2, 15, spec) {
        Some(at) => Err(Error::Overflow(non_finite_band2_message("the output grid's band 2", at))),
        None => Ok(()),
    }
}

/// [`check_finite`] for a grid's two-sided cells ([`crate::Sides`]): names the cell and
/// side of the first non-finite value.
pub(crate) fn check_finite_sides(sides: &crate::Sides, spec: &GridSpec) -> Result<()> {
    for (values, per) in [(&sides.data, 12), (&sides.band2, 15)] {
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            let site = (i / per) as u32;
            // The two-sided cell and side the site belongs to.
            let (j, side) = (0..sides.len())
                .flat_map(|j| (0..2).map(move |k| (j, k)))
                .find(|&(j, k)| sides.sites[j][k] == site)
                .unwrap_or((0, 0));
            let cell = sides.slot.iter().position(|&s| s as usize == j).unwrap_or(0);
            let (nx, ny) = (spec.dims[0] as usize, spec.dims[1] as usize);
            return Err(Error::Overflow(format!(
                "non-finite value {} in the output grid's {} side of two-sided cell ({}, {}, {}), value {}",
                values[i],
                ["front", "back"][side],
                cell % nx,
                (cell / nx) % ny,
                cell / (nx * ny),
                i % per
            )));
        }
    }
    Ok(())
}

/// A non-finite value of a grid: the value, its cell `[x, y, z]` and its index within the
/// cell's values.
pub(crate) type NonFinite = (f32, [usize; 3], usize);

/// The first non-finite value of `values`, `per_cell` floats per cell of `spec` in the
/// grid's cell order (x fastest).
pub(crate) fn first_non_finite(values: &[f32], per_cell: usize, spec: &GridSpec) -> Option<NonFinite> {
    let i = values.iter().position(|v| !v.is_finite())?;
    let cell = i / per_cell;
    let (nx, ny) = (spec.dims[0] as usize, spec.dims[1] as usize);
    Some((values[i], [cell % nx, (cell / nx) % ny, cell / (nx * ny)], i % per_cell))
}

/// What a non-finite value `at` of bands 0–1 (12 per cell, [`first_non_finite`]) in `what`
/// is called in errors: its value, cell and coefficient (the index within the cell).
pub(crate) fn non_finite_message(what: &str, (v, [x, y, z], k): NonFinite) -> String {
    format!("non-finite value {v} in {what} at cell ({x}, {y}, {z}), coefficient {k}")
}

/// [`non_finite_message`] for band 2 (15 per cell, `[ch·5 + k − 4]`): coefficient and channel.
pub(crate) fn non_finite_band2_message(what: &str, (v, [x, y, z], j): NonFinite) -> String {
    format!("non-finite value {v} in {what} at cell ({x}, {y}, {z}), coefficient {} of channel {}", 4 + j % 5, j / 5)
}
