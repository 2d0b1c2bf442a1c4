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
    let e = grid.irradiance(glam::Vec3::new(0.0, 0.01, 0.0), glam::Vec3::Y);
    println!("device: {}", lpv.device_name());
    println!("floor irradiance {e} W/m², {} VPLs", grid.stats.vpl_count);
    lpv::output::write_grid(&grid, out.as_ref())?; // grid.exr + grid.json
    println!("wrote {out}/grid.exr and {out}/grid.json");
    Ok(())
}
