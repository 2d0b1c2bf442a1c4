//! Stage 1 — reflective shadow maps (`kernels/rsm.cl`; CPU twin `src/cpu/rsm.rs`).
//!
//! Every light becomes one or more [`View`]s (spot: one perspective map of half-angle =
//! cutoff; point: six 90° cube faces; directional: one orthographic map fitted to the
//! scene bounds). Each view is rasterized at `res × res` texels; each texel that sees
//! geometry becomes a surfel with position, normal facing the light, reflected flux
//! `Φ = albedo·I·ω_t` (exact texel solid angle; 0 outside a spot's cone) or
//! `Φ = albedo·E⊥·A⊥` (orthographic), and true area `A` (notes §1).

use crate::cl::{kernel_args, launch, local_size, Cl, Kernel, Local, StageEvents};
use crate::error::Result;
use crate::scene::{Light, Triangle};
use glam::Vec3;
use ocl::Buffer;

/// The RSM kernels' layout constants, defined once in [`crate::sh`] (which writes them into
/// the kernels' generated header).
pub use crate::sh::{BAND_ROWS, CLIP_INTS, SNAP_INTS, TRI_FLOATS, VIEW_FLOATS};
/// Local size of the per-triangle binning kernels.
const BIN_LOCAL: usize = 64;
/// Local size of the bin fill: a larger work-group reserves list slots for more triangles
/// per global atomic.
const FILL_LOCAL: usize = 256;
/// Slots of the clipped-polygon cache: triangles that clipping turns into polygons are
/// clipped once per view by the binning and kept here; past this many the raster clips the
/// rest again in each band they touch (same texels, slower).
pub const CLIP_SLOTS: usize = 16384;

/// One rasterization view of a light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// Light position (perspective) or centre of the near plane (orthographic).
    pub origin: Vec3,
    /// Orthographic (directional light) or perspective.
    pub ortho: bool,
    /// Image-plane x axis (unit).
    pub right: Vec3,
    /// Image-plane y axis (unit).
    pub up: Vec3,
    /// Viewing direction (unit).
    pub forward: Vec3,
    /// Perspective: tangent of the half-angle along x; orthographic: half-width.
    pub sx: f32,
    /// Perspective: tangent of the half-angle along y; orthographic: half-height.
    pub sy: f32,
    /// Near clipping distance along `forward`.
    pub near: f32,
    /// Radiant intensity (W/sr) or, orthographic, irradiance (W/m²), RGB.
    pub radiometry: Vec3,
    /// Cosine of a spot's cutoff; `-2` when there is none.
    pub cos_cutoff: f32,
    /// Axis of a spot's cone (unit): `forward` for a light's own view; the lattice blend's
    /// nodes ([`blended_views`]) look along a snapped direction and cut the cone around
    /// the spot's true axis.
    pub axis: Vec3,
    /// Share of its light this view carries (1 for a light's own view; the lattice blend's
    /// nodes, [`blended_views`], carry weights that sum to 1 over a light): scales every
    /// texel's flux *and* surfel area, so that the nodes' occluders add up to one light's.
    pub weight: f32,
}

impl View {
    /// The layout `kernels/rsm.cl` reads.
    pub fn to_floats(&self) -> [f32; VIEW_FLOATS] {
        let mut f = [0f32; VIEW_FLOATS];
        f[0..3].copy_from_slice(&self.origin.to_array());
        f[3] = if self.ortho { 1.0 } else { 0.0 };
        f[4..7].copy_from_slice(&self.right.to_array());
        f[7] = self.sx;
        f[8..11].copy_from_slice(&self.up.to_array());
        f[11] = self.sy;
        f[12..15].copy_from_slice(&self.forward.to_array());
        f[15] = self.near;
        f[16..19].copy_from_slice(&self.radiometry.to_array());
        f[19] = self.cos_cutoff;
        f[20] = self.weight;
        f[21..24].copy_from_slice(&self.axis.to_array());
        f
    }
}

/// An orthonormal basis `(right, up)` for viewing along unit `fwd`.
fn basis(fwd: Vec3) -> (Vec3, Vec3) {
    let hint = if fwd.y.abs() < 0.99 { Vec3::Y } else { Vec3::X };
    let right = fwd.cross(hint).normalize();
    (right, right.cross(fwd))
}

/// The views of all lights, in light order (a point light contributes six).
/// `bounds` are the scene's; they set the near plane and fit orthographic views.
pub fn views_for_lights(lights: &[Light], bounds: (Vec3, Vec3)) -> Vec<View> {
    let (lo, hi) = bounds;
    let diag = (hi - lo).length().max(1e-30);
    let near = 1e-5 * diag;
    let mut out = Vec::new();
    for light in lights {
        match *light {
            Light::Spot { position, direction, cutoff_deg, intensity } => {
                let fwd = direction.normalize();
                let (right, up) = basis(fwd);
                let t = cutoff_deg.to_radians().tan();
                out.push(View {
                    origin: position,
                    ortho: false,
                    right,
                    up,
                    forward: fwd,
                    sx: t,
                    sy: t,
                    near,
                    radiometry: intensity,
                    cos_cutoff: cutoff_deg.to_radians().cos(),
                    weight: 1.0,
                    axis: fwd,
                });
            }
            Light::Point { position, intensity } => {
                for fwd in [Vec3::X, Vec3::NEG_X, Vec3::Y, Vec3::NEG_Y, Vec3::Z, Vec3::NEG_Z] {
                    let (right, up) = basis(fwd);
                    out.push(View {
                        origin: position,
                        ortho: false,
                        right,
                        up,
                        forward: fwd,
                        sx: 1.0,
                        sy: 1.0,
                        near,
                        radiometry: intensity,
                        cos_cutoff: -2.0,
                        weight: 1.0,
                        axis: fwd,
                    });
                }
            }
            Light::Directional { direction, irradiance } => {
                let fwd = direction.normalize();
                let (right, up) = basis(fwd);
                let mut mn = Vec3::splat(f32::INFINITY);
                let mut mx = Vec3::splat(f32::NEG_INFINITY);
                for i in 0..8 {
                    let c = Vec3::new(
                        if i & 1 == 0 { lo.x } else { hi.x },
                        if i & 2 == 0 { lo.y } else { hi.y },
                        if i & 4 == 0 { lo.z } else { hi.z },
                    );
                    let v = Vec3::new(c.dot(right), c.dot(up), c.dot(fwd));
                    mn = mn.min(v);
                    mx = mx.max(v);
                }
                let margin = 1e-4 * diag;
                let centre = 0.5 * (mn + mx);
                out.push(View {
                    origin: right * centre.x + up * centre.y + fwd * (mn.z - margin),
                    ortho: true,
                    right,
                    up,
                    forward: fwd,
                    sx: 0.5 * (mx.x - mn.x) + margin,
                    sy: 0.5 * (mx.y - mn.y) + margin,
                    near: 0.0,
                    radiometry: irradiance,
                    cos_cutoff: -2.0,
                    weight: 1.0,
                    axis: fwd,
                });
            }
        }
    }
    out
}

/// Pitch of [`blended_views`]' spot lattice in RSM texels (before its rounding to a power
/// of 2).
pub const SPOT_PITCH_TEXELS: f32 = 0.5;

/// Pitch of [`blended_views`]' directional lattice in RSM texels over the bounds' diagonal
/// (before its rounding to a power of 2).
pub const DIRECTIONAL_PITCH_TEXELS: f32 = 8.0;

/// Pitch of [`blended_views`]' point-light lattice (per cube face) in RSM texels (before its
/// rounding to a power of 2).
pub const POINT_PITCH_TEXELS: f32 = 1.0;

/// Lattice of a blended spot's view direction ([`blended_views`]): the view looks along the
/// spot's direction rounded to multiples of `1/SPOT_VIEW_SNAP` per component (then
/// normalised), so that a rotating spot keeps its texel lattice while its cone turns
/// within it; 0 = the view follows the spot's direction.
pub const SPOT_VIEW_SNAP: f32 = 32.0;

/// Distance from `p` along unit `d` to where the ray leaves the box `[lo, hi]`; `None`
/// when it never is inside it ahead of `p`.
fn exit_distance(p: Vec3, d: Vec3, lo: Vec3, hi: Vec3) -> Option<f32> {
    let (mut t0, mut t1) = (0f32, f32::INFINITY);
    for a in 0..3 {
        if d[a].abs() < 1e-12 {
            if p[a] < lo[a] || p[a] > hi[a] {
                return None;
            }
        } else {
            let (ta, tb) = ((lo[a] - p[a]) / d[a], (hi[a] - p[a]) / d[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
    }
    (t1 > t0 && t1.is_finite()).then_some(t1)
}

/// `2^round(log2 x)` for a positive finite `x`: the lattice pitch changes only in octave
/// jumps, never continuously (a continuously changing pitch would move every node).
fn octave(x: f32) -> f32 {
    x.log2().round().exp2()
}

/// The bilinear nodes around lattice coordinates `(a, b)` (pitch 1): `(i, j, weight)` with
/// the weight-0 nodes left out (weights sum to 1).
fn bilinear_nodes(a: f32, b: f32) -> Vec<(f32, f32, f32)> {
    let (fa, fb) = (a.floor(), b.floor());
    let (wa, wb) = (a - fa, b - fb);
    let mut out = Vec::with_capacity(4);
    for (i, ua) in [(fa, 1.0 - wa), (fa + 1.0, wa)] {
        for (j, ub) in [(fb, 1.0 - wb), (fb + 1.0, wb)] {
            if ua * ub > 0.0 {
                out.push((i, j, ua * ub));
            }
        }
    }
    out
}

/// The bilinear lattice nodes of perspective view `v` (a spot's, or one cube face of a point
/// light) in its own image plane: its origin's coordinates along `right` and `up` snap to a
/// lattice of pitch `pitch_texels` × the texel footprint (`fres` texels across) where the
/// view axis leaves `bounds` (their diagonal when it does not), rounded to a power of 2;
/// pushes one view per node of non-zero weight (`v` itself where the coordinates are not
/// finite).
fn image_plane_nodes(v: View, pitch_texels: f32, bounds: (Vec3, Vec3), fres: f32, out: &mut Vec<View>) {
    let (lo, hi) = bounds;
    let diag = (hi - lo).length().max(1e-30);
    let p = v.origin;
    let d = exit_distance(p, v.forward, lo, hi).unwrap_or(diag).max(1e-6 * diag);
    let q = octave(pitch_texels * 2.0 * v.sx * d / fres);
    let (a, b) = (p.dot(v.right) / q, p.dot(v.up) / q);
    if !(a.is_finite() && b.is_finite()) {
        out.push(v);
        return;
    }
    for (i, j, w) in bilinear_nodes(a, b) {
        let origin = p + v.right * (i * q - p.dot(v.right)) + v.up * (j * q - p.dot(v.up));
        out.push(View { origin, weight: w, ..v });
    }
}

/// The lights' RSM views with the lattice blend ([`crate::Tuning::rsm_blend`], issue 12):
/// each light's view is replaced by the views of up to 4 nodes of a lattice fixed in the
/// light's own space, with bilinear weights ([`View::weight`]) that sum to 1, so that a
/// slowly moving light changes the weights slowly instead of re-sampling the scene (each
/// node's texels stay where they are while the light moves between the nodes).
///
/// * Spot: the view looks along the spot's direction snapped to the lattice of
///   [`SPOT_VIEW_SNAP`] (its frustum widened to hold the cone, which is cut around the true
///   axis, [`View::axis`]), so that a rotating spot turns its cone over a fixed texel
///   lattice; the position's coordinates along that view's `right` and `up` axes snap to a
///   lattice of pitch `q` = [`SPOT_PITCH_TEXELS`] × the texel footprint at the distance `D`
///   where the view axis leaves the scene bounds (the bounds' diagonal when it does not),
///   rounded to a power of 2 (decision 0010: the position blend removes the spot's
///   re-sampling flicker, the direction snap the rotating spot's).
/// * Directional: the direction's azimuth about +y and its elevation snap to a lattice of
///   pitch π/m ≈ [`DIRECTIONAL_PITCH_TEXELS`] × one texel of the fitted orthographic view
///   over the bounds' diagonal (radians; `m` even, so that the azimuth lattice closes
///   around the circle and ±y are nodes: no seam, and a light passing over a pole stays
///   continuous).
/// * Point: each of the six cube faces keeps its fixed orientation (a lattice fixed in
///   direction space already) and its origin snaps, in the face's image plane, to a lattice
///   of pitch [`POINT_PITCH_TEXELS`] × the texel footprint where the face's axis leaves the
///   bounds (rounded to a power of 2); each face's nodes render that face only (up to 24
///   views). Motion along a face's axis is not blended for that face.
///
/// A light exactly on a node gives one view. `res` is the RSM resolution. Deterministic
/// (f32 arithmetic in a fixed order).
pub fn blended_views(lights: &[Light], bounds: (Vec3, Vec3), res: u32) -> Vec<View> {
    let (lo, hi) = bounds;
    let diag = (hi - lo).length().max(1e-30);
    let fres = res.max(1) as f32;
    let mut out = Vec::new();
    for light in lights {
        let base = views_for_lights(std::slice::from_ref(light), bounds);
        match *light {
            Light::Spot { cutoff_deg, .. } => {
                let mut v = base[0];
                let k = SPOT_VIEW_SNAP;
                if k > 0.0 {
                    // The view looks along the direction snapped to the lattice (1/k per
                    // component), widened to hold the cone around the true axis anywhere
                    // in its lattice cell; the cone is cut around the true axis (`axis`).
                    let e = 0.5 * 3f32.sqrt() / k;
                    let half = cutoff_deg.to_radians() + e / (1.0 - e);
                    let fs = (v.forward * k).round() / k;
                    if half < 89.5f32.to_radians() && fs.length() > 0.5 {
                        let fs = fs.normalize();
                        let (right, up) = basis(fs);
                        let t = half.tan();
                        v = View { right, up, forward: fs, sx: t, sy: t, ..v };
                    }
                }
                image_plane_nodes(v, SPOT_PITCH_TEXELS, bounds, fres, &mut out);
            }
            Light::Directional { direction, irradiance } => {
                let dn = direction.normalize();
                let v = base[0];
                if !dn.is_finite() {
                    out.push(v);
                    continue;
                }
                // step = π/m, m even: the azimuth lattice closes around the circle (no seam
                // at ±π) and the poles are nodes (a light passing over a pole moves
                // continuously onto the pole's node, whatever its azimuth).
                // (the raw pitch rounded to a power of 2 first, so that m changes only in
                // octave jumps as the fitted view's extent varies with the direction)
                let raw = octave(DIRECTIONAL_PITCH_TEXELS * 2.0 * v.sx / fres / diag);
                let m = 2.0 * (std::f32::consts::FRAC_PI_2 / raw).round().max(1.0);
                let step = std::f32::consts::PI / m;
                let (az, el) = (dn.x.atan2(dn.z), dn.y.clamp(-1.0, 1.0).asin());
                let pole = (m / 2.0) as i64;
                for (i, j, w) in bilinear_nodes(az / step, el / step) {
                    let (a, e) = (i * step, j * step);
                    let nd = if (j as i64).abs() >= pole {
                        Vec3::new(0.0, if j > 0.0 { 1.0 } else { -1.0 }, 0.0)
                    } else {
                        Vec3::new(e.cos() * a.sin(), e.sin(), e.cos() * a.cos())
                    };
                    let nv = views_for_lights(&[Light::Directional { direction: nd, irradiance }], bounds)[0];
                    out.push(View { weight: w, ..nv });
                }
            }
            Light::Point { .. } => {
                // Each cube face in its own image plane (its nodes render that face only).
                for v in base {
                    image_plane_nodes(v, POINT_PITCH_TEXELS, bounds, fres, &mut out);
                }
            }
        }
    }
    out
}

/// The views a frame renders for `lights` at RSM resolution `res`: [`blended_views`] with
/// the lattice blend (`blend`, [`crate::Tuning::rsm_blend`]), else [`views_for_lights`].
/// The one place that decides
/// (the frame, the memory estimate and `lpv bench`'s per-texel figures use it).
pub fn frame_views(lights: &[Light], bounds: (Vec3, Vec3), res: u32, blend: bool) -> Vec<View> {
    if blend {
        blended_views(lights, bounds, res)
    } else {
        views_for_lights(lights, bounds)
    }
}

/// The kernels' triangle table: per triangle `v0, v1, v2, albedo` (12 floats).
pub fn triangle_table(tris: &[Triangle]) -> Vec<f32> {
    let mut t = Vec::with_capacity(tris.len() * TRI_FLOATS);
    for tri in tris {
        for v in tri.v {
            t.extend_from_slice(&v.to_array());
        }
        t.extend_from_slice(&tri.albedo.to_array());
    }
    t
}

/// Texels of all views: `[view][row][column]`, each field 4 floats per texel.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RsmTexels {
    /// Surfel position (xyz) and true area (w), scene units.
    pub pos_area: Vec<[f32; 4]>,
    /// Unit normal facing the light (xyz); w = 1 for a VPL, 0 for geometry outside a
    /// spot cone (GV only), −1 for an empty texel.
    pub nrm_flag: Vec<[f32; 4]>,
    /// Reflected flux RGB (W); w unused.
    pub flux: Vec<[f32; 4]>,
}

/// First capacity of the RSM bin lists, (triangle, band) pairs: most triangles touch one
/// or two bands of [`BAND_ROWS`] rows; a frame that needs more grows the lists.
pub fn initial_bin_capacity(ntri: usize, res: usize) -> usize {
    2 * ntri + 8 * res.div_ceil(BAND_ROWS)
}

/// Slots of the clipped-polygon cache for `ntri` triangles: one per triangle up to
/// [`CLIP_SLOTS`].
pub fn clip_slots(ntri: usize) -> usize {
    ntri.clamp(1, CLIP_SLOTS)
}

/// Device side of the RSM stage.
pub(crate) struct ClRsm {
    bin_count: Kernel,
    bin_count16: Kernel,
    /// Bin with `rsm_bin_count16` (16 triangles per work-item in float16 lanes) instead of
    /// `rsm_bin_count` (one per work-item); same bins, same snapped vertices. Set by
    /// `ClPipeline::set_kernel_layout`.
    pub lanes: bool,
    bin_scan: Kernel,
    bin_fill: Kernel,
    raster: Kernel,
    resolve: Kernel,
    omega: Kernel,
    /// Texel solid-angle tables by `(res, sx bits, sy bits)`, computed once each.
    omega_tables: Vec<((usize, u32, u32), Buffer<f32>)>,
}

/// Device-side RSM texels (float4 arrays) for all views.
pub(crate) struct RsmBuffers {
    pub pos_area: Buffer<f32>,
    pub nrm_flag: Buffer<f32>,
    pub flux: Buffer<f32>,
    pub depth: Buffer<u64>,
    pub texels: usize,
    /// Binning: band range per triangle (2 per triangle), per-band counts, offsets and
    /// cursors, the triangle lists, and the largest list total seen past `capacity`.
    ranges: Buffer<u32>,
    snapped: Buffer<i32>,
    /// Clipped polygons ([`CLIP_INTS`] per slot, `clip_slots` slots) and the slot counter.
    clipped: Buffer<i32>,
    nclip: Buffer<u32>,
    clip_slots: usize,
    counts: Buffer<u32>,
    offsets: Buffer<u32>,
    cursors: Buffer<u32>,
    list: Buffer<u32>,
    pub capacity: usize,
    pub overflow: Buffer<u32>,
}

impl RsmBuffers {
    /// Buffers for `texels` texels of `res`² views of `ntri` triangles, with room for
    /// `capacity` (triangle, band) pairs in the bin lists.
    pub fn new(cl: &Cl, texels: usize, res: usize, ntri: usize, capacity: usize) -> Result<RsmBuffers> {
        let nbands = res.div_ceil(BAND_ROWS);
        Ok(RsmBuffers {
            pos_area: cl.buffer(texels * 4)?,
            nrm_flag: cl.buffer(texels * 4)?,
            flux: cl.buffer(texels * 4)?,
            depth: cl.buffer(res * res)?,
            texels,
            ranges: cl.buffer(2 * ntri)?,
            snapped: cl.buffer(SNAP_INTS * ntri)?,
            clipped: cl.buffer(CLIP_INTS * clip_slots(ntri))?,
            nclip: cl.buffer(1)?,
            clip_slots: clip_slots(ntri),
            counts: cl.buffer(nbands)?,
            offsets: cl.buffer(nbands)?,
            cursors: cl.buffer(nbands)?,
            list: cl.buffer(capacity)?,
            capacity,
            overflow: cl.buffer(1)?,
        })
    }

    /// A first guess at the bin list capacity: see [`initial_bin_capacity`].
    pub fn initial_capacity(ntri: usize, res: usize) -> usize {
        initial_bin_capacity(ntri, res)
    }

    /// Reads all texels back (tests, debugging).
    pub fn download(&self, cl: &Cl) -> Result<RsmTexels> {
        let f = |b: &Buffer<f32>| -> Result<Vec<[f32; 4]>> {
            Ok(cl.download(b, self.texels * 4)?.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect())
        };
        Ok(RsmTexels { pos_area: f(&self.pos_area)?, nrm_flag: f(&self.nrm_flag)?, flux: f(&self.flux)? })
    }
}

kernel_args! {
    /// `rsm_bin_count` / `rsm_bin_count16`: triangle setup and the bands each one touches.
    struct BinCountArgs<'a> {
        tris: &'a Buffer<f32>,
        ntri: u32,
        views: &'a Buffer<f32>,
        view: u32,
        res: i32,
        ranges: &'a Buffer<u32>,
        counts: &'a Buffer<u32>,
        snapped: &'a Buffer<i32>,
        clipped: &'a Buffer<i32>,
        nclip: &'a Buffer<u32>,
        clip_cap: u32,
        nbands: u32,
        hist: Local,
    }
}
kernel_args! {
    /// `rsm_bin_scan`: the bands' list offsets (the total past `capacity` into `overflow`).
    struct BinScanArgs<'a> {
        counts: &'a Buffer<u32>,
        nbands: u32,
        capacity: u32,
        offsets: &'a Buffer<u32>,
        cursors: &'a Buffer<u32>,
        overflow: &'a Buffer<u32>,
    }
}
kernel_args! {
    /// `rsm_bin_fill`: every triangle appended to its bands' lists.
    struct BinFillArgs<'a> {
        ranges: &'a Buffer<u32>,
        ntri: u32,
        capacity: u32,
        cursors: &'a Buffer<u32>,
        list: &'a Buffer<u32>,
        nbands: u32,
        lcount: Local,
        lbase: Local,
    }
}
kernel_args! {
    /// `rsm_raster`: one work-item per band of rows.
    struct RasterArgs<'a> {
        tris: &'a Buffer<f32>,
        views: &'a Buffer<f32>,
        view: u32,
        res: i32,
        offsets: &'a Buffer<u32>,
        counts: &'a Buffer<u32>,
        capacity: u32,
        list: &'a Buffer<u32>,
        snapped: &'a Buffer<i32>,
        clipped: &'a Buffer<i32>,
        depth: &'a Buffer<u64>,
    }
}
kernel_args! {
    /// `rsm_omega`: the exact solid angle of every texel.
    struct OmegaArgs<'a> { res: i32, sx: f32, sy: f32, omega: &'a Buffer<f32> }
}
kernel_args! {
    /// `rsm_resolve`: the winning triangle of every texel as a surfel.
    struct ResolveArgs<'a> {
        tris: &'a Buffer<f32>,
        views: &'a Buffer<f32>,
        view: u32,
        res: i32,
        depth: &'a Buffer<u64>,
        omega_table: &'a Buffer<f32>,
        pos_area: &'a Buffer<f32>,
        nrm_flag: &'a Buffer<f32>,
        flux: &'a Buffer<f32>,
    }
}

impl ClRsm {
    pub fn new(cl: &Cl) -> Result<ClRsm> {
        let p = cl.program("rsm", include_str!("../kernels/rsm.cl"))?;
        Ok(ClRsm {
            bin_count: cl.kernel::<BinCountArgs>(&p, "rsm_bin_count")?,
            bin_count16: cl.kernel::<BinCountArgs>(&p, "rsm_bin_count16")?,
            lanes: false,
            bin_scan: cl.kernel::<BinScanArgs>(&p, "rsm_bin_scan")?,
            bin_fill: cl.kernel::<BinFillArgs>(&p, "rsm_bin_fill")?,
            raster: cl.kernel::<RasterArgs>(&p, "rsm_raster")?,
            resolve: cl.kernel::<ResolveArgs>(&p, "rsm_resolve")?,
            omega: cl.kernel::<OmegaArgs>(&p, "rsm_omega")?,
            omega_tables: Vec::new(),
        })
    }

    /// Index of the solid-angle table of `view` at `res` in `omega_tables`, enqueueing its
    /// computation the first time (orthographic views use any table: they do not read it).
    fn omega_table(&mut self, cl: &Cl, view: &View, res: usize, ev: &mut StageEvents) -> Result<usize> {
        let key = if view.ortho { (res, 0, 0) } else { (res, view.sx.to_bits(), view.sy.to_bits()) };
        if let Some(i) = self.omega_tables.iter().position(|(k, _)| *k == key) {
            return Ok(i);
        }
        if view.ortho {
            if let Some(i) = self.omega_tables.iter().position(|((r, _, _), _)| *r == res) {
                return Ok(i);
            }
        }
        // A handful of distinct tables at most per scene; drop them all past that bound.
        if self.omega_tables.len() >= 16 {
            self.omega_tables.clear();
        }
        let buf = cl.buffer::<f32>(res * res)?;
        launch(
            cl,
            &self.omega,
            &[res, res],
            Some(&[local_size(res, 64), 1]),
            &OmegaArgs { res: res as i32, sx: view.sx, sy: view.sy, omega: &buf },
            "rsm",
            ev,
        )?;
        self.omega_tables.push((key, buf));
        Ok(self.omega_tables.len() - 1)
    }

    /// Enqueues clear → raster → resolve for every view.
    #[allow(clippy::too_many_arguments)]
    pub fn enqueue(
        &mut self,
        cl: &Cl,
        tris: &Buffer<f32>,
        ntri: usize,
        views: &Buffer<f32>,
        view_list: &[View],
        res: usize,
        out: &RsmBuffers,
        ev: &mut StageEvents,
    ) -> Result<()> {
        let gtri = ntri.div_ceil(BIN_LOCAL) * BIN_LOCAL;
        let nbands = res.div_ceil(BAND_ROWS);
        for (v, view) in view_list.iter().enumerate() {
            let table = self.omega_table(cl, view, res, ev)?;
            out.depth.cmd().fill(u64::MAX, None).enq().map_err(|e| crate::Error::cl("clearing the RSM depth", e))?;
            if ntri > 0 {
                cl.zero(&out.counts)?;
                cl.zero(&out.nclip)?;
                let (count, gcount) = if self.lanes {
                    (&self.bin_count16, ntri.div_ceil(16).div_ceil(BIN_LOCAL) * BIN_LOCAL)
                } else {
                    (&self.bin_count, gtri)
                };
                launch(
                    cl,
                    count,
                    &[gcount],
                    Some(&[BIN_LOCAL]),
                    &BinCountArgs {
                        tris,
                        ntri: ntri as u32,
                        views,
                        view: v as u32,
                        res: res as i32,
                        ranges: &out.ranges,
                        counts: &out.counts,
                        snapped: &out.snapped,
                        clipped: &out.clipped,
                        nclip: &out.nclip,
                        clip_cap: out.clip_slots as u32,
                        nbands: nbands as u32,
                        hist: Local(nbands),
                    },
                    "rsm",
                    ev,
                )?;
                let cap = out.capacity as u32;
                launch(
                    cl,
                    &self.bin_scan,
                    &[1],
                    Some(&[1]),
                    &BinScanArgs {
                        counts: &out.counts,
                        nbands: nbands as u32,
                        capacity: cap,
                        offsets: &out.offsets,
                        cursors: &out.cursors,
                        overflow: &out.overflow,
                    },
                    "rsm",
                    ev,
                )?;
                launch(
                    cl,
                    &self.bin_fill,
                    &[ntri.div_ceil(FILL_LOCAL) * FILL_LOCAL],
                    Some(&[FILL_LOCAL]),
                    &BinFillArgs {
                        ranges: &out.ranges,
                        ntri: ntri as u32,
                        capacity: cap,
                        cursors: &out.cursors,
                        list: &out.list,
                        nbands: nbands as u32,
                        lcount: Local(nbands),
                        lbase: Local(nbands),
                    },
                    "rsm",
                    ev,
                )?;
                launch(
                    cl,
                    &self.raster,
                    &[nbands],
                    Some(&[1]),
                    &RasterArgs {
                        tris,
                        views,
                        view: v as u32,
                        res: res as i32,
                        offsets: &out.offsets,
                        counts: &out.counts,
                        capacity: cap,
                        list: &out.list,
                        snapped: &out.snapped,
                        clipped: &out.clipped,
                        depth: &out.depth,
                    },
                    "rsm",
                    ev,
                )?;
            }
            launch(
                cl,
                &self.resolve,
                &[res, res],
                Some(&[local_size(res, 16), 1]),
                &ResolveArgs {
                    tris,
                    views,
                    view: v as u32,
                    res: res as i32,
                    depth: &out.depth,
                    omega_table: &self.omega_tables[table].1,
                    pos_area: &out.pos_area,
                    nrm_flag: &out.nrm_flag,
                    flux: &out.flux,
                },
                "rsm",
                ev,
            )?;
        }
        Ok(())
    }
}
