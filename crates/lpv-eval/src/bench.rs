//! `lpv bench`: per-stage OpenCL and CPU-twin milliseconds, achieved GB/s and GFLOP/s
//! against this machine's peak (measured in the same run by `kernels/peak.cl`), and how
//! the cost grows with triangles, RSM texels and grid cells.
//!
//! The byte and flop counts are models of what each stage must move or compute (listed
//! with [`PROPAGATE_FLOPS_PER_CELL`], [`GATHER_BYTES_PER_VISIT`] and the functions below),
//! not hardware counters.

use lpv::error::Result;
use lpv::{ClPipeline, Config, Device, GridPlacement, Lpv, Scene, ShGrid, Tuning};
use std::path::{Path, PathBuf};

/// Flops per destination cell and step of `kernels/propagate.cl` with occlusion and the
/// rescale policy: 6 directions × (5 faces × (10 occlusion + 3 colours × 19)) = 2010,
/// plus the next step's rescale factors 30 faces × 3 colours × 10 = 900, plus 12
/// accumulation adds and the flux partial.
pub const PROPAGATE_FLOPS_PER_CELL: f64 = 2935.0;
/// Bytes per cell and step that propagation must move at least: read 15 + write 15
/// planes of the grid, read + write 12 of the accumulation, read 12 of the GV faces.
pub const PROPAGATE_BYTES_PER_CELL: f64 = 4.0 * (15.0 + 15.0 + 24.0 + 12.0);
/// Bytes per cell visit of the gather's march (`kernels/gather.cl`): the 15 packed words of
/// a record it may read (emission 6 f32, lobe direction and opacity tensor 9 bf16 in 5
/// words, plane 4 f32 — the plane only where a cell is planar, counted always), each a
/// separate gathered load in `gather16`.
pub const GATHER_BYTES_PER_VISIT: f64 = 4.0 * lpv::sh::MARCH_WORDS as f64;
/// Flops per cell visit of a volume cell: the lobe cosine 7, the emission 3 × 4, the
/// opacity quadratic form 12 with the direction's products hoisted, transmittance 5
/// (sqrt, max, min, sub, mul), the DDA step 4 (three compares, one add); a planar cell
/// adds ~25.
pub const GATHER_FLOPS_PER_VISIT: f64 = 40.0;

/// The default scenes: the repository's Cornell box and bunny, and `../shared`'s Sponza
/// and conference room (skipped, with a note, where absent).
pub fn default_scenes() -> Vec<PathBuf> {
    [
        "scenes/cornell_spot.json",
        "scenes/bunny_spot.json",
        "../shared/scenes/dabrovic_sponza_spot.json",
        "../shared/scenes/conference_spot.json",
    ]
    .iter()
    .map(PathBuf::from)
    .collect()
}

/// Median of a non-empty list.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// A frame's grid, its median stage milliseconds by stage name, and its median total.
type FrameTimes = (ShGrid, Vec<(String, f64)>, f64);

/// Median stage milliseconds and total of `warm` frames after one cold frame.
fn time_frames(lpv: &mut Lpv, scene: &Scene, warm: usize) -> Result<FrameTimes> {
    let mut g = lpv.compute(scene)?;
    let mut runs = Vec::new();
    for _ in 0..warm {
        g = lpv.compute(scene)?;
        runs.push(g.stats.clone());
    }
    let stages = runs[0]
        .timings_ms
        .iter()
        .map(|(n, _)| {
            let v = runs.iter().map(|s| s.timings_ms.iter().find(|(m, _)| m == n).map_or(0.0, |x| x.1)).collect();
            (n.clone(), median(v))
        })
        .collect();
    let total = median(runs.iter().map(|s| s.total_ms).collect());
    Ok((g, stages, total))
}

/// Cell visits of the gather of `scene` on grid `spec` with configuration `c` (one view
/// set, no cascades), from the CPU twin's stages: the work its byte and flop model counts.
fn gather_visits(scene: &Scene, spec: &lpv::GridSpec, c: &Config) -> Result<u64> {
    let t = Tuning::default();
    let views = lpv::rsm::frame_views(&scene.lights, scene.bounds(), c.rsm_resolution, t.rsm_blend);
    let texels = lpv::cpu::rsm::render(&scene.triangles, &views, c.rsm_resolution as usize);
    let pad = lpv::propagate::Padded::new(spec);
    let inj = lpv::cpu::inject::inject(&texels, spec, &pad, lpv::inject::vpl_offset(true));
    let g = lpv::GatherParams::from_config(c, &t, spec)
        .ok_or_else(|| lpv::Error::Config("gather visits of a propagating configuration".into()))?;
    let scene_occ = lpv::voxel::occluders(&scene.triangles, spec);
    lpv::cpu::gather::visits(&[*spec], &[(&inj.cur, &inj.occ, Some(&scene_occ))], &g)
}

/// The configuration benchmarked: the default preset (what `lpv grid` computes without
/// options) with grid `cells` and RSM `res`.
fn config(device: Device, cells: u32, res: u32) -> Config {
    Config { grid: GridPlacement::FitScene { cells }, rsm_resolution: res, device, ..Config::default() }
}

fn ms_of(stages: &[(String, f64)], name: &str) -> f64 {
    stages.iter().filter(|(n, _)| n == name).map(|(_, v)| v).sum()
}

/// One stage of one scene: OpenCL and CPU-twin milliseconds and the achieved rates.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct StageRow {
    /// Scene file stem.
    pub scene: String,
    /// Triangles of the scene.
    pub triangles: usize,
    /// `rsm`, `rsm_scalar`, `inject`, `inject_atomic`, the transport (`gather`, `gather_scalar`,
    /// `gather_fast` (the fast preset's), or `propagate` incl. finalize) or `frame` (the whole
    /// frame).
    pub stage: String,
    /// OpenCL milliseconds (median of the warm frames).
    pub cl_ms: f64,
    /// CPU-twin milliseconds (median of the warm frames).
    pub cpu_ms: f64,
    /// `cpu_ms / cl_ms`.
    pub cpu_over_cl: f64,
    /// Achieved GB/s of the stage's byte model, where it has one.
    pub gbs: Option<f64>,
    /// `gbs` as a percentage of the measured triad bandwidth.
    pub pct_bandwidth: Option<f64>,
    /// Achieved GFLOP/s of the stage's flop model, where it has one.
    pub gflops: Option<f64>,
    /// `gflops` as a percentage of the measured FMA peak.
    pub pct_flops: Option<f64>,
    /// The gather's cell visits per frame (the twin's march count; gather rows only).
    #[serde(default)]
    pub visits: Option<f64>,
    /// The gather's record loads (`MARCH_WORDS` per visit) as a percentage of the measured
    /// gathered-load rate, the ceiling of per-lane loads (gather rows only; above 100 %
    /// where the loads are rows).
    #[serde(default)]
    pub pct_gather: Option<f64>,
    /// The same loads as a percentage of the measured row-load rate, the ceiling of the
    /// probe rays' loads from their rows (gather rows only).
    #[serde(default)]
    pub pct_rows: Option<f64>,
}

/// RSM and injection cost against RSM texels.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct RsmScaling {
    /// RSM resolution per face (texels per side).
    pub resolution: u32,
    /// Texels of all faces.
    pub texels: f64,
    /// RSM milliseconds.
    pub rsm_ms: f64,
    /// Injection milliseconds.
    pub inject_ms: f64,
    /// `(rsm + inject)` nanoseconds per texel.
    pub ns_per_texel: f64,
}

/// Propagation cost against grid cells.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct GridScaling {
    /// Cells along the longest axis.
    pub grid: u32,
    /// Cells of the grid.
    pub cells: f64,
    /// Milliseconds per propagation step (with the gather: of the whole transport).
    pub ms_per_step: f64,
    /// Nanoseconds per cell and step.
    pub ns_per_cell_step: f64,
}

/// RSM cost against triangles (one row per scene).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct TriangleScaling {
    /// Scene file stem.
    pub scene: String,
    /// Triangles.
    pub triangles: usize,
    /// RSM milliseconds.
    pub rsm_ms: f64,
    /// RSM nanoseconds per triangle.
    pub ns_per_triangle: f64,
}

/// The read's cost: [`ShGrid::irradiance_at_surface`] on one thread at
/// [`READ_POINTS`] points of a scene's default grid.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ReadCost {
    /// Scene file stem.
    pub scene: String,
    /// SH bands read (3: the default grid; 2: the same grid without its band 2).
    pub bands: u32,
    /// Nanoseconds per shaded point (median of [`READ_REPEATS`] passes).
    pub ns_per_point: f64,
}

/// Points per pass of the read's benchmark: uniform in the grid's box, each with its own
/// unit normal (the path tracer's hashed uniforms, a fixed sequence).
pub const READ_POINTS: usize = 1 << 16;
/// Passes over the points per median.
pub const READ_REPEATS: usize = 5;

/// Everything `lpv bench` measures (and `lpv bench --json FILE` writes).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct BenchReport {
    /// The OpenCL device.
    pub device: String,
    /// The host processor (`/proc/cpuinfo` model name, where readable).
    pub host_cpu: String,
    /// Hardware threads of the host.
    pub host_threads: usize,
    /// UTC date of the run (`YYYY-MM-DD`).
    pub date: String,
    /// Peak triad bandwidth measured in the same run (GB/s, float16, 3×12 MiB).
    pub peak_gbs: f64,
    /// Peak FMA rate measured in the same run (GFLOP/s, float16).
    pub peak_gflops: f64,
    /// Peak gathered-load rate measured in the same run (G floats/s: float16 gathers from
    /// an L1-resident table), the ceiling of the gather march's record loads; its
    /// `gather` row's GB/s is 4 bytes per such load.
    pub peak_gather_gfloats: f64,
    /// Peak row-load rate measured in the same run (G floats/s: unaligned float16 vload16s
    /// from the same table), the ceiling of the probe rays' record loads (0 in reports
    /// written before it was measured).
    #[serde(default)]
    pub peak_row_gfloats: f64,
    /// Grid cells along the longest axis, RSM resolution, steps, occlusion, formulation.
    pub config: serde_json::Value,
    /// OpenCL warm frames per median.
    pub cl_frames: usize,
    /// CPU-twin warm frames per median.
    pub cpu_frames: usize,
    /// One row per scene and stage.
    pub rows: Vec<StageRow>,
    /// Scenes that could not be loaded, with the reason (skipped aloud).
    pub skipped: Vec<(String, String)>,
    /// RSM + injection against texels (on the largest scene up to 100k triangles).
    pub rsm_scaling: Vec<RsmScaling>,
    /// Propagation against cells (same scene).
    pub grid_scaling: Vec<GridScaling>,
    /// RSM against triangles (every scene).
    pub triangle_scaling: Vec<TriangleScaling>,
    /// The scene of `rsm_scaling` and `grid_scaling`.
    pub scaling_scene: Option<String>,
    /// The read's cost per shaded point, per scene at 3 and 2 bands (absent in the files of
    /// before 2026-12-24).
    #[serde(default)]
    pub read: Vec<ReadCost>,
}

/// OpenCL warm frames per median.
const CL_FRAMES: usize = 5;
/// CPU-twin warm frames per median.
const CPU_FRAMES: usize = 2;
/// Warm frames per median of the scaling runs.
const SCALING_FRAMES: usize = 3;

/// Runs the benchmark on `scenes` (missing or invalid ones are listed in
/// [`BenchReport::skipped`]) and returns its figures; [`BenchReport::table`] prints them.
pub fn run(scenes: &[PathBuf]) -> Result<BenchReport> {
    let mut cl = ClPipeline::new()?;
    let peaks = cl.peaks()?;
    let (peak_gbs, peak_gflops, peak_gather_gfloats) = (peaks.triad_gbs, peaks.fma_gflops, peaks.gather_gfloats);
    let base = config(Device::OpenCl, 32, 512);
    let mut report = BenchReport {
        device: cl.device_name().to_string(),
        host_cpu: host_cpu(),
        host_threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        date: utc_date(),
        peak_gbs,
        peak_gflops,
        peak_gather_gfloats,
        peak_row_gfloats: peaks.row_gfloats,
        config: serde_json::json!({
            "grid": 32, "rsm": base.rsm_resolution, "steps": base.steps, "occlusion": Tuning::default().occlusion,
            "formulation": base.transport.name(),
        }),
        cl_frames: CL_FRAMES,
        cpu_frames: CPU_FRAMES,
        rows: Vec::new(),
        skipped: Vec::new(),
        rsm_scaling: Vec::new(),
        grid_scaling: Vec::new(),
        triangle_scaling: Vec::new(),
        scaling_scene: None,
        read: Vec::new(),
    };
    // Propagation's byte and flop models count cells × steps; the gather's count its cell
    // visits (GATHER_BYTES_PER_VISIT); it has no steps (its scaling rows are plain ms).
    let gather = base.transport == lpv::Transport::Gather;
    let steps = if gather { 1.0 } else { base.steps as f64 };
    let mut loaded = Vec::new();
    for path in scenes {
        let scene = match Scene::from_json(path) {
            Ok(s) => s,
            Err(e) => {
                report.skipped.push((short(path), e.to_string()));
                continue;
            }
        };
        let mut lcl = Lpv::new(config(Device::OpenCl, 32, 512))?;
        let (g, st, total) = time_frames(&mut lcl, &scene, CL_FRAMES)?;
        let mut lcpu = Lpv::new(config(Device::Cpu, 32, 512))?;
        let (_, sc, total_cpu) = time_frames(&mut lcpu, &scene, CPU_FRAMES)?;
        let cells = g.spec.cell_count() as f64;
        let texels = lpv::rsm::frame_views(&scene.lights, scene.bounds(), 512, Tuning::default().rsm_blend).len()
            as f64
            * 512.0
            * 512.0;
        let vpls = g.stats.vpl_count as f64;
        let mut row = |stage: &str, cl_ms: f64, cpu_ms: f64, bytes: Option<f64>, flops: Option<f64>| {
            let gbs = bytes.map(|b| b / (cl_ms * 1e-3) / 1e9);
            let gflops = flops.map(|f| f / (cl_ms * 1e-3) / 1e9);
            // Gather rows: their visits back out of the byte model, against the gathered-load rate.
            let visits = stage.starts_with("gather").then(|| bytes.map(|b| b / GATHER_BYTES_PER_VISIT)).flatten();
            let share =
                |peak: f64| visits.map(|v| 100.0 * v * lpv::sh::MARCH_WORDS as f64 / (cl_ms * 1e-3) / (peak * 1e9));
            let (pct_gather, pct_rows) = (share(peak_gather_gfloats), share(peaks.row_gfloats));
            report.rows.push(StageRow {
                scene: short(path),
                triangles: scene.triangles.len(),
                stage: stage.to_string(),
                cl_ms,
                cpu_ms,
                cpu_over_cl: cpu_ms / cl_ms,
                gbs,
                pct_bandwidth: gbs.map(|g| 100.0 * g / peak_gbs),
                gflops,
                pct_flops: gflops.map(|g| 100.0 * g / peak_gflops),
                visits,
                pct_gather,
                pct_rows,
            });
        };
        // Models: RSM resolve writes 48 B and reads 8 B per texel; injection reads 48 B per
        // texel and read-modify-writes 12 floats per VPL and 4 per surfel, then reduces.
        row("rsm", ms_of(&st, "rsm"), ms_of(&sc, "rsm"), Some(texels * 56.0), None);
        // The GPU layout (KernelLayout::Scalar: one triangle, one cell per work-item) on the
        // same device, beside the default's (Lanes16 on CPU devices); same grid, same twin.
        let scalar = Tuning { kernel_layout: lpv::KernelLayout::Scalar, ..Tuning::default() };
        let (_, ss, _) =
            time_frames(&mut Lpv::with_tuning(config(Device::OpenCl, 32, 512), scalar)?, &scene, CL_FRAMES)?;
        row("rsm_scalar", ms_of(&ss, "rsm"), ms_of(&sc, "rsm"), Some(texels * 56.0), None);
        let inject_bytes = texels * 48.0 + vpls * 96.0 + texels * 32.0 + 4.0 * cells * 48.0;
        row("inject", ms_of(&st, "inject"), ms_of(&sc, "inject"), Some(inject_bytes), None);
        // The atomic scatter (Injection::Atomic, the GPU path) on the same device and twin.
        let atomic =
            |d| Lpv::with_tuning(config(d, 32, 512), Tuning { injection: lpv::Injection::Atomic, ..Tuning::default() });
        let (_, sa, _) = time_frames(&mut atomic(Device::OpenCl)?, &scene, CL_FRAMES)?;
        let (_, sac, _) = time_frames(&mut atomic(Device::Cpu)?, &scene, CPU_FRAMES)?;
        row("inject_atomic", ms_of(&sa, "inject"), ms_of(&sac, "inject"), Some(inject_bytes), None);
        // The gather's model counts its cell visits (the twin's march on the twin's inputs).
        let visits = if gather { Some(gather_visits(&scene, &g.spec, lcl.config())? as f64) } else { None };
        let (prop_bytes, prop_flops) = match visits {
            Some(v) => (v * GATHER_BYTES_PER_VISIT, v * GATHER_FLOPS_PER_VISIT),
            None => (cells * steps * PROPAGATE_BYTES_PER_CELL, cells * steps * PROPAGATE_FLOPS_PER_CELL),
        };
        // The transport's row: `gather` (and its GPU layout, `gather_scalar`), or
        // `propagate` with its finalize.
        let key = if gather { "gather" } else { "propagate" };
        let transport_ms = |t: &[(String, f64)]| ms_of(t, key) + ms_of(t, "finalize");
        row(key, transport_ms(&st), ms_of(&sc, key), Some(prop_bytes), Some(prop_flops));
        if gather {
            row("gather_scalar", transport_ms(&ss), ms_of(&sc, key), Some(prop_bytes), Some(prop_flops));
            // The fast preset's gather (16 cells, RSM 256) on the same scene.
            let fast = |d| Config { device: d, ..Config::preset(lpv::Quality::Fast) };
            let (gf, sf, _) = time_frames(&mut Lpv::new(fast(Device::OpenCl))?, &scene, CL_FRAMES)?;
            let (_, sfc, _) = time_frames(&mut Lpv::new(fast(Device::Cpu))?, &scene, CPU_FRAMES)?;
            let v = gather_visits(&scene, &gf.spec, &fast(Device::Cpu))? as f64;
            let (b, f) = (v * GATHER_BYTES_PER_VISIT, v * GATHER_FLOPS_PER_VISIT);
            row("gather_fast", transport_ms(&sf), ms_of(&sfc, key), Some(b), Some(f));
        }
        row("frame", total, total_cpu, None, None);
        let two = ShGrid { band2: Vec::new(), ..g.clone() };
        for grid in [&g, &two] {
            let bands = if grid.band2.is_empty() { 2 } else { 3 };
            report.read.push(ReadCost { scene: short(path), bands, ns_per_point: read_ns(grid) });
        }
        loaded.push((path.clone(), scene));
    }
    scaling(&loaded, steps, &mut report)?;
    Ok(report)
}

/// [`ReadCost::ns_per_point`] of `grid`: [`READ_POINTS`] reads at 1 cell along the normal
/// (the gather's offset) with the default [`lpv::Read`], on this thread.
fn read_ns(grid: &ShGrid) -> f64 {
    let (lo, hi) = (grid.spec.origin, grid.spec.max_corner());
    // Per point two draws of the path tracer's hashed uniforms: three for the position,
    // two for the normal (uniform on the sphere).
    let pts: Vec<(glam::Vec3, glam::Vec3)> = (0..READ_POINTS as u64)
        .map(|i| {
            let ((a, b), (c, d)) = (crate::reference::uniforms(1, i, 0), crate::reference::uniforms(1, i, 1));
            let p = lo + (hi - lo) * glam::Vec3::new(a, b, c);
            let (z, phi) = (2.0 * d - 1.0, std::f32::consts::TAU * crate::reference::uniforms(1, i, 2).0);
            let r = (1.0 - z * z).max(0.0).sqrt();
            (p, glam::Vec3::new(r * phi.cos(), r * phi.sin(), z))
        })
        .collect();
    let times = (0..READ_REPEATS)
        .map(|_| {
            let t = std::time::Instant::now();
            let mut sum = glam::Vec3::ZERO;
            for &(p, n) in &pts {
                sum += grid.irradiance_at_surface(p, n, 1.0, lpv::Read::default());
            }
            std::hint::black_box(sum);
            t.elapsed().as_secs_f64() * 1e9 / READ_POINTS as f64
        })
        .collect();
    median(times)
}

fn short(p: &Path) -> String {
    p.file_stem().map_or_else(|| p.display().to_string(), |s| s.to_string_lossy().into_owned())
}

/// How the OpenCL cost grows: RSM and injection against texels, propagation against cells.
fn scaling(scenes: &[(PathBuf, Scene)], steps: f64, report: &mut BenchReport) -> Result<()> {
    let Some((path, scene)) = scenes.iter().max_by_key(|(_, s)| s.triangles.len().min(100_000)) else { return Ok(()) };
    report.scaling_scene = Some(short(path));
    for res in [256u32, 512, 1024] {
        let mut l = Lpv::new(config(Device::OpenCl, 32, res))?;
        let (_, st, _) = time_frames(&mut l, scene, SCALING_FRAMES)?;
        let texels = lpv::rsm::frame_views(&scene.lights, scene.bounds(), res, Tuning::default().rsm_blend).len()
            as f64
            * (res * res) as f64;
        let (r, i) = (ms_of(&st, "rsm"), ms_of(&st, "inject"));
        report.rsm_scaling.push(RsmScaling {
            resolution: res,
            texels,
            rsm_ms: r,
            inject_ms: i,
            ns_per_texel: (r + i) * 1e6 / texels,
        });
    }
    for n in [16u32, 32, 64] {
        let (g, st, _) = time_frames(&mut Lpv::new(config(Device::OpenCl, n, 512))?, scene, SCALING_FRAMES)?;
        let per_step = (ms_of(&st, "gather") + ms_of(&st, "propagate")) / steps;
        let cells = g.spec.cell_count() as f64;
        report.grid_scaling.push(GridScaling {
            grid: n,
            cells,
            ms_per_step: per_step,
            ns_per_cell_step: per_step * 1e6 / cells,
        });
    }
    for (path, scene) in scenes {
        let (_, st, _) = time_frames(&mut Lpv::new(config(Device::OpenCl, 32, 512))?, scene, SCALING_FRAMES)?;
        let r = ms_of(&st, "rsm");
        let triangles = scene.triangles.len();
        report.triangle_scaling.push(TriangleScaling {
            scene: short(path),
            triangles,
            rsm_ms: r,
            ns_per_triangle: r * 1e6 / triangles as f64,
        });
    }
    Ok(())
}

impl BenchReport {
    /// The per-stage table as Markdown (what `docs/PERFORMANCE.md` shows).
    pub fn stage_table_markdown(&self) -> String {
        let mut s = String::from(
            "| scene | tris | stage | OpenCL ms | CPU twin ms | CPU/CL | GB/s | % BW | GFLOP/s | % FLOP | M visits \
             | % gather ceiling | % row ceiling |\n",
        );
        s += "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
        let f = |v: Option<f64>, p: usize| v.map_or("—".to_string(), |x| format!("{x:.p$}"));
        for r in &self.rows {
            s += &format!(
                "| {} | {} | {} | {:.3} | {:.3} | {:.1} | {} | {} | {} | {} | {} | {} | {} |\n",
                r.scene,
                r.triangles,
                r.stage,
                r.cl_ms,
                r.cpu_ms,
                r.cpu_over_cl,
                f(r.gbs, 1),
                f(r.pct_bandwidth, 0),
                f(r.gflops, 1),
                f(r.pct_flops, 0),
                f(r.visits.map(|v| v / 1e6), 2),
                f(r.pct_gather, 0),
                f(r.pct_rows, 0)
            );
        }
        s
    }

    /// The whole report as the text tables `lpv bench` prints.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let c = &self.config;
        let _ = writeln!(
            s,
            "device: {} — peak measured now: {:.1} GB/s (float16 triad, 3×12 MiB), {:.0} GFLOP/s (float16 FMA), \
             {:.1} G gathered floats/s ({:.1} GB/s; float16 gathers, L1), {:.1} G row-loaded floats/s \
             (vload16, L1)",
            self.device,
            self.peak_gbs,
            self.peak_gflops,
            self.peak_gather_gfloats,
            4.0 * self.peak_gather_gfloats,
            self.peak_row_gfloats
        );
        let _ = writeln!(s, "host: {} ({} threads), {}", self.host_cpu, self.host_threads, self.date);
        let _ = writeln!(
            s,
            "config: the default preset — grid {} along the longest axis, RSM {}² per face, {} transport \
             ({} steps if propagating), occlusion {}; OpenCL: median of {} warm frames, CPU twin: median of {}\n",
            c["grid"],
            c["rsm"],
            c["formulation"].as_str().unwrap_or("?"),
            c["steps"],
            c["occlusion"],
            self.cl_frames,
            self.cpu_frames
        );
        let _ = writeln!(
            s,
            "{:<22} {:>7} {:<10} {:>9} {:>9} {:>7} {:>8} {:>6} {:>9} {:>6}",
            "scene", "tris", "stage", "CL ms", "CPU ms", "CPU/CL", "GB/s", "%BW", "GFLOP/s", "%FLOP"
        );
        for (scene, why) in &self.skipped {
            let _ = writeln!(s, "{scene:<22} skipped: {why}");
        }
        let f = |v: Option<f64>, w: usize, p: usize| v.map_or(format!("{:>w$}", "—"), |x| format!("{x:>w$.p$}"));
        for r in &self.rows {
            let _ = writeln!(
                s,
                "{:<22} {:>7} {:<10} {:>9.3} {:>9.3} {:>7.1} {} {} {} {}",
                r.scene,
                r.triangles,
                r.stage,
                r.cl_ms,
                r.cpu_ms,
                r.cpu_over_cl,
                f(r.gbs, 8, 1),
                f(r.pct_bandwidth, 6, 0),
                f(r.gflops, 9, 1),
                f(r.pct_flops, 6, 0)
            );
        }
        if let Some(scene) = &self.scaling_scene {
            let _ = writeln!(s, "\nscaling on {scene}; OpenCL median of {SCALING_FRAMES} warm frames");
            let _ = writeln!(
                s,
                "{:<14} {:>10} {:>10} {:>10} {:>12}",
                "RSM per face", "texels", "rsm ms", "inject ms", "ns / texel"
            );
            for r in &self.rsm_scaling {
                let _ = writeln!(
                    s,
                    "{:<14} {:>10} {:>10.3} {:>10.3} {:>12.2}",
                    format!("{}²", r.resolution),
                    r.texels,
                    r.rsm_ms,
                    r.inject_ms,
                    r.ns_per_texel
                );
            }
            let step = if c["formulation"] == "gather" { "transport" } else { "step" };
            let _ = writeln!(
                s,
                "{:<14} {:>10} {:>14} {:>14}",
                "grid N",
                "cells",
                format!("ms / {step}"),
                format!("ns / cell·{step}")
            );
            for r in &self.grid_scaling {
                let _ =
                    writeln!(s, "{:<14} {:>10} {:>14.4} {:>14.2}", r.grid, r.cells, r.ms_per_step, r.ns_per_cell_step);
            }
            let _ = writeln!(s, "{:<22} {:>10} {:>10} {:>14}", "triangles (scene)", "tris", "rsm ms", "ns / triangle");
            for r in &self.triangle_scaling {
                let _ =
                    writeln!(s, "{:<22} {:>10} {:>10.3} {:>14.1}", r.scene, r.triangles, r.rsm_ms, r.ns_per_triangle);
            }
        }
        if !self.read.is_empty() {
            let _ = writeln!(s, "\nthe read (ShGrid::irradiance_at_surface, one thread, {READ_POINTS} points)");
            let _ = writeln!(s, "{:<22} {:>6} {:>12}", "scene", "bands", "ns / point");
            for r in &self.read {
                let _ = writeln!(s, "{:<22} {:>6} {:>12.1}", r.scene, r.bands, r.ns_per_point);
            }
        }
        s
    }
}

/// The host processor's model name from `/proc/cpuinfo` ("unknown" where unreadable).
pub fn host_cpu() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// Today's UTC date as `YYYY-MM-DD` (civil-from-days, Howard Hinnant's algorithm).
pub fn utc_date() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let z = (secs / 86_400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}
