//! Error metrics between two images of the same quantity (`lpv compare A.exr B.exr`):
//! `A` is the estimate, `B` the reference.
//!
//! - relative L2: `‖a − b‖₂ / ‖b‖₂` over all pixels and channels;
//! - energy ratio: `Σa / Σb` over all pixels and channels;
//! - percentiles (50, 90, 99, nearest rank) of the per-pixel relative error
//!   `‖a_p − b_p‖₂ / ‖b_p‖₂` (RGB norms) over the pixels whose reference channel mean
//!   `(R+G+B)/3` exceeds 1 % of the reference's mean over all pixels and channels.

use crate::image::RgbImage;
use lpv::error::{Error, Result};

/// Threshold of the per-pixel statistics, as a fraction of the reference image mean.
pub const MASK_FRACTION: f64 = 0.01;

/// The metrics of [`compare`]. All are dimensionless.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Metrics {
    /// `‖a − b‖₂ / ‖b‖₂` over all pixels and channels.
    pub relative_l2: f64,
    /// `Σa / Σb` over all pixels and channels.
    pub energy_ratio: f64,
    /// Median per-pixel relative error over the masked pixels.
    pub p50: f64,
    /// 90th percentile of the per-pixel relative error.
    pub p90: f64,
    /// 99th percentile of the per-pixel relative error.
    pub p99: f64,
    /// Pixels in the mask (reference above [`MASK_FRACTION`] of its mean).
    pub masked_pixels: usize,
    /// All pixels.
    pub pixels: usize,
}

/// Compares estimate `a` with reference `b` (same size). Errors: different sizes, empty
/// images, a reference with zero (or non-finite) sum.
pub fn compare(a: &RgbImage, b: &RgbImage) -> Result<Metrics> {
    if (a.width, a.height) != (b.width, b.height) || a.rgb.len() != b.rgb.len() {
        return Err(Error::Config(format!(
            "images differ in size: {}×{} vs {}×{}",
            a.width, a.height, b.width, b.height
        )));
    }
    compare_pixels(&a.rgb, &b.rgb)
}

/// [`compare`] on raw pixel slices of equal length.
pub fn compare_pixels(a: &[[f32; 3]], b: &[[f32; 3]]) -> Result<Metrics> {
    if a.len() != b.len() || a.is_empty() {
        return Err(Error::Config(format!("cannot compare {} with {} pixels", a.len(), b.len())));
    }
    let (mut d2, mut b2, mut sa, mut sb) = (0f64, 0f64, 0f64, 0f64);
    for (p, q) in a.iter().zip(b) {
        for c in 0..3 {
            let (x, y) = (p[c] as f64, q[c] as f64);
            d2 += (x - y) * (x - y);
            b2 += y * y;
            sa += x;
            sb += y;
        }
    }
    if !(sb.is_finite() && sb != 0.0 && b2 > 0.0 && sa.is_finite() && d2.is_finite()) {
        return Err(Error::Config(format!("reference sum {sb} (must be finite and non-zero), estimate sum {sa}")));
    }
    let mean = sb / (3 * b.len()) as f64;
    let mut rel: Vec<f32> = a
        .iter()
        .zip(b)
        .filter(|(_, q)| (q[0] as f64 + q[1] as f64 + q[2] as f64) / 3.0 > MASK_FRACTION * mean)
        .map(|(p, q)| {
            let dn: f64 = (0..3).map(|c| (p[c] as f64 - q[c] as f64).powi(2)).sum::<f64>().sqrt();
            let bn: f64 = (0..3).map(|c| (q[c] as f64).powi(2)).sum::<f64>().sqrt();
            (dn / bn) as f32
        })
        .collect();
    rel.sort_by(f32::total_cmp);
    let pct = |q: f64| crate::image::percentile(&rel, q) as f64;
    Ok(Metrics {
        relative_l2: (d2 / b2).sqrt(),
        energy_ratio: sa / sb,
        p50: pct(0.5),
        p90: pct(0.9),
        p99: pct(0.99),
        masked_pixels: rel.len(),
        pixels: a.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(w: u32, h: u32, f: impl Fn(usize) -> [f32; 3]) -> RgbImage {
        RgbImage { width: w, height: h, rgb: (0..(w * h) as usize).map(f).collect() }
    }

    #[test]
    fn identical_images() {
        let b = img(4, 3, |i| [i as f32, 1.0, 2.0]);
        let m = compare(&b, &b).unwrap();
        assert_eq!((m.relative_l2, m.energy_ratio, m.p50, m.p99), (0.0, 1.0, 0.0, 0.0));
        assert_eq!((m.pixels, m.masked_pixels), (12, 12));
    }

    #[test]
    fn scaled_image() {
        let b = img(5, 2, |i| [1.0 + i as f32, 2.0, 0.5]);
        let a = img(5, 2, |i| b.rgb[i].map(|c| 1.1 * c));
        let m = compare(&a, &b).unwrap();
        assert!((m.relative_l2 - 0.1).abs() < 1e-6 && (m.energy_ratio - 1.1).abs() < 1e-6);
        assert!((m.p50 - 0.1).abs() < 1e-6 && (m.p99 - 0.1).abs() < 1e-6);
    }

    #[test]
    fn hand_computed_and_mask() {
        // b = [3,4,0] and [0,0,0] (masked out: below 1 % of the mean); a = [0,4,0], [1,0,0].
        let b = RgbImage { width: 2, height: 1, rgb: vec![[3.0, 4.0, 0.0], [0.0; 3]] };
        let a = RgbImage { width: 2, height: 1, rgb: vec![[0.0, 4.0, 0.0], [1.0, 0.0, 0.0]] };
        let m = compare(&a, &b).unwrap();
        assert!((m.relative_l2 - (10f64).sqrt() / 5.0).abs() < 1e-9);
        assert!((m.energy_ratio - 5.0 / 7.0).abs() < 1e-9);
        assert_eq!(m.masked_pixels, 1);
        assert!((m.p50 - 0.6).abs() < 1e-6 && (m.p90 - 0.6).abs() < 1e-6);
        // 100 pixels with per-pixel errors 0.01, 0.02, …, 1.00.
        let b = img(10, 10, |_| [1.0, 1.0, 1.0]);
        let a = img(10, 10, |i| [1.0 + 0.01 * (i + 1) as f32; 3]);
        let m = compare(&a, &b).unwrap();
        assert!((m.p50 - 0.50).abs() < 1e-5 && (m.p90 - 0.90).abs() < 1e-5 && (m.p99 - 0.99).abs() < 1e-5, "{m:?}");
    }

    #[test]
    fn bad_inputs() {
        let b = img(2, 2, |_| [1.0; 3]);
        assert!(compare(&img(2, 1, |_| [1.0; 3]), &b).is_err());
        assert!(compare(&b, &img(2, 2, |_| [0.0; 3])).is_err());
        assert!(compare(&img(2, 2, |_| [f32::NAN; 3]), &b).is_err());
    }
}

/// The error of an image region: the pixels with one label (e.g. the cascade that shaded
/// them, [`lpv::ShGrid::cascade_at`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RegionMetrics {
    /// The label (cascade index).
    pub label: u8,
    /// Pixels with it.
    pub pixels: usize,
    /// `‖a − b‖₂ / ‖b‖₂` over them; `None` where the reference is zero there.
    pub relative_l2: Option<f64>,
    /// `Σa / Σb` over them; `None` where the reference sums to zero.
    pub energy_ratio: Option<f64>,
}

/// [`RegionMetrics`] of every label present in `labels` (one per pixel of `a` and `b`;
/// [`NO_LABEL`] pixels are left out), in label order.
pub fn by_label(labels: &[u8], a: &[[f32; 3]], b: &[[f32; 3]]) -> Vec<RegionMetrics> {
    let mut acc = std::collections::BTreeMap::<u8, [f64; 5]>::new();
    for ((&l, p), q) in labels.iter().zip(a).zip(b) {
        if l == NO_LABEL {
            continue;
        }
        let e = acc.entry(l).or_default();
        e[4] += 1.0;
        for c in 0..3 {
            let (x, y) = (p[c] as f64, q[c] as f64);
            e[0] += (x - y) * (x - y);
            e[1] += y * y;
            e[2] += x;
            e[3] += y;
        }
    }
    acc.into_iter()
        .map(|(label, e)| RegionMetrics {
            label,
            pixels: e[4] as usize,
            relative_l2: (e[1] > 0.0).then(|| (e[0] / e[1]).sqrt()),
            energy_ratio: (e[3] > 0.0).then(|| e[2] / e[3]),
        })
        .collect()
}

/// The label of a pixel that belongs to no region (no surface).
pub const NO_LABEL: u8 = u8::MAX;

/// The image gradient across the boundaries between labels (cascade seams): over every
/// pair of horizontally or vertically adjacent pixels with different labels (neither
/// [`NO_LABEL`]), the mean absolute luminance difference of the estimate and of the
/// reference at the same pairs (W/m²/sr), and their ratio (1 = the seam is as visible as
/// the scene's own variation there; `None` without pairs or with a flat reference).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Seam {
    /// Adjacent pixel pairs across a label boundary.
    pub pairs: usize,
    /// Mean |Δ luminance| of the estimate over them.
    pub estimate_gradient: f64,
    /// Mean |Δ luminance| of the reference over them.
    pub reference_gradient: f64,
    /// `estimate_gradient / reference_gradient`.
    pub ratio: Option<f64>,
}

/// [`Seam`] of estimate `a` against reference `b`, row-major images `width` pixels wide.
pub fn seam(labels: &[u8], width: usize, a: &[[f32; 3]], b: &[[f32; 3]]) -> Seam {
    let lum = crate::image::luminance;
    let (mut n, mut ga, mut gb) = (0usize, 0f64, 0f64);
    let mut pair = |i: usize, j: usize| {
        if labels[i] != labels[j] && labels[i] != NO_LABEL && labels[j] != NO_LABEL {
            n += 1;
            ga += (lum(a[i]) - lum(a[j])).abs() as f64;
            gb += (lum(b[i]) - lum(b[j])).abs() as f64;
        }
    };
    for i in 0..labels.len().min(a.len()).min(b.len()) {
        if (i + 1) % width != 0 && i + 1 < labels.len() {
            pair(i, i + 1);
        }
        if i + width < labels.len() {
            pair(i, i + width);
        }
    }
    let (ea, eb) = if n > 0 { (ga / n as f64, gb / n as f64) } else { (0.0, 0.0) };
    Seam { pairs: n, estimate_gradient: ea, reference_gradient: eb, ratio: (n > 0 && eb > 0.0).then(|| ea / eb) }
}
