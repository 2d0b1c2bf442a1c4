//! Stage 1 — reflective shadow maps (`kernels/rsm.cl`; CPU twin `src/cpu/rsm.rs`).
//!
//! Every light becomes one or more [`View`]s (spot: one perspective map of half-angle =
//! cutoff; point: six 90° cube faces; directional: one orthographic map fitted to the
//! scene bounds). Each view is rasterized at `res × res` texels; each texel that sees
//! geometry becomes a surfel with position, normal facing the light, reflected flux
//! `Φ = albedo·I·ω_t` (exact texel solid angle; 0 outside a spot's cone) or
//! `Φ = albedo·E⊥·A⊥` (orthographic), and true area `A` (notes §1).

use crate::cl::{launch, local_size, Arg, Cl, Kernel, StageEvents};
use crate::error::Result;
use crate::scene::{Light, Triangle};
use glam::Vec3;
use ocl::Buffer;

/// Floats per view in the kernels' view table.
pub const VIEW_FLOATS: usize = 24;
/// Floats per triangle in the kernels' triangle table (3 vertices, albedo).
pub const TRI_FLOATS: usize = 12;
/// Local size of `rsm_raster` along triangles.
const RASTER_LOCAL: usize = 64;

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
                });
            }
        }
    }
    out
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

/// Row slices per triangle in `rsm_raster`: many for few (large) triangles so both
/// cores share a wall that covers the whole map, one for many (small) triangles.
pub fn raster_slices(ntri: usize) -> u32 {
    (2048 / ntri.max(1)).clamp(1, 64) as u32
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

/// Device buffers of the RSM stage.
pub(crate) struct ClRsm {
    raster: Kernel,
    resolve: Kernel,
}

/// Device-side RSM texels (float4 arrays) for all views.
pub(crate) struct RsmBuffers {
    pub pos_area: Buffer<f32>,
    pub nrm_flag: Buffer<f32>,
    pub flux: Buffer<f32>,
    pub depth: Buffer<u64>,
    pub texels: usize,
}

impl RsmBuffers {
    pub fn new(cl: &Cl, texels: usize, res: usize) -> Result<RsmBuffers> {
        Ok(RsmBuffers {
            pos_area: cl.buffer(texels * 4)?,
            nrm_flag: cl.buffer(texels * 4)?,
            flux: cl.buffer(texels * 4)?,
            depth: cl.buffer(res * res)?,
            texels,
        })
    }

    /// Reads all texels back (tests, debugging).
    pub fn download(&self, cl: &Cl) -> Result<RsmTexels> {
        let f = |b: &Buffer<f32>| -> Result<Vec<[f32; 4]>> {
            Ok(cl.download(b, self.texels * 4)?.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect())
        };
        Ok(RsmTexels { pos_area: f(&self.pos_area)?, nrm_flag: f(&self.nrm_flag)?, flux: f(&self.flux)? })
    }
}

impl ClRsm {
    pub fn new(cl: &Cl) -> Result<ClRsm> {
        let p = cl.program("rsm", include_str!("../kernels/rsm.cl"))?;
        Ok(ClRsm { raster: cl.kernel(&p, "rsm_raster")?, resolve: cl.kernel(&p, "rsm_resolve")? })
    }

    /// Enqueues clear → raster → resolve for every view.
    #[allow(clippy::too_many_arguments)]
    pub fn enqueue(
        &self,
        cl: &Cl,
        tris: &Buffer<f32>,
        ntri: usize,
        views: &Buffer<f32>,
        nviews: usize,
        res: usize,
        out: &RsmBuffers,
        ev: &mut StageEvents,
    ) -> Result<()> {
        let slices = raster_slices(ntri);
        let gtri = ntri.div_ceil(RASTER_LOCAL) * RASTER_LOCAL;
        for v in 0..nviews {
            out.depth.cmd().fill(u64::MAX, None).enq().map_err(|e| crate::Error::cl("clearing the RSM depth", e))?;
            if ntri > 0 {
                launch(
                    cl,
                    &self.raster,
                    &[gtri, slices as usize],
                    Some(&[RASTER_LOCAL, 1]),
                    &[
                        Arg::F(tris),
                        Arg::U32(ntri as u32),
                        Arg::F(views),
                        Arg::U32(v as u32),
                        Arg::I32(res as i32),
                        Arg::I32(slices as i32),
                        Arg::L(&out.depth),
                    ],
                    "rsm",
                    ev,
                )?;
            }
            launch(
                cl,
                &self.resolve,
                &[res, res],
                Some(&[local_size(res, 16), 1]),
                &[
                    Arg::F(tris),
                    Arg::F(views),
                    Arg::U32(v as u32),
                    Arg::I32(res as i32),
                    Arg::L(&out.depth),
                    Arg::F(&out.pos_area),
                    Arg::F(&out.nrm_flag),
                    Arg::F(&out.flux),
                ],
                "rsm",
                ev,
            )?;
        }
        Ok(())
    }
}
