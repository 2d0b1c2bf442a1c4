//! Self-test of the independent reflected-flux reference (`common::reference_flux`).

mod common;

use common::reference_flux::reflected_flux;
use glam::Vec3;
use lpv::{Light, Triangle};
use std::f64::consts::PI;

fn quad(p: [Vec3; 4], albedo: Vec3) -> [Triangle; 2] {
    [Triangle { v: [p[0], p[1], p[2]], albedo }, Triangle { v: [p[0], p[2], p[3]], albedo }]
}

fn check(got: [f64; 3], want: [f64; 3], rel: f64, what: &str) {
    for k in 0..3 {
        let e = (got[k] - want[k]).abs() / want[k].abs();
        assert!(
            e <= rel,
            "{what}, channel {k}: reference {} W, expected {} W (rel. error {e:.2e} > {rel})",
            got[k],
            want[k]
        );
    }
}

const ALBEDO: Vec3 = Vec3::new(0.2, 0.5, 0.8);

#[test]
fn spot_onto_big_plane() {
    let tris = quad(
        [
            Vec3::new(-20.0, 0.0, -20.0),
            Vec3::new(20.0, 0.0, -20.0),
            Vec3::new(20.0, 0.0, 20.0),
            Vec3::new(-20.0, 0.0, 20.0),
        ],
        ALBEDO,
    );
    let cutoff = 35.0f32;
    let i = Vec3::new(1.0, 2.0, 3.0);
    let light = Light::Spot {
        position: Vec3::new(0.3, 2.0, -0.2),
        direction: Vec3::new(0.0, -3.0, 0.0),
        cutoff_deg: cutoff,
        intensity: i,
    };
    let got = reflected_flux(&tris, &light, 20_000);
    let omega = 2.0 * PI * (1.0 - (cutoff as f64).to_radians().cos());
    let want = [0, 1, 2].map(|k| ALBEDO[k] as f64 * i[k] as f64 * omega);
    check(got, want, 2e-3, "spot straight down onto a big plane");
}

#[test]
fn point_inside_closed_cube() {
    let c = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
    // Unit cube [0,1]³ (12 triangles, mixed windings: the reference is two-sided).
    let faces = [
        [c(0., 0., 0.), c(1., 0., 0.), c(1., 1., 0.), c(0., 1., 0.)],
        [c(0., 0., 1.), c(0., 1., 1.), c(1., 1., 1.), c(1., 0., 1.)],
        [c(0., 0., 0.), c(0., 1., 0.), c(0., 1., 1.), c(0., 0., 1.)],
        [c(1., 0., 0.), c(1., 0., 1.), c(1., 1., 1.), c(1., 1., 0.)],
        [c(0., 0., 0.), c(0., 0., 1.), c(1., 0., 1.), c(1., 0., 0.)],
        [c(0., 1., 0.), c(1., 1., 0.), c(1., 1., 1.), c(0., 1., 1.)],
    ];
    let tris: Vec<Triangle> = faces.iter().flat_map(|f| quad(*f, ALBEDO)).collect();
    assert_eq!(tris.len(), 12);
    let i = Vec3::new(0.5, 1.0, 4.0);
    let light = Light::Point { position: Vec3::new(0.3, 0.6, 0.45), intensity: i };
    let got = reflected_flux(&tris, &light, 50_000);
    let want = [0, 1, 2].map(|k| ALBEDO[k] as f64 * 4.0 * PI * i[k] as f64);
    check(got, want, 2e-3, "point light inside a closed cube");
}

#[test]
fn point_above_square_sees_its_solid_angle() {
    // Partial coverage: only the square's solid angle 4·atan(a²/(h√(2a²+h²))) is lit.
    let (a, h) = (1.0f32, 1.0f32);
    let tris =
        quad([Vec3::new(-a, 0.0, -a), Vec3::new(a, 0.0, -a), Vec3::new(a, 0.0, a), Vec3::new(-a, 0.0, a)], ALBEDO);
    let i = Vec3::splat(2.0);
    let light = Light::Point { position: Vec3::new(0.0, h, 0.0), intensity: i };
    let got = reflected_flux(&tris, &light, 200_000);
    let (a, h) = (a as f64, h as f64);
    let omega = 4.0 * (a * a / (h * (2.0 * a * a + h * h).sqrt())).atan();
    let want = [0, 1, 2].map(|k| ALBEDO[k] as f64 * i[k] as f64 * omega);
    check(got, want, 5e-3, "point light above a square");
}

#[test]
fn directional_onto_tilted_plane() {
    // A 2×3 rectangle tilted about an oblique axis, lit obliquely: the projection is a
    // parallelogram not aligned with the ray grid.
    let o = Vec3::new(0.5, 1.0, -0.3);
    let u = Vec3::new(1.0, 0.3, 0.2).normalize() * 2.0;
    let w = u.cross(Vec3::new(0.2, 1.0, 0.4)).normalize() * 3.0;
    let tris = quad([o, o + u, o + u + w, o + w], ALBEDO);
    let dir = Vec3::new(0.3, -1.0, 0.5);
    let e = Vec3::new(3.0, 2.0, 1.0);
    let light = Light::Directional { direction: dir, irradiance: e };
    let got = reflected_flux(&tris, &light, 250_000);
    let d = dir.as_dvec3().normalize();
    let a_perp: f64 = tris
        .iter()
        .map(|t| {
            let (p0, p1, p2) = (t.v[0].as_dvec3(), t.v[1].as_dvec3(), t.v[2].as_dvec3());
            0.5 * (p1 - p0).cross(p2 - p0).dot(d).abs()
        })
        .sum();
    assert!(a_perp > 1.0, "projected area {a_perp} too small for a meaningful test");
    let want = [0, 1, 2].map(|k| ALBEDO[k] as f64 * e[k] as f64 * a_perp);
    check(got, want, 5e-3, "directional light onto a tilted plane");
}

#[test]
fn occluder_shadows_and_nearest_hit_wins() {
    // Spot onto a big plane with a small dark square in between: the square is hit first
    // and reflects with its own albedo; the plane loses exactly that solid angle.
    let floor = quad(
        [
            Vec3::new(-20.0, 0.0, -20.0),
            Vec3::new(20.0, 0.0, -20.0),
            Vec3::new(20.0, 0.0, 20.0),
            Vec3::new(-20.0, 0.0, 20.0),
        ],
        Vec3::splat(0.5),
    );
    let (a, h) = (0.25f32, 1.0f32); // square at distance h below the light
    let dark = quad(
        [Vec3::new(-a, 2.0 - h, -a), Vec3::new(a, 2.0 - h, -a), Vec3::new(a, 2.0 - h, a), Vec3::new(-a, 2.0 - h, a)],
        Vec3::splat(0.1),
    );
    let tris: Vec<Triangle> = floor.iter().chain(dark.iter()).copied().collect();
    let cutoff = 40.0f32;
    let light = Light::Spot {
        position: Vec3::new(0.0, 2.0, 0.0),
        direction: -Vec3::Y,
        cutoff_deg: cutoff,
        intensity: Vec3::ONE,
    };
    let got = reflected_flux(&tris, &light, 200_000);
    let cone = 2.0 * PI * (1.0 - (cutoff as f64).to_radians().cos());
    let (a, h) = (a as f64, h as f64);
    let sq = 4.0 * (a * a / (h * (2.0 * a * a + h * h).sqrt())).atan();
    let want = 0.5 * (cone - sq) + 0.1 * sq;
    check(got, [want; 3], 2e-3, "spot with an occluding square");
}
