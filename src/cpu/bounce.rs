//! CPU twin of `kernels/bounce.cl` ([`crate::bounce`]): the same float operations in the
//! same order, so the twin's bounces are the kernels' bit for bit.

use crate::bounce::{FeedbackGrid, Surfels, SURFEL_FLOATS};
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
    emit_lists(phi, scale, surf, &surf.emission, pad)
}

/// [`emit`] into the animated mode's feedback grid `f` (its emission lists and cells).
pub fn emit_feedback(phi: &[f32], scale: [f32; 3], surf: &Surfels, f: &FeedbackGrid) -> Vec<f32> {
    emit_lists(phi, scale, surf, &f.emission, &Padded::new(&f.spec))
}

/// [`emit`] along the emission lists `e` of `pad`'s cells.
fn emit_lists(phi: &[f32], scale: [f32; 3], surf: &Surfels, e: &crate::bounce::Emission, pad: &Padded) -> Vec<f32> {
    let (offsets, src, weight) = (&e.offsets, &e.src, &e.weight);
    let mut cur = vec![0f32; 12 * pad.pc];
    let (nx, ny) = (pad.nx, pad.ny);
    let sums: Vec<[f32; 12]> = (0..nx * ny * pad.nz)
        .into_par_iter()
        .map(|c| {
            let mut acc = [0f32; 12];
            for e in offsets[c] as usize..offsets[c + 1] as usize {
                let s = src[e] as usize;
                let w = weight[e];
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

/// `bounce_upsample`: the feedback grid `f`'s gathered light `coarse` (12 floats a row)
/// read at every row of the frame's grid into `out` (12 floats a row): added with `acc`,
/// else written.
pub fn upsample(coarse: &[f32], f: &FeedbackGrid, out: &mut [f32], acc: bool) {
    out.par_chunks_mut(12).enumerate().for_each(|(r, o)| {
        let mut s = [0f32; 12];
        for k in 0..8 {
            let wk = f.weights[r * 8 + k];
            let c = &coarse[f.rows[r * 8 + k] as usize * 12..][..12];
            for j in 0..12 {
                s[j] += wk * c[j];
            }
        }
        for j in 0..12 {
            o[j] = if acc { o[j] + s[j] } else { s[j] };
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridSpec;
    use glam::Vec3;

    #[test]
    fn the_upsample_reads_the_weighted_rows_and_adds_or_writes() {
        // Two frame rows reading a 2-row coarse grid: one half and half, one wholly row 1.
        let spec = GridSpec::new([2, 1, 1], Vec3::ZERO, 1.0).unwrap();
        let mut rows = vec![0u32, 1, 0, 1, 0, 1, 0, 1];
        rows.extend([1u32; 8]);
        let mut weights = vec![0.125f32; 8];
        weights.extend([1.0f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let f = FeedbackGrid {
            spec,
            sop: Vec::new(),
            occ: Vec::new(),
            sides: crate::Sides::default(),
            emission: crate::bounce::Emission { offsets: vec![0, 0, 0], ..Default::default() },
            rows,
            weights,
            outside: 0,
        };
        let coarse: Vec<f32> = (0..24).map(|i| if i < 12 { 2.0 } else { 4.0 }).collect();
        let mut out = vec![1f32; 24];
        upsample(&coarse, &f, &mut out, true);
        assert!(out[..12].iter().all(|&v| v == 4.0) && out[12..].iter().all(|&v| v == 5.0), "{out:?}");
        upsample(&coarse, &f, &mut out, false);
        assert!(out[..12].iter().all(|&v| v == 3.0) && out[12..].iter().all(|&v| v == 4.0), "{out:?}");
    }
}
