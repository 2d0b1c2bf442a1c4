//! Grid placement ([`GridSpec`]), the output SH grid ([`ShGrid`]) and its [`Stats`].

use crate::error::{Error, Result};
use crate::read::Read;
use crate::sh;
use glam::Vec3;

/// Largest grid dimension accepted (cells per axis).
pub const MAX_GRID_DIM: u32 = 256;
/// Largest |coordinate| of a grid corner (and, in [`crate::Lpv::compute`], of a vertex or
/// light position), scene units: a margin below the scale at which the RSM's f32 rasterizer
/// loses every texel (decision 0018).
pub const MAX_COORD: f32 = 1e15;
/// Smallest cell edge accepted: radiance is intensity / s², and s² must stay a normal f32
/// with room to spare (the Cornell box scaled by 1e-12, cell ≈ 1e-13, gave non-finite
/// radiance and lost every VPL).
pub const MIN_CELL_SIZE: f32 = 1e-9;

/// Placement of a regular grid of cubic cells.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridSpec {
    /// Cells along x, y, z.
    pub dims: [u32; 3],
    /// World position of the grid's minimum corner (scene units).
    pub origin: Vec3,
    /// Edge length of a cubic cell (scene units).
    pub cell_size: f32,
}

impl GridSpec {
    /// The 8 cells whose centres surround world point `p` (corner `k`: `+1` along x, y, z
    /// for bits 0, 1, 2 of `k`) as `(cell index, trilinear weight)`, clamped to the
    /// outermost centres (weights sum to 1, some may be 0): the read of
    /// [`ShGrid::radiance_at`] and of the bounces' surfels.
    pub fn trilinear(&self, p: Vec3) -> [(usize, f32); 8] {
        let u = (p - self.origin) / self.cell_size - 0.5;
        let mut i0 = [0usize; 3];
        let mut f = [0f32; 3];
        for a in 0..3 {
            let hi = (self.dims[a] - 1) as f32;
            let ua = u[a].clamp(0.0, hi);
            let fl = ua.floor().min((self.dims[a] as f32 - 2.0).max(0.0));
            i0[a] = fl as usize;
            f[a] = ua - fl;
        }
        std::array::from_fn(|corner| {
            let o = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
            let mut w = 1.0;
            let mut idx = [0usize; 3];
            for a in 0..3 {
                w *= if o[a] == 1 { f[a] } else { 1.0 - f[a] };
                idx[a] = (i0[a] + o[a]).min(self.dims[a] as usize - 1);
            }
            (self.index(idx[0], idx[1], idx[2]), w)
        })
    }

    /// Fits a grid to the box `[lo, hi]`: cubic cells, `n` cells along the longest
    /// axis of which one on each side is padding, the box centred on every axis.
    pub fn fit(lo: Vec3, hi: Vec3, n: u32) -> Result<GridSpec> {
        if !(lo.is_finite() && hi.is_finite()) || lo.cmpgt(hi).any() {
            return Err(Error::Config(format!("grid bounds [{lo}, {hi}] are not a finite box")));
        }
        if !(3..=MAX_GRID_DIM).contains(&n) {
            return Err(Error::Config(format!(
                "grid size {n}: must be 3..={MAX_GRID_DIM} (one padding cell on each side)"
            )));
        }
        let ext = hi - lo;
        if !ext.is_finite() {
            return Err(Error::Config(format!("grid bounds [{lo}, {hi}]: the extent overflows f32")));
        }
        let longest = ext.max_element();
        if longest <= 0.0 {
            return Err(Error::Config("grid bounds have zero extent".into()));
        }
        let cell = longest / (n - 2) as f32;
        let mut dims = [0u32; 3];
        let mut origin = Vec3::ZERO;
        for a in 0..3 {
            let inner = ((ext[a] / cell).ceil() as u32).clamp(1, n - 2);
            dims[a] = inner + 2;
            let centre = 0.5 * (lo[a] + hi[a]);
            origin[a] = centre - 0.5 * dims[a] as f32 * cell;
        }
        GridSpec::new(dims, origin, cell)
    }

    /// A grid with explicit placement; validates the values.
    pub fn new(dims: [u32; 3], origin: Vec3, cell_size: f32) -> Result<GridSpec> {
        if dims.iter().any(|&d| d == 0 || d > MAX_GRID_DIM) {
            return Err(Error::Config(format!("grid dims {dims:?}: each must be 1..={MAX_GRID_DIM}")));
        }
        if !(cell_size.is_finite() && cell_size > 0.0 && origin.is_finite()) {
            return Err(Error::Config(format!("grid cell size {cell_size} / origin {origin} invalid")));
        }
        if !(MIN_CELL_SIZE..=MAX_COORD).contains(&cell_size) {
            return Err(Error::Config(format!(
                "grid cell size {cell_size}: must be in [{MIN_CELL_SIZE:e}, {MAX_COORD:e}] scene units"
            )));
        }
        let g = GridSpec { dims, origin, cell_size };
        let far = origin.abs().max(g.max_corner().abs()).max_element();
        if far.is_nan() || far > MAX_COORD {
            return Err(Error::Config(format!(
                "grid [{origin}, {}]: a corner coordinate exceeds {MAX_COORD:e} in magnitude",
                g.max_corner()
            )));
        }
        Ok(g)
    }

    /// Number of cells.
    pub fn cell_count(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    /// Linear index of cell `(x, y, z)`: `(z·ny + y)·nx + x`.
    pub fn index(&self, x: usize, y: usize, z: usize) -> usize {
        (z * self.dims[1] as usize + y) * self.dims[0] as usize + x
    }

    /// World position of the centre of cell `(x, y, z)`.
    pub fn cell_centre(&self, x: usize, y: usize, z: usize) -> Vec3 {
        self.origin + (Vec3::new(x as f32, y as f32, z as f32) + 0.5) * self.cell_size
    }

    /// World position of the grid's maximum corner.
    pub fn max_corner(&self) -> Vec3 {
        self.origin + Vec3::new(self.dims[0] as f32, self.dims[1] as f32, self.dims[2] as f32) * self.cell_size
    }
}

/// Per-frame statistics. Flux is in watts per colour channel.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Stats {
    /// RSM texels that hold a VPL (lit geometry inside the light's cone).
    pub vpl_count: u64,
    /// VPLs whose injection cell lies outside the grid (counted, not injected).
    pub vpls_outside: u64,
    /// Flux of all VPLs, inside the grid or not (W).
    pub rsm_flux: [f64; 3],
    /// Flux injected into the grid, i.e. of the VPLs inside it (W).
    pub injected_flux: [f64; 3],
    /// Flux carried by the grid after each propagation step (entry k: after step k+1), W.
    pub flux_per_step: Vec<[f64; 3]>,
    /// Milliseconds per stage, in pipeline order.
    pub timings_ms: Vec<(String, f64)>,
    /// Wall-clock milliseconds of the whole frame.
    pub total_ms: f64,
    /// Directions each cell of this grid gathered along ([`crate::Config::directions_for`],
    /// per cascade [`crate::gather::GatherParams::directions_of`]); 0 for the propagating
    /// formulations.
    pub gather_directions: u32,
    /// What the bounces after the first did ([`crate::Config::bounces`]; cascade 0 only).
    pub bounces: BounceStats,
}

/// What a frame's bounces after the first did ([`crate::Stats::bounces`], [`crate::bounce`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BounceStats {
    /// Flux (W per channel) re-emitted by each bounce after the first, in order (bounce 2
    /// first); for [`crate::Bounces::All`] also the next bounce's, which sets the tail.
    pub flux: Vec<[f64; 3]>,
    /// Bounces after the first whose light was gathered.
    pub gathered: u32,
    /// The geometric tail's factor per channel ([`crate::bounce::tail_factor`]) that multiplied the last
    /// gathered bounce ([`crate::Bounces::All`]); `None` for a fixed count.
    pub tail: Option<[f32; 3]>,
    /// Surfels re-emitting ([`crate::bounce::surfels`]), surfel sides whose emission point lies outside
    /// the grid, and those facing an enclosed region ([`crate::bounce::Surfels::enclosed`]).
    pub surfels: usize,
    /// See `surfels`.
    pub surfels_outside: usize,
    /// See `surfels`.
    pub surfels_enclosed: usize,
    /// The animated mode's: surfels whose emission point lies outside its feedback grid
    /// ([`crate::bounce::FeedbackGrid::outside`]; they re-emit nothing into it).
    pub feedback_outside: usize,
    /// The animated mode's bounces ([`crate::bounce::Feedback`]): `flux` is what the
    /// surfels re-emitted from the previous frame's grid, gathered by this frame's part of
    /// the feedback gather (`gathered` 1).
    pub from_previous_frame: bool,
}

/// The output: SH of radiance (W/m²/sr) at cell centres, 4 coefficients × RGB per cell.
///
/// `data[12·i + 4·c + k]` is coefficient `k` (basis of [`crate::sh`]) of colour channel `c`
/// (0 = R, 1 = G, 2 = B) of cell `i` = [`GridSpec::index`]. Radiance is the accumulated
/// cell intensity divided by `cell_size²` (notes §5).
///
/// With cascades ([`crate::Config::cascades`] > 1, [`crate::cascade`]) `spec` and `data`
/// are the finest cascade (cascade 0) and [`ShGrid::coarser`] holds cascades 1… (cell size
/// doubling, the last one the fitted grid); [`ShGrid::irradiance_at_surface`] reads them
/// all, blended.
#[derive(Clone, Debug, PartialEq)]
pub struct ShGrid {
    /// Grid placement.
    pub spec: GridSpec,
    /// Coefficients, 12 per cell (see the type docs).
    pub data: Vec<f32>,
    /// Band 2 (coefficients 4..8, [`crate::sh::basis_band2`]) of a 3-band grid
    /// ([`crate::Config::bands`]): `band2[15·i + 5·c + (k − 4)]`; empty for 2 bands, the
    /// default.
    pub band2: Vec<f32>,
    /// Statistics of the frame that produced it (with cascades: the flux figures are this
    /// cascade's, the timings the whole frame's).
    pub stats: Stats,
    /// The coarser cascades, from the next one out to the fitted grid, each with its own
    /// flux statistics; empty for a single grid.
    pub coarser: Vec<ShGrid>,
    /// Two-sided cells ([`Sides`]): the radiance on either side of the cells that a scene
    /// surface crosses, which reads replace the cell's centre value with; empty (every cell
    /// one-sided) for the propagating transports, cascades and the full march.
    pub sides: Sides,
}

/// The two-sided cells of a grid (decision 0030): in every cell whose scene triangles form
/// a plane ([`crate::gather::side_planes`]), the radiance SH on each side of that plane:
/// gathered by a probe [`crate::config::SIDE_PROBE_OFFSET`] cells off the plane (a
/// *site*), or the cell's centre value where the centre lies on that side at least as far
/// off. A read at point `p` ([`ShGrid::radiance_at`]) takes, for each such cell among its
/// 8, the side `p` lies on ([`Sides::side_of`]), so that a wall's cell gives the room in
/// front of it the light in front of the wall and the room behind it the light behind,
/// rather than what its centre sees.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sides {
    /// Per cell ([`GridSpec::index`]) its two-sided cell number `j`, or [`Sides::NONE`];
    /// empty: no cell is two-sided.
    pub slot: Vec<u32>,
    /// Per two-sided cell its plane: the unit normal `N` and the offset `h` of the plane
    /// from the cell's centre along `N` (cells), `[N.x, N.y, N.z, h]`.
    pub planes: Vec<[f32; 4]>,
    /// Per two-sided cell the sites of its front (where `N` points) and back, or
    /// [`Sides::NONE`] where the cell's own value stands for that side.
    pub sites: Vec<[u32; 2]>,
    /// Per site the radiance SH (W/m²/sr), 12 floats as [`ShGrid::data`]:
    /// `data[12·site + 4·c + k]`.
    pub data: Vec<f32>,
    /// Band 2 of a 3-band grid's sites, `band2[15·site + 5·c + (k − 4)]`; empty for 2
    /// bands.
    pub band2: Vec<f32>,
}

impl Sides {
    /// [`Sides::slot`] of a one-sided cell, [`Sides::sites`] of a side the centre gives.
    pub const NONE: u32 = u32::MAX;

    /// Two-sided cells with these planes and sites ([`Sides::slot`], [`Sides::planes`],
    /// [`Sides::sites`]) and no values yet.
    pub fn new(slot: Vec<u32>, planes: Vec<[f32; 4]>, sites: Vec<[u32; 2]>) -> Sides {
        Sides { slot, planes, sites, data: Vec::new(), band2: Vec::new() }
    }

    /// Two-sided cells in all.
    pub fn len(&self) -> usize {
        self.planes.len()
    }

    /// Whether no cell is two-sided.
    pub fn is_empty(&self) -> bool {
        self.planes.is_empty()
    }

    /// Sites in all (the gathered sides).
    pub fn site_count(&self) -> usize {
        self.sites.iter().flatten().filter(|&&s| s != Sides::NONE).count()
    }

    /// The two-sided cell number of cell `i`, if it is one.
    pub fn of(&self, i: usize) -> Option<usize> {
        self.slot.get(i).copied().filter(|&j| j != Sides::NONE).map(|j| j as usize)
    }

    /// Which side of two-sided cell `j` (cell `i` of `spec`) world point `p` lies on: 0 in
    /// front of its plane (on it too), 1 behind.
    pub fn side_of(&self, spec: &GridSpec, i: usize, j: usize, p: Vec3) -> usize {
        let [nx, ny, _] = spec.dims.map(|d| d as usize);
        let c = Vec3::new((i % nx) as f32, ((i / nx) % ny) as f32, (i / (nx * ny)) as f32) + 0.5;
        let q = (p - spec.origin) / spec.cell_size - c;
        let [a, b, cz, h] = self.planes[j];
        if a * q.x + b * q.y + cz * q.z - h >= 0.0 {
            0
        } else {
            1
        }
    }

    /// The site a read at `p` takes for cell `i` of `spec`: `None` where it reads the
    /// cell's own value (a one-sided cell, or the side its centre gives).
    pub fn site(&self, spec: &GridSpec, i: usize, p: Vec3) -> Option<usize> {
        let j = self.of(i)?;
        let s = self.sites[j][self.side_of(spec, i, j, p)];
        (s != Sides::NONE).then_some(s as usize)
    }

    /// The row of the gather's output (its cells, then the sites:
    /// [`crate::gather::side_rows`]) that a read at `p` takes for cell `i` of `spec`.
    pub fn row(&self, spec: &GridSpec, i: usize, p: Vec3) -> usize {
        match self.site(spec, i, p) {
            Some(s) => spec.cell_count() + s,
            None => i,
        }
    }
}

impl ShGrid {
    /// A zero grid.
    pub fn zeros(spec: GridSpec) -> ShGrid {
        ShGrid {
            spec,
            data: vec![0.0; spec.cell_count() * 12],
            band2: Vec::new(),
            stats: Stats::default(),
            coarser: Vec::new(),
            sides: Sides::default(),
        }
    }

    /// The cascades, finest first: this grid (its `spec`, `data`, `stats`), then
    /// [`ShGrid::coarser`]. One entry for a single grid.
    pub fn cascades(&self) -> Vec<&ShGrid> {
        std::iter::once(self).chain(self.coarser.iter()).collect()
    }

    /// Coefficients `[channel][k]` of cell `(x, y, z)`.
    pub fn coeffs(&self, x: usize, y: usize, z: usize) -> [[f32; 4]; 3] {
        let i = self.spec.index(x, y, z) * 12;
        let d = &self.data[i..i + 12];
        [[d[0], d[1], d[2], d[3]], [d[4], d[5], d[6], d[7]], [d[8], d[9], d[10], d[11]]]
    }

    /// Radiance SH `[channel][k]` at world point `p`, trilinearly interpolated between cell
    /// centres (clamped to the outermost centres), a two-sided cell ([`ShGrid::sides`])
    /// giving the side `p` lies on.
    pub fn radiance_at(&self, p: Vec3) -> [[f32; 4]; 3] {
        let mut out = [[0f32; 4]; 3];
        self.trilinear(p, |w, i| {
            let c = self.cell_values(i, p);
            for ch in 0..3 {
                for k in 0..4 {
                    out[ch][k] += w * c[4 * ch + k];
                }
            }
        });
        out
    }

    /// Band 2 `[channel][k − 4]` at `p`, interpolated as [`ShGrid::radiance_at`]; zero
    /// for a 2-band grid.
    pub fn band2_at(&self, p: Vec3) -> [[f32; 5]; 3] {
        let mut out = [[0f32; 5]; 3];
        if self.band2.is_empty() {
            return out;
        }
        self.trilinear(p, |w, i| {
            let c = self.cell_band2(i, p);
            for ch in 0..3 {
                for k in 0..5 {
                    out[ch][k] += w * c[5 * ch + k];
                }
            }
        });
        out
    }

    /// The 12 coefficients cell `i` gives a read at `p`: its side of `p` where it is
    /// two-sided ([`Sides::site`]), else its own.
    fn cell_values(&self, i: usize, p: Vec3) -> &[f32] {
        match self.sides.site(&self.spec, i, p) {
            Some(s) => &self.sides.data[s * 12..][..12],
            None => &self.data[i * 12..i * 12 + 12],
        }
    }

    /// Band 2 (15 floats) of cell `i` for a read at `p`, as [`ShGrid::cell_values`].
    fn cell_band2(&self, i: usize, p: Vec3) -> &[f32] {
        match self.sides.site(&self.spec, i, p) {
            Some(s) => &self.sides.band2[s * 15..][..15],
            None => &self.band2[i * 15..i * 15 + 15],
        }
    }

    /// Calls `add(weight, cell index)` for the (up to 8) cells whose centres surround `p`,
    /// trilinear weights ([`GridSpec::trilinear`]); zero weights skipped.
    fn trilinear(&self, p: Vec3, mut add: impl FnMut(f32, usize)) {
        for (i, w) in self.spec.trilinear(p) {
            if w != 0.0 {
                add(w, i);
            }
        }
    }

    /// Irradiance (W/m², RGB) at world point `p` on a surface with unit normal `n`:
    /// `E = ∫ L(ω) ⟨−n, ω⟩₊ dω` (notes §5; `ω` is the direction light travels) from the
    /// trilinearly interpolated radiance SH, read with the default [`Read`] — never
    /// negative ([`crate::read`]).
    pub fn irradiance(&self, p: Vec3, n: Vec3) -> Vec3 {
        self.irradiance_with(p, n, Read::default())
    }

    /// [`ShGrid::irradiance`] with the reconstruction `read` ([`Read::ClampedIncoming`], the
    /// default, takes out the light leaving the surface and clamps the radiance per
    /// direction, [`crate::read::clamped_incoming`]; [`Read::Linear`] is the plain dot
    /// product with the cosine lobe around `−n`, which can be negative). A 3-band grid adds
    /// its band 2, weighted by [`crate::read::BAND2_READ_WEIGHT`]
    /// ([`crate::read::irradiance_3`] for the others).
    pub fn irradiance_with(&self, p: Vec3, n: Vec3, read: Read) -> Vec3 {
        let l = self.radiance_at(p);
        if matches!(read, Read::ClampedRadiance | Read::ClampedIncoming) {
            let l2 = (!self.band2.is_empty()).then(|| self.band2_at(p));
            let l2 = l2.as_ref().map(|b| (b, crate::read::BAND2_READ_WEIGHT));
            return Vec3::from_array(if read == Read::ClampedIncoming {
                crate::read::clamped_incoming(&l, l2, n)
            } else {
                crate::read::clamped_radiance(&l, l2, n)
            });
        }
        if self.band2.is_empty() {
            return Vec3::from_array(std::array::from_fn(|ch| crate::read::irradiance(&l[ch], n, read)));
        }
        let l2 = self.band2_at(p);
        Vec3::from_array(std::array::from_fn(|ch| {
            crate::read::irradiance_3(&l[ch], &l2[ch], n, read, crate::read::BAND2_READ_WEIGHT)
        }))
    }

    /// Total flux (W, RGB) carried by the grid's intensity, `Σ 2√π·c0·s²` over cells.
    pub fn flux(&self) -> [f64; 3] {
        let s2 = (self.spec.cell_size as f64).powi(2);
        let mut f = [0f64; 3];
        for cell in self.data.chunks_exact(12) {
            for (ch, fc) in f.iter_mut().enumerate() {
                *fc += cell[4 * ch] as f64 * sh::FLUX_FROM_C0 as f64 * s2;
            }
        }
        f
    }
}
