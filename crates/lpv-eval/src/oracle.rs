//! The oracle grid (`lpv oracle`): the exact 2-band SH projection of the incident
//! one-bounce radiance at every cell centre, by ray casting — what an LPV grid would hold
//! with perfect injection and transport, to compare grids in grid space
//! ([`crate::grid_compare`]).
//!
//! **Definition.** For a ray from the cell centre `c` along unit `u` whose first hit
//! ([`Tracer::hit`], two-sided, normal flipped towards `c`) is `y`, the radiance arriving
//! at `c` is `L = albedo(y)/π · E_direct(y)` ([`Tracer::direct_irradiance`], shadowed),
//! travelling in direction `ω = −u`; a miss is 0 (with more bounces, [`compute_bounces`],
//! `E_direct(y)` plus one path sample of `y`'s indirect irradiance). Coefficient `k` of channel `ch` is
//! `∫ L_ch(ω) S_k(ω) dω`, estimated as `(4π/R) Σ L_ch · S_k(−u)` over `R` directions, in
//! W/m²/sr like [`ShGrid`]. A centre inside a closed solid is exactly 0: every hit is an
//! inner face, whose flipped normal faces away from an outside light or whose shadow ray
//! leaves through another face.
//!
//! **Sampling.** Stratified over the sphere ([`stratified_direction`]): `m = ⌊√R⌋` bands of
//! `cos θ` (band `r` holds the strata `⌈rR/m⌉ … ⌈(r+1)R/m⌉−1`), each split evenly in `φ`, so
//! all `R` strata have the solid angle `4π/R`; one direction per stratum, jittered by
//! [`uniforms`]`(seed, cell index, stratum)`. Cell `i`'s rays depend only on `(seed, i, s)`,
//! cells are computed in parallel and written in place, each accumulated in f64 in stratum
//! order: the grid is bit-identical for any thread count.
//!
//! **Noise.** The standard error of each coefficient comes from the sample variance within
//! pairs of consecutive strata (the collapsed-strata estimator, `Var ≈ Σ (v_a − v_b)² / R²`
//! for per-sample values `v`): conservative, i.e. never below the true variance in
//! expectation, and far tighter than the plain sample variance, which ignores the
//! stratification. [`Noise`] summarises it over the grid.
//!
//! **Two-sided cells.** A single grid of [`compute_cascades_bounces`] (`lpv oracle`) has
//! the product's two-sided cells ([`lpv::Sides`], [`compute_sides`]): the same planes and
//! sites, each site projected exactly as a cell centre is, with its own stream (cell count
//! plus site number), so that a read of the oracle takes the same sides as a read of the
//! product's grid.

use crate::reference::{uniforms, Bounces, Tracer};
use glam::{DVec3, Vec3};
use lpv::error::{Error, Result};
use lpv::grid::{GridSpec, ShGrid};
use lpv::scene::Scene;
use rayon::prelude::*;
use std::f64::consts::PI;
use std::path::Path;
use std::time::Instant;

/// Default seed of `lpv oracle`.
pub const DEFAULT_SEED: u64 = 0x0AC1_E000_5EED;
/// Default directions per cell of `lpv oracle` (72²; its cost and noise: decision 0019).
pub const DEFAULT_RAYS: u32 = 5184;
/// Most directions per cell accepted.
pub const MAX_RAYS: u32 = 1 << 24;

/// Noise of an oracle grid, from the per-coefficient standard errors `se` (module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Noise {
    /// `√(Σ se²) / ‖data‖₂` over all cells and the 12 coefficients (dimensionless): the
    /// expected relative L2 distance of the grid from the exact projection.
    pub relative_l2: f64,
    /// The same over coefficient 0 only (dimensionless).
    pub relative_l2_band0: f64,
    /// Mean `se` over all cells and coefficients (W/m²/sr).
    pub mean_se: f64,
}

/// An oracle grid with its noise and cost.
#[derive(Clone, Debug)]
pub struct Oracle {
    /// The grid (W/m²/sr); its [`lpv::Stats`] hold only the timing (`oracle`, total).
    pub grid: ShGrid,
    /// Standard error of every value of `grid.data`, same layout (W/m²/sr).
    pub se: Vec<f32>,
    /// Directions per cell.
    pub rays_per_cell: u32,
    /// Seed of the directions.
    pub seed: u64,
    /// Wall-clock seconds (BVH build included).
    pub seconds: f64,
    /// Noise summary.
    pub noise: Noise,
    /// The light's bounces in the radiance projected ([`Bounces::N`]`(1)`: one bounce).
    pub bounces: Bounces,
}

/// Salt of the seed of the paths an oracle ray continues with beyond its first surface
/// (more than one bounce), so that they do not reuse the directions' random numbers.
pub const BOUNCE_SEED_SALT: u64 = 0xB0_0C_E5;

/// The SH projection of one cell: mean and standard error of the 12 coefficients,
/// `[4·ch + k]`, in the units of the radiance given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projection {
    /// Coefficients.
    pub mean: [f64; 12],
    /// Their standard errors.
    pub se: [f64; 12],
    /// Band 2 (coefficients 4..8, `[5·ch + k − 4]`, [`lpv::sh::basis_band2`]).
    pub band2: [f64; 15],
}

/// Direction (unit) of stratum `s` of `rays` from uniforms `(u1, u2)` ∈ [0, 1)² (module
/// docs): uniform over the stratum's patch of `4π/rays` sr.
pub fn stratified_direction(s: u32, rays: u32, u1: f32, u2: f32) -> Vec3 {
    let (s, n) = (s as u64, rays.max(1) as u64);
    let m = ((n as f64).sqrt() as u64).max(1);
    let band = s * m / n;
    let start = (band * n).div_ceil(m);
    let count = ((band + 1) * n).div_ceil(m) - start;
    let z = -1.0 + 2.0 * (start as f64 + u1 as f64 * count as f64) / n as f64;
    let phi = 2.0 * PI * ((s - start) as f64 + u2 as f64) / count as f64;
    let r = (1.0 - z * z).max(0.0).sqrt();
    DVec3::new(r * phi.cos(), r * phi.sin(), z).as_vec3().normalize()
}

/// The f64 SH basis `[S0..S3]` at unit `w` (the f32 [`lpv::sh::basis`] in f64).
fn basis(w: DVec3) -> [f64; 4] {
    let c0 = 0.5 / PI.sqrt();
    let c1 = 3f64.sqrt() * c0;
    [c0, -c1 * w.y, c1 * w.z, -c1 * w.x]
}

/// Projects the radiance arriving at a point onto the SH basis with `rays` stratified
/// directions of stream `stream`: `radiance(u)` is the RGB radiance arriving along the
/// ray direction `u` (travelling `−u`). `rays ≥ 2`.
pub fn project(rays: u32, seed: u64, stream: u64, mut radiance: impl FnMut(Vec3) -> Vec3) -> Projection {
    let (mut sum, mut pair) = ([0f64; 12], [0f64; 12]);
    let mut first = [0f64; 12];
    let mut sum2 = [0f64; 15];
    let w = 4.0 * PI;
    for s in 0..rays {
        let (u1, u2) = uniforms(seed, stream, s as u64);
        let u = stratified_direction(s, rays, u1, u2);
        let l = radiance(u).as_dvec3();
        let b = basis(-u.as_dvec3());
        let b2 = lpv::sh::basis_band2((-u.as_dvec3()).to_array());
        for ch in 0..3 {
            for k in 0..5 {
                sum2[5 * ch + k] += w * l[ch] * b2[k];
            }
        }
        let mut v = [0f64; 12];
        for ch in 0..3 {
            for k in 0..4 {
                v[4 * ch + k] = w * l[ch] * b[k];
            }
        }
        for j in 0..12 {
            sum[j] += v[j];
            if s % 2 == 0 {
                first[j] = v[j];
            } else {
                pair[j] += (v[j] - first[j]).powi(2);
            }
        }
    }
    let n = rays as f64;
    let pairs = (rays / 2).max(1) as f64;
    Projection {
        mean: sum.map(|x| x / n),
        // Σ over pairs of (v_a − v_b)² / R², scaled by R/(2P) for an odd R.
        se: pair.map(|p| (p * n / (2.0 * pairs)).sqrt() / n),
        band2: sum2.map(|x| x / n),
    }
}

/// The oracle grid of `scene` at placement `spec` with `rays` directions per cell.
pub fn grid(scene: &Scene, spec: &GridSpec, rays: u32, seed: u64) -> Result<ShGrid> {
    compute(scene, spec, rays, seed).map(|o| o.grid)
}

/// [`grid`] with the standard errors, noise summary and timing.
/// Errors: `rays` outside `2..=MAX_RAYS` ([`Error::Config`]).
pub fn compute(scene: &Scene, spec: &GridSpec, rays: u32, seed: u64) -> Result<Oracle> {
    compute_bands(scene, spec, rays, seed, 2)
}

/// [`compute`] with `bands` 2 or 3 (3: the grid's [`ShGrid::band2`] holds the exact
/// projection's band 2 too; the noise figures stay those of bands 0–1).
pub fn compute_bands(scene: &Scene, spec: &GridSpec, rays: u32, seed: u64, bands: u32) -> Result<Oracle> {
    compute_bounces(scene, spec, rays, seed, bands, Bounces::N(1))
}

/// [`compute_bands`] of the radiance with the light's `bounces` (cells only, no two-sided
/// cells: [`compute_cascades_bounces`] adds them): where a ray meets a
/// surface `y`, `albedo(y)/π · (E_direct(y) + E_ind(y))`, `E_ind` one path sample of the
/// remaining bounces ([`Tracer::indirect_sample_bounces`], seed salted with
/// [`BOUNCE_SEED_SALT`], stream the cell, sample the ray); one bounce bit for bit as
/// [`compute_bands`] was. The noise figures include the paths'.
pub fn compute_bounces(
    scene: &Scene,
    spec: &GridSpec,
    rays: u32,
    seed: u64,
    bands: u32,
    bounces: Bounces,
) -> Result<Oracle> {
    compute_grid(scene, spec, rays, seed, bands, bounces, false)
}

/// The projection of the radiance arriving at world point `c` (the light's `bounces`) with
/// `rays` stratified directions of stream `stream` ([`project`]), as the oracle does at a
/// cell centre (stream: the cell index) and at a two-sided cell's site (stream: the cell
/// count plus the site number): for a ray along `u` whose first hit is `y`,
/// `albedo(y)/π · (E_direct(y) + E_ind(y))` (W/m²/sr), `E_ind` one path sample of the
/// bounces after the first ([`Tracer::indirect_sample_bounces`], seed salted with
/// [`BOUNCE_SEED_SALT`], stream `stream`, sample the ray); 0 for a miss.
pub fn project_at(tracer: &Tracer, c: Vec3, rays: u32, seed: u64, stream: u64, bounces: Bounces) -> Projection {
    // The bounces after a ray's first surface (none for one bounce).
    let rest = match bounces {
        Bounces::N(n) => (n > 1).then(|| Bounces::N(n - 1)),
        Bounces::All => Some(Bounces::All),
    };
    let mut ray = 0u64;
    project(rays, seed, stream, |u| {
        ray += 1;
        match tracer.hit(c, u, u32::MAX) {
            Some(y) => {
                let mut e = tracer.direct_irradiance(&y);
                if let Some(rest) = rest {
                    e += tracer.indirect_sample_bounces(&y, seed ^ BOUNCE_SEED_SALT, stream, ray - 1, rest);
                }
                y.albedo / std::f32::consts::PI * e
            }
            None => Vec3::ZERO,
        }
    })
}

/// [`compute_bounces`], with `with_sides` also the grid's two-sided cells ([`ShGrid::sides`],
/// [`compute_sides`]).
fn compute_grid(
    scene: &Scene,
    spec: &GridSpec,
    rays: u32,
    seed: u64,
    bands: u32,
    bounces: Bounces,
    with_sides: bool,
) -> Result<Oracle> {
    if !(2..=MAX_RAYS).contains(&rays) {
        return Err(Error::Config(format!("oracle rays per cell {rays}: must be 2..={MAX_RAYS}")));
    }
    let t0 = Instant::now();
    let tracer = Tracer::new(scene);
    let mut grid = ShGrid::zeros(*spec);
    let mut se = vec![0f32; grid.data.len()];
    let [nx, ny, _] = spec.dims.map(|d| d as usize);
    let mut band2 = vec![0f32; spec.cell_count() * 15];
    grid.data.par_chunks_mut(12).zip(se.par_chunks_mut(12)).zip(band2.par_chunks_mut(15)).enumerate().for_each(
        |(i, ((out, err), b2))| {
            let c = spec.cell_centre(i % nx, (i / nx) % ny, i / (nx * ny));
            let p = project_at(&tracer, c, rays, seed, i as u64, bounces);
            for j in 0..12 {
                out[j] = p.mean[j] as f32;
                err[j] = p.se[j] as f32;
            }
            for (b, v) in b2.iter_mut().zip(&p.band2) {
                *b = *v as f32;
            }
        },
    );
    if bands == 3 {
        grid.band2 = band2;
    }
    if with_sides {
        grid.sides = compute_sides(&tracer, scene, spec, rays, seed, bands, bounces);
    }
    let seconds = t0.elapsed().as_secs_f64();
    grid.stats.timings_ms = vec![("oracle".into(), seconds * 1e3)];
    grid.stats.total_ms = seconds * 1e3;
    let noise = noise(&grid.data, &se);
    Ok(Oracle { grid, se, rays_per_cell: rays, seed, seconds, noise, bounces })
}

/// The two-sided cells of the oracle grid of `scene` at `spec` ([`ShGrid::sides`]): the
/// planes and sites of [`lpv::gather::side_planes`] from the scene's occluders
/// ([`lpv::voxel::occluders`]), the product's, and at every site
/// ([`lpv::gather::side_positions`]) the radiance projected exactly as at a cell centre
/// ([`project_at`], stream `cells + site`, so that the sites' directions are independent
/// of every cell's): 12 values a site in [`lpv::Sides::data`] and, with `bands` 3, 15 in
/// [`lpv::Sides::band2`] (W/m²/sr). Parallel over the sites, each accumulated alone: the
/// same for any thread count. Empty where no cell is two-sided.
pub fn compute_sides(
    tracer: &Tracer,
    scene: &Scene,
    spec: &GridSpec,
    rays: u32,
    seed: u64,
    bands: u32,
    bounces: Bounces,
) -> lpv::Sides {
    let mut sides = lpv::gather::side_planes(spec, &lpv::voxel::occluders(&scene.triangles, spec));
    let at = lpv::gather::side_positions(spec, &sides);
    let cells = spec.cell_count() as u64;
    let projections: Vec<Projection> = at
        .par_iter()
        .enumerate()
        .map(|(site, q)| {
            let c = spec.origin + spec.cell_size * Vec3::from_array(*q);
            project_at(tracer, c, rays, seed, cells + site as u64, bounces)
        })
        .collect();
    sides.data = projections.iter().flat_map(|p| p.mean.map(|v| v as f32)).collect();
    if bands == 3 {
        sides.band2 = projections.iter().flat_map(|p| p.band2.map(|v| v as f32)).collect();
    }
    sides
}

/// [`compute`] for every cascade of `specs` (finest first, [`lpv::cascade`]): the
/// oracle grid with the coarser cascades in [`ShGrid::coarser`], `se` concatenated in
/// cascade order, the noise over all cascades' values.
pub fn compute_cascades(scene: &Scene, specs: &[GridSpec], rays: u32, seed: u64, bands: u32) -> Result<Oracle> {
    compute_cascades_bounces(scene, specs, rays, seed, bands, Bounces::N(1))
}

/// [`compute_cascades`] with the light's `bounces` ([`compute_bounces`]). A single grid
/// (`specs` of one) has two-sided cells ([`ShGrid::sides`], [`compute_sides`]) as the product's
/// default gather grid has, so that a read of it ([`ShGrid::irradiance`], `lpv render
/// --from-grid`) takes each two-sided cell's side of the read point; with several cascades
/// none (the product's cascades have none). Its cells are [`compute_bounces`]'s bit for bit;
/// `se` and the noise figures are the cells' only.
pub fn compute_cascades_bounces(
    scene: &Scene,
    specs: &[GridSpec],
    rays: u32,
    seed: u64,
    bands: u32,
    bounces: Bounces,
) -> Result<Oracle> {
    let with_sides = specs.len() == 1;
    let mut all = specs
        .iter()
        .map(|s| compute_grid(scene, s, rays, seed, bands, bounces, with_sides))
        .collect::<Result<Vec<_>>>()?;
    let mut first = all.remove(0);
    for o in all {
        first.seconds += o.seconds;
        first.se.extend(o.se);
        first.grid.coarser.push(o.grid);
    }
    let data: Vec<f32> = first.grid.cascades().iter().flat_map(|g| g.data.iter().copied()).collect();
    first.noise = noise(&data, &first.se);
    first.grid.stats.timings_ms = vec![("oracle".into(), first.seconds * 1e3)];
    first.grid.stats.total_ms = first.seconds * 1e3;
    Ok(first)
}

/// The [`Noise`] of `data` with standard errors `se` (same layout).
pub fn noise(data: &[f32], se: &[f32]) -> Noise {
    let (mut d2, mut e2, mut d2_0, mut e2_0, mut esum) = (0f64, 0f64, 0f64, 0f64, 0f64);
    for (j, (&d, &e)) in data.iter().zip(se).enumerate() {
        let (d, e) = (d as f64, e as f64);
        d2 += d * d;
        e2 += e * e;
        esum += e;
        if j % 4 == 0 {
            d2_0 += d * d;
            e2_0 += e * e;
        }
    }
    let ratio = |e: f64, d: f64| if d > 0.0 { (e / d).sqrt() } else { 0.0 };
    Noise { relative_l2: ratio(e2, d2), relative_l2_band0: ratio(e2_0, d2_0), mean_se: esum / data.len().max(1) as f64 }
}

/// The `grid.json` of an oracle: [`lpv::output::grid_json`]'s keys in its order (its
/// `stats` zero but for the timings), then `source` (`"oracle"`), `rays_per_cell`, `seed`,
/// `seconds`, `threads` and `noise`.
pub fn oracle_json(o: &Oracle) -> String {
    let base = lpv::output::grid_json(&o.grid);
    let body = base.trim_end().strip_suffix('}').expect("grid.json is an object").trim_end();
    let extra = [
        ("source", serde_json::json!("oracle")),
        ("rays_per_cell", o.rays_per_cell.into()),
        ("seed", o.seed.into()),
        ("seconds", o.seconds.into()),
        ("threads", rayon::current_num_threads().into()),
        ("noise", serde_json::to_value(o.noise).expect("noise serializes")),
    ];
    // More than one bounce: named (absent: one, the file of before).
    let bounces = crate::reference::bounces_json(o.bounces).map(|b| ("bounces", b));
    let extra = extra.into_iter().chain(bounces);
    let mut s = body.to_string();
    for (k, v) in extra {
        let v = serde_json::to_string_pretty(&v).expect("JSON").replace('\n', "\n  ");
        s.push_str(&format!(",\n  \"{k}\": {v}"));
    }
    s + "\n}\n"
}

/// Creates `dir` and writes `dir/grid.exr` (and with cascades `dir/grid_c{k}.exr`) as
/// [`lpv::output::write_grid`] does, the layout of `lpv grid`, and `dir/grid.json`
/// ([`oracle_json`]).
pub fn write_oracle(o: &Oracle, dir: &Path) -> Result<()> {
    let (_, json) = lpv::output::output_paths(dir);
    lpv::output::write_grid(&o.grid, dir)?;
    std::fs::write(&json, oracle_json(o)).map_err(|source| Error::Io { path: json.clone(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strata_tile_the_sphere_evenly() {
        // Each stratum's corners (u = 0 and u → 1) bound its patch; the patches' z bands and
        // φ ranges tile the sphere: the mean of z over stratum centres is 0 and every
        // direction is unit.
        for rays in [2u32, 7, 64, 1000] {
            let mut zsum = 0.0;
            for s in 0..rays {
                let d = stratified_direction(s, rays, 0.5, 0.5);
                assert!((d.length() - 1.0).abs() < 1e-6);
                zsum += d.z as f64;
            }
            assert!(zsum.abs() < 1e-4 * rays as f64, "rays {rays}: Σz {zsum}");
            assert!(stratified_direction(0, rays, 0.0, 0.0).z <= -1.0 + 2.0 / rays as f32 + 1e-6);
            assert!(stratified_direction(rays - 1, rays, 0.999_999, 0.5).z > 1.0 - 2.0 / rays as f32 - 1e-6);
        }
    }
}
