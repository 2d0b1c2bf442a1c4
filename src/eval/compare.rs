//! Error metrics between two images of the same quantity (`lpv compare A.exr B.exr`):
//! `A` is the estimate, `B` the reference.
//!
//! - relative L2: `‖a − b‖₂ / ‖b‖₂` over all pixels and channels;
//! - energy ratio: `Σa / Σb` over all pixels and channels;
//! - percentiles (50, 90, 99, nearest rank) of the per-pixel relative error
//!   `‖a_p − b_p‖₂ / ‖b_p‖₂` (RGB norms) over the pixels whose reference channel mean
//!   `(R+G+B)/3` exceeds 1 % of the reference's mean over all pixels and channels.

use crate::error::{Error, Result};
use crate::eval::image::RgbImage;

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
        return Err(Error::Config(format!(
            "reference sum {sb} (must be finite and non-zero), estimate sum {sa}"
        )));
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
    let pct = |q: f64| crate::eval::image::percentile(&rel, q) as f64;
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
