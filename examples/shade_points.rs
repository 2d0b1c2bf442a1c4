//! Computes a grid and shades a few surface points from it: the irradiance `E` (W/m²) a
//! surface with normal `n` receives at `p`, and the outgoing one-bounce radiance
//! `albedo/π · E` (W/m²/sr) a Lambertian surface of that albedo sends to a camera — what
//! `lpv render` does per pixel, with the lookup pushed along the normal by
//! `Config::surface_offset_cells` (0.875 cell for the default's two-sided grid) and the
//! default read (the light leaving the surface taken out, then the radiance clamped per
//! direction, `lpv::Read::ClampedIncoming`).
//!
//! `cargo run --release --example shade_points [SCENE.json]` (default the Cornell box).

use glam::Vec3;
use lpv::{Config, Lpv, Scene};
use std::f32::consts::PI;

fn main() -> lpv::Result<()> {
    let path = std::env::args().nth(1).unwrap_or_else(|| "scenes/cornell_spot.json".into());
    let scene = Scene::from_json(path.as_ref())?;
    let grid = Lpv::new(Config::default())?.compute(&scene)?;
    let (lo, hi) = scene.bounds();
    let mid = 0.5 * (lo + hi);
    let offset = Config::default().surface_offset_cells(&lpv::Tuning::default()) * grid.spec.cell_size;

    // (what, point on the surface, normal facing into the room)
    let points = [
        ("floor, centre", Vec3::new(mid.x, lo.y, mid.z), Vec3::Y),
        ("ceiling, centre", Vec3::new(mid.x, hi.y, mid.z), Vec3::NEG_Y),
        ("left wall", Vec3::new(lo.x, mid.y, mid.z), Vec3::X),
        ("right wall", Vec3::new(hi.x, mid.y, mid.z), Vec3::NEG_X),
        ("back wall", Vec3::new(mid.x, mid.y, lo.z), Vec3::Z),
    ];
    let albedo = Vec3::splat(0.7);
    println!("{:<16} {:>32} {:>36}", "point", "E (W/m², RGB)", "albedo/π·E (W/m²/sr, albedo 0.7)");
    for (what, p, n) in points {
        let e = grid.irradiance(p + offset * n, n);
        let l = albedo / PI * e;
        println!("{what:<16} {:>32} {:>36}", format!("{:.4}", e), format!("{:.4}", l));
    }
    Ok(())
}
