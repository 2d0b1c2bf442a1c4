//! Grid-space error metrics between two SH grids of the same placement
//! (`lpv compare-grids A B`): `A` is the estimate, `B` the reference (e.g. the
//! [`crate::oracle`] grid).
//!
//! - relative L2 `‖a − b‖₂ / ‖b‖₂` over all cells and channels: of coefficient 0 (band 0),
//!   of coefficients 1–3 (band 1), and of all 12;
//! - band-0 energy ratio `Σa₀ / Σb₀` per channel and over all channels;
//! - with cascades: the relative L2 per cascade, and over the cells a reader uses
//!   ([`owned_cells`]: each cascade's cells outside the next finer one);
//! - the same by distance to the nearest surface, in cells ([`surface_distance`], the
//!   Chebyshev distance to a cell a triangle passes through) or, without a scene, to the
//!   grid boundary ([`boundary_distance`]): rows 0, 1, …, 5 and ≥ 6;
//! - [`write_slices_png`]: band-0 slices of A, B and A − B side by side.

use glam::Vec3;
use lpv::error::{Error, Result};
use lpv::grid::{GridSpec, ShGrid};
use lpv::scene::Triangle;
use std::collections::VecDeque;
use std::path::Path;

/// Distance rows of [`GridMetrics::by_distance`]: 0..LAST_ROW exact, then ≥ LAST_ROW.
pub const LAST_ROW: u32 = 6;

/// One distance row of [`GridMetrics::by_distance`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct DistanceRow {
    /// `"0"` … `"5"`, `">=6"`.
    pub distance: String,
    /// Cells in the row.
    pub cells: usize,
    /// `Σ a₀` over the row's cells and channels (W/m²/sr).
    pub a0_sum: f64,
    /// `Σ b₀` over the row's cells and channels (W/m²/sr).
    pub b0_sum: f64,
    /// `‖a − b‖₂ / ‖b‖₂` over the row's cells, channels and 12 coefficients; `None` when
    /// `B` is zero there.
    pub relative_l2: Option<f64>,
}

/// The metrics of [`compare_grids`]; all dimensionless unless stated.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct GridMetrics {
    /// Cells per axis of both grids.
    pub dims: [u32; 3],
    /// Relative L2 of coefficient 0.
    pub relative_l2_band0: f64,
    /// Relative L2 of coefficients 1–3; `None` when B's band 1 is zero.
    pub relative_l2_band1: Option<f64>,
    /// Relative L2 of all 12 coefficients.
    pub relative_l2: f64,
    /// `Σa₀ / Σb₀` per channel (R, G, B); `None` where `Σb₀ = 0`.
    pub energy_ratio_rgb: [Option<f64>; 3],
    /// `Σa₀ / Σb₀` over all channels: the flux-weighted mean of the channels' ratios.
    pub energy_ratio: f64,
    /// What the rows' distance is measured to: `"surface"` or `"boundary"`.
    pub distance_to: &'static str,
    /// Rows by distance in cells (0 … 5, ≥ 6), over all cascades (each in its own cells).
    pub by_distance: Vec<DistanceRow>,
    /// Relative L2 of all coefficients per cascade, finest first (one entry for a single
    /// grid); `None` where B is zero. The headline figures pool every cascade's cells.
    pub cascade_relative_l2: Vec<Option<f64>>,
    /// Relative L2 of all coefficients over the cells a reader of the cascades uses
    /// ([`owned_cells`]: each cascade's cells outside the next finer one); `None` where B is
    /// zero there. A single grid's owned cells are all its cells: the pooled
    /// [`GridMetrics::relative_l2`] (to the summation order).
    pub owned_relative_l2: Option<f64>,
    /// `Σa₀ / Σb₀` over all channels of the same cells; `None` where `Σb₀ = 0` there.
    pub owned_energy_ratio: Option<f64>,
}

/// Per cell of every cascade of `g` (concatenated in cascade order, finest first, as
/// [`compare_grids`] reads them): whether the cell is one a reader of the cascades uses,
/// i.e. its centre lies outside the next finer cascade's box (every cell of the finest
/// cascade, or of a single grid). Cascades nest on whole cells of the next coarser one
/// ([`lpv::gather::RecordLayout::new`]), so these cells partition the outermost grid's
/// volume: the coarser cells under a finer cascade are read only in the blend band
/// ([`lpv::cascade::BLEND_CELLS`]) and, through the merged far field, from further away.
pub fn owned_cells(g: &ShGrid) -> Vec<bool> {
    let cs = g.cascades();
    let mut v = Vec::with_capacity(cs.iter().map(|c| c.spec.cell_count()).sum());
    for (k, c) in cs.iter().enumerate() {
        let s = c.spec;
        let finer = (k > 0).then(|| cs[k - 1].spec);
        for z in 0..s.dims[2] as usize {
            for y in 0..s.dims[1] as usize {
                for x in 0..s.dims[0] as usize {
                    let p = s.cell_centre(x, y, z);
                    v.push(finer.map_or(true, |f| !(p.cmpgt(f.origin).all() && p.cmplt(f.max_corner()).all())));
                }
            }
        }
    }
    v
}

fn placement_matches(a: &GridSpec, b: &GridSpec) -> bool {
    let tol = 1e-5 * b.cell_size.max(a.cell_size);
    a.dims == b.dims && (a.cell_size - b.cell_size).abs() <= tol && (a.origin - b.origin).abs().max_element() <= tol
}

fn spec_text(s: &GridSpec) -> String {
    format!("dims {:?} origin {} cell {}", s.dims, s.origin, s.cell_size)
}

fn ratio(num: f64, den: f64) -> Option<f64> {
    (den != 0.0).then(|| (num / den).sqrt())
}

/// Compares estimate `a` with reference `b`. `surface_distance` gives each cell's
/// distance in cells ([`surface_distance`]); `None` uses [`boundary_distance`].
/// Errors ([`Error::Config`]): different placements (within 1e-5 cell), a
/// `surface_distance` of the wrong length, a reference that is zero in band 0.
pub fn compare_grids(a: &ShGrid, b: &ShGrid, surface_distance: Option<&[u32]>) -> Result<GridMetrics> {
    let (ca, cb) = (a.cascades(), b.cascades());
    if ca.len() != cb.len() {
        return Err(Error::Config(format!("A has {} cascades, B has {}", ca.len(), cb.len())));
    }
    for (k, (x, y)) in ca.iter().zip(&cb).enumerate() {
        if !placement_matches(&x.spec, &y.spec) || x.data.len() != y.data.len() {
            let c = if ca.len() > 1 { format!(" (cascade {k})") } else { String::new() };
            return Err(Error::Config(format!(
                "grid placements differ{c}: A has {}, B has {}",
                spec_text(&x.spec),
                spec_text(&y.spec)
            )));
        }
    }
    let cells: usize = cb.iter().map(|g| g.spec.cell_count()).sum();
    let own;
    let (dist, distance_to) = match surface_distance {
        Some(d) if d.len() != cells => {
            return Err(Error::Config(format!("{} surface distances for {cells} cells", d.len())));
        }
        Some(d) => (d, "surface"),
        None => {
            own = cb.iter().flat_map(|g| boundary_distance(&g.spec)).collect::<Vec<_>>();
            (&own[..], "boundary")
        }
    };
    let rows = LAST_ROW as usize + 1;
    // Per row: Σ(a−b)², Σb², Σa₀, Σb₀, cells.
    let mut row = vec![[0f64; 5]; rows];
    let (mut d0, mut b0, mut d1, mut b1) = (0f64, 0f64, 0f64, 0f64);
    let (mut sa, mut sb) = ([0f64; 3], [0f64; 3]);
    let mut per_cascade = Vec::with_capacity(ca.len());
    let owned = owned_cells(b);
    // Over the owned cells: Σ(a−b)², Σb², Σa₀, Σb₀.
    let mut own = [0f64; 4];
    let mut i = 0;
    for (ga, gb) in ca.iter().zip(&cb) {
        let (mut num, mut den) = (0f64, 0f64);
        for (xa, xb) in ga.data.chunks_exact(12).zip(gb.data.chunks_exact(12)) {
            let r = &mut row[dist[i].min(LAST_ROW) as usize];
            let o = owned[i];
            i += 1;
            r[4] += 1.0;
            for j in 0..12 {
                let (x, y) = (xa[j] as f64, xb[j] as f64);
                let (dd, yy) = ((x - y).powi(2), y * y);
                r[0] += dd;
                r[1] += yy;
                num += dd;
                den += yy;
                if o {
                    own[0] += dd;
                    own[1] += yy;
                    if j % 4 == 0 {
                        own[2] += x;
                        own[3] += y;
                    }
                }
                if j % 4 == 0 {
                    (d0, b0) = (d0 + dd, b0 + yy);
                    sa[j / 4] += x;
                    sb[j / 4] += y;
                    r[2] += x;
                    r[3] += y;
                } else {
                    (d1, b1) = (d1 + dd, b1 + yy);
                }
            }
        }
        per_cascade.push(ratio(num, den));
    }
    if b0 == 0.0 || sb.iter().sum::<f64>() == 0.0 {
        return Err(Error::Config("the reference grid B is zero in band 0".into()));
    }
    let by_distance = row
        .iter()
        .enumerate()
        .map(|(k, r)| DistanceRow {
            distance: if k as u32 == LAST_ROW { format!(">={LAST_ROW}") } else { k.to_string() },
            cells: r[4] as usize,
            a0_sum: r[2],
            b0_sum: r[3],
            relative_l2: ratio(r[0], r[1]),
        })
        .collect();
    Ok(GridMetrics {
        dims: b.spec.dims,
        relative_l2_band0: (d0 / b0).sqrt(),
        relative_l2_band1: ratio(d1, b1),
        relative_l2: ((d0 + d1) / (b0 + b1)).sqrt(),
        energy_ratio_rgb: [0, 1, 2].map(|c| (sb[c] != 0.0).then(|| sa[c] / sb[c])),
        energy_ratio: sa.iter().sum::<f64>() / sb.iter().sum::<f64>(),
        distance_to,
        by_distance,
        cascade_relative_l2: per_cascade,
        owned_relative_l2: ratio(own[0], own[1]),
        owned_energy_ratio: (own[3] != 0.0).then(|| own[2] / own[3]),
    })
}

/// [`surface_distance`] of every cascade of `grid`, concatenated in cascade order (the
/// layout [`compare_grids`] takes).
pub fn cascade_surface_distance(tris: &[lpv::Triangle], grid: &ShGrid) -> Vec<u32> {
    grid.cascades().iter().flat_map(|g| surface_distance(tris, &g.spec)).collect()
}

/// Chebyshev distance (cells) of every cell to the grid boundary: 0 for the outermost
/// layer, `min` over axes of `min(i, n−1−i)`.
pub fn boundary_distance(spec: &GridSpec) -> Vec<u32> {
    let [nx, ny, nz] = spec.dims;
    let mut d = Vec::with_capacity(spec.cell_count());
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                d.push([(x, nx), (y, ny), (z, nz)].iter().map(|&(i, n)| i.min(n - 1 - i)).min().unwrap_or(0));
            }
        }
    }
    d
}

/// Conservative triangle–box overlap (separating-axis test of Akenine-Möller: the box
/// axes, the triangle normal and the nine edge cross products); touching counts.
fn tri_box_overlap(centre: Vec3, half: Vec3, tri: &[Vec3; 3]) -> bool {
    let v = tri.map(|p| p - centre);
    let e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
    let separated = |axis: Vec3| {
        let p = v.map(|q| q.dot(axis));
        let r = half.dot(axis.abs());
        p.iter().cloned().fold(f32::INFINITY, f32::min) > r || p.iter().cloned().fold(f32::NEG_INFINITY, f32::max) < -r
    };
    let mut axes = vec![Vec3::X, Vec3::Y, Vec3::Z, e[0].cross(e[1])];
    for edge in e {
        for a in [Vec3::X, Vec3::Y, Vec3::Z] {
            axes.push(a.cross(edge));
        }
    }
    !axes.into_iter().any(separated)
}

/// Chebyshev distance (cells, 26-neighbour BFS) of every cell of `spec` to the nearest
/// "surface" cell, one a triangle passes through (conservative triangle–box overlap, the
/// cell box grown by 1e-4 cell; a triangle on a cell face marks both cells).
/// `u32::MAX` everywhere when no triangle touches the grid.
pub fn surface_distance(triangles: &[Triangle], spec: &GridSpec) -> Vec<u32> {
    let n = spec.dims.map(|d| d as i64);
    let s = spec.cell_size;
    let mut dist = vec![u32::MAX; spec.cell_count()];
    let mut queue = VecDeque::new();
    let half = Vec3::splat(0.5 * s * (1.0 + 1e-4));
    for t in triangles {
        let lo = t.v[0].min(t.v[1]).min(t.v[2]);
        let hi = t.v[0].max(t.v[1]).max(t.v[2]);
        let cell = |p: Vec3, a: usize| ((p[a] - spec.origin[a]) / s).floor() as i64;
        let (a0, a1) =
            ([0, 1, 2].map(|a| (cell(lo, a) - 1).max(0)), [0, 1, 2].map(|a| (cell(hi, a) + 1).min(n[a] - 1)));
        for z in a0[2]..=a1[2] {
            for y in a0[1]..=a1[1] {
                for x in a0[0]..=a1[0] {
                    let i = spec.index(x as usize, y as usize, z as usize);
                    if dist[i] != 0 && tri_box_overlap(spec.cell_centre(x as usize, y as usize, z as usize), half, &t.v)
                    {
                        dist[i] = 0;
                        queue.push_back([x, y, z]);
                    }
                }
            }
        }
    }
    while let Some(c) = queue.pop_front() {
        let d = dist[spec.index(c[0] as usize, c[1] as usize, c[2] as usize)];
        for k in 0..27 {
            let q = [c[0] + k % 3 - 1, c[1] + (k / 3) % 3 - 1, c[2] + k / 9 - 1];
            if (0..3).all(|a| (0..n[a]).contains(&q[a])) {
                let j = spec.index(q[0] as usize, q[1] as usize, q[2] as usize);
                if dist[j] == u32::MAX {
                    dist[j] = d + 1;
                    queue.push_back(q);
                }
            }
        }
    }
    dist
}

/// The value scales of [`write_slices_png`] (band 0 summed over colours, W/m²/sr).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SliceScales {
    /// The value drawn white in the A and B panels.
    pub white: f32,
    /// The `|A − B|` drawn fully saturated in the difference panel.
    pub diff: f32,
}

/// Band 0 summed over the colours, `Σ_c data[12·i + 4·c]`, per cell.
fn band0(g: &ShGrid) -> Vec<f32> {
    g.data.chunks_exact(12).map(|c| c[0] + c[4] + c[8]).collect()
}

/// Writes a PNG of the middle slice along z, y and x (one row each: z-slice with x right and
/// y up, y-slice with x right and z up, x-slice with z right and y up), three panels per
/// row: A | B | A − B, of band 0 summed over the colours. A and B are grey (sRGB-encoded)
/// with one shared exposure (white = the 99th percentile of both grids' shown values), the
/// difference in false colour (red: A > B, blue: A < B, white: equal) saturating at the
/// 99th percentile of the shown `|A − B|`. Each cell is drawn as a square of pixels so that
/// the longest axis spans at least 128. Grids must share `dims` ([`Error::Config`]).
pub fn write_slices_png(a: &ShGrid, b: &ShGrid, path: &Path) -> Result<SliceScales> {
    if a.spec.dims != b.spec.dims {
        return Err(Error::Config(format!("slice PNG: dims {:?} vs {:?}", a.spec.dims, b.spec.dims)));
    }
    let [nx, ny, nz] = a.spec.dims.map(|d| d as usize);
    let (va, vb) = (band0(a), band0(b));
    let idx = |x: usize, y: usize, z: usize| (z * ny + y) * nx + x;
    // (width, height, cell of panel pixel (col, row-from-bottom)).
    type Slice<'a> = (usize, usize, Box<dyn Fn(usize, usize) -> usize + 'a>);
    let slices: [Slice; 3] = [
        (nx, ny, Box::new(move |u, v| idx(u, v, nz / 2))),
        (nx, nz, Box::new(move |u, v| idx(u, ny / 2, v))),
        (nz, ny, Box::new(move |u, v| idx(nx / 2, v, u))),
    ];
    let (mut shown, mut diffs) = (Vec::new(), Vec::new());
    for (w, h, f) in &slices {
        for v in 0..*h {
            for u in 0..*w {
                let i = f(u, v);
                shown.extend([va[i].abs(), vb[i].abs()]);
                diffs.push((va[i] - vb[i]).abs());
            }
        }
    }
    let scale_of = |v: &[f32]| {
        let p = crate::image::percentile(v, 0.99);
        if p > 0.0 && p.is_finite() {
            p
        } else {
            1.0
        }
    };
    let (white, dscale) = (scale_of(&shown), scale_of(&diffs));
    let scale = 128usize.div_ceil(nx.max(ny).max(nz)).max(1);
    let gap = 4usize;
    let (pw, ph) = (nx.max(nz) * scale, ny.max(nz) * scale);
    let (width, height) = (3 * pw + 2 * gap, 3 * ph + 2 * gap);
    let mut img = vec![40u8; width * height * 3];
    let grey = |x: f32| {
        let g = (x / white).clamp(0.0, 1.0);
        let g = if g <= 0.003_130_8 { 12.92 * g } else { 1.055 * g.powf(1.0 / 2.4) - 0.055 };
        [(g * 255.0 + 0.5) as u8; 3]
    };
    let diverging = |d: f32| {
        let t = (d / dscale).clamp(-1.0, 1.0);
        let f = ((1.0 - t.abs()) * 255.0 + 0.5) as u8;
        if t >= 0.0 {
            [255, f, f]
        } else {
            [f, f, 255]
        }
    };
    for (r, (w, h, f)) in slices.iter().enumerate() {
        for v in 0..h * scale {
            for u in 0..w * scale {
                let i = f(u / scale, v / scale);
                let cols = [grey(va[i]), grey(vb[i]), diverging(va[i] - vb[i])];
                let row = r * (ph + gap) + (h * scale - 1 - v);
                for (p, c) in cols.iter().enumerate() {
                    let col = p * (pw + gap) + u;
                    img[(row * width + col) * 3..][..3].copy_from_slice(c);
                }
            }
        }
    }
    let io = |source| Error::Io { path: path.to_path_buf(), source };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width as u32, height as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let png_err = |e: png::EncodingError| Error::Exr { path: path.to_path_buf(), msg: format!("PNG: {e}") };
    let mut wr = enc.write_header().map_err(png_err)?;
    wr.write_image_data(&img).map_err(png_err)?;
    wr.finish().map_err(png_err)?;
    Ok(SliceScales { white, diff: dscale })
}
