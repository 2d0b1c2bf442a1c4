//! The path-traced reference against answers computed independently in the test:
//! a point light over a floor beside a perpendicular wall (one-bounce irradiance by 2D
//! quadrature over the wall), convergence as 1/√spp, and the bounces of a closed box.

#[path = "../../../tests/common/mod.rs"]
mod common;

use glam::Vec3;
use lpv::{Camera, Light, Scene, Triangle};
use lpv_eval::reference::{render_reference, Tracer};

fn quad(a: Vec3, b: Vec3, c: Vec3, d: Vec3, albedo: Vec3) -> [Triangle; 2] {
    [Triangle { v: [a, b, c], albedo }, Triangle { v: [a, c, d], albedo }]
}

/// Floor y = 0 over x ∈ [0, 2], z ∈ [-1, 1]; wall x = 0 over y ∈ [0, 2], same z; a point
/// light at (1, 1, 0). Only the wall lights the floor (floor-to-floor has zero cosine).
#[test]
fn floor_beside_a_lit_wall_matches_quadrature() {
    let (af, aw) = (Vec3::new(0.8, 0.6, 0.4), Vec3::new(0.7, 0.5, 0.3));
    let mut tris = Vec::new();
    tris.extend(quad(Vec3::new(0., 0., -1.), Vec3::new(2., 0., -1.), Vec3::new(2., 0., 1.), Vec3::new(0., 0., 1.), af));
    tris.extend(quad(Vec3::new(0., 0., -1.), Vec3::new(0., 2., -1.), Vec3::new(0., 2., 1.), Vec3::new(0., 0., 1.), aw));
    let lp = Vec3::new(1.0, 1.0, 0.0);
    let i = 3.0f64;
    let scene = Scene::new(tris, vec![Light::Point { position: lp, intensity: Vec3::splat(i as f32) }]).unwrap();
    let x = Vec3::new(0.7, 0.0, 0.3);

    // Quadrature: E(x) = ∫_wall aw/π · E_d(y) · cos_x cos_y / r² dA, E_d(y) = I cos_l / r_l²,
    // midpoint rule on 600×600 cells (no occluder between wall and floor: V = 1).
    let m = 600;
    let h = 2.0 / m as f64;
    let mut e = 0.0f64;
    for a in 0..m {
        for b in 0..m {
            let y = [0.0, (a as f64 + 0.5) * h, -1.0 + (b as f64 + 0.5) * h];
            let l = [lp.x as f64 - y[0], lp.y as f64 - y[1], lp.z as f64 - y[2]];
            let rl2 = l[0] * l[0] + l[1] * l[1] + l[2] * l[2];
            let ed = i * (l[0] / rl2.sqrt()) / rl2;
            let d = [x.x as f64 - y[0], x.y as f64 - y[1], x.z as f64 - y[2]];
            let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            let r = r2.sqrt();
            let (cos_y, cos_x) = (d[0] / r, y[1] / r);
            e += ed * cos_x * cos_y / r2 * h * h;
        }
    }
    let e_want = aw.as_dvec3() / std::f64::consts::PI * e;

    let tracer = Tracer::new(&scene);
    let s = tracer.hit(x + Vec3::Y, -Vec3::Y, u32::MAX).unwrap();
    assert!((s.p - x).length() < 1e-6 && s.n == Vec3::Y);
    let (got, se) = tracer.indirect_irradiance(&s, 40_000, 7, 0);
    for c in 0..3 {
        let z = (got[c] as f64 - e_want[c]) / se[c] as f64;
        assert!(
            z.abs() < 4.0,
            "channel {c}: path tracer {} ± {} vs quadrature {} \
             (z = {z})",
            got[c],
            se[c],
            e_want[c]
        );
        assert!(se[c] as f64 / e_want[c] < 0.01, "standard error too large: {} of {}", se[c], e_want[c]);
    }
}

fn cornell() -> Scene {
    let mut s = Scene::from_json(&common::repo().join("scenes/cornell_spot.json")).unwrap();
    let cam = s.camera.unwrap();
    s.camera = Some(Camera { width: 32, height: 32, ..cam });
    s
}

fn rms(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    let s: f64 = a.iter().zip(b).flat_map(|(p, q)| (0..3).map(move |c| (p[c] as f64 - q[c] as f64).powi(2))).sum();
    (s / (3 * a.len()) as f64).sqrt()
}

#[test]
fn error_falls_as_one_over_root_spp() {
    let scene = cornell();
    let truth = render_reference(&scene, 4096, 99).unwrap();
    let errs: Vec<f64> =
        [4, 16, 64].iter().map(|&n| rms(&render_reference(&scene, n, 1).unwrap().rgb, &truth.rgb)).collect();
    for k in 0..2 {
        let ratio = errs[k] / errs[k + 1];
        assert!((1.6..=2.5).contains(&ratio), "RMS errors {errs:?}: ×4 spp gave ratio {ratio}");
    }
    // The reported standard error predicts the actual error of the 64-spp image.
    let r64 = render_reference(&scene, 64, 1).unwrap();
    let predicted = r64.std_error.relative_l2;
    let norm = (truth.rgb.iter().flat_map(|p| p.map(|c| (c as f64).powi(2))).sum::<f64>()
        / (3 * truth.rgb.len()) as f64)
        .sqrt();
    let actual = errs[2] / norm;
    assert!(actual / predicted > 0.8 && actual / predicted < 1.25, "actual rel L2 {actual} vs predicted {predicted}");
}

#[test]
fn deterministic_across_thread_counts() {
    let scene = cornell();
    let a = render_reference(&scene, 8, 3).unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let b = pool.install(|| render_reference(&scene, 8, 3).unwrap());
    assert_eq!(a.rgb, b.rgb);
    assert!(a.rgb.iter().any(|p| p[0] > 0.0));
    let mut no_cam = scene.clone();
    no_cam.camera = None;
    assert!(render_reference(&no_cam, 8, 3).is_err());
    assert!(render_reference(&scene, 0, 3).is_err());
}

/// A closed box of albedo ρ (the library's 12 triangles) with a point light inside: every
/// photon hits a wall, so the irradiance of bounce n integrated over the walls is
/// `Φ·ρⁿ` (`Φ = 4π·I`), and the indirect term's with `N` bounces `Φ·(ρ + … + ρᴺ)`, with
/// all of them `Φ·ρ/(1 − ρ)`. Estimated from area-uniform points on the walls (normals
/// inward) with their standard errors (measured 2026-12-24: 15.39 ± 0.26, 24.52 ± 0.33,
/// 29.97 ± 0.36, 38.10 ± 0.41 W against 15.08, 24.13, 29.56, 37.70; the same points for
/// all four, so their deviations are correlated).
#[test]
fn bounces_in_a_closed_box_follow_the_geometric_series() {
    use lpv_eval::reference::Bounces;
    let rho = 0.6f64;
    let (lo, hi) = (Vec3::ZERO, Vec3::new(2.0, 1.0, 1.5));
    let tris = common::closed_box(lo, hi, Vec3::splat(rho as f32));
    let i = 2.0f64;
    let light = Light::Point { position: Vec3::new(0.7, 0.6, 0.5), intensity: Vec3::splat(i as f32) };
    let scene = Scene::new(tris, vec![light]).unwrap();
    let t = Tracer::new(&scene);
    let ext = hi - lo;
    let faces = [ext.y * ext.z, ext.x * ext.z, ext.x * ext.y];
    let area = 2.0 * (faces[0] + faces[1] + faces[2]) as f64;
    // Area-uniform points: a face pair by area, a side, a point on it, found by a ray from
    // the box's centre (the normal then faces inward).
    let mut r = common::Lcg(7);
    let centre = (lo + hi) * 0.5;
    let points: Vec<_> = (0..400)
        .map(|_| {
            let pick = r.next() * (faces[0] + faces[1] + faces[2]);
            let axis = if pick < faces[0] {
                0
            } else if pick < faces[0] + faces[1] {
                1
            } else {
                2
            };
            let mut p = lo + ext * Vec3::new(r.next(), r.next(), r.next());
            p[axis] = if r.next() < 0.5 { lo[axis] } else { hi[axis] };
            t.hit(centre, (p - centre).normalize(), u32::MAX).expect("the box is closed")
        })
        .collect();
    let phi = 4.0 * std::f64::consts::PI * i;
    // The integral over the walls and its standard error: the spread between the points
    // (which dominates) and each point's own Monte Carlo error.
    let integral = |b: Bounces| -> (f64, f64) {
        let e: Vec<(f64, f64)> = points
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let (m, se) = t.indirect_irradiance_bounces(s, 256, 11, k as u64, b);
                (m.x as f64, (se.x as f64).powi(2))
            })
            .collect();
        let n = e.len() as f64;
        let mean = e.iter().map(|v| v.0).sum::<f64>() / n;
        let spread = e.iter().map(|v| (v.0 - mean).powi(2)).sum::<f64>() / (n * (n - 1.0));
        let own = e.iter().map(|v| v.1).sum::<f64>() / (n * n);
        (area * mean, area * (spread + own).sqrt())
    };
    for (b, want) in [
        (Bounces::N(1), phi * rho),
        (Bounces::N(2), phi * (rho + rho * rho)),
        (Bounces::N(3), phi * (rho + rho * rho + rho.powi(3))),
        (Bounces::All, phi * rho / (1.0 - rho)),
    ] {
        let (got, se) = integral(b);
        eprintln!("{}: {got:.4} ± {se:.4} W against {want:.4}", b.name());
        assert!((got - want).abs() <= 4.0 * se + 0.01 * want, "{}: {got} ± {se} against {want}", b.name());
    }
    // One bounce is the estimator of before, bit for bit: the single-surface sample from
    // the same uniforms.
    for (k, s) in points.iter().enumerate().take(50) {
        let (u1, u2) = lpv_eval::reference::uniforms(3, k as u64, 5);
        assert_eq!(t.indirect_sample_bounces(s, 3, k as u64, 5, Bounces::N(1)), t.indirect_sample(s, u1, u2));
    }
    assert_eq!(Bounces::parse("all"), Ok(Bounces::All));
    assert_eq!(Bounces::parse("2"), Ok(Bounces::N(2)));
    assert!(Bounces::parse("0").is_err() && Bounces::parse("two").is_err());
}
