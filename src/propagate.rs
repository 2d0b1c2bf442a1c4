//! Stage 3 — propagation (`kernels/propagate.cl`; CPU twin `src/cpu/propagate.rs`).
//!
//! Each step gathers, for every destination cell, from its 6 neighbours through the 5
//! faces of the destination seen from each source centre: face flux
//! `Φ_f = Δω·I_src(ω_c)` (exact solid angles, no 1/(4π)), times the geometry volume's
//! transmittance `1 − B(−ω_c)` at the shared face when occlusion is on, re-emitted as
//! `(Φ_f/π)·lobe(face normal)`. Negative 2-band intensities follow the
//! [`crate::EnergyPolicy`]. Ping-pong buffers; the output accumulates the injected grid
//! and every step.

use crate::cl::{launch, local_size, Arg, Cl, Kernel, StageEvents};
use crate::error::Result;
use crate::grid::GridSpec;
use ocl::Buffer;

/// Padded structure-of-arrays layout of the propagation buffers: plane `k` holds
/// `px·py·pz` floats, cell `(x, y, z)` at `((z+1)·py + (y+1))·px + (x+1)`, with a zero
/// halo; `px` leaves room for whole 16-cell rows (`nvx` work-items per row).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Padded {
    /// Grid cells along x, y, z.
    pub nx: usize,
    /// See `nx`.
    pub ny: usize,
    /// See `nx`.
    pub nz: usize,
    /// Work-items per row (16 cells each).
    pub nvx: usize,
    /// Padded row length.
    pub px: usize,
    /// Padded rows per slice.
    pub py: usize,
    /// Padded slices.
    pub pz: usize,
    /// Floats per plane.
    pub pc: usize,
}

impl Padded {
    /// The layout for `spec`.
    pub fn new(spec: &GridSpec) -> Padded {
        let [nx, ny, nz] = spec.dims.map(|d| d as usize);
        let nvx = nx.div_ceil(16);
        let (px, py, pz) = (nvx * 16 + 2, ny + 2, nz + 2);
        Padded { nx, ny, nz, nvx, px, py, pz, pc: px * py * pz }
    }

    /// Offset of cell `(x, y, z)` within a plane (`x` may be `nx`, `y` may be `ny`…).
    pub fn index(&self, x: usize, y: usize, z: usize) -> usize {
        ((z + 1) * self.py + (y + 1)) * self.px + (x + 1)
    }

    /// Propagation work-items per step.
    pub fn work_items(&self) -> usize {
        self.nvx * self.ny * self.nz
    }
}

/// Whether step `step` (1-based) applies occlusion.
pub fn occludes(step: u32, occlusion: bool, first_step: bool) -> bool {
    occlusion && (step > 1 || first_step)
}

/// Device side of the propagation stage.
pub(crate) struct ClPropagate {
    gv_faces: Kernel,
    /// `[notes' transport, directional transport]`, indexed by `Formulation::directional`.
    rescale_init: [Kernel; 2],
    /// See `rescale_init`.
    propagate: [Kernel; 2],
    finalize: Kernel,
}

/// Device buffers of the propagation stage.
pub(crate) struct PropagateBuffers {
    /// Ping-pong grids, 15 planes each (12 SH + 3 rescale factors; the directional
    /// transport uses plane 12 only, for the channel sum, and leaves 13..14 as they were).
    pub grids: [Buffer<f32>; 2],
    /// Accumulated intensity, 12 planes.
    pub acc: Buffer<f32>,
    /// Face-averaged geometry volume, 12 planes.
    pub gvf: Buffer<f32>,
    /// Flux partials: `(steps + 1) × work_items × 3`.
    pub stats: Buffer<f32>,
    /// Output radiance SH, 12 floats per cell.
    pub out: Buffer<f32>,
}

impl PropagateBuffers {
    pub fn new(cl: &Cl, spec: &GridSpec, steps: u32) -> Result<PropagateBuffers> {
        let pad = Padded::new(spec);
        Ok(PropagateBuffers {
            grids: [cl.buffer(pad.pc * 15)?, cl.buffer(pad.pc * 15)?],
            acc: cl.buffer(pad.pc * 12)?,
            gvf: cl.buffer(pad.pc * 12)?,
            stats: cl.buffer((steps as usize + 1) * pad.work_items() * 3)?,
            out: cl.buffer(spec.cell_count() * 12)?,
        })
    }
}

/// What one frame's propagation needs to know.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PropagateParams {
    /// Propagation steps.
    pub steps: u32,
    /// Geometry-volume occlusion on.
    pub occlusion: bool,
    /// Occlusion on the first step too.
    pub occlusion_first_step: bool,
    /// [`crate::EnergyPolicy`] as the kernels' integer.
    pub policy: i32,
    /// Radiometric chain.
    pub formulation: crate::config::Formulation,
    /// Finalize limits each channel's band 1 to `|c1| ≤ (√3/2)·c0` (under the
    /// [`crate::EnergyPolicy::ClampRescale`] policy only), so that the linear read is never
    /// negative; `false` outputs the unmodified projection ([`crate::Config::limit_output`]).
    pub limit_output: bool,
    /// The gather's settings (used by [`crate::Formulation::Gather`] only).
    pub gather: crate::config::GatherParams,
}

impl PropagateParams {
    /// Whether finalize limits band 1: [`PropagateParams::limit_output`] under the rescale
    /// policy.
    pub fn output_limited(&self) -> bool {
        self.limit_output && self.policy == crate::EnergyPolicy::ClampRescale.id()
    }

    /// The parameters `config` implies for grid `spec`, the outermost cascade (which
    /// resolves [`crate::Config::directions_for`] and
    /// [`crate::Config::cascade_directions_for`]).
    pub fn from_config(c: &crate::Config, spec: &GridSpec) -> PropagateParams {
        let gather = c.formulation == crate::config::Formulation::Gather;
        PropagateParams {
            // The gather has no propagation steps: only the injected grid's flux is reported.
            steps: if gather { 0 } else { c.steps },
            occlusion: c.occlusion,
            occlusion_first_step: c.occlusion_first_step,
            policy: match c.formulation {
                crate::config::Formulation::Directional
                | crate::config::Formulation::Corrected
                | crate::config::Formulation::Gather => c.energy_policy.id(),
                crate::config::Formulation::Crytek2009 => crate::EnergyPolicy::Clamp.id(),
            },
            formulation: c.formulation,
            limit_output: c.limit_output,
            gather: crate::config::GatherParams {
                directions: c.directions_for(spec),
                levels: c.gather_levels,
                switch_cells: c.gather_switch_cells,
                occlusion: c.occlusion,
                planar: if c.gather_planes { crate::sh::GATHER_PLANAR } else { 2.0 },
                scene_occluders: c.gather_scene_occluders,
                bands: c.bands,
                merge: c.cascade_merge,
                footprint_planes: c.cascade_planes,
                rotation: c.gather_rotation,
                cascade_directions: std::array::from_fn(|k| if k < c.cascades as usize { c.cascade_directions_for(k, spec) } else { 0 }),
            },
        }
    }
}

impl ClPropagate {
    pub fn new(cl: &Cl) -> Result<ClPropagate> {
        let p = cl.program("propagate", include_str!("../kernels/propagate.cl"))?;
        Ok(ClPropagate {
            gv_faces: cl.kernel(&p, "gv_faces")?,
            rescale_init: [cl.kernel(&p, "rescale_init")?, cl.kernel(&p, "rescale_init_dir")?],
            propagate: [cl.kernel(&p, "propagate")?, cl.kernel(&p, "propagate_dir")?],
            finalize: cl.kernel(&p, "finalize")?,
        })
    }

    /// Enqueues GV faces → `steps` ping-pong steps → finalize. Expects the injected grid
    /// in `bufs.grids[0]` and `bufs.acc`, the geometry volume in `gv`.
    pub fn enqueue(
        &self,
        cl: &Cl,
        spec: &GridSpec,
        gv: &Buffer<f32>,
        bufs: &PropagateBuffers,
        p: &PropagateParams,
        ev: &mut StageEvents,
    ) -> Result<()> {
        let pad = Padded::new(spec);
        let [nx, ny, nz] = [pad.nx as i32, pad.ny as i32, pad.nz as i32];
        let (px, py, pc) = (pad.px as i32, pad.py as i32, pad.pc as u32);
        if p.occlusion {
            launch(
                cl,
                &self.gv_faces,
                &[pad.nx + 1, pad.ny + 1, pad.nz + 1],
                Some(&[local_size(pad.nx + 1, 64), 1, 1]),
                &[Arg::F(gv), Arg::I32(nx), Arg::I32(ny), Arg::I32(nz), Arg::I32(px), Arg::I32(py), Arg::U32(pc), Arg::F(&bufs.gvf)],
                "propagate",
                ev,
            )?;
        }
        let dir = p.formulation.directional() as usize;
        if p.policy == crate::EnergyPolicy::ClampRescale.id() {
            launch(
                cl,
                &self.rescale_init[dir],
                &[pad.nvx, pad.ny, pad.nz],
                Some(&[pad.nvx, local_size(pad.ny, 4), 1]),
                &[Arg::F(&bufs.grids[0]), Arg::I32(nx), Arg::I32(px), Arg::I32(py), Arg::U32(pc)],
                "propagate",
                ev,
            )?;
        }
        for step in 1..=p.steps {
            let (src, dst) = (&bufs.grids[(step as usize + 1) % 2], &bufs.grids[step as usize % 2]);
            launch(
                cl,
                &self.propagate[dir],
                &[pad.nvx, pad.ny, pad.nz],
                // (N/16, 4, 1): the shape pocl-limits.md §7 measured fastest.
                Some(&[pad.nvx, local_size(pad.ny, 4), 1]),
                &[
                    Arg::F(src),
                    Arg::F(dst),
                    Arg::F(&bufs.acc),
                    Arg::F(&bufs.gvf),
                    Arg::I32(nx),
                    Arg::I32(px),
                    Arg::I32(py),
                    Arg::U32(pc),
                    Arg::I32(occludes(step, p.occlusion, p.occlusion_first_step) as i32),
                    Arg::I32(p.policy),
                    Arg::F32(p.formulation.face_scale()),
                    Arg::F(&bufs.stats),
                    Arg::U32((step as usize * pad.work_items() * 3) as u32),
                ],
                "propagate",
                ev,
            )?;
        }
        launch(
            cl,
            &self.finalize,
            &[pad.nx, pad.ny, pad.nz],
            Some(&[local_size(pad.nx, 64), 1, 1]),
            &[
                Arg::F(&bufs.acc),
                Arg::I32(nx),
                Arg::I32(ny),
                Arg::I32(px),
                Arg::I32(py),
                Arg::U32(pc),
                Arg::F32(spec.cell_size),
                Arg::I32(p.output_limited() as i32),
                Arg::F32(p.formulation.out_scale()),
                Arg::F(&bufs.out),
            ],
            "finalize",
            ev,
        )
    }
}

/// The result of a propagation run: the last step's grid, the accumulation, the
/// finalized output and the flux partials of every grid (slot 0 = injected).
#[derive(Clone, Debug, PartialEq)]
pub struct Propagated {
    /// Last grid (15 planes, padded SoA); the injected grid after 0 steps.
    pub last: Vec<f32>,
    /// Accumulated intensity (12 planes, padded SoA).
    pub acc: Vec<f32>,
    /// Radiance SH, 12 per cell ([`crate::ShGrid::data`] layout).
    pub out: Vec<f32>,
    /// Flux partials, `(steps + 1) × work_items × 3`.
    pub stats: Vec<f32>,
}

/// Flux (W, RGB) of each grid in a propagation's partials (slot 0 = injected).
pub fn flux_per_grid(stats: &[f32], pad: &Padded) -> Vec<[f64; 3]> {
    stats
        .chunks_exact(pad.work_items() * 3)
        .map(|s| {
            let mut f = [0f64; 3];
            for w in s.chunks_exact(3) {
                for c in 0..3 {
                    f[c] += w[c] as f64;
                }
            }
            f
        })
        .collect()
}
