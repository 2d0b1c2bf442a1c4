//! Cascaded grids (Kaplanyan & Dachsbacher, "Cascaded light propagation volumes", I3D
//! 2010): nested grids of (up to) equal cell count, each with twice the cell size of the
//! one inside it, centred near the camera, so that cells are fine where the viewer looks
//! and coarse far away. The outermost cascade is the single fitted grid
//! ([`crate::Config::grid`]); cascade `k` has `2^(K−1−k)` times smaller cells.
//!
//! Placement ([`place`]): every inner cascade is centred on the camera position pushed
//! along the view direction by [`crate::config::CASCADE_PUSH`] of its own extent (the
//! bounds' centre without a camera), its corner snapped to its *next* cascade's cell
//! boundaries (multiples of `2·s_k` from the outer grid's corner, so its cells pair up
//! into the next one's, which the gather needs) and clamped inside the next cascade.
//! [`Anchors`] keep each placement until its target has moved more than one of its cells
//! (hysteresis), so a slowly moving camera does not change the grid at all.
//!
//! Transport: the gather ([`crate::gather::RecordLayout`]) marches each cascade's own cells
//! near the cell and the coarser cascades beyond, so every cascade holds the whole field;
//! propagation is refused with cascades (`Config::validate`).
//!
//! Reading: [`crate::ShGrid::irradiance_at_surface`] reads the finest cascade containing the
//! lookup point and blends into the next coarser one over [`BLEND_CELLS`] cells of its
//! border, where that border lies inside the outermost cascade (not on the scene's edge).

use crate::error::{Error, Result};
use crate::grid::{GridSpec, ShGrid};
use crate::read::Read;
use crate::scene::Camera;
use glam::Vec3;

/// Width, in the inner cascade's cells, of the band inside an inner cascade's border over
/// which reads blend linearly into the next coarser cascade (decision 0013).
pub const BLEND_CELLS: f32 = 2.0;

pub use crate::config::MAX_CASCADES;

/// The point cascades are centred on: the camera position pushed along its view direction
/// by `push` times `extent` (scene units), or `fallback` (the bounds' centre) without a
/// camera.
pub fn target(camera: Option<&Camera>, push: f32, extent: f32, fallback: Vec3) -> Vec3 {
    match camera {
        Some(c) => {
            let d = (c.look_at - c.position).normalize_or_zero();
            c.position + d * (push * extent)
        }
        None => fallback,
    }
}

/// Cells per axis of inner cascade `k` of `count` around `outer` with `cells` along the
/// longest axis: `cells` rounded up to even, but no more than the outer grid covers at
/// that cell size (a flat room keeps its height).
fn inner_dims(outer: &GridSpec, cells: u32, k: u32, count: u32) -> [u32; 3] {
    let scale = 1u32 << (count - 1 - k);
    let n = cells.next_multiple_of(2);
    outer.dims.map(|d| n.min(d * scale))
}

/// Where each cascade last snapped, kept between frames by [`crate::Lpv`] for hysteresis.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Anchors {
    /// The outer grid and cascade count the anchors belong to (a change resets them).
    key: Option<(GridSpec, u32, u32)>,
    /// Per inner cascade (finest first): the target it snapped to, and its corner.
    snapped: Vec<(Vec3, Vec3)>,
}

/// The cascades (finest first, the outer grid last) for `count` cascades around the
/// fitted grid `outer` with `cells` along the longest axis, centred per [`target`] with
/// `push`. `anchors` holds the previous frame's placements: a cascade whose target moved
/// by at most one of its cells (on every axis) since it last snapped keeps its corner.
pub fn place(
    outer: &GridSpec,
    cells: u32,
    count: u32,
    camera: Option<&Camera>,
    push: f32,
    anchors: &mut Anchors,
) -> Result<Vec<GridSpec>> {
    if !(1..=MAX_CASCADES).contains(&count) {
        return Err(Error::Config(format!("cascades {count}: must be 1..={MAX_CASCADES}")));
    }
    let key = Some((*outer, cells, count));
    if anchors.key != key {
        *anchors = Anchors { key, snapped: vec![(Vec3::NAN, Vec3::NAN); count as usize - 1] };
    }
    let centre = outer.origin + 0.5 * (outer.max_corner() - outer.origin);
    let mut specs = vec![*outer];
    // From the outside in: each cascade nests in the one just placed.
    for k in (0..count - 1).rev() {
        let next = specs[0];
        let cell = outer.cell_size / (1u32 << (count - 1 - k)) as f32;
        let dims = inner_dims(outer, cells, k, count);
        let size = Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32) * cell;
        let t = target(camera, push, size.max_element(), centre);
        let (prev_t, prev_o) = anchors.snapped[k as usize];
        let fits = |o: Vec3| GridSpec::new(dims, o, cell).is_ok_and(|g| nests(&g, &next));
        let keep = prev_t.is_finite() && (t - prev_t).abs().max_element() <= cell && fits(prev_o);
        let corner = if keep {
            prev_o
        } else {
            // Snap to multiples of the next cascade's cell from the outer corner, then
            // clamp inside the next cascade (whose corner is on that lattice too).
            let q = 2.0 * cell;
            let want = ((t - 0.5 * size - outer.origin) / q).round();
            let lo = ((next.origin - outer.origin) / q).round();
            let hi = lo + Vec3::new(next.dims[0] as f32, next.dims[1] as f32, next.dims[2] as f32)
                - Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32) / 2.0;
            let o = outer.origin + want.clamp(lo, hi) * q;
            anchors.snapped[k as usize] = (t, o);
            o
        };
        specs.insert(0, GridSpec::new(dims, corner, cell)?);
    }
    Ok(specs)
}

/// The grids of a frame of `config` for a scene with bounds `[lo, hi]` and `camera`, finest
/// first: the fitted grid alone, or [`crate::Config::cascades`] cascades around it
/// ([`place`] with `anchors`, the previous frames' placements).
pub fn specs(
    config: &crate::Config,
    (lo, hi): (Vec3, Vec3),
    camera: Option<&Camera>,
    anchors: &mut Anchors,
) -> Result<Vec<GridSpec>> {
    let outer = config.grid_spec(lo, hi)?;
    match config.cells() {
        Some(cells) if config.cascades > 1 => {
            place(&outer, cells, config.cascades, camera, crate::config::CASCADE_PUSH, anchors)
        }
        _ => Ok(vec![outer]),
    }
}

/// The grids a fresh [`crate::Lpv`] with `config` computes for `scene` on its first frame
/// ([`specs`] without history): what tools that must match `lpv grid`'s placement (`lpv
/// oracle`) use.
pub fn specs_for(config: &crate::Config, scene: &crate::Scene) -> Result<Vec<GridSpec>> {
    specs(config, scene.bounds(), scene.camera.as_ref(), &mut Anchors::default())
}

/// Whether `inner` lies inside `outer` (within a thousandth of a cell).
fn nests(inner: &GridSpec, outer: &GridSpec) -> bool {
    let e = 1e-3 * outer.cell_size;
    inner.origin.cmpge(outer.origin - e).all() && inner.max_corner().cmple(outer.max_corner() + e).all()
}

/// Blend weight of an inner cascade `g` at point `q` (scene units): 1 deeper than
/// [`BLEND_CELLS`] cells inside the band between its outermost cell centres, falling
/// linearly to 0 at them (0 outside); sides that lie on the border of `outer`, the
/// outermost cascade (the scene's edge, where no coarser cascade is better), do not blend.
/// A side shared with the next cascade inside the outermost one blends like any other (the
/// next cascade blends out there too, into the one around it).
pub fn blend_weight(g: &GridSpec, outer: &GridSpec, q: Vec3) -> f32 {
    let s = g.cell_size;
    let (lo, hi) = (g.origin + 0.5 * s, g.max_corner() - 0.5 * s);
    let e = 1e-3 * outer.cell_size;
    let mut d = f32::INFINITY;
    for a in 0..3 {
        if g.origin[a] > outer.origin[a] + e {
            d = d.min(q[a] - lo[a]);
        }
        if g.max_corner()[a] < outer.max_corner()[a] - e {
            d = d.min(hi[a] - q[a]);
        }
    }
    (d / (BLEND_CELLS * s)).clamp(0.0, 1.0)
}

impl ShGrid {
    /// Irradiance (W/m², RGB) on a surface at `p` with unit normal `n`, read `offset_cells`
    /// cells along `n` (each cascade in its own cells) with `read`: from the finest
    /// cascade whose blend weight there ([`blend_weight`]) is positive,
    /// mixed linearly with the next coarser ones. For a single grid it is
    /// [`ShGrid::irradiance_with`] at `p + offset_cells·cell_size·n`.
    pub fn irradiance_at_surface(&self, p: Vec3, n: Vec3, offset_cells: f32, read: Read) -> Vec3 {
        let all = self.cascades();
        let outer = &all[all.len() - 1].spec;
        let mut e = Vec3::ZERO;
        let mut rest = 1f32;
        for (k, g) in all.iter().enumerate() {
            let delta = offset_cells * g.spec.cell_size;
            let q = p + n * delta;
            let w = if k + 1 < all.len() { blend_weight(&g.spec, outer, q) } else { 1.0 };
            if w > 0.0 {
                e += g.irradiance_with(q, n, read) * (rest * w);
                rest *= 1.0 - w;
            }
            if rest <= 0.0 {
                break;
            }
        }
        e
    }

    /// The index of the finest cascade that [`ShGrid::irradiance_at_surface`] reads with a
    /// weight of at least ½ at `p` (0 for a single grid; where it changes between
    /// neighbouring pixels lies a cascade seam).
    pub fn cascade_at(&self, p: Vec3, n: Vec3, offset_cells: f32) -> usize {
        let all = self.cascades();
        let outer = &all[all.len() - 1].spec;
        for k in 0..all.len() - 1 {
            let q = p + n * (offset_cells * all[k].spec.cell_size);
            if blend_weight(&all[k].spec, outer, q) >= 0.5 {
                return k;
            }
        }
        all.len() - 1
    }
}
