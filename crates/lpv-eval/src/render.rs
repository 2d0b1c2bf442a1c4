//! The camera-view indirect image from the LPV grid (`lpv render`): the same quantity as
//! [`crate::reference`], `albedo(x)/π · E(x + δ·n, n)` per pixel, `E` from
//! [`ShGrid::irradiance`] (trilinear radiance SH · cosine lobe), `δ` = `offset_cells` ×
//! cell size along the normal facing the camera (default: the transport's
//! [`lpv::Transport::default_offset_cells`]).
//!
//! **G-buffer.** Position, normal and albedo per pixel come from the RSM raster itself
//! (`kernels/rsm.cl` on OpenCL, its CPU twin [`lpv::cpu::rsm::render`] otherwise): the
//! pinhole camera is one perspective RSM [`View`] at the camera with unit radiometry and no
//! cone, on a square map of `R` texels per side whose texel pitch equals the camera's
//! pixel pitch (`R ≥ max(W, H)`, `R − W` and `R − H` even), of which the image is the
//! centred `W × H` window (texel row 0 is the bottom: image row `r` is texel row
//! `(R − H)/2 + H − 1 − r`). The texel's normal faces the "light" (the camera); its albedo is
//! recovered from the resolve's flux and area, `albedo = Φ·d²/(A·cos θ)` (unit intensity).
//! When no such `R` exists (W and H of different parity) or `R` exceeds
//! [`lpv::config::MAX_RSM_RESOLUTION`], the primary hits are ray-cast with
//! [`crate::bvh::Bvh`] instead ([`GbufferSource::RayCast`]).

use crate::reference::{camera_basis, camera_ray, Tracer};
use glam::Vec3;
use lpv::config::{Config, Tuning, MAX_RSM_RESOLUTION};
use lpv::error::{Error, Result};
use lpv::rsm::View;
use lpv::scene::{Camera, Scene};
use lpv::{ClPipeline, Lpv, ShGrid};
use rayon::prelude::*;
use std::f32::consts::PI;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Normal offset of the grid lookup (cells) of the propagating transports (the usual half
/// cell); each transport's own default is [`lpv::Transport::default_offset_cells`].
pub const DEFAULT_OFFSET_CELLS: f32 = 0.5;

/// How the G-buffer was produced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GbufferSource {
    /// `kernels/rsm.cl` on the OpenCL device.
    RsmKernel,
    /// The RSM raster's CPU twin.
    RsmCpuTwin,
    /// Primary rays through the BVH (camera shape the square RSM cannot window).
    RayCast,
}

/// Per-pixel surface data of the camera view; `None` where the pixel sees nothing.
#[derive(Clone, Debug, PartialEq)]
pub struct Gbuffer {
    /// Pixels across.
    pub width: u32,
    /// Pixels down.
    pub height: u32,
    /// Row-major, row 0 at the top: position (scene units), unit normal facing the
    /// camera, albedo.
    pub px: Vec<Option<(Vec3, Vec3, Vec3)>>,
    /// Where it came from.
    pub source: GbufferSource,
}

/// The square RSM map size windowing the camera, if there is one within limits.
pub fn raster_size(cam: &Camera) -> Option<u32> {
    let (w, h) = (cam.width, cam.height);
    let r = w.max(h);
    ((r - w) % 2 == 0 && (r - h) % 2 == 0 && r <= MAX_RSM_RESOLUTION).then_some(r)
}

/// The RSM [`View`] of the camera on an `r × r` map (see the module docs).
pub fn camera_view(cam: &Camera, r: u32, scene_diag: f32) -> View {
    let (f, right, up) = camera_basis(cam);
    let pitch = 2.0 * (0.5 * cam.fov_y_deg.to_radians()).tan() / cam.height as f32;
    let s = 0.5 * pitch * r as f32;
    View {
        origin: cam.position,
        ortho: false,
        right,
        up,
        forward: f,
        sx: s,
        sy: s,
        near: 1e-5 * scene_diag.max(1e-30),
        radiometry: Vec3::ONE,
        cos_cutoff: -2.0,
        weight: 1.0,
        axis: f,
    }
}

/// Rasterizes the G-buffer of `scene`'s camera with the RSM raster (on `cl` when given,
/// else the CPU twin), or ray-casts it when the camera has no square window (module docs).
pub fn gbuffer(scene: &Scene, cl: Option<&mut ClPipeline>) -> Result<Gbuffer> {
    let cam = scene.camera.ok_or_else(|| Error::Config("the scene has no camera to render".into()))?;
    let (w, h) = (cam.width as usize, cam.height as usize);
    let Some(r) = raster_size(&cam) else {
        return Ok(gbuffer_raycast(scene));
    };
    let (lo, hi) = scene.bounds();
    let view = camera_view(&cam, r, (hi - lo).length());
    let r = r as usize;
    let (texels, source) = match cl {
        Some(p) => (p.rsm(&scene.triangles, &[view], r)?, GbufferSource::RsmKernel),
        None => (lpv::cpu::rsm::render(&scene.triangles, &[view], r), GbufferSource::RsmCpuTwin),
    };
    let (ox, oy) = ((r - w) / 2, (r - h) / 2);
    let px = (0..w * h)
        .into_par_iter()
        .map(|k| {
            let (row, col) = (k / w, k % w);
            let t = (oy + h - 1 - row) * r + ox + col;
            let nf = texels.nrm_flag[t];
            if nf[3] < 0.0 {
                return None;
            }
            let pa = texels.pos_area[t];
            let p = Vec3::new(pa[0], pa[1], pa[2]);
            let n = Vec3::new(nf[0], nf[1], nf[2]);
            let d = p - cam.position;
            let dist2 = d.length_squared();
            let cosi = (-n.dot(d / dist2.sqrt())).max(1e-6);
            let phi = texels.flux[t];
            let k = dist2 / (pa[3] * cosi);
            let albedo = Vec3::new(phi[0], phi[1], phi[2]) * k;
            (pa[3] > 0.0 && albedo.is_finite()).then_some((p, n, albedo.clamp(Vec3::ZERO, Vec3::ONE)))
        })
        .collect();
    Ok(Gbuffer { width: cam.width, height: cam.height, px, source })
}

/// The G-buffer by primary rays through the BVH (pixel centres, two-sided, normal toward
/// the camera).
pub fn gbuffer_raycast(scene: &Scene) -> Gbuffer {
    let cam = scene.camera.expect("camera checked by the caller");
    let tracer = Tracer::new(scene);
    let w = cam.width as usize;
    let px = (0..w * cam.height as usize)
        .into_par_iter()
        .map(|k| {
            let d = camera_ray(&cam, (k / w) as u32, (k % w) as u32);
            tracer.hit(cam.position, d, u32::MAX).map(|s| (s.p, s.n, s.albedo))
        })
        .collect();
    Gbuffer { width: cam.width, height: cam.height, px, source: GbufferSource::RayCast }
}

/// Shades the G-buffer from `grid`: `albedo/π · E(p + offset_cells·s·n, n)` (W/m²/sr),
/// each cascade read in its own cells and blended ([`ShGrid::irradiance_at_surface`]).
pub fn shade(g: &Gbuffer, grid: &ShGrid, offset_cells: f32) -> Vec<[f32; 3]> {
    g.px.par_iter()
        .map(|px| match px {
            Some((p, n, a)) => {
                (*a / PI * grid.irradiance_at_surface(*p, *n, offset_cells, lpv::Read::default())).to_array()
            }
            None => [0.0; 3],
        })
        .collect()
}

/// Largest [`RenderSettings::frames`].
pub const MAX_RENDER_FRAMES: u32 = 1024;

/// Settings of one render.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    /// The LPV configuration (grid, RSM, transport, device, ...).
    pub config: Config,
    /// The lab's settings ([`Tuning::default`]: the product's).
    pub tuning: Tuning,
    /// Normal offset of the grid lookup in cells.
    pub offset_cells: f32,
    /// Frames computed on one pipeline before the last is shaded (at least 1): with the
    /// animated mode ([`Config::temporal`]) the image of a still light after that many
    /// frames (its bounces accumulate over them, [`lpv::bounce::Feedback`]).
    pub frames: u32,
}

impl Default for RenderSettings {
    fn default() -> Self {
        let config = Config::default();
        RenderSettings::new(config)
    }
}

impl RenderSettings {
    /// `config` with the product's tuning, read at its offset
    /// ([`lpv::Config::surface_offset_cells`]).
    pub fn new(config: Config) -> RenderSettings {
        RenderSettings {
            config,
            tuning: Tuning::default(),
            offset_cells: config.surface_offset_cells(&Tuning::default()),
            frames: 1,
        }
    }
}

/// A rendered indirect image with its grid and timings.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// Pixels across.
    pub width: u32,
    /// Pixels down.
    pub height: u32,
    /// Row-major RGB, row 0 at the top, W/m²/sr.
    pub rgb: Vec<[f32; 3]>,
    /// The grid it was shaded from.
    pub grid: ShGrid,
    /// Device of the grid and G-buffer.
    pub device: String,
    /// How the G-buffer was produced.
    pub gbuffer: GbufferSource,
    /// Milliseconds per stage: the grid's stages, then `gbuffer` (rasterized on the
    /// frame's own OpenCL pipeline, or on the CPU twin), `shade`.
    pub timings_ms: Vec<(String, f64)>,
    /// Wall-clock milliseconds of everything (pipeline creation included).
    pub total_ms: f64,
    /// The directory the grid was read from ([`render_from_grid`]); `None` when computed.
    pub from_grid: Option<PathBuf>,
    /// Per pixel, the cascade that shaded it ([`ShGrid::cascade_at`]; 0 for a single grid),
    /// [`crate::compare::NO_LABEL`] where no surface is seen.
    pub cascade: Vec<u8>,
    /// How far the camera sees ([`view_depth`]; `None` where no pixel sees a surface).
    pub view_depth: Option<ViewDepth>,
}

/// How far a camera sees, against the scene's size: the measure of the cascades' rule
/// (decision 0013: cascades paid only where the camera sees a small part of the scene).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ViewDepth {
    /// Median distance from the camera to the surfaces its pixels see (scene units).
    pub p50: f32,
    /// 90th percentile of those distances (scene units).
    pub p90: f32,
    /// The scene's longest extent (its bounds' longest side, scene units).
    pub extent: f32,
    /// `extent / p90`.
    pub extent_over_p90: f32,
}

/// [`ViewDepth`] of G-buffer `g` seen from `eye` in a scene whose bounds' longest side is
/// `extent`: percentiles of the hit distances (nearest rank on the sorted distances), `None`
/// without hits.
pub fn view_depth(g: &Gbuffer, eye: Vec3, extent: f32) -> Option<ViewDepth> {
    let mut d: Vec<f32> = g.px.iter().flatten().map(|(p, _, _)| (*p - eye).length()).collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f32::total_cmp);
    let at = |q: f64| d[((d.len() - 1) as f64 * q).round() as usize];
    let (p50, p90) = (at(0.5), at(0.9));
    Some(ViewDepth { p50, p90, extent, extent_over_p90: extent / p90 })
}

/// Computes the grid of `scene` and shades its camera view.
pub fn render(scene: &Scene, s: &RenderSettings) -> Result<Rendered> {
    render_with(scene, s, None)
}

/// Shades `scene`'s camera view from the grid written in `dir` (`grid.exr` + `grid.json`,
/// read with [`lpv::output::read_grid`]) instead of computing one; the G-buffer as in
/// [`render`] (on `s.config`'s device). Timings: `read_grid`, `gbuffer`, `shade`.
pub fn render_from_grid(scene: &Scene, s: &RenderSettings, dir: &Path) -> Result<Rendered> {
    render_with(scene, s, Some(dir))
}

fn render_with(scene: &Scene, s: &RenderSettings, from: Option<&Path>) -> Result<Rendered> {
    let t0 = Instant::now();
    if scene.camera.is_none() {
        return Err(Error::Config("the scene has no camera to render".into()));
    }
    if !(s.offset_cells.is_finite() && (-4.0..=4.0).contains(&s.offset_cells)) {
        return Err(Error::Config(format!("normal offset {} cells: must be in [-4, 4]", s.offset_cells)));
    }
    if !(1..=MAX_RENDER_FRAMES).contains(&s.frames) {
        return Err(Error::Config(format!("frames {}: must be 1..={MAX_RENDER_FRAMES}", s.frames)));
    }
    let mut lpv = Lpv::with_tuning(s.config, s.tuning)?;
    let device = lpv.device_name();
    let (grid, mut timings) = match from {
        None => {
            let mut grid = lpv.compute(scene)?;
            for _ in 1..s.frames {
                grid = lpv.compute(scene)?;
            }
            let timings = grid.stats.timings_ms.clone();
            (grid, timings)
        }
        Some(dir) => {
            let lap = Instant::now();
            let grid = lpv::output::read_grid(dir)?;
            (grid, vec![("read_grid".to_string(), lap.elapsed().as_secs_f64() * 1e3)])
        }
    };
    let rasterizable = scene.camera.as_ref().and_then(raster_size).is_some();
    let lap = Instant::now();
    let g = gbuffer(scene, lpv.opencl_pipeline().filter(|_| rasterizable))?;
    timings.push(("gbuffer".into(), lap.elapsed().as_secs_f64() * 1e3));
    let lap = Instant::now();
    let rgb = shade(&g, &grid, s.offset_cells);
    timings.push(("shade".into(), lap.elapsed().as_secs_f64() * 1e3));
    let cascade =
        g.px.iter()
            .map(|px| px.map_or(crate::compare::NO_LABEL, |(p, n, _)| grid.cascade_at(p, n, s.offset_cells) as u8))
            .collect();
    let (lo, hi) = scene.bounds();
    let eye = scene.camera.as_ref().expect("checked above").position;
    let view_depth = view_depth(&g, eye, (hi - lo).max_element());
    Ok(Rendered {
        width: g.width,
        height: g.height,
        rgb,
        grid,
        device,
        gbuffer: g.source,
        timings_ms: timings,
        total_ms: t0.elapsed().as_secs_f64() * 1e3,
        from_grid: from.map(Path::to_path_buf),
        cascade,
        view_depth,
    })
}

/// File names written by [`write_render`].
pub const EXR_FILE: &str = "indirect.exr";
/// Preview PNG file name.
pub const PNG_FILE: &str = "indirect.png";
/// Metadata file name.
pub const JSON_FILE: &str = "render.json";

/// Writes `DIR/indirect.exr` (RGB f32, W/m²/sr), `DIR/indirect.png` (preview, exposure of
/// [`crate::image`]) and `DIR/render.json` (settings, grid placement, device, G-buffer
/// source, per-stage ms, preview exposure, where the grid came from: `grid_source`
/// `"computed"` or `"from_grid"` with `from_grid` the directory, else null; `view_depth`:
/// [`ViewDepth`]'s fields or null). With a grid
/// read from a directory the `settings` grid options are those given, not the grid's.
pub fn write_render(r: &Rendered, s: &RenderSettings, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| Error::Io { path: dir.to_owned(), source })?;
    crate::image::write_rgb_exr(&dir.join(EXR_FILE), r.width, r.height, &r.rgb)?;
    let exposure = crate::image::write_preview_png(&dir.join(PNG_FILE), r.width, r.height, &r.rgb)?;
    let c = &s.config;
    let mut timings = serde_json::Map::new();
    for (k, v) in &r.timings_ms {
        timings.insert(k.clone(), (*v).into());
    }
    timings.insert("total".into(), r.total_ms.into());
    let cells = match c.grid {
        lpv::GridPlacement::FitScene { cells } | lpv::GridPlacement::FitBounds { cells, .. } => Some(cells),
        lpv::GridPlacement::Fixed(_) => None,
    };
    let cascade_pixels: Vec<usize> =
        (0..r.grid.cascades().len()).map(|k| r.cascade.iter().filter(|&&c| c as usize == k).count()).collect();
    let json = serde_json::json!({
        "settings": {
            "grid": cells,
            "rsm": c.rsm_resolution,
            "steps": c.steps,
            "occlusion": s.tuning.occlusion,
            "formulation": c.transport.name(),
            "cascades": c.cascades,
            "bounces": c.bounces.name(),
            "directions": r.grid.stats.gather_directions,
            "rotate_directions": s.tuning.rotate_directions,
            "probes": c.probes(&s.tuning),
            "device": format!("{:?}", c.device),
            "offset_cells": s.offset_cells,
            "frames": s.frames,
            "tuning": {
                "occlusion": s.tuning.occlusion,
                "levels": s.tuning.levels,
                "rotate_directions": s.tuning.rotate_directions,
                "probes": s.tuning.probes,
                "rsm_blend": s.tuning.rsm_blend,
                "occlusion_first_step": s.tuning.occlusion_first_step,
                "kernel_layout": format!("{:?}", s.tuning.kernel_layout),
                "injection": format!("{:?}", s.tuning.injection),
            },
        },
        "device": r.device,
        "gbuffer": r.gbuffer,
        "width": r.width,
        "height": r.height,
        "grid_dims": r.grid.spec.dims,
        "cell_size": r.grid.spec.cell_size,
        "timings_ms": timings,
        "preview_exposure": exposure,
        "units": crate::reference::units_of(c.bounces),
        "exr": EXR_FILE,
        "grid_source": if r.from_grid.is_some() { "from_grid" } else { "computed" },
        "cascades": r.grid.cascades().len(),
        "cascade_pixels": cascade_pixels,
        "from_grid": r.from_grid.as_ref().map(|p| p.display().to_string()),
        "view_depth": r.view_depth,
    });
    let path = dir.join(JSON_FILE);
    std::fs::write(&path, serde_json::to_string_pretty(&json).expect("JSON"))
        .map_err(|source| Error::Io { path, source })
}

/// The bounces an image's metadata names: `reference.json`'s `bounces` or `render.json`'s
/// `settings.bounces` beside `exr` (absent from a file of before: 1); `None` without
/// either file.
pub fn bounces_beside(exr: &Path) -> Option<lpv::Bounces> {
    use lpv::Bounces;
    let dir = exr.parent()?;
    for (file, key) in [(crate::reference::JSON_FILE, &["bounces"][..]), (JSON_FILE, &["settings", "bounces"][..])] {
        let Ok(text) = std::fs::read_to_string(dir.join(file)) else { continue };
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else { continue };
        let mut at = &v;
        for k in key {
            at = &at[*k];
        }
        return Some(match at {
            serde_json::Value::Null => Bounces::N(1),
            serde_json::Value::Number(n) => Bounces::N(n.as_u64().unwrap_or(1) as u32),
            other => Bounces::parse(other.as_str().unwrap_or("1")).unwrap_or(Bounces::N(1)),
        });
    }
    None
}

/// How a render compares with a path-traced reference of the same camera: the image
/// metrics, the metrics per cascade region ([`Rendered::cascade`]), and the cascade seam.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AgainstReference {
    /// Over the whole image ([`crate::compare::compare_pixels`]).
    pub metrics: crate::compare::Metrics,
    /// Per cascade that shaded the pixels, finest first.
    pub by_cascade: Vec<crate::compare::RegionMetrics>,
    /// The image gradient across cascade boundaries against the reference's there.
    pub seam: crate::compare::Seam,
}

/// Compares `r` with `reference` (same size). Errors as [`crate::compare::compare`].
pub fn against_reference(r: &Rendered, reference: &crate::image::RgbImage) -> Result<AgainstReference> {
    use crate::compare;
    if (reference.width, reference.height) != (r.width, r.height) {
        return Err(Error::Config(format!(
            "reference is {}×{}, the render {}×{}",
            reference.width, reference.height, r.width, r.height
        )));
    }
    Ok(AgainstReference {
        metrics: compare::compare_pixels(&r.rgb, &reference.rgb, r.width)?,
        by_cascade: compare::by_label(&r.cascade, &r.rgb, &reference.rgb),
        seam: compare::seam(&r.cascade, r.width as usize, &r.rgb, &reference.rgb),
    })
}
