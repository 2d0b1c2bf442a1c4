//! Two-sided cells (decision 0030, `lpv::Sides`): a thin wall's cells read dark behind the
//! wall and lit in front of it, without stripes along it.

mod common;

use glam::Vec3;
use lpv::scene::shapes::{closed_box, quad};
use lpv::{Config, GridPlacement, Light, Lpv, Scene, ShGrid};

/// A floor (y = 0, x and z in [−1, 1]) with a thin box standing on it across the middle
/// (x in `X0` ± `THIN`/2, taller than the light), and a spot light on its −x side aimed at
/// the box's lit face and the floor before it: the +x side sees no direct light, and
/// indirect light only over the box's top.
fn thin_box() -> Scene {
    let albedo = Vec3::splat(0.7);
    let mut triangles = quad(1, 0.0, [-1.0, -1.0], [1.0, 1.0], albedo).to_vec();
    triangles.extend(closed_box(Vec3::new(X0 - 0.5 * THIN, 0.0, -0.8), Vec3::new(X0 + 0.5 * THIN, 1.4, 0.8), albedo));
    let lights = vec![Light::Spot {
        position: Vec3::new(-0.7, 0.9, 0.0),
        direction: Vec3::new(0.6, -0.5, 0.0).normalize(),
        cutoff_deg: 60.0,
        intensity: Vec3::splat(10.0),
    }];
    Scene { triangles, lights, camera: None, report: Default::default() }
}

/// The thin box's thickness (scene units; the grid's cells are 2/22).
const THIN: f32 = 0.02;
/// The thin box's middle: a cell centre of the 24-cell grid (x from −12 to 12 cells of
/// 2/22), so that the cells whose centres lie on either side of it are a cell apart and a
/// one-sided read mixes the two sides.
const X0: f32 = 1.0 / 22.0;

/// Irradiance (channel sum) read as the product reads a surface: at `p + offset·s·n`.
fn read(g: &ShGrid, p: Vec3, n: Vec3, offset: f32) -> f32 {
    g.irradiance_at_surface(p, n, offset, lpv::Read::default()).dot(Vec3::ONE)
}

on_each_device! {
    fn a_thin_box_reads_dark_behind_and_lit_in_front_without_stripes(device: Device) {
        let scene = thin_box();
        let c = Config { grid: GridPlacement::FitScene { cells: 24 }, device, ..Config::default() };
        let off = c.surface_offset_cells(&lpv::Tuning::default());
        let g = Lpv::new(c).unwrap().compute(&scene).unwrap();
        assert!(!g.sides.is_empty(), "the box's faces and the floor make two-sided cells");
        let one = ShGrid { sides: Default::default(), ..g.clone() };
        // Points on the box's two faces, every quarter cell along z over its middle.
        let s = g.spec.cell_size;
        let zs: Vec<f32> = (0..24).map(|k| -0.6 + k as f32 * 0.25 * s).collect();
        let face = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        assert!((g.spec.origin.x + 12.5 * s - X0).abs() < 1e-4, "the box sits on a cell centre");
        let (lit, dark) = (X0 - 0.5 * THIN, X0 + 0.5 * THIN);
        let at = |g: &ShGrid, x: f32, n: Vec3| -> Vec<f32> { zs.iter().map(|&z| read(g, face(x, 0.3, z), n, off)).collect() };
        let (lit_two, dark_two) = (at(&g, lit, Vec3::NEG_X), at(&g, dark, Vec3::X));
        let (lit_one, dark_one) = (at(&one, lit, Vec3::NEG_X), at(&one, dark, Vec3::X));
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
        eprintln!(
            "{device:?}: lit face {:.4} (one-sided {:.4}), dark face {:.4} (one-sided {:.4})",
            mean(&lit_two),
            mean(&lit_one),
            mean(&dark_two),
            mean(&dark_one)
        );
        // Behind the box: dark, and much darker than a read that mixes in the lit side's
        // cells (measured 2026-12-24: dark face 0.055 against the lit face's 4.24, and the
        // one-sided read's 0.281).
        assert!(mean(&dark_two) < 0.1 * mean(&lit_two), "dark face {} against lit {}", mean(&dark_two), mean(&lit_two));
        assert!(mean(&dark_two) < 0.5 * mean(&dark_one), "dark face {} against one-sided {}", mean(&dark_two), mean(&dark_one));
        // In front: lit, and no stripes along the face: neighbouring reads a quarter cell
        // apart differ by little of the mean (measured: at most 0.028 of it).
        assert!(mean(&lit_two) > 0.0);
        let step = lit_two.windows(2).map(|w| (w[1] - w[0]).abs()).fold(0f32, f32::max) / mean(&lit_two);
        eprintln!("{device:?}: largest step along the lit face {step:.4} of its mean");
        assert!(step < 0.1, "a stripe along the lit face: a step of {step} of the mean");
    }
}
