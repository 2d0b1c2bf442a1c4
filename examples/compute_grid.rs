//! Computes the Cornell box's grid and writes it: the README's library snippet.
//!
//! `cargo run --release --example compute_grid [SCENE.json] [OUT_DIR]`
//! (defaults: `scenes/cornell_spot.json`, `out/example`).

use lpv::{Config, Lpv, Scene};

fn main() -> lpv::Result<()> {
    let mut args = std::env::args().skip(1);
    let scene_path = args.next().unwrap_or_else(|| "scenes/cornell_spot.json".into());
    let out = args.next().unwrap_or_else(|| "out/example".into());

    let scene = Scene::from_json(scene_path.as_ref())?;
    let mut lpv = Lpv::new(Config::default())?;
    let grid = lpv.compute(&scene)?;
    // The ceiling's centre, read 0.75 cell below it (a surface's own cell holds its emission).
    let (_, hi) = scene.bounds();
    let p = glam::Vec3::new(0.0, hi.y - 0.75 * grid.spec.cell_size, 0.0);
    let e = grid.irradiance(p, glam::Vec3::NEG_Y);
    println!("device: {}", lpv.device_name());
    println!("ceiling irradiance {e} W/m², {} VPLs", grid.stats.vpl_count);
    lpv::output::write_grid(&grid, out.as_ref())?; // grid.exr + grid.json
    println!("wrote {out}/grid.exr and {out}/grid.json");
    Ok(())
}
