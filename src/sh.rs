//! 2-band real spherical harmonics, the clamped-cosine lobe, and the propagation
//! geometry (face directions and their exact solid angles).
//!
//! Conventions (`../shared/reference/lpv-notes.md` §2): basis
//! `S0 = 1/(2√π)`, `S1 = −√3/(2√π)·y`, `S2 = √3/(2√π)·z`, `S3 = −√3/(2√π)·x`,
//! coefficients stored in the order `[c0, c1, c2, c3]` per colour channel.
//! These are the single source of truth: the OpenCL kernels receive them through
//! [`cl_header`], generated from the constants below.

#![allow(clippy::excessive_precision)] // constants are given to f64 digits; the f32 rounding is intended

use glam::Vec3;
use std::f64::consts::PI;

/// `1/(2√π)`: the constant band-0 basis function.
pub const SH_C0: f32 = 0.282_094_791_773_878_14;
/// `√3/(2√π)`: the band-1 normalisation.
pub const SH_C1: f32 = 0.488_602_511_902_919_9;
/// `√π/2`: band-0 coefficient of the clamped-cosine lobe (notes §2).
pub const LOBE_C0: f32 = 0.886_226_925_452_758;
/// `√(π/3)`: band-1 magnitude of the clamped-cosine lobe.
pub const LOBE_C1: f32 = 1.023_326_707_946_488_5;
/// `1/π`.
pub const INV_PI: f32 = std::f32::consts::FRAC_1_PI;
/// `√π`: band-0 coefficient of a saturated (`min(1, k·cos⁺)`, `k → ∞`) blocking lobe.
pub const SQRT_PI: f32 = 1.772_453_850_905_516;
/// `√(3π)`: band-1 scale of the saturated blocking lobe.
pub const SQRT_3PI: f32 = 3.069_980_123_839_465_5;
/// `√3/2`: band-1 limit `|c₁| ≤ (√3/2)·c0` under which irradiance is non-negative.
pub const IRRADIANCE_CONE: f32 = 0.866_025_403_784_438_6;
/// `2√π`: ∫ S0 dω, so the flux (W) of an intensity SH `c` is `FLUX_FROM_C0 · c0`.
pub const FLUX_FROM_C0: f32 = 3.544_907_701_811_032;

/// Exact solid angle (sr) of the far face of a neighbour cell seen from the source
/// centre: `4·atan(√11/33)`.
pub const FAR_FACE_SOLID_ANGLE: f32 = 0.400_669_684_6;
/// Exact solid angle (sr) of a side face: `2·atan(3√11/11) − π/3`.
pub const SIDE_FACE_SOLID_ANGLE: f32 = 0.423_431_354_4;

/// Band-1 gain of the directional transport's face evaluation
/// ([`crate::Transport::Directional`]): a cell's intensity towards a face is evaluated
/// as `c0·S0 + k·(c1·S1 + c2·S2 + c3·S3)` with `k = 8`, so face fluxes follow the
/// light's direction (as `k → ∞`, a clamped cosine around the cell's mean flux direction)
/// instead of the 2-band lobe's broad tail (a third of its peak at 90°). The stored grid
/// stays the exact SH projection; only this evaluation is sharpened, and the energy policy
/// rescales the clamped face fluxes to the cell's flux as before. A power of two, so the
/// scaling is exact (decision 0002).
pub const TRANSPORT_SHARPENING: f32 = 8.0;

/// `2/√π`: with `c0` the band 0 of a clamped-cosine intensity lobe, its peak is
/// `c0·2/√π` (`Φ/π` with `Φ = 2√π·c0`); the gather's emission model (`kernels/gather.cl`).
pub const TWO_OVER_SQRT_PI: f32 = std::f32::consts::FRAC_2_SQRT_PI;
/// Transmittance below which a gather ray stops marching (`kernels/gather.cl`): at most
/// 0.1 % of what lies behind is dropped.
pub const GATHER_MIN_T: f32 = 1e-3;
/// Floats per light cell of the occluder grid ([`crate::inject::Injected::occ`]): the
/// two-sided opacity tensor `Σ (A/s²)·n nᵀ` (xx yy zz xy xz yz), then `Σ (A/s²)·h·n`, `h`
/// each surfel's signed distance from the cell centre along `n` (cells), from which the
/// gather places the cell's surface plane (`kernels/gather.cl`).
pub const OCC_FLOATS: usize = 9;
/// Floats per cell of the gather's record (`kernels/gather.cl` `gather_prep`): emission `a`,
/// `b` (RGB), lobe direction `d`, opacity tensor (6), plane offset, plane normal (3, zero
/// where the cell occludes as a volume), 1 where the plane is static (the scene
/// triangles': the pyramid fits its planes from these, decision 0027), else 0.
pub const RECORD_FLOATS: usize = 20;
/// 32-bit words per cell of the gather march's packed records (`kernels/gather.cl`
/// `gather_pack`, twin `cpu::gather::pack`): the emission as f32 (words 0..5), the lobe
/// direction and opacity tensor as bf16 pairs (words 6..9, and word 10 with the plane flag in
/// its high half), the plane offset and normal as f32 (words 11..14).
pub const MARCH_WORDS: usize = 15;
/// The high half of a packed record's word 10 ([`MARCH_WORDS`]) where the cell is a plane:
/// bf16 1.0.
pub const MARCH_PLANE_FLAG: u32 = 0x3F80;
/// The same where the cell is a volume whose lobe leaves its centre's side of its principal
/// plane (the probe at its centre takes its isotropic part alone; decision 0038): bf16 2.0.
pub const MARCH_HIDE_FLAG: u32 = 0x4000;
/// Floats per view in the RSM kernels' view table (`crate::rsm::View::to_floats`).
pub const VIEW_FLOATS: usize = 24;
/// Floats per triangle in the RSM kernels' triangle table (3 vertices, albedo).
pub const TRI_FLOATS: usize = 12;
/// Ints per triangle of the RSM binning's snapped-vertex cache (`kernels/rsm.cl`): x, y of
/// 3 vertices in fixed point, their depth bits, and a tag (1 = snapped triangle, −1 − slot =
/// a clipped polygon's slot, 0 = clip again).
pub const SNAP_INTS: usize = 10;
/// Ints per slot of the RSM's clipped-polygon cache: the vertex count, then x, y and depth
/// bits of up to 9 vertices.
pub const CLIP_INTS: usize = 28;
/// Rows per raster band of the RSM rasterizer (one work-item per band).
pub const BAND_ROWS: usize = 16;
/// The RSM clip guard band, in view extents: triangles are clipped against 2× the view
/// (so snapped coordinates fit an int), not against the view itself.
pub const RSM_GUARD: f32 = 2.0;
/// Sub-pixel steps per RSM texel of the snapped fixed-point vertices (8 bits).
pub const RSM_SUBPIX: f32 = 256.0;
/// Floats per entry of the gather's direction table (`crate::gather::directions`): `u`
/// (xyz), `c1·4π/D` (band 1's weight per unit of `u`), the projection weights
/// `S_k(−u)·4π/D` of coefficients 0..3, then of 4..8
/// (band 2, read only by 3-band grids), 3 floats of padding.
pub const DIRECTION_FLOATS: usize = 16;
/// Cells of a row that share one rotation of the gather's direction table
/// (`crate::gather::rotations`, [`crate::Tuning::rotate_directions`]): `gather16`'s cells per
/// work-item.
pub const ROTATION_ROW_CELLS: usize = 16;
/// Floats per rotation of `crate::gather::rotations`: a row-major 3 × 3 matrix.
pub const ROTATION_FLOATS: usize = 9;
/// Planarity `λ_max / tr M` of a cell's opacity tensor from which the gather treats its
/// occluders as one plane through their area-weighted mean offset (`kernels/gather.cl`,
/// passed as the `planar` argument of [`crate::gather::GatherParams::planar`]; decision 0003).
pub const GATHER_PLANAR: f32 = 0.6;

/// Closed form of [`FAR_FACE_SOLID_ANGLE`] in f64.
pub fn far_face_solid_angle_f64() -> f64 {
    4.0 * (11f64.sqrt() / 33.0).atan()
}

/// Closed form of [`SIDE_FACE_SOLID_ANGLE`] in f64.
pub fn side_face_solid_angle_f64() -> f64 {
    2.0 * (3.0 * 11f64.sqrt() / 11.0).atan() - PI / 3.0
}

/// SH basis `[S0..S3]` evaluated at unit direction `w`.
pub fn basis(w: Vec3) -> [f32; 4] {
    [SH_C0, -SH_C1 * w.y, SH_C1 * w.z, -SH_C1 * w.x]
}

/// The band-2 real SH basis `[S4..S8]` at unit `w`, in f64 (the 3-band grids'
/// coefficients 4..8, [`crate::Config::bands`]): `S4 = √(15/π)/2·xy`, `S5 = −√(15/π)/2·yz`,
/// `S6 = √(5/π)/4·(3z² − 1)`, `S7 = −√(15/π)/2·xz`, `S8 = √(15/π)/4·(x² − y²)` (the
/// Condon–Shortley signs of bands 0 and 1, as in Sloan's "Stupid SH tricks").
pub fn basis_band2(w: [f64; 3]) -> [f64; 5] {
    let pi = std::f64::consts::PI;
    let (a, b, c) = ((15.0 / pi).sqrt() / 2.0, (5.0 / pi).sqrt() / 4.0, (15.0 / pi).sqrt() / 4.0);
    let [x, y, z] = w;
    [a * x * y, -a * y * z, b * (3.0 * z * z - 1.0), -a * x * z, c * (x * x - y * y)]
}

/// `π/4`: the clamped cosine's band-2 convolution factor (Ramamoorthi & Hanrahan's `Â₂`):
/// the irradiance of band-2 radiance `L₂ₘ` towards `n` is `Σ (π/4)·L₂ₘ·S₂ₘ(−n)`.
pub const COSINE_A2: f32 = std::f32::consts::FRAC_PI_4;

/// SH coefficients of the clamped-cosine lobe `⟨n, ω⟩₊` around unit `n`.
pub fn cosine_lobe(n: Vec3) -> [f32; 4] {
    [LOBE_C0, -LOBE_C1 * n.y, LOBE_C1 * n.z, -LOBE_C1 * n.x]
}

/// Evaluates a 2-band SH function at unit direction `w`.
pub fn eval(c: &[f32; 4], w: Vec3) -> f32 {
    let b = basis(w);
    c[0] * b[0] + c[1] * b[1] + c[2] * b[2] + c[3] * b[3]
}

/// The six axis directions, in the order the kernels use: +x, −x, +y, −y, +z, −z.
pub const AXES: [[i32; 3]; 6] = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]];

/// One of the 30 (neighbour direction, face) pairs of the propagation gather.
#[derive(Clone, Copy, Debug)]
pub struct Face {
    /// Direction `d` from source centre to destination centre (axis index into [`AXES`]).
    pub dir: usize,
    /// Central direction `ω_c` from the source centre to the face centre (unit).
    pub central: Vec3,
    /// Solid angle of the face seen from the source centre (sr).
    pub solid_angle: f32,
    /// Outward normal of the face (re-emission direction).
    pub normal: Vec3,
}

fn axis(i: usize) -> Vec3 {
    let a = AXES[i];
    Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32)
}

/// The 30 faces: for each direction `d` (6), the far face (normal `d`) then the
/// four side faces (normal `e`, `e ⊥ d`, in [`AXES`] order).
pub fn faces() -> Vec<Face> {
    let mut out = Vec::with_capacity(30);
    for di in 0..6 {
        let d = axis(di);
        out.push(Face { dir: di, central: d, solid_angle: FAR_FACE_SOLID_ANGLE, normal: d });
        for ei in 0..6 {
            let e = axis(ei);
            if e.dot(d).abs() > 0.5 {
                continue;
            }
            out.push(Face {
                dir: di,
                central: (2.0 * d + e).normalize(),
                solid_angle: SIDE_FACE_SOLID_ANGLE,
                normal: e,
            });
        }
    }
    out
}

fn fmt_f32(x: f32) -> String {
    // `{:e}` prints the shortest representation that round-trips.
    format!("{:e}f", x)
}

fn fmt_table(name: &str, rows: &[[f32; 4]]) -> String {
    let body: Vec<String> = rows
        .iter()
        .map(|r| format!("({}, {}, {}, {})", fmt_f32(r[0]), fmt_f32(r[1]), fmt_f32(r[2]), fmt_f32(r[3])))
        .map(|s| format!("(float4){s}"))
        .collect();
    format!("__constant float4 {name}[{}] = {{\n  {}\n}};\n", rows.len(), body.join(",\n  "))
}

/// Per-face tables the propagation uses, shared by the CPU twin and the kernels.
pub struct FaceTables {
    /// `basis(ω_c)`: evaluates the source intensity towards the face.
    pub eval: Vec<[f32; 4]>,
    /// `basis(ω_c)` with band 1 times [`TRANSPORT_SHARPENING`]: the directional
    /// transport's evaluation.
    pub eval_dir: Vec<[f32; 4]>,
    /// `basis(−ω_c)`: evaluates the geometry volume for light arriving along `ω_c`.
    pub eval_occ: Vec<[f32; 4]>,
    /// `cosine_lobe(normal) / π`: reprojection per watt of face flux (notes §4).
    pub repr: Vec<[f32; 4]>,
    /// `basis(ω_c)`: the directional transport's reprojection per watt, the exact SH
    /// projection of flux travelling along the face's central direction.
    pub repr_dir: Vec<[f32; 4]>,
    /// Solid angle `Δω` (sr) per face.
    pub weight: Vec<f32>,
}

/// Builds the 30-entry tables (ordered as [`faces`]).
pub fn face_tables() -> FaceTables {
    let f = faces();
    FaceTables {
        eval: f.iter().map(|f| basis(f.central)).collect(),
        eval_dir: f
            .iter()
            .map(|f| {
                let b = basis(f.central);
                [b[0], b[1] * TRANSPORT_SHARPENING, b[2] * TRANSPORT_SHARPENING, b[3] * TRANSPORT_SHARPENING]
            })
            .collect(),
        eval_occ: f.iter().map(|f| basis(-f.central)).collect(),
        repr: f.iter().map(|f| cosine_lobe(f.normal).map(|c| c * INV_PI)).collect(),
        repr_dir: f.iter().map(|f| basis(f.central)).collect(),
        weight: f.iter().map(|f| f.solid_angle).collect(),
    }
}

/// OpenCL C text that defines every shared constant and table; prepended to each
/// kernel source so the kernels and the CPU twin cannot drift apart.
pub fn cl_header() -> String {
    let t = face_tables();
    let mut s = String::new();
    s.push_str("#pragma OPENCL FP_CONTRACT OFF\n");
    for (n, v) in [
        ("SH_C0", SH_C0),
        ("SH_C1", SH_C1),
        ("LOBE_C0", LOBE_C0),
        ("LOBE_C1", LOBE_C1),
        ("FLUX_FROM_C0", FLUX_FROM_C0),
        ("INV_PI", INV_PI),
        ("SQRT_PI", SQRT_PI),
        ("SQRT_3PI", SQRT_3PI),
        ("IRRADIANCE_CONE", IRRADIANCE_CONE),
        ("FAR_FACE_SOLID_ANGLE", FAR_FACE_SOLID_ANGLE),
        ("SIDE_FACE_SOLID_ANGLE", SIDE_FACE_SOLID_ANGLE),
        ("TWO_OVER_SQRT_PI", TWO_OVER_SQRT_PI),
        ("GATHER_MIN_T", GATHER_MIN_T),
        ("GUARD", RSM_GUARD),
        ("SUBPIX", RSM_SUBPIX),
    ] {
        s.push_str(&format!("#define {n} {}\n", fmt_f32(v)));
    }
    for (n, v) in [
        ("OCC_FLOATS", OCC_FLOATS),
        ("RECORD_FLOATS", RECORD_FLOATS),
        ("MARCH_WORDS", MARCH_WORDS),
        ("DIRECTION_FLOATS", DIRECTION_FLOATS),
        ("ROTATION_ROW_CELLS", ROTATION_ROW_CELLS),
        ("ROTATION_FLOATS", ROTATION_FLOATS),
        ("VIEW_FLOATS", VIEW_FLOATS),
        ("TRI_FLOATS", TRI_FLOATS),
        ("SNAP_INTS", SNAP_INTS),
        ("CLIP_INTS", CLIP_INTS),
        ("BAND_ROWS", BAND_ROWS),
        ("MARCH_PLANE_FLAG", MARCH_PLANE_FLAG as usize),
        ("MARCH_HIDE_FLAG", MARCH_HIDE_FLAG as usize),
    ] {
        s.push_str(&format!("#define {n} {v}\n"));
    }
    let axes: Vec<String> = AXES.iter().map(|a| format!("(int4)({}, {}, {}, 0)", a[0], a[1], a[2])).collect();
    s.push_str(&format!("__constant int4 AXES[6] = {{ {} }};\n", axes.join(", ")));
    s.push_str(&fmt_table("FACE_EVAL", &t.eval));
    s.push_str(&fmt_table("FACE_EVAL_DIR", &t.eval_dir));
    s.push_str(&fmt_table("FACE_EVAL_OCC", &t.eval_occ));
    s.push_str(&fmt_table("FACE_REPR", &t.repr));
    s.push_str(&fmt_table("FACE_REPR_DIR", &t.repr_dir));
    let w: Vec<String> = t.weight.iter().map(|w| fmt_f32(*w)).collect();
    s.push_str(&format!("__constant float FACE_WEIGHT[30] = {{ {} }};\n", w.join(", ")));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_match_closed_forms() {
        let pi = PI;
        // f32 constants: within half an ulp (relative 6e-8) of the exact values.
        assert!((SH_C0 as f64 - 1.0 / (2.0 * pi.sqrt())).abs() < 6e-8 * 0.29);
        assert!((SH_C1 as f64 - 3f64.sqrt() / (2.0 * pi.sqrt())).abs() < 6e-8 * 0.49);
        assert!((LOBE_C0 as f64 - pi.sqrt() / 2.0).abs() < 1e-7);
        assert!((LOBE_C1 as f64 - (pi / 3.0).sqrt()).abs() < 1e-7);
        assert!((FLUX_FROM_C0 as f64 - 2.0 * pi.sqrt()).abs() < 1e-6);
        assert!((SQRT_PI as f64 - pi.sqrt()).abs() < 1e-7);
        assert!((SQRT_3PI as f64 - (3.0 * pi).sqrt()).abs() < 1e-6);
        assert!((IRRADIANCE_CONE as f64 - 3f64.sqrt() / 2.0).abs() < 6e-8);
        assert!((FAR_FACE_SOLID_ANGLE as f64 - far_face_solid_angle_f64()).abs() < 1e-7);
        assert!((SIDE_FACE_SOLID_ANGLE as f64 - side_face_solid_angle_f64()).abs() < 1e-7);
        assert!((TWO_OVER_SQRT_PI as f64 - 2.0 / pi.sqrt()).abs() < 1e-7);
    }

    #[test]
    fn thirty_faces_cover_the_sphere() {
        let f = faces();
        assert_eq!(f.len(), 30);
        let total: f64 = f.iter().map(|f| f.solid_angle as f64).sum();
        assert!((total - 4.0 * PI).abs() < 1e-5, "faces sum to {total} sr, expected 4π");
    }
}
