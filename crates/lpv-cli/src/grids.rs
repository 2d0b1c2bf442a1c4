//! `lpv oracle` (the ray-cast reference grid) and `lpv compare-grids` (grid-space error).

use crate::frame::PlacementArgs;
use lpv::{output, Error, Result, Scene};
use lpv_eval::grid_compare::{self, GridMetrics};
use lpv_eval::oracle;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub(crate) struct OracleArgs {
    /// Scene JSON (mesh path relative to it, lights).
    #[arg(value_name = "SCENE.json")]
    pub(crate) scene: PathBuf,
    /// Output directory (created if missing): grid.exr and grid.json as `lpv grid` writes.
    #[arg(long, value_name = "DIR")]
    pub(crate) out: PathBuf,
    /// `--quality`, `--grid` and `--cascades`, exactly as `lpv grid` takes them.
    #[command(flatten)]
    pub(crate) placement: PlacementArgs,
    /// Stratified directions per cell.
    #[arg(long, value_name = "R", default_value_t = oracle::DEFAULT_RAYS)]
    pub(crate) rays: u32,
    /// SH bands: 2, or 3 (band 2 too, in grid.exr layers sh4..sh8).
    #[arg(long, value_name = "B", default_value_t = 2)]
    pub(crate) bands: u32,
    /// Random seed of the directions.
    #[arg(long, value_name = "S", default_value_t = oracle::DEFAULT_SEED)]
    pub(crate) seed: u64,
    /// The light's bounces in the radiance projected: N ≥ 1, or all (a path sample per
    /// ray beyond its first surface, as `lpv reference --bounces`); grid.json names it
    /// (absent: 1).
    #[arg(long, value_name = "N|all", default_value = "1", value_parser = lpv_eval::reference::Bounces::parse)]
    pub(crate) bounces: lpv_eval::reference::Bounces,
}

#[derive(clap::Args)]
pub(crate) struct CompareGridsArgs {
    /// The estimate: a directory with grid.exr + grid.json.
    #[arg(value_name = "A_DIR")]
    pub(crate) a: PathBuf,
    /// The reference (e.g. `lpv oracle`'s output), same placement as A.
    #[arg(value_name = "B_DIR")]
    pub(crate) b: PathBuf,
    /// Print the metrics as JSON.
    #[arg(long)]
    pub(crate) json: bool,
    /// Rows by distance to the scene's surfaces (voxelized into the grid) instead of to
    /// the grid boundary.
    #[arg(long, value_name = "SCENE.json")]
    pub(crate) scene: Option<PathBuf>,
    /// Slice image (A | B | A − B) [default: A_DIR/compare_grids.png].
    #[arg(long, value_name = "FILE")]
    pub(crate) png: Option<PathBuf>,
}

pub(crate) fn run_oracle(a: &OracleArgs) -> Result<()> {
    let scene = Scene::from_json(&a.scene)?;
    // The placement of `lpv grid` with the same --quality/--grid.
    let specs = lpv::cascade::specs_for(&a.placement.config(), &scene)?;
    if !(2..=3).contains(&a.bands) {
        return Err(lpv::Error::Config(format!("--bands {}: must be 2 or 3", a.bands)));
    }
    let o = oracle::compute_cascades_bounces(&scene, &specs, a.rays, a.seed, a.bands, a.bounces)?;
    oracle::write_oracle(&o, &a.out)?;
    let n = &o.noise;
    for (k, s) in specs.iter().enumerate() {
        let c = if specs.len() > 1 { format!(" (cascade {k})") } else { String::new() };
        println!("grid{c}: {}×{}×{} cells of {} (origin {})", s.dims[0], s.dims[1], s.dims[2], s.cell_size, s.origin);
    }
    println!(
        "{} rays per cell in {:.2} s ({} threads); noise: relative L2 {:.5} (band 0 {:.5}), \
         mean std error {:.3e} W/m²/sr",
        o.rays_per_cell,
        o.seconds,
        rayon::current_num_threads(),
        n.relative_l2,
        n.relative_l2_band0,
        n.mean_se
    );
    let (exr, json) = output::output_paths(&a.out);
    println!("wrote {} and {}", exr.display(), json.display());
    Ok(())
}

fn opt(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.5}"))
}

fn print_metrics(m: &GridMetrics) {
    println!(
        "relative L2    band 0 {:.5}  band 1 {}  all {:.5}",
        m.relative_l2_band0,
        opt(m.relative_l2_band1),
        m.relative_l2
    );
    let e = m.energy_ratio_rgb.map(opt);
    println!("energy ratio   Σa0/Σb0 {:.5}  (R {}  G {}  B {})", m.energy_ratio, e[0], e[1], e[2]);
    if m.cascade_relative_l2.len() > 1 {
        let per: Vec<String> =
            m.cascade_relative_l2.iter().enumerate().map(|(k, v)| format!("c{k} {}", opt(*v))).collect();
        println!("per cascade    relative L2 {}", per.join("  "));
        println!(
            "owned cells    relative L2 {}  energy ratio {}  (each cascade's cells outside the next finer one)",
            opt(m.owned_relative_l2),
            opt(m.owned_energy_ratio)
        );
    }
    println!("by distance to the {} (cells):", m.distance_to);
    println!("  {:>5} {:>8} {:>14} {:>14} {:>9}", "dist", "cells", "Σa0", "Σb0", "rel L2");
    for r in &m.by_distance {
        println!(
            "  {:>5} {:>8} {:>14.6e} {:>14.6e} {:>9}",
            r.distance,
            r.cells,
            r.a0_sum,
            r.b0_sum,
            opt(r.relative_l2)
        );
    }
}

pub(crate) fn run_compare_grids(a: &CompareGridsArgs) -> Result<()> {
    let t0 = Instant::now();
    let ga = output::read_grid(&a.a)?;
    let gb = output::read_grid(&a.b)?;
    let dist = match &a.scene {
        Some(p) => Some(grid_compare::cascade_surface_distance(&Scene::from_json(p)?.triangles, &gb)),
        None => None,
    };
    let m = grid_compare::compare_grids(&ga, &gb, dist.as_deref()).map_err(|e| match e {
        Error::Config(msg) => Error::Config(format!("{} (A) vs {} (B): {msg}", a.a.display(), a.b.display())),
        other => other,
    })?;
    let png = a.png.clone().unwrap_or_else(|| a.a.join("compare_grids.png"));
    let sc = grid_compare::write_slices_png(&ga, &gb, &png)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&m).expect("JSON"));
    } else {
        print_metrics(&m);
        println!(
            "wrote {} (middle z, y, x slices: A | B | A − B of band 0 summed over colours; white {:.4e}, \
             difference saturated at ±{:.4e} W/m²/sr) in {:.2} s",
            png.display(),
            sc.white,
            sc.diff,
            t0.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
