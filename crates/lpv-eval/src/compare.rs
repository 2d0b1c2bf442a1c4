//! Error metrics between two images of the same quantity (`lpv compare A.exr B.exr`):
//! `A` is the estimate, `B` the reference.
//!
//! - relative L2: `‖a − b‖₂ / ‖b‖₂` over all pixels and channels;
//! - energy ratio: `Σa / Σb` over all pixels and channels;
//! - percentiles (50, 90, 99, nearest rank) of the per-pixel relative error
//!   `‖a_p − b_p‖₂ / ‖b_p‖₂` (RGB norms) over the pixels whose reference channel mean
//!   `(R+G+B)/3` exceeds 1 % of the reference's mean over all pixels and channels;
//! - blocks off by > 30 % (issue 26): the image cut into [`BLOCK_PIXELS`]² blocks (the
//!   partial blocks at the right and bottom edges are blocks over the pixels they hold), each
//!   block's mean [`LUMINANCE`] in both images; a block counts where the reference's block
//!   mean is at least [`BLOCK_MIN_FRACTION`] of the reference's mean luminance over the
//!   image, and is off where the estimate's block mean differs from the reference's by more
//!   than [`BLOCK_OFF_FRACTION`] of the reference's. The metric is the share of off blocks
//!   among the counted ones ([`Metrics::blocks_off`]; the count in [`Metrics::blocks`]).
//!   A reference with a positive mean luminance always has a counted block (some block's
//!   mean is at least the image's); one without (only possible with negative values)
//!   counts none, and its share is 0.

use crate::image::RgbImage;
use lpv::error::{Error, Result};

/// Threshold of the per-pixel statistics, as a fraction of the reference image mean.
pub const MASK_FRACTION: f64 = 0.01;

/// Side of the blocks of [`Metrics::blocks_off`], pixels.
pub const BLOCK_PIXELS: usize = 16;

/// A block counts in [`Metrics::blocks_off`] where the reference's mean luminance over it is
/// at least this fraction of the reference's mean luminance over the whole image.
pub const BLOCK_MIN_FRACTION: f64 = 0.05;

/// A counted block is off where the estimate's block mean luminance differs from the
/// reference's by more than this fraction of the reference's (strictly more).
pub const BLOCK_OFF_FRACTION: f64 = 0.30;

/// Rec. 709 luminance weights of linear R, G, B (the blocks' luminance; the same as
/// [`crate::image::luminance`]).
pub const LUMINANCE: [f64; 3] = [0.2126, 0.7152, 0.0722];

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
    /// Share (0..=1) of the counted blocks whose mean luminance is off by more than
    /// [`BLOCK_OFF_FRACTION`] of the reference's (module docs); 0 when no block counts.
    pub blocks_off: f64,
    /// Blocks counted in [`Metrics::blocks_off`] (reference block mean luminance at least
    /// [`BLOCK_MIN_FRACTION`] of the reference image's).
    pub blocks: usize,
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
    compare_pixels(&a.rgb, &b.rgb, a.width)
}

/// [`compare`] on raw pixel slices of equal length, row-major images `width` pixels wide
/// (the blocks need the rows). Errors as [`compare`], and a `width` of 0 or one that does
/// not divide the pixel count.
pub fn compare_pixels(a: &[[f32; 3]], b: &[[f32; 3]], width: u32) -> Result<Metrics> {
    if a.len() != b.len() || a.is_empty() {
        return Err(Error::Config(format!("cannot compare {} with {} pixels", a.len(), b.len())));
    }
    if width == 0 || a.len() % width as usize != 0 {
        return Err(Error::Config(format!("{} pixels are not rows of width {width}", a.len())));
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
    let (blocks_off, blocks) = blocks_off(a, b, width as usize);
    Ok(Metrics {
        relative_l2: (d2 / b2).sqrt(),
        energy_ratio: sa / sb,
        p50: pct(0.5),
        p90: pct(0.9),
        p99: pct(0.99),
        masked_pixels: rel.len(),
        pixels: a.len(),
        blocks_off,
        blocks,
    })
}

/// [`Metrics::blocks_off`] and [`Metrics::blocks`] of estimate `a` against reference `b`
/// (same length, a whole number of rows `width` pixels wide).
fn blocks_off(a: &[[f32; 3]], b: &[[f32; 3]], width: usize) -> (f64, usize) {
    let lum = |p: [f32; 3]| (0..3).map(|c| LUMINANCE[c] * p[c] as f64).sum::<f64>();
    let height = b.len() / width;
    let mean = b.iter().map(|&q| lum(q)).sum::<f64>() / b.len() as f64;
    let (bx, by) = (width.div_ceil(BLOCK_PIXELS), height.div_ceil(BLOCK_PIXELS));
    // Per block: Σ luminance of a, of b, and the pixels.
    let mut acc = vec![[0f64; 3]; bx * by];
    for (i, (&p, &q)) in a.iter().zip(b).enumerate() {
        let (x, y) = (i % width, i / width);
        let e = &mut acc[(y / BLOCK_PIXELS) * bx + x / BLOCK_PIXELS];
        e[0] += lum(p);
        e[1] += lum(q);
        e[2] += 1.0;
    }
    let (mut counted, mut off) = (0usize, 0usize);
    for [sa, sb, n] in acc {
        let (ma, mb) = (sa / n, sb / n);
        if mean > 0.0 && mb >= BLOCK_MIN_FRACTION * mean {
            counted += 1;
            if (ma - mb).abs() > BLOCK_OFF_FRACTION * mb {
                off += 1;
            }
        }
    }
    (if counted > 0 { off as f64 / counted as f64 } else { 0.0 }, counted)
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
        assert_eq!((m.blocks_off, m.blocks), (0.0, 1));
        let b = img(40, 20, |i| [1.0 + (i % 7) as f32, 2.0, 0.5]);
        let m = compare(&b, &b).unwrap();
        assert_eq!((m.blocks_off, m.blocks), (0.0, 6), "3 × 2 blocks, partial ones included");
    }

    #[test]
    fn blocks_off_by_more_than_30_percent() {
        // 40 × 20 pixels: 3 × 2 blocks of 16 × 16, 8 × 16 (right), 16 × 4 and 8 × 4 (bottom).
        // Reference grey 1 (luminance 1) except block (1, 0), 0.02: under 5 % of the image
        // mean (0.686), not counted. The estimate scales each block by its factor.
        let (w, h) = (40u32, 20u32);
        let block = |i: usize| (i % w as usize / 16, i / w as usize / 16);
        let b = img(w, h, |i| if block(i) == (1, 0) { [0.02; 3] } else { [1.0; 3] });
        let factor = |blk: (usize, usize)| match blk {
            (0, 0) => 1.29, // just under 30 %: not off
            (1, 0) => 3.0,  // dim: not counted
            (2, 0) => 1.31, // just over, a partial block (8 × 16): off
            (0, 1) => 0.69, // 31 % low, a partial block (16 × 4): off
            (1, 1) => 0.71, // 29 % low: not off
            _ => 1.0,       // (2, 1), the 8 × 4 corner: exact
        };
        let a = img(w, h, |i| b.rgb[i].map(|c| c * factor(block(i))));
        let m = compare(&a, &b).unwrap();
        assert_eq!(m.blocks, 5);
        assert!((m.blocks_off - 2.0 / 5.0).abs() < 1e-12, "{m:?}");
        // Only the partial corner block off, by luminance: its green halved (weight 0.7152).
        let a = img(w, h, |i| if block(i) == (2, 1) { [1.0, 0.5, 1.0] } else { b.rgb[i] });
        let m = compare(&a, &b).unwrap();
        assert!((m.blocks_off - 0.2).abs() < 1e-12 && m.blocks == 5, "{m:?}");
        // Colour shifts that keep the luminance are not off.
        let l = LUMINANCE;
        let a = img(w, h, |i| {
            if block(i) == (0, 0) {
                [1.0 + 0.5 / l[0] as f32, 1.0 - 0.5 / l[1] as f32, 1.0]
            } else {
                b.rgb[i]
            }
        });
        assert_eq!(compare(&a, &b).unwrap().blocks_off, 0.0);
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
        assert!(compare_pixels(&b.rgb, &b.rgb, 0).is_err());
        assert!(compare_pixels(&b.rgb, &b.rgb, 3).unwrap_err().to_string().contains("width 3"));
        assert!(compare_pixels(&b.rgb, &b.rgb, 4).is_ok(), "one row of 4");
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
