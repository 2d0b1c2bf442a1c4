//! CPU twin of `kernels/rsm.cl`, function for function, same operation order
//! (the kernels compile with `FP_CONTRACT OFF` and correctly rounded `/` and `sqrt`).

use crate::rsm::{RsmTexels, View};
use crate::scene::Triangle;
use glam::Vec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::sh::{RSM_GUARD as GUARD, RSM_SUBPIX as SUBPIX};
const NO_HIT: u64 = u64::MAX;

fn dot3(a: Vec3, b: Vec3) -> f32 {
    a.x * b.x + a.y * b.y + a.z * b.z
}

fn cross3(a: Vec3, b: Vec3) -> Vec3 {
    Vec3::new(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x)
}

fn clip_dist(k: usize, v: Vec3, sx: f32, sy: f32, near: f32, ortho: bool) -> f32 {
    let gx = if ortho { GUARD * sx } else { GUARD * sx * v.z };
    let gy = if ortho { GUARD * sy } else { GUARD * sy * v.z };
    match k {
        0 => v.z - near,
        1 => gx - v.x,
        2 => gx + v.x,
        3 => gy - v.y,
        _ => gy + v.y,
    }
}

fn owner(dx: i64, dy: i64) -> bool {
    dy > 0 || (dy == 0 && dx < 0)
}

/// Mirrors `raster_tri` for all row slices at once; `write(texel, key)` is the depth test.
fn raster_tri(p: [(i64, i64, f32); 3], ortho: bool, tri: u32, res: i32, write: &mut impl FnMut(usize, u64)) {
    let [(x0, y0, d0), (mut x1, mut y1, mut d1), (mut x2, mut y2, mut d2)] = p;
    let mut area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0);
    if area == 0 {
        return;
    }
    if area < 0 {
        std::mem::swap(&mut x1, &mut x2);
        std::mem::swap(&mut y1, &mut y2);
        std::mem::swap(&mut d1, &mut d2);
        area = -area;
    }
    let ax = [x1, x2, x0];
    let ay = [y1, y2, y0];
    let dx = [x2 - x1, x0 - x2, x1 - x0];
    let dy = [y2 - y1, y0 - y2, y1 - y0];
    let bias: [i64; 3] = std::array::from_fn(|k| if owner(dx[k], dy[k]) { 0 } else { -1 });
    let minx = x0.min(x1.min(x2));
    let maxx = x0.max(x1.max(x2));
    let miny = y0.min(y1.min(y2));
    let maxy = y0.max(y1.max(y2));
    let i0 = 0.max((minx - 128) >> 8) as i32;
    let i1 = ((res - 1) as i64).min((maxx - 128) >> 8) as i32;
    let j0 = 0.max((miny - 128) >> 8) as i32;
    let j1 = ((res - 1) as i64).min((maxy - 128) >> 8) as i32;
    if i0 > i1 || j0 > j1 {
        return;
    }
    let inv_area = 1.0 / area as f32;
    let db = -256.0 * ((dy[0] as f32 * d0 + dy[1] as f32 * d1) + dy[2] as f32 * d2) * inv_area;
    for j in j0..=j1 {
        let py = j as i64 * 256 + 128;
        let px = i0 as i64 * 256 + 128;
        // e_k(i) = e_k(i0) − 256·dy_k·(i − i0): solve e_k(i) ≥ 0 for the covered span (one
        // division per edge and row here; the kernel carries the same quotients from row
        // to row, which gives the same integers).
        let e: [i64; 3] = std::array::from_fn(|k| dx[k] * (py - ay[k]) - dy[k] * (px - ax[k]) + bias[k]);
        let (mut lo, mut hi) = (i0 as i64, i1 as i64);
        for k in 0..3 {
            let st = dy[k] * 256;
            if st == 0 {
                if e[k] < 0 {
                    hi = i0 as i64 - 1;
                }
            } else if st > 0 {
                if e[k] < 0 {
                    hi = i0 as i64 - 1;
                } else {
                    hi = hi.min(i0 as i64 + e[k] / st);
                }
            } else if e[k] < 0 {
                lo = lo.max(i0 as i64 + (-e[k] + (-st) - 1) / (-st));
            }
        }
        let (lo, hi) = (lo.min(i1 as i64 + 1) as i32, hi as i32);
        // Depth is affine along the row: d(i) = da + db·(i − i0).
        let da =
            ((e[0] - bias[0]) as f32 * d0 + (e[1] - bias[1]) as f32 * d1 + (e[2] - bias[2]) as f32 * d2) * inv_area;
        for i in lo..=hi {
            let d = da + db * (i - i0) as f32;
            let hi32 = if ortho { d.max(0.0).to_bits() } else { 0xFFFF_FFFFu32 - d.max(0.0).to_bits() };
            write(j as usize * res as usize + i as usize, ((hi32 as u64) << 32) | tri as u64);
        }
    }
}

/// Mirrors `rsm_raster` (all slices of one triangle): clip, snap, fan, rasterize.
fn rsm_raster(t: &Triangle, tri: u32, view: &View, res: i32, write: &mut impl FnMut(usize, u64)) {
    let ortho = view.ortho;
    let (sx, sy, near) = (view.sx, view.sy, view.near);
    let mut poly = [Vec3::ZERO; 9];
    let mut tmp = [Vec3::ZERO; 9];
    for k in 0..3 {
        let d = t.v[k] - view.origin;
        poly[k] = Vec3::new(dot3(d, view.right), dot3(d, view.up), dot3(d, view.forward));
    }
    // Outcodes: trivially reject a triangle outside one plane, skip clipping when inside all.
    let (mut out_all, mut out_any) = (31u32, 0u32);
    for v in &poly[..3] {
        let code = (0..5).fold(0u32, |c, pl| c | ((clip_dist(pl, *v, sx, sy, near, ortho) < 0.0) as u32) << pl);
        out_all &= code;
        out_any |= code;
    }
    if out_all != 0 {
        return;
    }
    let mut n = 3;
    for pl in 0..5 {
        if (out_any >> pl) & 1 == 0 {
            continue;
        }
        let mut m = 0;
        for i in 0..n {
            let p = poly[i];
            let q = poly[if i + 1 == n { 0 } else { i + 1 }];
            let dp = clip_dist(pl, p, sx, sy, near, ortho);
            let dq = clip_dist(pl, q, sx, sy, near, ortho);
            if dp >= 0.0 {
                tmp[m] = p;
                m += 1;
            }
            if (dp >= 0.0) != (dq >= 0.0) {
                let (vi, vo) = if dp >= 0.0 { (p, q) } else { (q, p) };
                let (di, dout) = if dp >= 0.0 { (dp, dq) } else { (dq, dp) };
                let s = di / (di - dout);
                tmp[m] = Vec3::new(vi.x + (vo.x - vi.x) * s, vi.y + (vo.y - vi.y) * s, vi.z + (vo.z - vi.z) * s);
                m += 1;
            }
        }
        n = m;
        if n < 3 {
            return;
        }
        poly[..n].copy_from_slice(&tmp[..n]);
    }
    let half = 0.5 * res as f32;
    let (inv_sx, inv_sy) = (1.0 / sx, 1.0 / sy);
    let mut pts = [(0i64, 0i64, 0f32); 9];
    for i in 0..n {
        let v = poly[i];
        let iz = 1.0 / v.z;
        let u = if ortho { v.x * inv_sx } else { (v.x * iz) * inv_sx };
        let w = if ortho { v.y * inv_sy } else { (v.y * iz) * inv_sy };
        pts[i] = (
            ((u + 1.0) * half * SUBPIX + 0.5).floor() as i64,
            ((w + 1.0) * half * SUBPIX + 0.5).floor() as i64,
            if ortho { v.z } else { iz },
        );
    }
    for k in 1..n - 1 {
        raster_tri([pts[0], pts[k], pts[k + 1]], ortho, tri, res, write);
    }
}

/// Mirrors `texel_atan`: a short series for z < 0.01 (exact to f32), `atan` above.
fn texel_atan(z: f32) -> f32 {
    let z2 = z * z;
    if z < 0.01 {
        z * (1.0 - z2 * (0.333_333_34 - z2 * 0.2))
    } else {
        z.atan()
    }
}

/// Mirrors `texel_solid_angle`: the exact solid angle (sr) of texel `(i, j)` of a
/// perspective map with half-angle tangents `sx`, `sy`.
pub fn texel_solid_angle(i: i32, j: i32, res: i32, sx: f32, sy: f32) -> f32 {
    let fres = res as f32;
    let u0 = ((2 * i) as f32 / fres - 1.0) * sx;
    let u1 = ((2 * i + 2) as f32 / fres - 1.0) * sx;
    let w0 = ((2 * j) as f32 / fres - 1.0) * sy;
    let w1 = ((2 * j + 2) as f32 / fres - 1.0) * sy;
    let num = (u1 - u0) * (w1 - w0);
    let a = Vec3::new(u0, w0, 1.0);
    let b = Vec3::new(u1, w0, 1.0);
    let c = Vec3::new(u1, w1, 1.0);
    let e = Vec3::new(u0, w1, 1.0);
    let (la, lb, lc, le) = (dot3(a, a).sqrt(), dot3(b, b).sqrt(), dot3(c, c).sqrt(), dot3(e, e).sqrt());
    let den1 = la * lb * lc + dot3(a, b) * lc + dot3(a, c) * lb + dot3(b, c) * la;
    let den2 = la * lc * le + dot3(a, c) * le + dot3(a, e) * lc + dot3(c, e) * la;
    2.0 * texel_atan(num / den1) + 2.0 * texel_atan(num / den2)
}

/// Mirrors `rsm_resolve` for texel `(i, j)`; returns `(pos_area, nrm_flag, flux)`.
fn rsm_resolve(tris: &[Triangle], view: &View, res: i32, i: i32, j: i32, key: u64) -> [[f32; 4]; 3] {
    if key == NO_HIT {
        return [[0.0; 4], [0.0, 0.0, 0.0, -1.0], [0.0; 4]];
    }
    let ortho = view.ortho;
    let (sx, sy) = (view.sx, view.sy);
    let fres = res as f32;
    let u = (2 * i + 1) as f32 / fres - 1.0;
    let v = (2 * j + 1) as f32 / fres - 1.0;
    let (ro, dir) = if ortho {
        (view.origin + view.right * (u * sx) + view.up * (v * sy), view.forward)
    } else {
        let d = view.forward + view.right * (u * sx) + view.up * (v * sy);
        (view.origin, d / dot3(d, d).sqrt())
    };
    let t = &tris[(key & 0xFFFF_FFFF) as usize];
    let [v0, v1, v2] = t.v;
    let mut nrm = cross3(v1 - v0, v2 - v0);
    nrm = nrm / dot3(nrm, nrm).sqrt();
    let denom = dot3(nrm, dir);
    let mut dist = dot3(nrm, v0 - ro) / denom;
    if !dist.is_finite() || denom.abs() < 1e-8 {
        let hi = (key >> 32) as u32;
        let d = f32::from_bits(if ortho { hi } else { 0xFFFF_FFFF - hi });
        dist = if ortho { d } else { (1.0 / d) / dot3(dir, view.forward) };
    }
    let p = ro + dir * dist;
    if denom > 0.0 {
        nrm = -nrm;
    }
    let cosi = (-dot3(nrm, dir)).max(1e-6);
    let mut inside = 1.0f32;
    let (phi, area);
    if ortho {
        let aperp = (2.0 * sx / fres) * (2.0 * sy / fres);
        phi = t.albedo * view.radiometry * aperp;
        area = aperp / cosi;
    } else {
        let omega = texel_solid_angle(i, j, res, sx, sy);
        if view.cos_cutoff > -1.5 && dot3(dir, view.axis) < view.cos_cutoff {
            inside = 0.0;
        }
        phi = t.albedo * view.radiometry * (omega * inside);
        area = dist * dist * omega / cosi;
    }
    let (area, phi) = (area * view.weight, phi * view.weight);
    [[p.x, p.y, p.z, area], [nrm.x, nrm.y, nrm.z, inside], [phi.x, phi.y, phi.z, 0.0]]
}

/// Rasterizes and resolves every view: the CPU twin of `ClRsm::enqueue`.
pub fn render(tris: &[Triangle], views: &[View], res: usize) -> RsmTexels {
    let n = res * res;
    let mut out = RsmTexels {
        pos_area: Vec::with_capacity(views.len() * n),
        nrm_flag: Vec::with_capacity(views.len() * n),
        flux: Vec::with_capacity(views.len() * n),
    };
    let depth: Vec<AtomicU64> = (0..n).map(|_| AtomicU64::new(NO_HIT)).collect();
    for view in views {
        depth.par_iter().for_each(|d| d.store(NO_HIT, Ordering::Relaxed));
        tris.par_iter().enumerate().for_each(|(k, t)| {
            rsm_raster(t, k as u32, view, res as i32, &mut |o, key| {
                depth[o].fetch_min(key, Ordering::Relaxed);
            })
        });
        let texels: Vec<[[f32; 4]; 3]> = (0..n)
            .into_par_iter()
            .map(|o| {
                let (i, j) = ((o % res) as i32, (o / res) as i32);
                rsm_resolve(tris, view, res as i32, i, j, depth[o].load(Ordering::Relaxed))
            })
            .collect();
        for t in texels {
            out.pos_area.push(t[0]);
            out.nrm_flag.push(t[1]);
            out.flux.push(t[2]);
        }
    }
    out
}

/// How many times each texel of `view` is covered by `tris` (no depth test): the
/// rasterizer's watertightness, tested on meshes whose triangles share edges.
pub fn coverage(tris: &[Triangle], view: &View, res: usize) -> Vec<u32> {
    let mut count = vec![0u32; res * res];
    for (k, t) in tris.iter().enumerate() {
        rsm_raster(t, k as u32, view, res as i32, &mut |o, _| count[o] += 1);
    }
    count
}
