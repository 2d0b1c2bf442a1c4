//! CPU twin of `kernels/bounce.cl` ([`crate::bounce`]): the same float operations in the
//! same order, so the twin's bounces are the kernels' bit for bit.

use crate::bounce::{Surfels, SURFEL_FLOATS};
use crate::propagate::Padded;
use rayon::prelude::*;

/// `bounce_read`: every surfel's re-emitted flux (3 per surfel) from `grid` (12 per cell)
/// and `band2` (15 per cell; empty for a 2-band grid).
pub fn read(grid: &[f32], band2: &[f32], surf: &Surfels) -> Vec<f32> {
    let three = !band2.is_empty();
    let mut phi = vec![0f32; surf.len() * 3];
    phi.par_chunks_mut(3).enumerate().for_each(|(s, out)| {
        let t = &surf.table[s * SURFEL_FLOATS..(s + 1) * SURFEL_FLOATS];
        let c = &surf.cells[s * 8..s * 8 + 8];
        for ch in 0..3 {
            let mut l = [0f32; 4];
            let mut b = [0f32; 5];
            for i in 0..8 {
                let w = t[i];
                let g = &grid[c[i] as usize * 12 + 4 * ch..];
                for k in 0..4 {
                    l[k] += w * g[k];
                }
                if three {
                    let g2 = &band2[c[i] as usize * 15 + 5 * ch..];
                    for k in 0..5 {
                        b[k] += w * g2[k];
                    }
                }
            }
            let mut e = l[0] * t[8] + l[1] * t[9] + l[2] * t[10] + l[3] * t[11];
            if three {
                e += b[0] * t[12] + b[1] * t[13] + b[2] * t[14] + b[3] * t[15] + b[4] * t[16];
            }
            out[ch] = t[17 + ch] * if e > 0.0 { e } else { 0.0 };
        }
    });
    phi
}

/// `bounce_emit`: the re-emitted intensity of fluxes `phi` × `scale` (per channel) as a
/// padded SoA light grid (planes 0..11 of `pad`, halo zero).
pub fn emit(phi: &[f32], scale: [f32; 3], surf: &Surfels, pad: &Padded) -> Vec<f32> {
    let mut cur = vec![0f32; 12 * pad.pc];
    let (nx, ny) = (pad.nx, pad.ny);
    let sums: Vec<[f32; 12]> = (0..nx * ny * pad.nz)
        .into_par_iter()
        .map(|c| {
            let mut acc = [0f32; 12];
            for e in surf.offsets[c] as usize..surf.offsets[c + 1] as usize {
                let s = surf.src[e] as usize;
                let w = surf.weight[e];
                let t = &surf.table[s * SURFEL_FLOATS..];
                let lobe = [t[8], -t[9], -t[10], -t[11]];
                for ch in 0..3 {
                    let a = (phi[s * 3 + ch] * scale[ch]) * w;
                    for k in 0..4 {
                        acc[4 * ch + k] += a * lobe[k];
                    }
                }
            }
            acc
        })
        .collect();
    for (c, acc) in sums.iter().enumerate() {
        let (x, y, z) = (c % nx, (c / nx) % ny, c / (nx * ny));
        let p = pad.index(x, y, z);
        for q in 0..12 {
            cur[q * pad.pc + p] = acc[q];
        }
    }
    cur
}

/// `bounce_add`: `total += add·scale` of each float's channel (`per` floats per channel).
pub fn add(total: &mut [f32], add: &[f32], per: usize, scale: [f32; 3]) {
    for (i, (t, a)) in total.iter_mut().zip(add).enumerate() {
        let ch = (i % (3 * per)) / per;
        *t += *a * scale[ch];
    }
}

/// [`add`] of a grid and its band 2 (empty for a 2-band grid), as `ClPipeline`'s
/// `add_bounce` adds both: `total += l·scale`, `total2 += l2·scale`.
pub fn add_grid(total: &mut [f32], total2: &mut [f32], (l, l2): (&[f32], &[f32]), scale: [f32; 3]) {
    add(total, l, 4, scale);
    add(total2, l2, 5, scale);
}
