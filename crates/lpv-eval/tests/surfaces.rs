//! Issue 26: the grid read at surfaces, against the path tracer's one-bounce irradiance at
//! the same points (`reference::Tracer::indirect_irradiance`), where the 2-band read shows
//! patches: an oblique thin box lit from one side, and the ceiling beside a point light.

use glam::Vec3;
use lpv::scene::shapes::{closed_box, quad};
use lpv::scene::{Light, Scene, Triangle};
use lpv::{Config, Device, GridPlacement, Lpv, Read, ShGrid};
use lpv_eval::reference::{SurfacePoint, Tracer};

/// Samples of the path tracer per point.
const SPP: u32 = 4096;

/// Luminance-like scalar of an RGB irradiance (the mean of the channels).
fn mean(e: Vec3) -> f64 {
    ((e.x + e.y + e.z) / 3.0) as f64
}

/// The surface point the ray from `from` along `d` hits first (it must hit).
fn surface(t: &Tracer, from: Vec3, d: Vec3) -> SurfacePoint {
    t.hit(from, d.normalize(), u32::MAX).expect("the probe ray hits the scene")
}

/// The default grid of `scene` (the twin) with `bands` (0: automatic) at 32 cells.
fn grid(scene: &Scene, bands: u32) -> ShGrid {
    let c = Config {
        grid: GridPlacement::FitScene { cells: 32 },
        rsm_resolution: 512,
        device: Device::Cpu,
        bands,
        ..Config::default()
    };
    Lpv::new(c).unwrap().compute(scene).unwrap()
}

/// The grid's irradiance at `s` as every renderer reads it (the default read, 1 cell along
/// the normal).
fn read(g: &ShGrid, s: &SurfacePoint) -> f64 {
    read_with(g, s, Read::default())
}

/// [`read`] with the reconstruction `how`.
fn read_with(g: &ShGrid, s: &SurfacePoint, how: Read) -> f64 {
    mean(g.irradiance_at_surface(s.p, s.n, 1.0, how))
}

/// A floor and a thin box turned 20° about y, lit by a directional light from the front:
/// the box's front face sees the lit floor, its back face the floor in its shadow.
fn thin_box() -> (Scene, Vec3, Vec3) {
    let white = Vec3::splat(0.8);
    let mut tris: Vec<Triangle> = quad(1, 0.0, [-1.5, -1.5], [1.5, 1.5], white).to_vec();
    let (s, c) = 20f32.to_radians().sin_cos();
    let turn = |p: Vec3| Vec3::new(c * p.x + s * p.z, p.y, -s * p.x + c * p.z);
    for mut t in closed_box(Vec3::new(-0.5, 0.0, -0.04), Vec3::new(0.5, 1.0, 0.04), white) {
        t.v = t.v.map(turn);
        tris.push(t);
    }
    let light = Light::Directional { direction: Vec3::new(0.0, -0.6, -1.0).normalize(), irradiance: Vec3::splat(3.0) };
    (Scene::new(tris, vec![light]).unwrap(), turn(Vec3::Z), turn(Vec3::X))
}

#[test]
fn an_oblique_thin_box_lit_from_the_front_reads_without_stripes_and_dark_behind() {
    let (scene, n, along) = thin_box();
    let t = Tracer::new(&scene);
    // 24 points across each face at mid-height, found by rays towards the face.
    let points = |side: f32| -> Vec<SurfacePoint> {
        (0..24)
            .map(|i| {
                let u = -0.42 + 0.84 * i as f32 / 23.0;
                surface(&t, along * u + Vec3::Y * 0.5 + n * (side * 0.5), -n * side)
            })
            .collect()
    };
    let (front, back) = (points(1.0), points(-1.0));
    let truth = |ps: &[SurfacePoint]| -> Vec<f64> {
        ps.iter().enumerate().map(|(i, s)| mean(t.indirect_irradiance(s, SPP, 7, i as u64).0)).collect()
    };
    let (tf, tb) = (truth(&front), truth(&back));
    let m = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    // Stripes: the profile's shape against the truth's, each over its own mean (the level
    // is the transport's; this is the lattice showing through the read).
    let stripes = |v: &[f64]| {
        let (mv, mt) = (m(v), m(&tf));
        (v.iter().zip(&tf).map(|(a, b)| (a / mv - b / mt).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
    };
    let measure = |bands| {
        let g = grid(&scene, bands);
        let f: Vec<f64> = front.iter().map(|s| read(&g, s)).collect();
        let b: Vec<f64> = back.iter().map(|s| read(&g, s)).collect();
        eprintln!(
            "bands {bands}: front {:.4} vs {:.4}, stripes {:.3}; back {:.4} vs {:.4}",
            m(&f),
            m(&tf),
            stripes(&f),
            m(&b),
            m(&tb)
        );
        (m(&f) / m(&tf), stripes(&f), m(&b) / m(&tb))
    };
    // Measured (2026-12-24, the clamped-incoming read of decision 0032): the default (3
    // bands) front 0.95 of the truth, stripes 0.025, back 1.08; 2 bands (read as the
    // clamped radiance): front 0.67, stripes 0.065 (a period of the lattice), back 1.09.
    // With the clamped radiance (0031) the default read 0.90 / 0.020 / 1.07, with the
    // irradiance clamp before it 0.75 / 0.028 / 0.95 and 0.58 / 0.106 / 1.07.
    let (front3, stripes3, back3) = measure(0);
    let (front2, stripes2, _) = measure(2);
    assert!(stripes3 <= 0.05, "the default's front face is striped: {stripes3}");
    assert!(stripes2 >= 2.0 * stripes3, "2 bands: stripes {stripes2} against {stripes3}");
    assert!((0.65..=1.1).contains(&front3) && front3 > front2, "front level {front3} (2 bands {front2})");
    // Dark behind: the back face no brighter than the floor in the box's shadow gives it.
    assert!((0.8..=1.2).contains(&back3), "back face {back3} of the truth");
}

#[test]
fn a_point_light_under_the_ceiling_leaves_no_dark_blob() {
    let scene =
        Scene::from_json(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/cornell_point.json"))
            .unwrap();
    let t = Tracer::new(&scene);
    let Light::Point { position: l, .. } = scene.lights[0] else { panic!("a point light") };
    // Points on the ceiling around the light's foot, found by rays straight up.
    let ring = |r: f32, k: usize| -> Vec<SurfacePoint> {
        (0..k)
            .map(|i| {
                let a = std::f32::consts::TAU * i as f32 / k as f32;
                surface(&t, Vec3::new(l.x + r * a.cos(), l.y, l.z + r * a.sin()), Vec3::Y)
            })
            .collect()
    };
    let pts: Vec<SurfacePoint> = [0.05, 0.15, 0.3, 0.5].iter().flat_map(|&r| ring(r, 12)).collect();
    let truth: Vec<f64> =
        pts.iter().enumerate().map(|(i, s)| mean(t.indirect_irradiance(s, SPP, 3, i as u64).0)).collect();
    let ratios = |bands, how| -> Vec<f64> {
        let g = grid(&scene, bands);
        pts.iter().zip(&truth).map(|(s, b)| read_with(&g, s, how) / b).collect()
    };
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    // Measured (2026-12-24): the default (3 bands, the clamped-incoming read of decision
    // 0032) 0.85–0.98 of the truth; 2 bands 0.63–0.83 (the clamped radiance, 0031), but
    // 0.00–0.05 within 0.05 of the foot with the irradiance clamp: the black blob, the
    // clamped read of a cell dominated by the ceiling's own light. The clamped radiance
    // read 0.58–0.96 with 3 bands (lowest by the light's foot), the default before 0031
    // 0.55–0.87.
    let (three, two, two_clamped) = (ratios(0, Read::default()), ratios(2, Read::default()), ratios(2, Read::Clamped));
    let max = |v: &[f64]| v.iter().copied().fold(0f64, f64::max);
    eprintln!(
        "ratio: default {:.3}–{:.3}, 2 bands {:.3}–{:.3}, clamped {:.3}",
        min(&three),
        max(&three),
        min(&two),
        max(&two),
        min(&two_clamped)
    );
    assert!(min(&three) >= 0.7 && min(&two) >= 0.45, "a dark blob: {three:?} {two:?}");
    assert!(min(&two_clamped) < 0.1, "the irradiance clamp must show the blob this test looks for: {two_clamped:?}");
    assert!(three.iter().chain(&two).all(|&r| r <= 1.2), "{three:?} {two:?}");
}
