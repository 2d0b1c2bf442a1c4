//! Loads a grid that `lpv grid` (or `examples/compute_grid`) wrote and queries it: the
//! placement from `grid.json`, the coefficients from `grid.exr`.
//!
//! `cargo run --release --example read_grid_exr [GRID_DIR]` (default `out/example`; when
//! that directory has no grid yet, the Cornell box is computed and written there first).

use glam::Vec3;
use lpv::{output, Config, Lpv, Scene};
use std::path::PathBuf;

fn main() -> lpv::Result<()> {
    let dir = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "out/example".into()));
    if !output::output_paths(&dir).1.exists() {
        println!("{} holds no grid.json: computing scenes/cornell_spot.json into it", dir.display());
        let grid = Lpv::new(Config::default())?.compute(&Scene::from_json("scenes/cornell_spot.json".as_ref())?)?;
        output::write_grid(&grid, &dir)?;
    }

    let grid = output::read_grid(&dir)?;
    let s = &grid.spec;
    println!("{}: {:?} cells of {} m, origin {}", dir.display(), s.dims, s.cell_size, s.origin);
    println!("flux carried by the grid: {:?} W", grid.flux());

    // The brightest cell by band 0 (summed over colours), and the radiance SH there.
    let (mut best, mut best_c0) = ((0, 0, 0), f32::MIN);
    for z in 0..s.dims[2] as usize {
        for y in 0..s.dims[1] as usize {
            for x in 0..s.dims[0] as usize {
                let c = grid.coeffs(x, y, z);
                let c0 = c[0][0] + c[1][0] + c[2][0];
                if c0 > best_c0 {
                    (best, best_c0) = ((x, y, z), c0);
                }
            }
        }
    }
    let (x, y, z) = best;
    let centre = s.cell_centre(x, y, z);
    println!("brightest cell {best:?} at {centre}: radiance SH [R, G, B][k] = {:?} W/m²/sr", grid.coeffs(x, y, z));

    // Irradiance there towards the six axis normals.
    for n in [Vec3::X, Vec3::NEG_X, Vec3::Y, Vec3::NEG_Y, Vec3::Z, Vec3::NEG_Z] {
        println!("  E(n = {n:>16}) = {:.4} W/m²", grid.irradiance(centre, n));
    }
    Ok(())
}
