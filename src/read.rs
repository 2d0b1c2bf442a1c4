//! Reading irradiance from 2-band radiance SH, never negative.
//!
//! The grid holds the unmodified 2-band projection of radiance (notes §5). Its linear
//! irradiance `E(n) = E0 + d·n` — `E0 = (√π/2)·c0`, `d = √(π/3)·(c3, c1, −c2)` from the
//! basis signs of [`crate::sh`] — goes negative wherever `|d| > E0`, which the exact field
//! does a lot (a cell beside a lit wall sees light from one side only). How a read turns
//! the coefficients into a non-negative `E` is a [`Read`]:
//!
//! - [`Read::ClampedIncoming`] (the default): [`Read::ClampedRadiance`] of the series less
//!   its estimate of the light leaving the surface. Light travelling away from a surface
//!   (`n·ω > 0`) never reaches it, yet beside a bright surface it is most of what a cell
//!   holds, and its truncated series rings into the directions the read integrates:
//!   positive near the horizon, negative towards `−n`, where the clamp drops it, so the
//!   surface lights itself. The read takes out a uniform lobe over that hemisphere of the
//!   radiance [`outgoing_radiance`] estimates, then clamps (decision 0032). A 2-band series
//!   reads as [`Read::ClampedRadiance`]: its two bands cannot tell the light leaving from
//!   the light arriving well enough (measured worse, 0032);
//! - [`Read::ClampedRadiance`]: the radiance the coefficients give clamped at zero in
//!   every direction, `E = ∫ max(0, L(ω)) ⟨−n, ω⟩₊ dω`, by a fixed quadrature
//!   ([`READ_DIRECTIONS`] directions). Radiance is never negative, but a truncated series
//!   rings: beside a bright surface (light travelling away from it) the series goes
//!   negative in the directions the surface faces, and its irradiance there, the dot
//!   product, drops below zero although the other directions bring light. Clamping the
//!   radiance keeps that light; clamping the irradiance loses it (decision 0031; the
//!   default before 0032);
//! - [`Read::Linear`]: `E0 + d·n` as is (can be negative; for comparison);
//! - [`Read::Clamped`]: `max(0, E0 + d·n)` (the default before 0031);
//! - [`Read::Hazel`]: the non-linear L1 reconstruction of Geomerics/Enlighten (G. Hazel):
//!   `E = E0·(a + (1−a)(p+1)·q^p)`, `q = (1 + n·d̂)/2`, with `p = 1 + 2r`,
//!   `a = (1−r)/(1+r)`. For every `r ∈ [0, 1]` it is non-negative and its mean over the
//!   sphere is exactly `E0` (band 0 kept). Geomerics set `r = |d|/(2·E0)`, which keeps
//!   band 1 only approximately; here `r` solves the band-1 condition
//!   `mean(E·n) = d/3` exactly (a quadratic in `r`, [`hazel_r`]), which is possible while
//!   `ρ = |d|/E0 ≤ 9/5` (`r ≤ 1`). Above that (contrast no 2-band model of a non-negative
//!   irradiance holds exactly: a single distant light has `ρ = 2`) `r = 1` keeps band 0
//!   and as much of band 1 as a non-negative member of the family can.

use glam::Vec3;

/// How [`crate::ShGrid::irradiance_with`] reads irradiance from radiance SH.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Read {
    /// `E0 + d·n`, unclamped (negative where the 2-band function is).
    Linear,
    /// `max(0, E0 + d·n)`: the irradiance of the series, clamped (decision 0015's choice
    /// among these three).
    Clamped,
    /// The non-linear L1 reconstruction (module docs): non-negative, band 0 exact, band 1
    /// exact while `|d|/E0 ≤ 9/5`.
    Hazel,
    /// The series' radiance clamped at zero in every direction and integrated against the
    /// cosine ([`clamped_radiance`]; the default before decision 0032).
    ClampedRadiance,
    /// [`Read::ClampedRadiance`] of the series less its estimate of the light leaving the
    /// surface ([`clamped_incoming`]): the default, the most accurate (decision 0032). A
    /// 2-band series reads as [`Read::ClampedRadiance`].
    #[default]
    ClampedIncoming,
}

impl Read {
    /// The name the CLI (`--read`) and `render.json` use.
    pub fn name(self) -> &'static str {
        match self {
            Read::Linear => "linear",
            Read::Clamped => "clamped",
            Read::Hazel => "hazel",
            Read::ClampedRadiance => "clamped-radiance",
            Read::ClampedIncoming => "clamped-incoming",
        }
    }
}

/// Largest `|d|/E0` whose band 1 [`Read::Hazel`] keeps exactly (at `r = 1`: `3·0.6`).
pub const HAZEL_EXACT_CONTRAST: f64 = 1.8;

/// `(E0, d)` of 2-band radiance coefficients `c` (basis of [`crate::sh`]): the linear
/// irradiance is `E(n) = E0 + d·n` (W/m² for radiance in W/m²/sr).
pub fn linear_irradiance(c: &[f32; 4]) -> (f32, Vec3) {
    // lobe(−n) = (√π/2, +√(π/3)·n_y, −√(π/3)·n_z, +√(π/3)·n_x) = (LOBE_C0, LOBE_C1·…).
    (crate::sh::LOBE_C0 * c[0], crate::sh::LOBE_C1 * Vec3::new(c[3], c[1], -c[2]))
}

/// The `r` of the Hazel family whose band-1 moment is `ρ/3` (`ρ = |d|/E0`): the positive
/// root of `(4 − 2t)r² + (2 − 5t)r − 3t = 0`, `t = ρ/3`, which is
/// `mean(f·μ) = 2r(1+2r)/((1+r)(3+2r)) = t` solved for `r`; clamped to `[0, 1]`.
pub fn hazel_r(rho: f64) -> f64 {
    let t = (rho / 3.0).max(0.0);
    if t >= HAZEL_EXACT_CONTRAST / 3.0 {
        return 1.0;
    }
    let (a, b, c) = (4.0 - 2.0 * t, 2.0 - 5.0 * t, -3.0 * t);
    ((-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a)).clamp(0.0, 1.0)
}

/// Directions of [`Read::ClampedRadiance`]'s quadrature: points of a Fibonacci sphere, the
/// same for every normal (no frame to turn, so the read is continuous in the normal).
/// About half lie in a normal's hemisphere; 128 read the accuracy scenes as 256 or 400 do
/// (decision 0031).
pub const READ_DIRECTIONS: usize = 128;

/// The quadrature of [`Read::ClampedRadiance`], [`READ_DIRECTIONS`] entries (for a renderer
/// that reads the grid on its own): the unit direction light travels along (3 floats), its
/// 2-band basis values ([`crate::sh::basis`], 4) and band 2's ([`crate::sh::basis_band2`],
/// 5); each stands for `4π/`[`READ_DIRECTIONS`] sr.
pub fn read_table() -> &'static [[f32; 12]] {
    &read_quadrature().0
}

/// Point `i` of a Fibonacci sphere of `n` points (z evenly spaced, azimuth by the golden
/// angle): equal-weight quadrature nodes, [`read_table`]'s directions.
fn fibonacci_point(i: usize, n: usize) -> [f64; 3] {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
    let r = (1.0 - z * z).sqrt();
    let phi = golden * i as f64;
    [r * phi.cos(), r * phi.sin(), z]
}

/// [`read_table`], and the same by component (`[k][i]`: component `k` of direction `i`),
/// the layout [`clamped_radiance`] loops over.
#[allow(clippy::type_complexity)]
fn read_quadrature() -> &'static (Vec<[f32; 12]>, [[f32; READ_DIRECTIONS]; 12]) {
    static TABLE: std::sync::OnceLock<(Vec<[f32; 12]>, [[f32; READ_DIRECTIONS]; 12])> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let rows: Vec<[f32; 12]> = (0..READ_DIRECTIONS)
            .map(|i| {
                let w = fibonacci_point(i, READ_DIRECTIONS);
                let y = crate::sh::basis(Vec3::new(w[0] as f32, w[1] as f32, w[2] as f32));
                let y2 = crate::sh::basis_band2(w);
                let mut e = [0f32; 12];
                e[..3].copy_from_slice(&w.map(|v| v as f32));
                e[3..7].copy_from_slice(&y);
                e[7..].copy_from_slice(&y2.map(|v| v as f32));
                e
            })
            .collect();
        let cols = std::array::from_fn(|k| std::array::from_fn(|i| rows[i][k]));
        (rows, cols)
    })
}

/// Directions [`clamped_radiance`] sums in parallel, each into its own partial sum (added in
/// order at the end), so that the compiler can vectorise the loop and the sum stays the same
/// whatever it does.
const READ_LANES: usize = 8;

/// [`Read::ClampedRadiance`] of radiance SH `l` (per channel bands 0–1) and, for a 3-band
/// grid, band 2 `l2` weighted by `w2`, towards unit normal `n`:
/// `(4π/M)·Σ max(0, L(ω))·max(0, −n·ω)` over the `M` = [`READ_DIRECTIONS`] directions `ω`
/// of [`read_table`] (W/m² per channel; never negative), summed in `READ_LANES` (8) partial
/// sums.
pub fn clamped_radiance(l: &[[f32; 4]; 3], l2: Option<(&[[f32; 5]; 3], f32)>, n: Vec3) -> [f32; 3] {
    let t = &read_quadrature().1;
    // A 2-band grid: band 2 zero (each of its terms adds exactly 0).
    let (b, w2) = l2.map_or(([[0f32; 5]; 3], 0.0), |(b, w)| (*b, w));
    let mut acc = [[0f32; READ_LANES]; 3];
    for c in 0..READ_DIRECTIONS / READ_LANES {
        for j in 0..READ_LANES {
            let i = c * READ_LANES + j;
            let cosv = (-(t[0][i] * n.x + t[1][i] * n.y + t[2][i] * n.z)).max(0.0);
            for ch in 0..3 {
                let (c1, c2) = (&l[ch], &b[ch]);
                let v1 = c1[0] * t[3][i] + c1[1] * t[4][i] + c1[2] * t[5][i] + c1[3] * t[6][i];
                let v2 = c2[0] * t[7][i] + c2[1] * t[8][i] + c2[2] * t[9][i] + c2[3] * t[10][i] + c2[4] * t[11][i];
                acc[ch][j] += (v1 + w2 * v2).max(0.0) * cosv;
            }
        }
    }
    let dw = 4.0 * std::f32::consts::PI / READ_DIRECTIONS as f32;
    acc.map(|a| a.iter().sum::<f32>() * dw)
}

/// The weights [`outgoing_radiance`] puts on the band values at the normal (bands 0, 1, 2):
/// the zonal function `(1 + x)(1 + 3x)`, `x = n·ω`, in bands, normalised. They give `L` for
/// a uniform lobe of radiance `L` over the hemisphere light leaves the surface in (band
/// values `(½, ¾, 0)·L` at `n`) and 0 for uniform light arriving from the other one
/// (`(½, −¾, 0)·L`).
pub const OUTGOING_WEIGHTS: [f32; 3] = [1.0, 2.0 / 3.0, 0.2];

/// [`Read::ClampedIncoming`]'s estimate of the radiance leaving a surface of unit normal `n`
/// (W/m²/sr per channel, never negative) from radiance SH `l` (per channel bands 0–1) and
/// band 2 `l2` (unweighted): the light travelling along directions `ω` with `n·ω > 0`,
/// which cannot reach the surface. [`OUTGOING_WEIGHTS`] on the band values at `n`.
pub fn outgoing_radiance(l: &[[f32; 4]; 3], l2: &[[f32; 5]; 3], n: Vec3) -> [f32; 3] {
    let y = crate::sh::basis(n);
    let y2 = crate::sh::basis_band2([n.x as f64, n.y as f64, n.z as f64]);
    let [g0, g1, g2] = OUTGOING_WEIGHTS;
    std::array::from_fn(|ch| {
        let (c, b) = (&l[ch], &l2[ch]);
        let v1 = c[1] * y[1] + c[2] * y[2] + c[3] * y[3];
        let v2: f32 = (0..5).map(|k| b[k] * y2[k] as f32).sum();
        (g0 * c[0] * y[0] + g1 * v1 + g2 * v2).max(0.0)
    })
}

/// [`Read::ClampedIncoming`] of radiance SH `l` (per channel bands 0–1) and band 2 `l2`
/// weighted by `w2` (`None`: a 2-band grid, read as [`clamped_radiance`]) towards unit
/// normal `n` (W/m² per channel; never negative): [`clamped_radiance`] of the series less a
/// uniform lobe of radiance [`outgoing_radiance`] over the hemisphere `n·ω > 0`, whose
/// projection is `2π·S0(n)` in band 0, `π·Sk(n)` in band 1 ([`crate::sh::basis`]) and 0 in
/// band 2.
pub fn clamped_incoming(l: &[[f32; 4]; 3], l2: Option<(&[[f32; 5]; 3], f32)>, n: Vec3) -> [f32; 3] {
    let Some((b, w2)) = l2 else {
        return clamped_radiance(l, None, n);
    };
    let out = outgoing_radiance(l, b, n);
    let y = crate::sh::basis(n);
    let pi = std::f32::consts::PI;
    let lobe = [2.0 * pi * y[0], pi * y[1], pi * y[2], pi * y[3]];
    let rest: [[f32; 4]; 3] = std::array::from_fn(|ch| std::array::from_fn(|k| l[ch][k] - out[ch] * lobe[k]));
    clamped_radiance(&rest, Some((b, w2)), n)
}

/// Irradiance (W/m²) towards unit normal `n` of one channel's radiance coefficients `c`,
/// read as `read` says.
pub fn irradiance(c: &[f32; 4], n: Vec3, read: Read) -> f32 {
    let (e0, d) = linear_irradiance(c);
    match read {
        Read::ClampedRadiance | Read::ClampedIncoming => clamped_radiance(&[*c, [0.0; 4], [0.0; 4]], None, n)[0],
        Read::Linear => e0 + d.dot(n),
        Read::Clamped => (e0 + d.dot(n)).max(0.0),
        Read::Hazel => {
            if e0 <= 0.0 {
                return 0.0;
            }
            let len = d.length();
            if len <= 1e-6 * e0 {
                return e0;
            }
            let r = hazel_r((len / e0) as f64);
            let (a, p) = ((1.0 - r) / (1.0 + r), 1.0 + 2.0 * r);
            let q = (0.5 * (1.0 + d.dot(n) as f64 / len as f64)).clamp(0.0, 1.0);
            (e0 as f64 * (a + (1.0 - a) * (p + 1.0) * q.powf(p))) as f32
        }
    }
}

/// The weight [`crate::ShGrid::irradiance_with`] reads band 2 of a 3-band grid with (a
/// deringing window on the truncated series; the grid keeps the unmodified projection;
/// decision 0014).
pub const BAND2_READ_WEIGHT: f32 = 0.75;

/// [`irradiance`] of 3-band radiance: bands 0–1 `c` as [`irradiance`] reads them with
/// [`Read::Linear`] or [`Read::Hazel`], plus band 2 `b` (coefficients 4..8) convolved with
/// the clamped cosine and weighted, `w·Σ (π/4)·b_k·S_k(−n)` (`S_k(−n) = S_k(n)`: band 2 is
/// even); with [`Read::Clamped`] and [`Read::Hazel`] the sum is clamped at 0. With `w = 1`
/// and [`Read::Linear`] exact for the l ≤ 2 part of the radiance (Ramamoorthi & Hanrahan:
/// the irradiance's own bands 0–2); `w = 0` is the 2-band read.
pub fn irradiance_3(c: &[f32; 4], b: &[f32; 5], n: Vec3, read: Read, w: f32) -> f32 {
    let y = crate::sh::basis_band2([n.x as f64, n.y as f64, n.z as f64]);
    let e2: f32 = (0..5).map(|k| b[k] * y[k] as f32).sum::<f32>() * crate::sh::COSINE_A2 * w;
    match read {
        Read::Linear => irradiance(c, n, Read::Linear) + e2,
        Read::Clamped => (irradiance(c, n, Read::Linear) + e2).max(0.0),
        Read::Hazel => (irradiance(c, n, Read::Hazel) + e2).max(0.0),
        Read::ClampedRadiance => {
            clamped_radiance(&[*c, [0.0; 4], [0.0; 4]], Some((&[*b, [0.0; 5], [0.0; 5]], w)), n)[0]
        }
        Read::ClampedIncoming => {
            clamped_incoming(&[*c, [0.0; 4], [0.0; 4]], Some((&[*b, [0.0; 5], [0.0; 5]], w)), n)[0]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_3_band_read_is_exact_for_band_2_radiance_and_weight_0_is_the_2_band_read() {
        // L(ω) = 1 + 2(ω·a)², a unit: bands 0 and 2 only, so its 3-band projection is
        // exact and so is the irradiance read from it with weight 1 (against quadrature of
        // E(n) = ∫ L(ω)⟨−n, ω⟩₊ dω on the same 20 000 points).
        let a = Vec3::new(0.3, -0.5, 0.8).normalize();
        let pts = sphere(20000);
        let w4 = 4.0 * std::f64::consts::PI / pts.len() as f64;
        let l = |w: Vec3| 1.0 + 2.0 * (w.dot(a) as f64).powi(2);
        let (mut c, mut b) = ([0f64; 4], [0f64; 5]);
        for &w in &pts {
            let y1 = crate::sh::basis(w);
            let y2 = crate::sh::basis_band2([w.x as f64, w.y as f64, w.z as f64]);
            for k in 0..4 {
                c[k] += w4 * l(w) * y1[k] as f64;
            }
            for k in 0..5 {
                b[k] += w4 * l(w) * y2[k];
            }
        }
        let (c, b) = (c.map(|v| v as f32), b.map(|v| v as f32));
        for n in sphere(50) {
            let exact: f64 = pts.iter().map(|&w| l(w) * (-(w.dot(n)) as f64).max(0.0) * w4).sum();
            let got = irradiance_3(&c, &b, n, Read::Linear, 1.0) as f64;
            assert!((got - exact).abs() <= 2e-3 * exact, "n {n}: 3-band read {got} vs {exact}");
            assert_eq!(irradiance_3(&c, &b, n, Read::Clamped, 0.0), irradiance(&c, n, Read::Clamped));
        }
    }

    /// The 3-band projection (bands 0–1, band 2) of radiance `l` (a function of the
    /// direction light travels), by quadrature on `pts`.
    fn project(pts: &[Vec3], l: impl Fn(Vec3) -> f64) -> ([f32; 4], [f32; 5]) {
        let w4 = 4.0 * std::f64::consts::PI / pts.len() as f64;
        let (mut c, mut b) = ([0f64; 4], [0f64; 5]);
        for &w in pts {
            let (y1, y2) = (crate::sh::basis(w), crate::sh::basis_band2([w.x as f64, w.y as f64, w.z as f64]));
            for k in 0..4 {
                c[k] += w4 * l(w) * y1[k] as f64;
            }
            for k in 0..5 {
                b[k] += w4 * l(w) * y2[k];
            }
        }
        (c.map(|v| v as f32), b.map(|v| v as f32))
    }

    fn read_one(c: [f32; 4], b: Option<[f32; 5]>, n: Vec3) -> f32 {
        let l2 = b.map(|b| [b, [0.0; 5], [0.0; 5]]);
        clamped_radiance(&[c, [0.0; 4], [0.0; 4]], l2.as_ref().map(|b| (b, 1.0)), n)[0]
    }

    #[test]
    fn clamped_radiance_is_the_linear_read_where_the_series_is_positive() {
        // L(ω) = 1 + 0.6 ω·a (+ 0.3 (ω·a')² for 3 bands): positive everywhere, so the
        // clamp never acts and the read is the quadrature of the exact irradiance.
        let pts = sphere(20000);
        let (a, a2) = (Vec3::new(0.3, -0.5, 0.8).normalize(), Vec3::new(-0.7, 0.2, 0.4).normalize());
        let (c, _) = project(&pts, |w| 1.0 + 0.6 * w.dot(a) as f64);
        let (c3, b3) = project(&pts, |w| 1.0 + 0.6 * w.dot(a) as f64 + 0.3 * (w.dot(a2) as f64).powi(2));
        let mut worst = 0f32;
        for n in sphere(300) {
            let exact = irradiance(&c, n, Read::Linear);
            worst = worst.max((read_one(c, None, n) - exact).abs() / exact);
            let exact3 = irradiance_3(&c3, &b3, n, Read::Linear, 1.0);
            worst = worst.max((read_one(c3, Some(b3), n) - exact3).abs() / exact3);
            assert_eq!(irradiance(&c, n, Read::ClampedRadiance), read_one(c, None, n));
        }
        // The quadrature's error, READ_DIRECTIONS points cut by the hemisphere: measured
        // 0.8 % at most over these normals.
        assert!(worst < 0.015, "quadrature error {worst}");
    }

    #[test]
    fn clamped_radiance_keeps_the_light_that_a_bright_surface_rings_away() {
        // Beside a bright Lambertian surface (its light travels along +n, radiance
        // k·⟨n, ω⟩₊) under a dim uniform sky (radiance 1), a surface facing n receives the
        // sky alone: E = π. The truncated series rings negative towards −n, the more so the
        // brighter the surface and the fewer the bands: its irradiance, clamped, loses the
        // sky; its radiance, clamped, keeps much of it, and never more than the truth.
        let pts = sphere(20000);
        let n = Vec3::new(0.2, 0.9, -0.3).normalize();
        let exact = std::f32::consts::PI;
        let read = |k: f64, w: f32| {
            let (c, b) = project(&pts, |v| 1.0 + k * (v.dot(n) as f64).max(0.0));
            (irradiance_3(&c, &b, n, Read::Clamped, w), irradiance_3(&c, &b, n, Read::ClampedRadiance, w))
        };
        // 2 bands (w 0), k = 10: measured 0.52 against 1.78.
        let (clamped, kept) = read(10.0, 0.0);
        assert!(clamped < 0.2 * exact && kept > 0.5 * exact, "2 bands: {clamped} / {kept} against {exact}");
        // 3 bands read with the product's band-2 weight, k = 30: measured 0.81 against 1.19.
        let (clamped, kept) = read(30.0, BAND2_READ_WEIGHT);
        assert!(kept > 1.4 * clamped, "3 bands: {clamped} / {kept}");
        for k in [2.0, 5.0, 10.0, 30.0] {
            for w in [0.0, BAND2_READ_WEIGHT, 1.0] {
                let (_, kept) = read(k, w);
                assert!(kept <= 1.0 * exact, "k {k}, w {w}: {kept} over {exact}");
            }
            // The incoming read takes out a uniform lobe; this one leans towards n, so part
            // of it stays, and its band 2 (even) reads as light arriving from −n: measured
            // 2.98, 2.82, 2.99 and 4.63 (k 2, 5, 10, 30) against the clamped radiance's
            // 2.98, 2.75, 2.36 and 1.19 — nearer the truth each time, over it at k = 30.
            let (c, b) = project(&pts, |v| 1.0 + k * (v.dot(n) as f64).max(0.0));
            let incoming = irradiance_3(&c, &b, n, Read::ClampedIncoming, BAND2_READ_WEIGHT);
            let (_, kept) = read(k, BAND2_READ_WEIGHT);
            assert!((incoming - exact).abs() <= (kept - exact).abs(), "k {k}: {incoming} against {kept}");
        }
    }

    #[test]
    fn clamped_incoming_does_not_let_a_lit_surface_light_itself() {
        // A surface facing n under uniform light of radiance r arriving from the hemisphere
        // in front of it, itself leaving radiance le (a Lambertian surface: uniform over the
        // other hemisphere), receives E = π·r whatever le. The clamped radiance keeps the
        // positive ringing of le near the horizon and drops the negative towards −n, so the
        // surface lights itself; the incoming read takes le out first (its estimate is exact
        // for this field), leaving the quadrature's error.
        let pts = sphere(20000);
        let n = Vec3::new(-0.4, 0.3, 0.85).normalize();
        let exact = std::f32::consts::PI;
        for le in [0.0, 1.0, 10.0, 100.0] {
            let (c, b) = project(&pts, |v| if v.dot(n) < 0.0 { 1.0 } else { le });
            let incoming = irradiance_3(&c, &b, n, Read::ClampedIncoming, BAND2_READ_WEIGHT);
            let radiance = irradiance_3(&c, &b, n, Read::ClampedRadiance, BAND2_READ_WEIGHT);
            assert!((incoming - exact).abs() <= 0.015 * exact, "le {le}: {incoming} against {exact}");
            // The clamped radiance, measured: 1.00π, 1.00π, 1.22π and 7.7π (its self-light);
            // the incoming read 0.999π–1.002π.
            if le >= 10.0 {
                assert!(radiance > 1.15 * exact, "le {le}: the clamped radiance {radiance}");
            }
        }
        // A 2-band series is read as the clamped radiance.
        let (c, _) = project(&pts, |v| 0.3 + (v.dot(n) as f64).max(0.0));
        let l = [c, [0.0; 4], [0.0; 4]];
        assert_eq!(clamped_incoming(&l, None, n), clamped_radiance(&l, None, n));
    }

    #[test]
    fn clamped_radiance_is_continuous_in_the_normal() {
        // The quadrature's directions do not turn with the normal, so the read moves
        // smoothly as the normal does (a set turned to the normal jumps where its frame
        // does): over a full turn of the normal in 0.25° steps, through both poles, no
        // step changes the read of a one-sided field by more than 1 % of its largest
        // (measured: 0.25 %).
        let pts = sphere(20000);
        let m = Vec3::new(0.3, 0.2, 0.9).normalize();
        let (c, b) = project(&pts, |v| 0.2 + 3.0 * (v.dot(m) as f64).max(0.0));
        for read in [Read::ClampedRadiance, Read::ClampedIncoming] {
            let reads: Vec<f32> = (0..=1440)
                .map(|i| {
                    let a = (i as f32 * 0.25).to_radians();
                    irradiance_3(&c, &b, Vec3::new(a.sin(), 0.0, a.cos()), read, BAND2_READ_WEIGHT)
                })
                .collect();
            let top = reads.iter().copied().fold(0f32, f32::max);
            let step = reads.windows(2).map(|w| (w[1] - w[0]).abs()).fold(0f32, f32::max);
            assert!(top > 0.0 && step <= 0.01 * top, "{read:?}: largest step {step} of {top}");
        }
    }

    /// `n` quasi-uniform unit vectors (Fibonacci sphere): equal-weight quadrature nodes.
    fn sphere(n: usize) -> Vec<Vec3> {
        (0..n).map(|i| Vec3::from_array(fibonacci_point(i, n).map(|v| v as f32))).collect()
    }

    /// Coefficients whose linear irradiance is `E0 = e0`, `d = rho·e0·dir`.
    fn coeffs(e0: f32, rho: f32, dir: Vec3) -> [f32; 4] {
        let d = rho * e0 * dir.normalize();
        let k = crate::sh::LOBE_C1;
        [e0 / crate::sh::LOBE_C0, d.y / k, -d.z / k, d.x / k]
    }

    #[test]
    fn linear_read_is_the_cosine_lobe_dot_product() {
        let c = [0.7, -0.2, 0.35, 0.1];
        for n in sphere(50) {
            let lobe = crate::sh::cosine_lobe(-n);
            let dot: f32 = (0..4).map(|k| c[k] * lobe[k]).sum();
            assert!((irradiance(&c, n, Read::Linear) - dot).abs() < 1e-6, "n = {n}");
        }
    }

    #[test]
    fn hazel_keeps_band_0_and_band_1_exactly_up_to_its_contrast_limit() {
        let nodes = sphere(200_000);
        for (rho, dir) in [
            (0.0, Vec3::X),
            (0.3, Vec3::new(1.0, 2.0, -0.5)),
            (1.0, Vec3::NEG_Y),
            (1.5, Vec3::Z),
            (1.8, Vec3::new(-1.0, 1.0, 1.0)),
        ] {
            let c = coeffs(2.0, rho, dir);
            let (e0, d) = linear_irradiance(&c);
            let (mut mean, mut first) = (0f64, [0f64; 3]);
            for &n in &nodes {
                let e = irradiance(&c, n, Read::Hazel) as f64;
                assert!(e >= 0.0, "negative at rho {rho}, n {n}");
                mean += e;
                for a in 0..3 {
                    first[a] += e * n[a] as f64;
                }
            }
            let m = nodes.len() as f64;
            assert!((mean / m - e0 as f64).abs() < 2e-4 * e0 as f64, "rho {rho}: band 0 {} vs {e0}", mean / m);
            for a in 0..3 {
                // mean((E0 + d·n)·n) = d/3: the band-1 part of the linear read.
                let want = d[a] as f64 / 3.0;
                assert!(
                    (first[a] / m - want).abs() < 2e-4 * e0 as f64,
                    "rho {rho}, axis {a}: band 1 {} vs {want}",
                    first[a] / m
                );
            }
        }
    }

    #[test]
    fn every_read_but_linear_is_never_negative() {
        let nodes = sphere(2000);
        for (e0, rho) in [(1.0, 0.5), (1.0, 2.5), (1.0, 100.0), (-1.0, 0.5), (0.0, 0.0)] {
            let c = coeffs(e0, rho, Vec3::new(0.3, -1.0, 0.2));
            for &n in &nodes {
                for read in [Read::Clamped, Read::Hazel, Read::ClampedRadiance, Read::ClampedIncoming] {
                    let e = irradiance(&c, n, read);
                    assert!(e >= 0.0 && e.is_finite(), "{read:?} gives {e} at e0 {e0}, rho {rho}, n {n}");
                    // With a band 2 as strong as band 1, of either sign.
                    for s in [-1.0, 1.0] {
                        let b = [0.4, -0.7, 0.9, 0.2, -0.5].map(|v: f32| s * v * c[1].abs().max(c[0].abs()));
                        let e = irradiance_3(&c, &b, n, read, BAND2_READ_WEIGHT);
                        assert!(e >= 0.0 && e.is_finite(), "{read:?} (3 bands) gives {e} at e0 {e0}, rho {rho}, n {n}");
                    }
                }
            }
        }
        // The contrast above which band 1 can no longer be kept: r saturates at 1.
        assert_eq!(hazel_r(HAZEL_EXACT_CONTRAST), 1.0);
        assert!(hazel_r(1.0) < 1.0 && hazel_r(0.0) == 0.0);
    }
}
