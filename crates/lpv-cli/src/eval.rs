//! `lpv reference`, `lpv render`, `lpv compare` and `lpv sweep`: accuracy against the path
//! tracer.

use crate::frame::{make_config, transport, FormulationArg, FrameArgs, QualityArg};
use crate::DeviceArg;
use clap::ValueEnum;
use lpv::{Config, GridPlacement, Result, Scene, Tuning};
use std::path::PathBuf;

#[derive(clap::Args)]
pub(crate) struct ReferenceArgs {
    /// Scene JSON with a camera.
    #[arg(value_name = "SCENE.json")]
    pub(crate) scene: PathBuf,
    /// Samples per pixel.
    #[arg(long, value_name = "N", default_value_t = 256)]
    pub(crate) spp: u32,
    /// Random seed.
    #[arg(long, default_value_t = lpv_eval::reference::DEFAULT_SEED)]
    pub(crate) seed: u64,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub(crate) out: PathBuf,
    /// The light's bounces in the indirect term: N ≥ 1, or all (Russian roulette,
    /// unbiased); reference.json names it (absent: 1).
    #[arg(long, value_name = "N|all", default_value = "1", value_parser = lpv_eval::reference::Bounces::parse)]
    pub(crate) bounces: lpv_eval::reference::Bounces,
}

#[derive(clap::Args)]
pub(crate) struct RenderArgs {
    /// Scene JSON with a camera.
    #[arg(value_name = "SCENE.json")]
    pub(crate) scene: PathBuf,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub(crate) out: PathBuf,
    #[command(flatten)]
    pub(crate) frame: FrameArgs,
    /// Grid lookup offset along the normal, in cells [default: the transport's: 1 for the
    /// gather, 0.5 for propagation].
    #[arg(long, value_name = "CELLS", allow_hyphen_values = true)]
    pub(crate) offset: Option<f32>,
    /// Pick grid, steps, RSM, transport, cascades, directions, occlusion and rotation from
    /// this scene's measured sweep.csv, overriding those options: by --max-error, else by --quality: fast
    /// (fastest measured), balanced (fastest within 10 % of the best relative L2), accurate
    /// (lowest relative L2).
    #[arg(long, value_name = "SWEEP.csv")]
    pub(crate) sweep: Option<PathBuf>,
    /// With --sweep: the fastest measured configuration with relative L2 ≤ E.
    #[arg(long, value_name = "E", requires = "sweep")]
    pub(crate) max_error: Option<f64>,
    /// Shade the grid written in this directory (grid.exr + grid.json of `lpv grid` or
    /// `lpv oracle`) instead of computing one; the grid options then only name the device.
    #[arg(long, value_name = "GRID_DIR", conflicts_with = "sweep")]
    pub(crate) from_grid: Option<PathBuf>,
    /// Compare with this path-traced reference (`lpv reference`'s EXR): prints the image
    /// metrics, the metrics per cascade region and the cascade seam (image gradient across
    /// cascade boundaries over the reference's), and adds them to render.json as
    /// `reference`.
    #[arg(long, value_name = "REF.exr")]
    pub(crate) reference: Option<PathBuf>,
    /// Compute N frames of the (still) scene on one pipeline and shade the last: the
    /// animated mode's image after N frames (--temporal K, whose bounces accumulate over
    /// the frames); render.json's settings.frames. The timings are the last frame's.
    #[arg(long, value_name = "N", default_value_t = 1, conflicts_with = "from_grid")]
    pub(crate) frames: u32,
}

#[derive(clap::Args)]
pub(crate) struct CompareArgs {
    /// The estimate (EXR with R, G, B).
    #[arg(value_name = "A.exr")]
    pub(crate) a: PathBuf,
    /// The reference (EXR with R, G, B).
    #[arg(value_name = "B.exr")]
    pub(crate) b: PathBuf,
    /// Print the metrics as JSON (keys relative_l2, energy_ratio, p50, p90, p99,
    /// masked_pixels, pixels, blocks_off, blocks; bounces {a, b} where render.json or
    /// reference.json beside an image names them).
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(clap::Args)]
pub(crate) struct SweepArgs {
    /// Scene JSON with a camera.
    #[arg(value_name = "SCENE.json")]
    pub(crate) scene: PathBuf,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub(crate) out: PathBuf,
    /// Grid sizes.
    #[arg(long, value_delimiter = ',', default_values_t = [8, 16, 32, 64])]
    pub(crate) grids: Vec<u32>,
    /// Propagation step counts.
    #[arg(long, value_delimiter = ',', default_values_t = [1, 2, 4, 8, 16, 32, 64])]
    pub(crate) steps: Vec<u32>,
    /// RSM resolutions.
    #[arg(long, value_delimiter = ',', default_values_t = [64, 128, 256, 512, 1024])]
    pub(crate) rsms: Vec<u32>,
    /// Occlusion settings (on, off).
    #[arg(long, value_delimiter = ',', default_values = ["on", "off"])]
    pub(crate) occlusion: Vec<OnOff>,
    /// Transports: gather (the default), directional (propagation with the directional
    /// transport), corrected (propagation with the notes' transport).
    #[arg(long, value_delimiter = ',', default_values = ["gather", "directional", "corrected"])]
    pub(crate) formulations: Vec<FormulationArg>,
    /// Cascade counts (`lpv grid --cascades`), swept with the gather only (column
    /// `cascades`; propagation is swept with 1).
    #[arg(long, value_delimiter = ',', default_values_t = [1])]
    pub(crate) cascades: Vec<u32>,
    /// Gather directions per cell (`lpv grid --directions`; 0 = each grid's automatic
    /// count), swept with the gather only (column `directions`).
    #[arg(long, value_delimiter = ',', default_values_t = [0])]
    pub(crate) directions: Vec<u32>,
    /// Rotated gather directions (`--tuning rotate-directions`; on, off), swept with the
    /// gather's single grids only (column `rotation`).
    #[arg(long, value_delimiter = ',', default_values = ["off"])]
    pub(crate) rotate_directions: Vec<OnOff>,
    /// The gather's probe hierarchy (`--tuning probes`; on, off), swept with the gather's
    /// single 2-band grids only (column `probes`); off adds the full march's front.
    #[arg(long, value_delimiter = ',', default_values = ["on"])]
    pub(crate) probes: Vec<OnOff>,
    /// Bounces (`lpv grid --bounces`; N or all), above one swept with single grids of the
    /// gather and the directional propagation only (column `bounces`). The reference and
    /// the oracles have the list's most (all when listed), so that every row is measured
    /// against the same truth.
    #[arg(long, value_delimiter = ',', default_values = ["1"], value_parser = lpv_eval::reference::Bounces::parse)]
    pub(crate) bounces: Vec<lpv_eval::reference::Bounces>,
    /// Warm frames timed per configuration (median; at least 5).
    #[arg(long, default_value_t = 5)]
    pub(crate) repeats: u32,
    /// Samples per pixel of the cached reference.
    #[arg(long, default_value_t = 4096)]
    pub(crate) ref_spp: u32,
    /// Samples per pixel of the path tracer's own curve.
    #[arg(long, value_delimiter = ',', default_values_t = [1, 4, 16, 64, 256])]
    pub(crate) pt_spp: Vec<u32>,
    /// Implementation [default: OpenCL, falling back to the CPU twin with a warning].
    #[arg(long, value_enum, value_name = "DEVICE")]
    pub(crate) device: Option<DeviceArg>,
    /// Directions per cell of the oracle grid (`lpv oracle`) each configuration's grid is
    /// compared with (columns grid_relative_l2, grid_energy_ratio); 0: none. Computed once
    /// per grid size and cached in DIR/oracle_CELLS/; cost rays × cells³ (with 64 in --grids,
    /// 1024 rays may do: decision 0019).
    #[arg(long, value_name = "R", default_value_t = lpv_eval::oracle::DEFAULT_RAYS)]
    pub(crate) oracle_rays: u32,
    /// No progress bar.
    #[arg(long)]
    pub(crate) quiet: bool,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
pub(crate) enum OnOff {
    On,
    Off,
}

pub(crate) fn run_reference(a: &ReferenceArgs) -> Result<()> {
    let scene = Scene::from_json(&a.scene)?;
    let r = lpv_eval::reference::render_reference_bounces(&scene, a.spp, a.seed, a.bounces)?;
    lpv_eval::reference::write_reference(&r, a.seed, &a.out)?;
    let se = &r.std_error;
    println!(
        "{}×{} at {} spp, {} bounce(s), in {:.2} s ({} threads): mean {:.4e} W/m²/sr, std error per pixel \
         {:.3e}, of the image mean {:.3e}, relative L2 noise {:.4}",
        r.width,
        r.height,
        r.spp,
        r.bounces.name(),
        r.seconds,
        rayon::current_num_threads(),
        se.mean_value,
        se.mean_pixel,
        se.image_mean,
        se.relative_l2
    );
    println!("wrote {}", a.out.join(lpv_eval::reference::EXR_FILE).display());
    Ok(())
}

pub(crate) fn run_render(a: &RenderArgs) -> Result<()> {
    let scene = Scene::from_json(&a.scene)?;
    let (mut config, mut tuning) = make_config(&a.frame);
    if let Some(csv) = &a.sweep {
        use lpv_eval::sweep::Choice;
        let how = match (a.frame.placement.quality, a.max_error) {
            (_, Some(e)) => Choice::MaxError(e),
            (QualityArg::Fast, None) => Choice::Fast,
            (QualityArg::Accurate, None) => Choice::Accurate,
            (QualityArg::Balanced, None) => Choice::Balanced,
        };
        let rows = lpv_eval::sweep::read_csv(csv)?;
        let best = rows.iter().map(|r| r.metrics.relative_l2).fold(f64::INFINITY, f64::min);
        let r = lpv_eval::sweep::choose(&rows, how).ok_or_else(|| {
            lpv::Error::Config(format!(
                "no configuration in {} meets {how:?}; the best measured relative L2 is {best:.4}",
                csv.display()
            ))
        })?;
        println!(
            "chosen from {} ({how:?}): {} grid {} cascades {} directions {} rotation {} probes {} bounces {} steps {} \
             rsm {} occlusion {} (measured {:.2} ms, relative L2 {:.4})",
            csv.display(),
            r.transport.name(),
            r.grid,
            r.cascades,
            r.directions,
            r.rotation,
            r.probes,
            r.bounces.name(),
            r.steps,
            r.rsm,
            r.occlusion,
            r.ms,
            r.metrics.relative_l2
        );
        config = Config {
            grid: GridPlacement::FitScene { cells: r.grid },
            rsm_resolution: r.rsm,
            steps: r.steps,
            transport: r.transport,
            cascades: r.cascades,
            // The row's count (0 for propagation: automatic).
            directions: r.directions,
            bounces: r.bounces,
            ..config
        };
        tuning = Tuning { occlusion: r.occlusion, rotate_directions: r.rotation, probes: r.probes, ..tuning };
    }
    // The product's offset for this configuration; a grid read from a file is read at
    // the offset of what it holds (two-sided cells or not: its grid.json's `sides`).
    let offset_cells = match (a.offset, &a.from_grid) {
        (Some(o), _) => o,
        (None, Some(dir)) => {
            let path = dir.join(lpv::output::JSON_FILE);
            let text =
                std::fs::read_to_string(&path).map_err(|source| lpv::Error::Io { path: path.clone(), source })?;
            let j: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| lpv::Error::Json { path: path.clone(), msg: format!("not a grid.json: {e}") })?;
            if j.get("sides").is_some() {
                lpv::config::SIDED_READ_OFFSET_CELLS
            } else {
                config.transport.default_offset_cells()
            }
        }
        (None, None) => config.surface_offset_cells(&tuning),
    };
    let settings = lpv_eval::render::RenderSettings { config, tuning, offset_cells, frames: a.frames };
    let r = match &a.from_grid {
        Some(dir) => lpv_eval::render::render_from_grid(&scene, &settings, dir)?,
        None => lpv_eval::render::render(&scene, &settings)?,
    };
    lpv_eval::render::write_render(&r, &settings, &a.out)?;
    let d = r.grid.spec.dims;
    let from = r.from_grid.as_ref().map_or(String::new(), |p| format!(" read from {}", p.display()));
    println!("device: {}; G-buffer: {:?}; grid {}×{}×{}{from}", r.device, r.gbuffer, d[0], d[1], d[2]);
    for (stage, ms) in &r.timings_ms {
        println!("{stage:<14} {ms:>10.3} ms");
    }
    println!("{:<14} {:>10.3} ms", "total", r.total_ms);
    if let Some(v) = &r.view_depth {
        println!(
            "view depth: median {:.4}, 90th percentile {:.4}; scene extent {:.4} = {:.1}× the 90th percentile \
             (cascades pay where the camera sees a small part of the scene: decision 0013)",
            v.p50, v.p90, v.extent, v.extent_over_p90
        );
    }
    if let Some(refp) = &a.reference {
        let cmp = lpv_eval::render::against_reference(&r, &lpv_eval::image::read_rgb_exr(refp)?)?;
        println!(
            "against {}: relative L2 {:.5}, energy ratio {:.5}, blocks off by > 30 % {:.4} of {}",
            refp.display(),
            cmp.metrics.relative_l2,
            cmp.metrics.energy_ratio,
            cmp.metrics.blocks_off,
            cmp.metrics.blocks
        );
        let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.4}"));
        for c in &cmp.by_cascade {
            println!(
                "  cascade {}: {:>6} pixels, relative L2 {}, energy ratio {}",
                c.label,
                c.pixels,
                f(c.relative_l2),
                f(c.energy_ratio)
            );
        }
        let sm = &cmp.seam;
        println!(
            "  seam: {} pixel pairs across cascade boundaries, |Δ luminance| {:.4e} \
             against the reference's {:.4e}: ratio {}",
            sm.pairs,
            sm.estimate_gradient,
            sm.reference_gradient,
            f(sm.ratio)
        );
        let path = a.out.join(lpv_eval::render::JSON_FILE);
        let io = |source| lpv::Error::Io { path: path.clone(), source };
        let mut json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).map_err(io)?).expect("render.json was just written");
        let mut v = serde_json::to_value(&cmp).expect("serializable");
        v["exr"] = refp.display().to_string().into();
        json["reference"] = v;
        std::fs::write(&path, serde_json::to_string_pretty(&json).expect("JSON")).map_err(io)?;
    }
    println!("wrote {}", a.out.join(lpv_eval::render::EXR_FILE).display());
    Ok(())
}

pub(crate) fn run_compare(a: &CompareArgs) -> Result<()> {
    let m = lpv_eval::compare::compare(&lpv_eval::image::read_rgb_exr(&a.a)?, &lpv_eval::image::read_rgb_exr(&a.b)?)?;
    // The bounces each image holds, where its directory's render.json / reference.json says.
    let bounces = [&a.a, &a.b].map(|p| lpv_eval::render::bounces_beside(p));
    if let [Some(x), Some(y)] = bounces {
        if x != y {
            eprintln!("note: comparing an image of {} bounces with one of {}", x.name(), y.name());
        }
    }
    if a.json {
        let mut v = serde_json::to_value(m).expect("serializable");
        if bounces.iter().any(Option::is_some) {
            let name = |b: Option<lpv::Bounces>| b.map(|b| b.name());
            v["bounces"] = serde_json::json!({ "a": name(bounces[0]), "b": name(bounces[1]) });
        }
        println!("{}", serde_json::to_string_pretty(&v).expect("JSON"));
    } else {
        if let [Some(x), Some(y)] = bounces {
            println!("bounces        {} against {}", x.name(), y.name());
        }
        println!("relative L2    {:.5}", m.relative_l2);
        println!("energy ratio   {:.5}", m.energy_ratio);
        println!(
            "per-pixel relative error (pixels > 1 % of the reference mean: {} of {}): p50 {:.4}  p90 {:.4}  p99 {:.4}",
            m.masked_pixels, m.pixels, m.p50, m.p90, m.p99
        );
        println!(
            "blocks off by > 30 % {:.4} ({} of {} blocks of {px}×{px} pixels whose reference mean luminance is at \
             least 5 % of the image's)",
            m.blocks_off,
            (m.blocks_off * m.blocks as f64).round(),
            m.blocks,
            px = lpv_eval::compare::BLOCK_PIXELS
        );
    }
    Ok(())
}

pub(crate) fn run_sweep(a: &SweepArgs) -> Result<()> {
    let scene = Scene::from_json(&a.scene)?;
    let spec = lpv_eval::sweep::SweepSpec {
        grids: a.grids.clone(),
        steps: a.steps.clone(),
        rsms: a.rsms.clone(),
        occlusion: a.occlusion.iter().map(|o| *o == OnOff::On).collect(),
        transports: a.formulations.iter().map(|&f| transport(f)).collect(),
        cascades: a.cascades.clone(),
        directions: a.directions.clone(),
        rotation: a.rotate_directions.iter().map(|o| *o == OnOff::On).collect(),
        probes: a.probes.iter().map(|o| *o == OnOff::On).collect(),
        bounces: a.bounces.clone(),
        repeats: a.repeats,
        ref_spp: a.ref_spp,
        pt_spp: a.pt_spp.clone(),
        device: crate::device(a.device),
        oracle_rays: a.oracle_rays,
        ..Default::default()
    };
    let r = lpv_eval::sweep::run_sweep(&scene, &spec, &a.out, !a.quiet)?;
    println!("device: {}; camera G-buffer {:.1} ms (not in the frame times)", r.device, r.gbuffer_ms);
    let truth = lpv_eval::sweep::truth(&spec.bounces);
    if truth.more_than_one() {
        println!("reference and oracles: {} bounces", truth.name());
    }
    println!(
        "Pareto front (median warm frame ms, relative L2, energy ratio, share of blocks off by > 30 %, grid \
         relative L2 vs oracle):"
    );
    let mut front: Vec<_> = r.rows.iter().filter(|r| r.pareto).collect();
    front.sort_by(|x, y| x.ms.total_cmp(&y.ms));
    for f in front {
        let g = f.grid_relative_l2.map_or(String::new(), |x| format!("  grid L2 {x:.4}"));
        println!(
            "  {:<11} grid {:>3}{}{}{} steps {:>3} rsm {:>4} occlusion {:<3} {:>9.2} ms  rel L2 {:.4}  energy {:.4}  \
             blocks off {:.3}{g}",
            f.transport.name(),
            f.grid,
            if f.bounces.more_than_one() { format!(" {} bounces", f.bounces.name()) } else { String::new() },
            if f.cascades > 1 { format!(" ×{} cascades", f.cascades) } else { String::new() },
            if f.directions > 0 {
                format!(
                    " {} directions{}{}",
                    f.directions,
                    if f.rotation { " rotated" } else { "" },
                    if f.probes { " probes" } else { "" }
                )
            } else {
                String::new()
            },
            f.steps,
            f.rsm,
            if f.occlusion { "on" } else { "off" },
            f.ms,
            f.metrics.relative_l2,
            f.metrics.energy_ratio,
            f.metrics.blocks_off
        );
    }
    for o in &r.oracles {
        let k = if o.cascades > 1 { format!(" ×{} cascades", o.cascades) } else { String::new() };
        println!(
            "  oracle {}³{k}: {} rays, noise {:.3}{}",
            o.cells,
            o.rays,
            o.noise_relative_l2,
            if o.cached { " (cached)" } else { "" }
        );
    }
    for p in &r.pt {
        println!("  path tracer {:>5} spp {:>10.1} ms  rel L2 {:.4}", p.spp, p.ms, p.metrics.relative_l2);
    }
    println!(
        "wrote {}{}",
        a.out.join(lpv_eval::sweep::CSV_FILE).display(),
        if r.charts { " and the charts" } else { "" }
    );
    Ok(())
}
