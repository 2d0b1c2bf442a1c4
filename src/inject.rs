//! Stage 2 — injection of VPLs and of the geometry volume (`kernels/inject.cl`; CPU twin
//! `src/cpu/inject.rs`).
//!
//! Each RSM texel that holds a VPL adds `(Φ/π)·lobe(n)` per colour to the light-grid
//! cell containing `p + o·s·n` ([`vpl_offset`]); every texel that sees geometry adds the exact 2-band
//! projection of its blocking function `min(1, A⟨n,ω⟩₊/s²)` to the geometry-volume cell
//! (offset by half a cell) containing `p`, and its two-sided opacity tensor
//! `(A/s²)·n nᵀ` with its offset moment `(A/s²)·h·n` to the light cell containing `p`
//! (the gather's occluders, [`Injected::occ`]). Deterministic by privatisation: a fixed
//! number [`INJECT_GRIDS`] of private grids, each filled sequentially from a fixed texel
//! range, then summed in a fixed order: the CPU devices' scatter (decision 0007).
//!
//! The other injection, [`crate::Injection::Atomic`] (for GPUs, where 2 work-items would
//! carry every VPL): one work-item per texel adds every contribution with `atom_add` as
//! int64 fixed point (`inject_atomic`), at scales chosen per frame on the device from the
//! brightest VPL and the largest surfel ([`fixed_scale`]), then `resolve_*` converts the
//! sums to floats in the same layout. Integer sums are associative, so it is
//! deterministic for any schedule; it differs from the privatised float sums by the
//! rounding of each contribution to its scale ([`FIXED_POINT_BITS`]).

use crate::cl::{kernel_args, launch, local_size, Cl, Kernel, StageEvents};
use crate::error::Result;
use crate::grid::GridSpec;
use crate::propagate::Padded;
use crate::rsm::RsmBuffers;
pub use crate::sh::OCC_FLOATS;

/// How far along its normal a VPL is placed (cells) for propagation: half
/// a cell, so that its light starts propagating from in front of its surface.
pub const VPL_OFFSET_PROPAGATION: f32 = 0.5;
/// How far along its normal a VPL is placed (cells) for the gather: its own surface's cell
/// (the 0.02 keeps a surface on a cell face from landing behind itself by rounding), where
/// the gather's plane of that cell emits it (`kernels/gather.cl`; decision 0017).
pub const VPL_OFFSET_GATHER: f32 = 0.02;

/// The VPL offset (cells along the normal) that the gather (`gather`) or propagation
/// injects with.
pub fn vpl_offset(gather: bool) -> f32 {
    if gather {
        VPL_OFFSET_GATHER
    } else {
        VPL_OFFSET_PROPAGATION
    }
}
use ocl::Buffer;

/// `inject_bounds` work-items (partial maxima) of the atomic injection.
pub const BOUND_PARTS: usize = 64;

/// The atomic injection's fixed point: a quantity whose every contribution is at most `B`
/// in magnitude, over `n` texels, is summed in units of `2^-e` with `n·B·2^e < 2^62`
/// ([`fixed_scale`]), so no partial sum can reach `2^62` whatever the order (overflow is
/// still checked and reported as [`crate::Error::Overflow`]); each contribution is rounded
/// to the nearest unit, an absolute error ≤ `2^-(e+1)`, i.e. a relative error ≤ `n/2^63`
/// of the largest contribution (3·10⁻¹⁴ for 262 144 texels).
pub const FIXED_POINT_BITS: u32 = 62;

/// The fixed-point scale `2^(62 − e)` for `count` contributions of magnitude ≤ `bound`,
/// `count·bound < 2^e` (`count·bound` clamped to ≥ 2⁻⁶⁰); mirrors the kernel's
/// `fixed_scale` (`frexp`/`ldexp`, exact powers of two).
pub fn fixed_scale(count: f32, bound: f32) -> f32 {
    let x = (count * bound).max(f32::from_bits((127 - 60) << 23));
    // frexp: x = m·2^e, m ∈ [0.5, 1); x is normal here.
    let e = ((x.to_bits() >> 23) & 0xff) as i32 - 126;
    let k = FIXED_POINT_BITS as i32 - e;
    f32::from_bits(((k + 127) as u32) << 23)
}

/// Number of private grids (and injecting work-items). Fixed, not the thread count, so
/// the float sums — and the grid — are the same on every machine and thread count.
pub const INJECT_GRIDS: usize = 2;

/// Per-grid counters and flux sums the inject kernel reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct InjectCounts {
    /// Per private grid: `[vpls, vpls_outside, gv_texels_outside, overflow flag]` (the
    /// atomic injection fills grid 0's and sets the flag when a fixed-point sum wrapped).
    pub counters: Vec<u32>,
    /// Per private grid: `[rsm flux rgb, injected flux rgb, 0, 0]` (Kahan sums, W).
    pub sums: Vec<f32>,
}

impl InjectCounts {
    /// Whether the atomic injection's fixed-point sums overflowed (its flag in the first
    /// grid's `counters[3]`; always 0 for the privatised injection).
    pub fn overflowed(&self) -> bool {
        self.counters.get(3).is_some_and(|&c| c != 0)
    }

    /// `(vpl_count, vpls_outside, rsm_flux, injected_flux)` summed over grids in order.
    pub fn totals(&self) -> (u64, u64, [f64; 3], [f64; 3]) {
        let mut v = (0u64, 0u64, [0f64; 3], [0f64; 3]);
        for c in self.counters.chunks_exact(4) {
            v.0 += c[0] as u64;
            v.1 += c[1] as u64;
        }
        for s in self.sums.chunks_exact(8) {
            for ch in 0..3 {
                v.2[ch] += s[ch] as f64;
                v.3[ch] += s[3 + ch] as f64;
            }
        }
        v
    }
}

/// Texels per private grid.
pub fn texels_per_grid(texels: usize) -> usize {
    texels.div_ceil(INJECT_GRIDS).max(1)
}

/// Device side of the injection stage.
pub(crate) struct ClInject {
    inject: Kernel,
    reduce_light: Kernel,
    reduce_private: Kernel,
    bounds: Kernel,
    scale: Kernel,
    atomic: Kernel,
    resolve_light: Kernel,
    resolve_fixed: Kernel,
    resolve_sums: Kernel,
}

/// The atomic injection's int64 accumulators and scales.
struct FixedBuffers {
    light: Buffer<u64>,
    gv: Buffer<u64>,
    occ: Buffer<u64>,
    sums: Buffer<u64>,
    parts: Buffer<f32>,
    scales: Buffer<f32>,
}

/// Device buffers of the injection stage.
pub(crate) struct InjectBuffers {
    lgrids: Buffer<f32>,
    gvgrids: Buffer<f32>,
    occgrids: Buffer<f32>,
    pub counters: Buffer<u32>,
    pub sums: Buffer<f32>,
    /// The summed geometry volume, 4 coefficients per GV cell.
    pub gv: Buffer<f32>,
    /// The summed occluders, [`OCC_FLOATS`] per light cell ([`Injected::occ`]).
    pub occ: Buffer<f32>,
    /// The atomic injection's accumulators, allocated by its first frame.
    fixed: Option<FixedBuffers>,
}

impl InjectBuffers {
    /// The buffers of `spec`'s injection; with `atomic` also the fixed-point accumulators
    /// of [`ClInject::enqueue_atomic`].
    pub fn new(cl: &Cl, spec: &GridSpec, atomic: bool) -> Result<InjectBuffers> {
        let (cells, ngv) = (spec.cell_count(), gv_cells(spec));
        let fixed = if atomic {
            Some(FixedBuffers {
                light: cl.buffer(cells * 12)?,
                gv: cl.buffer(ngv * 4)?,
                occ: cl.buffer(cells * OCC_FLOATS)?,
                sums: cl.buffer(8)?,
                parts: cl.buffer(BOUND_PARTS * 2)?,
                scales: cl.buffer(4)?,
            })
        } else {
            None
        };
        Ok(InjectBuffers {
            lgrids: cl.buffer(INJECT_GRIDS * spec.cell_count() * 12)?,
            gvgrids: cl.buffer(INJECT_GRIDS * ngv * 4)?,
            occgrids: cl.buffer(INJECT_GRIDS * spec.cell_count() * OCC_FLOATS)?,
            counters: cl.buffer(INJECT_GRIDS * 4)?,
            sums: cl.buffer(INJECT_GRIDS * 8)?,
            gv: cl.buffer(ngv * 4)?,
            occ: cl.buffer(spec.cell_count() * OCC_FLOATS)?,
            fixed,
        })
    }

    pub fn download_counts(&self, cl: &Cl) -> Result<InjectCounts> {
        Ok(InjectCounts {
            counters: cl.download(&self.counters, INJECT_GRIDS * 4)?,
            sums: cl.download(&self.sums, INJECT_GRIDS * 8)?,
        })
    }
}

/// Cells of the geometry volume: `(nx+1)(ny+1)(nz+1)`, centred at the light grid's corners.
pub fn gv_cells(spec: &GridSpec) -> usize {
    spec.dims.iter().map(|&d| d as usize + 1).product()
}

kernel_args! {
    /// `inject`: the privatised scatter, one work-item per private grid.
    struct InjectArgs<'a> {
        pos_area: &'a Buffer<f32>,
        nrm_flag: &'a Buffer<f32>,
        flux: &'a Buffer<f32>,
        ntex: u32,
        per: u32,
        ox: f32,
        oy: f32,
        oz: f32,
        cell: f32,
        voff: f32,
        nx: i32,
        ny: i32,
        nz: i32,
        lgrids: &'a Buffer<f32>,
        gvgrids: &'a Buffer<f32>,
        occgrids: &'a Buffer<f32>,
        counters: &'a Buffer<u32>,
        sums: &'a Buffer<f32>,
    }
}
kernel_args! {
    /// `reduce_light`: the private light grids summed into the padded grid.
    struct ReduceLightArgs<'a> {
        lgrids: &'a Buffer<f32>,
        ngrids: u32,
        nx: i32,
        ny: i32,
        nz: i32,
        px: i32,
        py: i32,
        pc: u32,
        cur: &'a Buffer<f32>,
        acc: &'a Buffer<f32>,
        stats: &'a Buffer<f32>,
    }
}
kernel_args! {
    /// `reduce_private`: private grids summed in grid order.
    struct ReducePrivateArgs<'a> { src: &'a Buffer<f32>, ngrids: u32, n: u32, dst: &'a Buffer<f32> }
}
kernel_args! {
    /// `inject_bounds`: strided maxima of the contributions (atomic scatter).
    struct BoundsArgs<'a> {
        pos_area: &'a Buffer<f32>,
        nrm_flag: &'a Buffer<f32>,
        flux: &'a Buffer<f32>,
        ntex: u32,
        inv_s2: f32,
        part: &'a Buffer<f32>,
    }
}
kernel_args! {
    /// `inject_scale`: the fixed-point scale of every quantity.
    struct ScaleArgs<'a> {
        part: &'a Buffer<f32>,
        nparts: u32,
        ntex: u32,
        scales: &'a Buffer<f32>,
        counters: &'a Buffer<u32>,
    }
}
kernel_args! {
    /// `inject_atomic`: one work-item per texel, int64 `atom_add`.
    struct AtomicArgs<'a> {
        pos_area: &'a Buffer<f32>,
        nrm_flag: &'a Buffer<f32>,
        flux: &'a Buffer<f32>,
        ntex: u32,
        ox: f32,
        oy: f32,
        oz: f32,
        cell: f32,
        voff: f32,
        nx: i32,
        ny: i32,
        nz: i32,
        scales: &'a Buffer<f32>,
        lfix: &'a Buffer<u64>,
        gvfix: &'a Buffer<u64>,
        occfix: &'a Buffer<u64>,
        sumfix: &'a Buffer<u64>,
        counters: &'a Buffer<u32>,
    }
}
kernel_args! {
    /// `resolve_light`: the fixed-point light grid to floats in the padded layout.
    struct ResolveLightArgs<'a> {
        lfix: &'a Buffer<u64>,
        scales: &'a Buffer<f32>,
        nx: i32,
        ny: i32,
        nz: i32,
        px: i32,
        py: i32,
        pc: u32,
        cur: &'a Buffer<f32>,
        acc: &'a Buffer<f32>,
        stats: &'a Buffer<f32>,
    }
}
kernel_args! {
    /// `resolve_fixed`: one fixed-point quantity (`which`: its scale) to floats.
    struct ResolveFixedArgs<'a> {
        src: &'a Buffer<u64>,
        n: u32,
        scales: &'a Buffer<f32>,
        which: u32,
        dst: &'a Buffer<f32>,
    }
}
kernel_args! {
    /// `resolve_sums`: the flux sums to floats.
    struct ResolveSumsArgs<'a> { sumfix: &'a Buffer<u64>, scales: &'a Buffer<f32>, sums: &'a Buffer<f32> }
}

impl ClInject {
    pub fn new(cl: &Cl) -> Result<ClInject> {
        let p = cl.program("inject", include_str!("../kernels/inject.cl"))?;
        Ok(ClInject {
            inject: cl.kernel::<InjectArgs>(&p, "inject")?,
            reduce_light: cl.kernel::<ReduceLightArgs>(&p, "reduce_light")?,
            reduce_private: cl.kernel::<ReducePrivateArgs>(&p, "reduce_private")?,
            bounds: cl.kernel::<BoundsArgs>(&p, "inject_bounds")?,
            scale: cl.kernel::<ScaleArgs>(&p, "inject_scale")?,
            atomic: cl.kernel::<AtomicArgs>(&p, "inject_atomic")?,
            resolve_light: cl.kernel::<ResolveLightArgs>(&p, "resolve_light")?,
            resolve_fixed: cl.kernel::<ResolveFixedArgs>(&p, "resolve_fixed")?,
            resolve_sums: cl.kernel::<ResolveSumsArgs>(&p, "resolve_sums")?,
        })
    }

    /// Enqueues clear → inject → reduce, VPLs placed `voff` cells along their normals
    /// ([`vpl_offset`]): the injected grid lands in planes 0..14 of `cur` (with rescale
    /// factors) and 0..11 of `acc`, its flux partials in `stats`.
    #[allow(clippy::too_many_arguments)]
    pub fn enqueue(
        &self,
        cl: &Cl,
        rsm: &RsmBuffers,
        spec: &GridSpec,
        pad: &Padded,
        voff: f32,
        bufs: &InjectBuffers,
        cur: &Buffer<f32>,
        acc: &Buffer<f32>,
        stats: &Buffer<f32>,
        ev: &mut StageEvents,
    ) -> Result<()> {
        cl.zero(&bufs.lgrids)?;
        cl.zero(&bufs.gvgrids)?;
        cl.zero(&bufs.occgrids)?;
        let [nx, ny, nz] = spec.dims.map(|d| d as i32);
        let o = spec.origin;
        launch(
            cl,
            &self.inject,
            &[INJECT_GRIDS],
            Some(&[1]),
            &InjectArgs {
                pos_area: &rsm.pos_area,
                nrm_flag: &rsm.nrm_flag,
                flux: &rsm.flux,
                ntex: rsm.texels as u32,
                per: texels_per_grid(rsm.texels) as u32,
                ox: o.x,
                oy: o.y,
                oz: o.z,
                cell: spec.cell_size,
                voff,
                nx,
                ny,
                nz,
                lgrids: &bufs.lgrids,
                gvgrids: &bufs.gvgrids,
                occgrids: &bufs.occgrids,
                counters: &bufs.counters,
                sums: &bufs.sums,
            },
            "inject",
            ev,
        )?;
        launch(
            cl,
            &self.reduce_light,
            &[pad.nvx, pad.ny, pad.nz],
            Some(&[pad.nvx, local_size(pad.ny, 4), 1]),
            &ReduceLightArgs {
                lgrids: &bufs.lgrids,
                ngrids: INJECT_GRIDS as u32,
                nx,
                ny,
                nz,
                px: pad.px as i32,
                py: pad.py as i32,
                pc: pad.pc as u32,
                cur,
                acc,
                stats,
            },
            "inject",
            ev,
        )?;
        let mut reduce = |src: &Buffer<f32>, n: usize, dst: &Buffer<f32>| {
            launch(
                cl,
                &self.reduce_private,
                &[n.div_ceil(64) * 64],
                Some(&[64]),
                &ReducePrivateArgs { src, ngrids: INJECT_GRIDS as u32, n: n as u32, dst },
                "inject",
                ev,
            )
        };
        reduce(&bufs.gvgrids, gv_cells(spec) * 4, &bufs.gv)?;
        reduce(&bufs.occgrids, spec.cell_count() * OCC_FLOATS, &bufs.occ)
    }

    /// [`ClInject::enqueue`] with the atomic scatter ([`crate::Injection::Atomic`]): the same
    /// outputs in the same buffers (counters and sums in private grid 0's slots, the
    /// overflow flag in `counters[3]`), from int64 fixed-point sums.
    #[allow(clippy::too_many_arguments)]
    pub fn enqueue_atomic(
        &self,
        cl: &Cl,
        rsm: &RsmBuffers,
        spec: &GridSpec,
        pad: &Padded,
        voff: f32,
        bufs: &InjectBuffers,
        cur: &Buffer<f32>,
        acc: &Buffer<f32>,
        stats: &Buffer<f32>,
        ev: &mut StageEvents,
    ) -> Result<()> {
        let (cells, ngv) = (spec.cell_count(), gv_cells(spec));
        let fx = bufs
            .fixed
            .as_ref()
            .ok_or_else(|| crate::Error::Config("atomic injection: buffers allocated without it".into()))?;
        for b in [&fx.light, &fx.gv, &fx.occ, &fx.sums] {
            cl.zero(b)?;
        }
        cl.zero(&bufs.counters)?;
        cl.zero(&bufs.sums)?;
        let [nx, ny, nz] = spec.dims.map(|d| d as i32);
        let o = spec.origin;
        let ntex = rsm.texels as u32;
        let inv_s2 = 1.0 / (spec.cell_size * spec.cell_size);
        let bounds = BoundsArgs {
            pos_area: &rsm.pos_area,
            nrm_flag: &rsm.nrm_flag,
            flux: &rsm.flux,
            ntex,
            inv_s2,
            part: &fx.parts,
        };
        launch(cl, &self.bounds, &[BOUND_PARTS], Some(&[1]), &bounds, "inject", ev)?;
        let scale = ScaleArgs {
            part: &fx.parts,
            nparts: BOUND_PARTS as u32,
            ntex,
            scales: &fx.scales,
            counters: &bufs.counters,
        };
        launch(cl, &self.scale, &[1], Some(&[1]), &scale, "inject", ev)?;
        launch(
            cl,
            &self.atomic,
            &[(rsm.texels.max(1)).div_ceil(64) * 64],
            Some(&[64]),
            &AtomicArgs {
                pos_area: &rsm.pos_area,
                nrm_flag: &rsm.nrm_flag,
                flux: &rsm.flux,
                ntex,
                ox: o.x,
                oy: o.y,
                oz: o.z,
                cell: spec.cell_size,
                voff,
                nx,
                ny,
                nz,
                scales: &fx.scales,
                lfix: &fx.light,
                gvfix: &fx.gv,
                occfix: &fx.occ,
                sumfix: &fx.sums,
                counters: &bufs.counters,
            },
            "inject",
            ev,
        )?;
        launch(
            cl,
            &self.resolve_light,
            &[pad.nvx, pad.ny, pad.nz],
            Some(&[pad.nvx, local_size(pad.ny, 4), 1]),
            &ResolveLightArgs {
                lfix: &fx.light,
                scales: &fx.scales,
                nx,
                ny,
                nz,
                px: pad.px as i32,
                py: pad.py as i32,
                pc: pad.pc as u32,
                cur,
                acc,
                stats,
            },
            "inject",
            ev,
        )?;
        for (src, n, which, dst) in [(&fx.gv, ngv * 4, 1u32, &bufs.gv), (&fx.occ, cells * OCC_FLOATS, 2, &bufs.occ)] {
            let args = ResolveFixedArgs { src, n: n as u32, scales: &fx.scales, which, dst };
            launch(cl, &self.resolve_fixed, &[n.div_ceil(64) * 64], Some(&[64]), &args, "inject", ev)?;
        }
        let sums = ResolveSumsArgs { sumfix: &fx.sums, scales: &fx.scales, sums: &bufs.sums };
        launch(cl, &self.resolve_sums, &[1], Some(&[1]), &sums, "inject", ev)
    }
}

/// The injected grid in the propagation layout, plus everything the frame reports.
pub struct Injected {
    /// Planes 0..11 intensity SH, 12..14 zero (the rescale factors propagation fills; padded
    /// SoA, see [`Padded`]).
    pub cur: Vec<f32>,
    /// Planes 0..11: the accumulation buffer, initialised with the injected grid.
    pub acc: Vec<f32>,
    /// Geometry volume, 4 coefficients per GV cell (`(nx+1)(ny+1)(nz+1)` cells).
    pub gv: Vec<f32>,
    /// Occluders of each light cell, [`OCC_FLOATS`] per cell ([`crate::GridSpec::index`]
    /// order): the two-sided opacity tensor `Σ (A/s²)·n nᵀ` of its surfels (`xx yy zz xy xz
    /// yz`), then `Σ (A/s²)·h·n` (`h`: the surfel's signed distance from the cell centre
    /// along `n`, cells); read by the gather.
    pub occ: Vec<f32>,
    /// Flux partials of the injected grid, 3 per propagation work-item.
    pub stats: Vec<f32>,
    /// Counters and sums per private grid.
    pub counts: InjectCounts,
}
