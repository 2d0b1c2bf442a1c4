//! Stage 3 of [`crate::Formulation::Gather`] — the gather transport (`kernels/gather.cl`;
//! CPU twin `src/cpu/gather.rs`), in place of propagation.
//!
//! Every cell gathers the radiance arriving at its centre from [`directions`]: a ray per
//! direction is marched cell by cell through the injected VPL intensity grid (emission)
//! and the two-sided opacity grid [`crate::inject::Injected::occ`] (absorption), and the
//! radiance it brings is projected onto 2-band SH. The result is the grid directly
//! (radiance SH, W/m²/sr, [`crate::ShGrid::data`] layout): the first-collision field of
//! the VPLs, which is what the oracle (`lpv oracle`) computes exactly from the geometry.
//! Why it replaces propagation for the default, measured: docs/ACCURACY.md.

use crate::cl::{launch, local_size, Arg, Cl, Kernel, StageEvents};
pub use crate::config::GatherParams;
use crate::error::Result;
use crate::grid::GridSpec;
use crate::propagate::Padded;
use ocl::Buffer;

/// Floats per entry of the direction table: `u` (xyz, the way the ray looks), 0, then
/// `Y_k(−u)·4π/D` for k = 0..3 (the projection weights of light travelling `−u`).
pub const DIRECTION_FLOATS: usize = 8;
/// Floats per cell of the gather's per-cell record (`gather_prep`): emission `a`, `b` (RGB),
/// direction `d`, opacity tensor (6), padding.
pub const RECORD_FLOATS: usize = 16;

/// Dims of mip level `l` of a grid of `dims` cells: `ceil(d / 2^l)` per axis.
pub fn level_dims(dims: [u32; 3], l: u32) -> [i32; 3] {
    dims.map(|d| d.div_ceil(1 << l) as i32)
}

/// Offset (in cells) of each of `levels` levels in the record pyramid, and the total.
pub fn level_offsets(dims: [u32; 3], levels: u32) -> (Vec<usize>, usize) {
    let mut off = Vec::with_capacity(levels as usize);
    let mut total = 0usize;
    for l in 0..levels {
        off.push(total);
        let d = level_dims(dims, l);
        total += (d[0] * d[1] * d[2]) as usize;
    }
    (off, total)
}

/// The direction table of `d` directions (a multiple of 8): `d/8` equal-area directions
/// in the octant x, y, z > 0 (z uniform in (0, 1), azimuth by the golden-ratio sequence),
/// mirrored into all 8 octants, so a scene mirrored across an axis plane gathers along the
/// mirrored directions (the grid mirrors, up to float summation order). Computed in f64
/// and rounded once; shared by the kernel and the twin.
pub fn directions(d: u32) -> Vec<f32> {
    // `d` not a multiple of 8 (refused by Config::validate) rounds down; 0 gives no table.
    let k = d / 8;
    let w = 4.0 * std::f64::consts::PI / (8 * k.max(1)) as f64;
    let (c0, c1) = (0.5 / std::f64::consts::PI.sqrt(), 0.5 * (3.0 / std::f64::consts::PI).sqrt());
    let conj = (5f64.sqrt() - 1.0) / 2.0;
    let mut t = Vec::with_capacity(8 * k as usize * DIRECTION_FLOATS);
    for oct in 0..8 {
        let s = [if oct & 1 == 0 { 1.0 } else { -1.0 }, if oct & 2 == 0 { 1.0 } else { -1.0 }, if oct & 4 == 0 { 1.0 } else { -1.0 }];
        for i in 0..k {
            let z = 1.0 - (i as f64 + 0.5) / k as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = ((i as f64 + 0.5) * conj).fract() * std::f64::consts::FRAC_PI_2;
            let (x, y, z) = (s[0] * r * phi.cos(), s[1] * r * phi.sin(), s[2] * z);
            // Basis of ω = −u (src/sh.rs signs): S1 = −c1·ω_y, S2 = c1·ω_z, S3 = −c1·ω_x.
            let (ox, oy, oz) = (-x, -y, -z);
            let yw = [c0 * w, -c1 * oy * w, c1 * oz * w, -c1 * ox * w];
            t.extend([x as f32, y as f32, z as f32, 0.0]);
            t.extend(yw.map(|v| v as f32));
        }
    }
    t
}

/// The record pyramid's level tables on the device: cell offsets (`uint`) and dims
/// (`int4`) per level.
pub(crate) type LevelTables = (Buffer<u32>, Buffer<i32>);

/// Device side of the gather stage.
pub(crate) struct ClGather {
    prep: Kernel,
    down: Kernel,
    gather: Kernel,
}

impl ClGather {
    pub fn new(cl: &Cl) -> Result<ClGather> {
        let p = cl.program("gather", include_str!("../kernels/gather.cl"))?;
        Ok(ClGather { prep: cl.kernel(&p, "gather_prep")?, down: cl.kernel(&p, "gather_down")?, gather: cl.kernel(&p, "gather")? })
    }

    /// The record pyramid (floats) and the level tables (offsets, dims as int4) of a grid
    /// of `dims` with `levels` levels, on the device.
    pub fn buffers(cl: &Cl, dims: [u32; 3], levels: u32) -> Result<(Buffer<f32>, LevelTables)> {
        let (off, total) = level_offsets(dims, levels);
        let rec = cl.buffer::<f32>(total * RECORD_FLOATS)?;
        let offs = cl.buffer::<u32>(off.len())?;
        cl.upload(&offs, &off.iter().map(|&o| o as u32).collect::<Vec<_>>())?;
        let dims4: Vec<i32> = (0..levels).flat_map(|l| { let d = level_dims(dims, l); [d[0], d[1], d[2], 0] }).collect();
        let ld = cl.buffer::<i32>(dims4.len())?;
        cl.upload(&ld, &dims4)?;
        Ok((rec, (offs, ld)))
    }

    /// Enqueues the per-cell records (level 0 of the pyramid `rec`, [`RECORD_FLOATS`] per
    /// cell, [`level_offsets`]) from the injected grid `cur` (planes 0..11, padded SoA) and
    /// `occ`, the coarser levels, then the gather of every cell, which writes radiance SH
    /// into `out` (12 floats per cell). `tables` holds the levels' offsets and dims
    /// ([`ClGather::tables`]).
    #[allow(clippy::too_many_arguments)]
    pub fn enqueue(
        &self,
        cl: &Cl,
        spec: &GridSpec,
        cur: &Buffer<f32>,
        occ: &Buffer<f32>,
        rec: &Buffer<f32>,
        tables: &LevelTables,
        dirs: &Buffer<f32>,
        g: &GatherParams,
        out: &Buffer<f32>,
        ev: &mut StageEvents,
    ) -> Result<()> {
        let pad = Padded::new(spec);
        let [nx, ny, nz] = spec.dims.map(|d| d as usize);
        let local = [local_size(nx, 64), 1, 1];
        launch(
            cl,
            &self.prep,
            &[nx, ny, nz],
            Some(&local),
            &[
                Arg::F(cur),
                Arg::F(occ),
                Arg::I32(g.occlusion as i32),
                Arg::I32(nx as i32),
                Arg::I32(ny as i32),
                Arg::I32(nz as i32),
                Arg::I32(pad.px as i32),
                Arg::I32(pad.py as i32),
                Arg::U32(pad.pc as u32),
                Arg::F32(spec.cell_size),
                Arg::F(rec),
            ],
            "propagate",
            ev,
        )?;
        let (off, _) = level_offsets(spec.dims, g.levels);
        for l in 1..g.levels {
            let (fd, cd) = (level_dims(spec.dims, l - 1), level_dims(spec.dims, l));
            launch(
                cl,
                &self.down,
                &cd.map(|d| d as usize),
                None,
                &[
                    Arg::F(rec),
                    Arg::U32(off[l as usize - 1] as u32),
                    Arg::I32(fd[0]),
                    Arg::I32(fd[1]),
                    Arg::I32(fd[2]),
                    Arg::U32(off[l as usize] as u32),
                    Arg::I32(cd[0]),
                    Arg::I32(cd[1]),
                    Arg::I32(cd[2]),
                ],
                "propagate",
                ev,
            )?;
        }
        launch(
            cl,
            &self.gather,
            &[nx, ny, nz],
            Some(&local),
            &[
                Arg::F(rec),
                Arg::U(&tables.0),
                Arg::I(&tables.1),
                Arg::U32(g.levels),
                Arg::F32(g.switch_cells as f32),
                Arg::F(dirs),
                // The table's own length: `directions` rounds `g.directions` down to 8s.
                Arg::U32(g.directions / 8 * 8),
                Arg::F(out),
            ],
            "propagate",
            ev,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directions_are_unit_mirrored_and_project_a_constant_exactly() {
        for d in [8u32, 64, 128, 256] {
            let t = directions(d);
            assert_eq!(t.len(), d as usize * DIRECTION_FLOATS);
            let (mut w0, mut w1) = (0f64, [0f64; 3]);
            for e in t.chunks_exact(DIRECTION_FLOATS) {
                let len = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
                assert!((len - 1.0).abs() < 1e-6, "d {d}: |u| = {len}");
                w0 += e[4] as f64;
                for k in 0..3 {
                    w1[k] += e[5 + k] as f64;
                }
            }
            // A constant radiance L projects onto c0 = 2√π·L and nothing else.
            assert!((w0 - 2.0 * std::f64::consts::PI.sqrt()).abs() < 1e-5, "d {d}: Σ yw0 = {w0}");
            assert!(w1.iter().all(|v| v.abs() < 1e-5), "d {d}: band 1 of a constant {w1:?}");
            // Octant o holds the mirror images of octant 0.
            let k = d as usize / 8;
            for o in 1..8 {
                for i in 0..k {
                    let (a, b) = (&t[i * 8..i * 8 + 3], &t[(o * k + i) * 8..(o * k + i) * 8 + 3]);
                    for ax in 0..3 {
                        assert_eq!(b[ax].abs(), a[ax].abs(), "d {d}, octant {o}, entry {i}");
                    }
                }
            }
        }
    }

    #[test]
    fn level_tables_cover_every_cell_once() {
        let (off, total) = level_offsets([33, 10, 22], 3);
        assert_eq!(off, vec![0, 33 * 10 * 22, 33 * 10 * 22 + 17 * 5 * 11]);
        assert_eq!(total, 33 * 10 * 22 + 17 * 5 * 11 + 9 * 3 * 6);
        assert_eq!(level_dims([1, 1, 1], 2), [1, 1, 1]);
    }
}
