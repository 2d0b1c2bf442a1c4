//! The scene triangles' own occluders per light cell, for the gather
//! ([`crate::Transport::Gather`]): the RSM surfels ([`crate::inject::Injected::occ`]) only
//! hold the geometry the lights see, so unlit walls, the unlit sides of objects and the
//! backs of lit ones would not stop light. The gather adds these to the surfels' own
//! (`kernels/gather.cl` `gather_prep`), weighted by [`scene_occluder_weight`] where a cell
//! holds no surfel and fading out as the surfels cover its triangles
//! ([`SCENE_OCCLUDER_COVERAGE_GAIN`]).
//!
//! Computed on the host in f64, in triangle order, rounded once: deterministic and shared
//! by the kernels and the CPU twin (like the direction table). The frame caches it per
//! placement while the triangles do not change.

use crate::grid::GridSpec;
use crate::scene::Triangle;
use crate::sh::OCC_FLOATS;

/// Weight of the scene triangles' occluders in cells without RSM surfels (their coverage of
/// the cell, and so their opacity, is scaled by it; decision 0003): an unlit box's two
/// faces let through `(1 − w)²` of the light behind them. It is the weight of a 2-band
/// grid's gathers and of every gather of re-emitted light (the bounces after the first,
/// [`crate::gather::GatherParams::reemitted`], whose light leaves every surface); a 3-band
/// grid's first bounce takes [`SCENE_OCCLUDER_WEIGHT_3`].
pub const SCENE_OCCLUDER_WEIGHT: f32 = 0.25;

/// [`SCENE_OCCLUDER_WEIGHT`] of a 3-band grid's first bounce (decision 0039). A 2-band
/// transport's energy deficit capped the weight at 0.25 (decision 0003; the fast preset's
/// 2-band grid still loses with more); band 2 lifts it. For the re-emitted light, more
/// opaque occluders lose the bounces' light.
pub const SCENE_OCCLUDER_WEIGHT_3: f32 = 0.6;

/// The scene occluders' weight of a gather of `bands` SH bands whose light is `reemitted`
/// or not: [`SCENE_OCCLUDER_WEIGHT_3`] for a 3-band first bounce, else
/// [`SCENE_OCCLUDER_WEIGHT`] (`gather_prep`'s `sow`).
pub fn scene_occluder_weight(bands: u32, reemitted: bool) -> f32 {
    if bands == 3 && !reemitted {
        SCENE_OCCLUDER_WEIGHT_3
    } else {
        SCENE_OCCLUDER_WEIGHT
    }
}

/// Coverage gain of the scene triangles' occluders: in a cell whose RSM surfels cover a
/// share `c` of its triangles' area, the scene's occluders are added with weight
/// [`scene_occluder_weight`]`·max(0, 1 − gain·c)`, so that they fade out continuously as
/// the lit surfels come in.
pub const SCENE_OCCLUDER_COVERAGE_GAIN: f32 = 4.0;

/// The occluders of `tris` per cell of `spec`, in [`crate::inject::Injected::occ`]'s layout
/// ([`OCC_FLOATS`] per cell): each triangle is sampled at the centroids of its regular
/// subdivision into `m²` pieces (`m = ⌈longest edge / (s/4)⌉`); a piece of area `a` and
/// normal `n` whose centroid lies in cell `j` adds `k·n nᵀ` and `k·h·n` (`k = a/s²`, `h` its
/// signed distance from the cell centre along `n`, cells) to cell `j`, exactly as an RSM
/// surfel would. A centroid on a cell face (within 1e-5 cell) counts half on either side,
/// so that rounding cannot break a mirror symmetry. Degenerate triangles add nothing.
pub fn occluders(tris: &[Triangle], spec: &GridSpec) -> Vec<f32> {
    let nc = spec.cell_count();
    let mut acc = vec![0f64; nc * OCC_FLOATS];
    let s = spec.cell_size as f64;
    let o = spec.origin.to_array().map(|v| v as f64);
    let dims = spec.dims.map(|d| d as i64);
    for t in tris {
        pieces(t, 0.25 * s, |x, n, a| {
            let k = a / (s * s);
            let tv = [n[0] * n[0], n[1] * n[1], n[2] * n[2], n[0] * n[1], n[0] * n[2], n[1] * n[2]];
            let f: [f64; 3] = std::array::from_fn(|q| (x[q] - o[q]) / s);
            let cells = f.map(|x| {
                let r = x.round();
                if (x - r).abs() < 1e-5 {
                    [(r as i64 - 1, 0.5), (r as i64, 0.5)]
                } else {
                    [(x.floor() as i64, 1.0), (0, 0.0)]
                }
            });
            for (cx, wx) in cells[0] {
                for (cy, wy) in cells[1] {
                    for (cz, wz) in cells[2] {
                        let w = wx * wy * wz;
                        let c = [cx, cy, cz];
                        if w == 0.0 || (0..3).any(|q| c[q] < 0 || c[q] >= dims[q]) {
                            continue;
                        }
                        let r = &mut acc[((cz * dims[1] + cy) * dims[0] + cx) as usize * OCC_FLOATS..][..OCC_FLOATS];
                        for q in 0..6 {
                            r[q] += w * k * tv[q];
                        }
                        let h: f64 = (0..3).map(|q| (f[q] - (c[q] as f64 + 0.5)) * n[q]).sum();
                        for q in 0..3 {
                            r[6 + q] += w * k * h * n[q];
                        }
                    }
                }
            }
        });
    }
    acc.iter().map(|&x| x as f32).collect()
}

/// Samples triangle `t` at the centroids of its regular subdivision into `m²` pieces,
/// `m = ⌈longest edge / pitch⌉` (1..=1024), in a fixed order, in f64: `f(x, n, a)` per
/// piece with its centroid `x`, the triangle's unit normal `n` (by its winding) and the
/// piece's area `a`. A degenerate triangle (zero, non-finite or NaN area) gives none.
/// The sampling of [`occluders`] (at a quarter cell) and of [`crate::bounce::surfels`].
pub fn pieces(t: &Triangle, pitch: f64, mut f: impl FnMut([f64; 3], [f64; 3], f64)) {
    let len = |a: [f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let v = t.v.map(|p| p.to_array().map(|c| c as f64));
    let e1: [f64; 3] = std::array::from_fn(|k| v[1][k] - v[0][k]);
    let e2: [f64; 3] = std::array::from_fn(|k| v[2][k] - v[0][k]);
    let e3: [f64; 3] = std::array::from_fn(|k| v[2][k] - v[1][k]);
    let cr = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
    let cl = len(cr);
    if cl.is_nan() || cl <= 0.0 || !cl.is_finite() {
        return;
    }
    let n = cr.map(|c| c / cl);
    let m = ((len(e1).max(len(e2)).max(len(e3)) / pitch).ceil() as usize).clamp(1, 1024);
    let a = 0.5 * cl / (m * m) as f64;
    let mut sample = |u: f64, w: f64| f(std::array::from_fn(|q| v[0][q] + u * e1[q] + w * e2[q]), n, a);
    let mf = m as f64;
    for i in 0..m {
        for j in 0..m - i {
            sample((i as f64 + 1.0 / 3.0) / mf, (j as f64 + 1.0 / 3.0) / mf);
            if i + j + 1 < m {
                sample((i as f64 + 2.0 / 3.0) / mf, (j as f64 + 2.0 / 3.0) / mf);
            }
        }
    }
}

/// Power-iteration steps of [`plane`] (`PLANE_ITERATIONS` in the kernel).
const PLANE_ITERATIONS: usize = 4;
/// Mirrors `gather_prep`'s plane: for a cell's occluders `o` ([`OCC_FLOATS`]) whose tensor
/// `M` is planar, `λ_max ≥ planar·tr M` (`planar > 1`: never), the offset `h = H·N / tr M`
/// (cells) and the unit normal `N`, `M`'s principal eigenvector by power iteration from
/// its longest column (the first on ties).
#[allow(clippy::neg_cmp_op_on_partial_ord)] // as the kernel: NaN never makes a plane
pub fn plane(o: &[f32], planar: f32) -> Option<(f32, [f32; 3])> {
    if planar > 1.0 {
        return None;
    }
    principal_plane(o).filter(|p| p.2 >= planar * p.3).map(|p| (p.0, p.1))
}

/// [`plane`]'s fit at any planarity: the offset `h`, the unit normal `N`, `λ_max` and `tr M`
/// of occluders `o` (`None` where `tr M` or the iteration vanishes), so that one fit serves
/// several planarity tests (`λ_max ≥ planar·tr M`, written as [`plane`] writes it).
#[allow(clippy::neg_cmp_op_on_partial_ord)] // as the kernel: NaN never makes a plane
pub fn principal_plane(o: &[f32]) -> Option<(f32, [f32; 3], f32, f32)> {
    let tr = o[0] + o[1] + o[2];
    if !(tr > 0.0) {
        return None;
    }
    let m = [[o[0], o[3], o[4]], [o[3], o[1], o[5]], [o[4], o[5], o[2]]];
    let (mut best, mut bl) = (0usize, -1f32);
    for (c, col) in m.iter().enumerate() {
        let l = col[0] * col[0] + col[1] * col[1] + col[2] * col[2];
        if l > bl {
            bl = l;
            best = c;
        }
    }
    let mul = |e: [f32; 3]| m.map(|row| row[0] * e[0] + row[1] * e[1] + row[2] * e[2]);
    let mut e = m[best];
    for _ in 0..PLANE_ITERATIONS {
        let w = mul(e);
        let l = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        if !(l > 0.0) {
            return None;
        }
        e = w.map(|v| v / l);
    }
    let me = mul(e);
    let lam = e[0] * me[0] + e[1] * me[1] + e[2] * me[2];
    Some(((o[6] * e[0] + o[7] * e[1] + o[8] * e[2]) / tr, e, lam, tr))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn a_square_across_a_cell_gives_its_full_coverage_and_offset() {
        // Two triangles covering the plane z = 2.75 across cell (1, 1, 2) of unit cells
        // exactly: tensor zz = 1 (coverage 1), offset moment h·n = +0.25 along z (from the
        // centre 2.5), whichever way the triangles wind; neighbours untouched.
        let spec = GridSpec::new([3, 3, 4], Vec3::ZERO, 1.0).unwrap();
        let (a, b, c, d) = (
            Vec3::new(1.0, 1.0, 2.75),
            Vec3::new(2.0, 1.0, 2.75),
            Vec3::new(2.0, 2.0, 2.75),
            Vec3::new(1.0, 2.0, 2.75),
        );
        let albedo = Vec3::splat(0.5);
        for tris in [
            [Triangle { v: [a, b, c], albedo }, Triangle { v: [a, c, d], albedo }],
            [Triangle { v: [a, c, b], albedo }, Triangle { v: [a, d, c], albedo }],
        ] {
            let o = occluders(&tris, &spec);
            let i = spec.index(1, 1, 2) * OCC_FLOATS;
            let want = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.25];
            for (k, w) in want.iter().enumerate() {
                assert!((o[i + k] - w).abs() < 1e-6, "float {k}: {} vs {w}", o[i + k]);
            }
            let others: f32 =
                o.iter().enumerate().filter(|(j, _)| j / OCC_FLOATS != i / OCC_FLOATS).map(|(_, v)| v.abs()).sum();
            assert_eq!(others, 0.0, "other cells");
        }
    }
}
