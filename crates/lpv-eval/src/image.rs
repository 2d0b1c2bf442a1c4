//! Linear RGB images: EXR read/write (single part, `f32` channels `R, G, B`) and the
//! tonemapped PNG preview.
//!
//! **Preview exposure.** The linear image is multiplied by `0.8 / L99`, where `L99` is
//! the 99th percentile of the per-pixel luminance `0.2126 R + 0.7152 G + 0.0722 B` over
//! all pixels (no scaling when `L99 = 0`), clamped to [0, 1] and encoded with the sRGB
//! transfer function into 8-bit RGB.

use lpv::error::{Error, Result};
use std::path::Path;

/// A linear RGB image, row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbImage {
    /// Pixels across.
    pub width: u32,
    /// Pixels down.
    pub height: u32,
    /// `width·height` pixels, linear RGB (units of whatever the image holds).
    pub rgb: Vec<[f32; 3]>,
}

fn exr_err(path: &Path, e: exr::error::Error) -> Error {
    match e {
        exr::error::Error::Io(source) => Error::Io { path: path.to_path_buf(), source },
        other => Error::Exr { path: path.to_path_buf(), msg: other.to_string() },
    }
}

/// Writes `rgb` (row-major, `width·height` pixels) as a single-part EXR with `f32`
/// channels `R, G, B`.
pub fn write_rgb_exr(path: &Path, width: u32, height: u32, rgb: &[[f32; 3]]) -> Result<()> {
    if rgb.len() != width as usize * height as usize || rgb.is_empty() {
        return Err(Error::Exr {
            path: path.to_path_buf(),
            msg: format!("{} pixels given for a {width}×{height} image", rgb.len()),
        });
    }
    let w = width as usize;
    exr::prelude::write_rgb_file(path, w, height as usize, |x, y| {
        let p = rgb[y * w + x];
        (p[0], p[1], p[2])
    })
    .map_err(|e| exr_err(path, e))
}

/// Reads the first RGB(A) layer of an EXR (any sample type, converted to `f32`; alpha
/// ignored). A file without `R`, `G`, `B` channels is [`Error::Exr`].
pub fn read_rgb_exr(path: &Path) -> Result<RgbImage> {
    let img = exr::prelude::read_first_rgba_layer_from_file(
        path,
        |res, _| (res.width(), vec![[0f32; 3]; res.width() * res.height()]),
        |(w, px): &mut (usize, Vec<[f32; 3]>), pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            px[pos.y() * *w + pos.x()] = [r, g, b];
        },
    )
    .map_err(|e| exr_err(path, e))?;
    let size = img.layer_data.size;
    let (_, rgb) = img.layer_data.channel_data.pixels;
    Ok(RgbImage { width: size.width() as u32, height: size.height() as u32, rgb })
}

/// Rec. 709 luminance of a linear RGB value.
pub fn luminance(p: [f32; 3]) -> f32 {
    0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]
}

/// The `q`-quantile (0..=1, nearest rank) of `v`; 0 for an empty slice.
pub fn percentile(v: &[f32], q: f64) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f32::total_cmp);
    let k = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1;
    s[k]
}

/// A linear value (already exposed) as an 8-bit sRGB code value, clamped to [0, 1].
pub fn srgb(c: f32) -> u8 {
    let c = c.clamp(0.0, 1.0);
    let v = if c <= 0.003_130_8 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 };
    (v * 255.0 + 0.5) as u8
}

/// The preview exposure of `rgb`: `0.8 / (99th percentile of luminance)`, 1 when that is 0.
pub fn preview_exposure(rgb: &[[f32; 3]]) -> f32 {
    let lum: Vec<f32> = rgb.iter().map(|&p| luminance(p)).collect();
    let l99 = percentile(&lum, 0.99);
    if l99 > 0.0 && l99.is_finite() {
        0.8 / l99
    } else {
        1.0
    }
}

/// Writes the tonemapped 8-bit sRGB preview PNG (exposure: module docs); returns the
/// exposure used.
pub fn write_preview_png(path: &Path, width: u32, height: u32, rgb: &[[f32; 3]]) -> Result<f32> {
    let k = preview_exposure(rgb);
    let bytes: Vec<u8> = rgb.iter().flat_map(|p| p.map(|c| srgb(c * k))).collect();
    write_png_rgb8(path, width, height, &bytes)?;
    Ok(k)
}

/// Writes 8-bit RGB `bytes` (row-major, 3 per pixel) as a PNG.
pub fn write_png_rgb8(path: &Path, width: u32, height: u32, bytes: &[u8]) -> Result<()> {
    let io = |source| Error::Io { path: path.to_path_buf(), source };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Best);
    enc.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let png_err = |e: png::EncodingError| Error::Exr { path: path.to_path_buf(), msg: format!("PNG: {e}") };
    let mut w = enc.write_header().map_err(png_err)?;
    w.write_image_data(bytes).map_err(png_err)?;
    w.finish().map_err(png_err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exr_round_trip_and_bad_sizes() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let p = dir.join("a.exr");
        let rgb: Vec<[f32; 3]> = (0..6).map(|i| [i as f32, 0.5 * i as f32, -1.0]).collect();
        write_rgb_exr(&p, 3, 2, &rgb).unwrap();
        let back = read_rgb_exr(&p).unwrap();
        assert_eq!((back.width, back.height), (3, 2));
        assert_eq!(back.rgb, rgb);
        assert!(write_rgb_exr(&p, 4, 2, &rgb).is_err());
        assert!(read_rgb_exr(&dir.join("missing.exr")).is_err());
        let k = write_preview_png(&dir.join("a.png"), 3, 2, &rgb).unwrap();
        assert!(k > 0.0);
    }

    #[test]
    fn percentiles() {
        let v: Vec<f32> = (1..=100).map(|i| i as f32).collect();
        assert_eq!(percentile(&v, 0.99), 99.0);
        assert_eq!(percentile(&v, 0.5), 50.0);
        assert_eq!(percentile(&[], 0.5), 0.0);
        assert!((preview_exposure(&[[1.0, 1.0, 1.0]]) - 0.8).abs() < 1e-6);
    }
}
