//! Stage 3 — propagation (`kernels/propagate.cl`; CPU twin `src/cpu/propagate.rs`).
//!
//! Each step pulls, into every destination cell, from its 6 neighbours through the 5
//! faces of the destination seen from each source centre: face flux
//! `Φ_f = Δω·I_src(ω_c)` (exact solid angles, no 1/(4π)), times the geometry volume's
//! transmittance `1 − B(−ω_c)` at the shared face when occlusion is on, re-emitted as
//! `(Φ_f/π)·lobe(face normal)`. Negative 2-band intensities follow the
//! [`EnergyPolicy`]. Ping-pong buffers; the output accumulates the injected grid
//! and every step.

use crate::cl::{kernel_args, launch, local_size, Cl, Kernel, StageEvents};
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

kernel_args! {
    /// `gv_faces`: the geometry volume averaged onto the light grid's faces.
    struct GvFacesArgs<'a> {
        gv: &'a Buffer<f32>,
        nx: i32,
        ny: i32,
        nz: i32,
        px: i32,
        py: i32,
        pc: u32,
        gvf: &'a Buffer<f32>,
    }
}
kernel_args! {
    /// `rescale_init` / `rescale_init_dir`: the energy policy's factors of the injected grid.
    struct RescaleInitArgs<'a> { g: &'a Buffer<f32>, nx: i32, px: i32, py: i32, pc: u32 }
}
kernel_args! {
    /// `propagate` / `propagate_dir`: one step, `src` to `dst`, added to `acc`.
    struct StepArgs<'a> {
        src: &'a Buffer<f32>,
        dst: &'a Buffer<f32>,
        acc: &'a Buffer<f32>,
        gvf: &'a Buffer<f32>,
        nx: i32,
        px: i32,
        py: i32,
        pc: u32,
        occlude: bool,
        policy: i32,
        stats: &'a Buffer<f32>,
        stat_off: u32,
    }
}
kernel_args! {
    /// `finalize`: radiance SH from the accumulation.
    struct FinalizeArgs<'a> {
        acc: &'a Buffer<f32>,
        nx: i32,
        ny: i32,
        px: i32,
        py: i32,
        pc: u32,
        cell: f32,
        limit: bool,
        out: &'a Buffer<f32>,
    }
}

/// Device side of the propagation stage.
pub(crate) struct ClPropagate {
    gv_faces: Kernel,
    /// `[notes' transport, directional transport]`, indexed by [`Propagation::Directional`].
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
    /// The buffers of grid `spec` for `steps` steps, the output with room for `rows` rows
    /// of 12 floats (its cells, and a gather's two-sided cells' sites:
    /// [`crate::gather::side_rows`]).
    pub fn new(cl: &Cl, spec: &GridSpec, steps: u32, rows: usize) -> Result<PropagateBuffers> {
        let pad = Padded::new(spec);
        Ok(PropagateBuffers {
            grids: [cl.buffer(pad.pc * 15)?, cl.buffer(pad.pc * 15)?],
            acc: cl.buffer(pad.pc * 12)?,
            gvf: cl.buffer(pad.pc * 12)?,
            stats: cl.buffer((steps as usize + 1) * pad.work_items() * 3)?,
            out: cl.buffer(rows.max(spec.cell_count()) * 12)?,
        })
    }
}

/// What propagation does with negative 2-band intensity towards a face
/// (`../shared/reference/lpv-notes.md` §4, "energy trap"). Frames always clamp and
/// rescale (decision 0008); the other policies exist at this stage level only, for the
/// tests that show the trap.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnergyPolicy {
    /// Negative face fluxes are clamped to 0 and each source cell's positive face fluxes
    /// are scaled so they sum to the flux its 2-band intensity carries (`2√π·c0`), so no
    /// step creates energy; the output grid is limited per cell to `|c₁| ≤ (√3/2)·c0`, the
    /// cone on which irradiance is non-negative for every normal (`c0` is left unchanged).
    ClampRescale,
    /// Clamp negative face fluxes to 0 and nothing else, as most implementations do.
    Clamp,
    /// Propagate signed values: conserves flux but transports negative light.
    Signed,
}

impl EnergyPolicy {
    /// The integer the kernels receive.
    pub fn id(self) -> i32 {
        match self {
            EnergyPolicy::Signed => 0,
            EnergyPolicy::Clamp => 1,
            EnergyPolicy::ClampRescale => 2,
        }
    }
}

/// The two propagating transports ([`crate::Transport::Directional`],
/// [`crate::Transport::Corrected`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Propagation {
    /// Re-emission along each face's direction with a sharpened evaluation (decision 0002).
    Directional,
    /// The notes' reprojection as a cosine lobe towards the face normal.
    Corrected,
}

impl Propagation {
    /// The propagation `transport` runs, `None` for the gather.
    pub fn of(transport: crate::Transport) -> Option<Propagation> {
        match transport {
            crate::Transport::Gather => None,
            crate::Transport::Directional => Some(Propagation::Directional),
            crate::Transport::Corrected => Some(Propagation::Corrected),
        }
    }
}

/// What one frame's propagation needs to know.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PropagateParams {
    /// Propagation steps.
    pub steps: u32,
    /// Geometry-volume occlusion on ([`crate::Tuning::occlusion`]).
    pub occlusion: bool,
    /// Occlusion on the first step too ([`crate::Tuning::occlusion_first_step`]).
    pub occlusion_first_step: bool,
    /// Negative-lobe policy ([`EnergyPolicy::ClampRescale`] in every frame).
    pub policy: EnergyPolicy,
    /// The transport.
    pub propagation: Propagation,
    /// The light's bounces ([`crate::Config::bounces`]): each after the first re-emitted
    /// from the scene's surfels and propagated again ([`crate::bounce`]).
    pub bounces: crate::Bounces,
}

impl PropagateParams {
    /// Whether finalize limits each channel's band 1 to `|c1| ≤ (√3/2)·c0`, so that the
    /// linear read is never negative: under [`EnergyPolicy::ClampRescale`] (the others
    /// output the unmodified projection).
    pub fn output_limited(&self) -> bool {
        self.policy == EnergyPolicy::ClampRescale
    }

    /// The parameters of a frame of `config` with `tuning` (`None` for the gather).
    pub fn from_config(c: &crate::Config, t: &crate::Tuning) -> Option<PropagateParams> {
        Some(PropagateParams {
            steps: c.steps,
            occlusion: t.occlusion,
            occlusion_first_step: t.occlusion_first_step,
            policy: EnergyPolicy::ClampRescale,
            propagation: Propagation::of(c.transport)?,
            bounces: c.bounces,
        })
    }
}

impl ClPropagate {
    pub fn new(cl: &Cl) -> Result<ClPropagate> {
        let p = cl.program("propagate", include_str!("../kernels/propagate.cl"))?;
        Ok(ClPropagate {
            gv_faces: cl.kernel::<GvFacesArgs>(&p, "gv_faces")?,
            rescale_init: [
                cl.kernel::<RescaleInitArgs>(&p, "rescale_init")?,
                cl.kernel::<RescaleInitArgs>(&p, "rescale_init_dir")?,
            ],
            propagate: [cl.kernel::<StepArgs>(&p, "propagate")?, cl.kernel::<StepArgs>(&p, "propagate_dir")?],
            finalize: cl.kernel::<FinalizeArgs>(&p, "finalize")?,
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
                &GvFacesArgs { gv, nx, ny, nz, px, py, pc, gvf: &bufs.gvf },
                "propagate",
                ev,
            )?;
        }
        let dir = (p.propagation == Propagation::Directional) as usize;
        if p.policy == EnergyPolicy::ClampRescale {
            launch(
                cl,
                &self.rescale_init[dir],
                &[pad.nvx, pad.ny, pad.nz],
                Some(&[pad.nvx, local_size(pad.ny, 4), 1]),
                &RescaleInitArgs { g: &bufs.grids[0], nx, px, py, pc },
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
                &StepArgs {
                    src,
                    dst,
                    acc: &bufs.acc,
                    gvf: &bufs.gvf,
                    nx,
                    px,
                    py,
                    pc,
                    occlude: occludes(step, p.occlusion, p.occlusion_first_step),
                    policy: p.policy.id(),
                    stats: &bufs.stats,
                    stat_off: (step as usize * pad.work_items() * 3) as u32,
                },
                "propagate",
                ev,
            )?;
        }
        launch(
            cl,
            &self.finalize,
            &[pad.nx, pad.ny, pad.nz],
            Some(&[local_size(pad.nx, 64), 1, 1]),
            &FinalizeArgs {
                acc: &bufs.acc,
                nx,
                ny,
                px,
                py,
                pc,
                cell: spec.cell_size,
                limit: p.output_limited(),
                out: &bufs.out,
            },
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
