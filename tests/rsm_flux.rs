//! The RSM against closed forms and an independent ray-cast estimate (notes §1), on both
//! the OpenCL kernels and the CPU twin, and the rasterizer's watertightness.

mod common;

use glam::Vec3;
use lpv::rsm::{views_for_lights, RsmTexels};
use lpv::{cpu, Device, Light, Scene, Triangle};
use std::f64::consts::PI;

const RES: usize = 512;

/// Total reflected flux of all texels (W, RGB) and the number of VPL texels.
fn totals(t: &RsmTexels) -> ([f64; 3], usize) {
    let mut f = [0f64; 3];
    for x in &t.flux {
        for c in 0..3 {
            f[c] += x[c] as f64;
        }
    }
    (f, t.nrm_flag.iter().filter(|n| n[3] > 0.0).count())
}

/// RSM flux of `scene` on `device` (the OpenCL kernels or the CPU twin).
fn rsm_flux(scene: &Scene, device: Device) -> [f64; 3] {
    let views = views_for_lights(&scene.lights, scene.bounds());
    match device {
        Device::OpenCl => totals(&common::opencl().rsm(&scene.triangles, &views, RES).unwrap()).0,
        _ => totals(&cpu::rsm::render(&scene.triangles, &views, RES)).0,
    }
}

fn assert_rel(what: &str, got: [f64; 3], want: [f64; 3], tol: f64) {
    for c in 0..3 {
        let rel = (got[c] - want[c]).abs() / want[c];
        assert!(rel <= tol, "{what}: channel {c}: {} W vs expected {} W (rel {rel:.2e} > {tol})", got[c], want[c]);
    }
    eprintln!("{what}: {got:?} W vs {want:?} W");
}

on_each_device! {
    fn spot_on_a_plane_reflects_albedo_i_2pi_1_minus_cos(device: Device) {
        let albedo = Vec3::new(0.8, 0.5, 0.25);
        let tris = common::quad(1, 0.0, [-50.0, -50.0], [50.0, 50.0], albedo).to_vec();
        for cutoff in [10.0f32, 35.0, 60.0] {
            let i = Vec3::new(10.0, 20.0, 30.0);
            let light = Light::Spot {
                position: Vec3::new(0.3, 2.0, -0.2),
                direction: Vec3::new(0.0, -1.0, 0.0),
                cutoff_deg: cutoff,
                intensity: i,
            };
            let scene = Scene::new(tris.clone(), vec![light]).unwrap();
            let cone = 2.0 * PI * (1.0 - (cutoff as f64).to_radians().cos());
            let want = [0, 1, 2].map(|c| albedo[c] as f64 * i[c] as f64 * cone);
            let got = rsm_flux(&scene, device);
            assert_rel(&format!("{device:?} spot {cutoff}°"), got, want, 5e-3);
        }
    }
}

on_each_device! {
    fn point_light_in_a_closed_box_reflects_albedo_4pi_i(device: Device) {
        let albedo = Vec3::new(0.7, 0.6, 0.5);
        let tris = common::closed_box(Vec3::new(-1.0, -0.5, -2.0), Vec3::new(3.0, 1.5, 1.0), albedo);
        let i = Vec3::new(1.0, 2.0, 4.0);
        let scene = Scene::new(tris, vec![Light::Point { position: Vec3::new(0.2, 0.1, -0.3), intensity: i }]).unwrap();
        let want = [0, 1, 2].map(|c| albedo[c] as f64 * 4.0 * PI * i[c] as f64);
        let got = rsm_flux(&scene, device);
        assert_rel(&format!("{device:?} point in box"), got, want, 1e-2);
    }
}

on_each_device! {
    fn directional_light_on_a_plane_reflects_albedo_e_a_perp(device: Device) {
        let albedo = Vec3::new(0.9, 0.4, 0.2);
        // A 2×3 rectangle tilted about x; light coming down and sideways.
        let (a, b, c, d) = (
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(2.0, 1.5, 2.598),
            Vec3::new(0.0, 1.5, 2.598),
        );
        let tris = vec![Triangle { v: [a, b, c], albedo }, Triangle { v: [a, c, d], albedo }];
        let dir = Vec3::new(0.3, -1.0, 0.2).normalize();
        let e = Vec3::new(2.0, 3.0, 5.0);
        let n = (b - a).cross(d - a);
        let a_perp = (n.dot(dir).abs()) as f64; // |n| is the area, n·dir its projection
        let scene = Scene::new(tris, vec![Light::Directional { direction: dir, irradiance: e }]).unwrap();
        let want = [0, 1, 2].map(|k| albedo[k] as f64 * e[k] as f64 * a_perp);
        let got = rsm_flux(&scene, device);
        assert_rel(&format!("{device:?} directional"), got, want, 5e-3);
    }
}

on_each_device! {
    fn cornell_rsm_flux_matches_an_independent_ray_cast(device: Device) {
        let scene = common::cornell();
        let want = common::reference_flux::reflected_flux(&scene.triangles, &scene.lights[0], 400_000);
        let got = rsm_flux(&scene, device);
        assert_rel(&format!("{device:?} Cornell spot"), got, want, 5e-3);
    }
}

on_each_device! {
    fn several_lights_add_up(device: Device) {
        let albedo = Vec3::splat(0.5);
        let tris = common::closed_box(Vec3::splat(-1.0), Vec3::splat(1.0), albedo);
        let l1 = Light::Point { position: Vec3::new(0.1, 0.2, 0.3), intensity: Vec3::splat(1.0) };
        let l2 = Light::Point { position: Vec3::new(-0.4, -0.2, 0.1), intensity: Vec3::splat(3.0) };
        let scene = Scene::new(tris, vec![l1, l2]).unwrap();
        let want = [0.5 * 4.0 * PI * 4.0; 3];
        let got = rsm_flux(&scene, device);
        assert_rel(&format!("{device:?} two point lights"), got, want, 1e-2);
    }
}

#[test]
fn texel_solid_angles_of_a_cube_face_sum_to_4pi_over_6() {
    // A point light in a closed box sees every texel of all six faces; with albedo 1 and
    // I = 1 the flux of each face's texels is that face's total solid angle.
    let tris = common::closed_box(Vec3::splat(-1.0), Vec3::splat(1.0), Vec3::ONE);
    let scene = Scene::new(tris, vec![Light::Point { position: Vec3::ZERO, intensity: Vec3::ONE }]).unwrap();
    let views = views_for_lights(&scene.lights, scene.bounds());
    for res in [1usize, 7, 64, 512] {
        let t = cpu::rsm::render(&scene.triangles, &views, res);
        for face in 0..6 {
            let omega: f64 = t.flux[face * res * res..(face + 1) * res * res].iter().map(|f| f[0] as f64).sum();
            let rel = (omega - 4.0 * PI / 6.0).abs() / (4.0 * PI / 6.0);
            assert!(rel < 2e-5, "res {res} face {face}: Σω_t = {omega}, expected 4π/6 (rel {rel:.2e})");
        }
    }
}

/// A `n × n` grid of quads (shared edges, jittered inner vertices) in the plane y = 0.
fn tessellated_plane(n: usize, seed: u64) -> Vec<Triangle> {
    let mut r = common::Lcg(seed);
    let h = 1.0 / n as f32;
    let mut v = vec![Vec3::ZERO; (n + 1) * (n + 1)];
    for j in 0..=n {
        for i in 0..=n {
            let inner = i > 0 && j > 0 && i < n && j < n;
            let jit = |r: &mut common::Lcg| if inner { r.range(-0.3, 0.3) * h } else { 0.0 };
            v[j * (n + 1) + i] = Vec3::new(-0.5 + i as f32 * h + jit(&mut r), 0.0, -0.5 + j as f32 * h + jit(&mut r));
        }
    }
    let mut tris = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) =
                (v[j * (n + 1) + i], v[j * (n + 1) + i + 1], v[(j + 1) * (n + 1) + i + 1], v[(j + 1) * (n + 1) + i]);
            // Alternate diagonals and windings.
            if (i + j) % 2 == 0 {
                tris.push(Triangle { v: [a, b, c], albedo: Vec3::ONE });
                tris.push(Triangle { v: [a, d, c], albedo: Vec3::ONE });
            } else {
                tris.push(Triangle { v: [a, b, d], albedo: Vec3::ONE });
                tris.push(Triangle { v: [b, c, d], albedo: Vec3::ONE });
            }
        }
    }
    tris
}

#[test]
fn rasterization_is_watertight() {
    let tris = tessellated_plane(24, 3);
    // Perspective (spot from above, plane fills part of the map) and orthographic views,
    // and a point light close to the plane so triangles are clipped by the near plane and
    // the guard band.
    let lights = [
        Light::Spot {
            position: Vec3::new(0.05, 0.8, 0.02),
            direction: Vec3::new(0.1, -1.0, 0.0),
            cutoff_deg: 40.0,
            intensity: Vec3::ONE,
        },
        Light::Directional { direction: Vec3::new(0.2, -1.0, 0.3), irradiance: Vec3::ONE },
        Light::Point { position: Vec3::new(0.01, 0.05, -0.02), intensity: Vec3::ONE },
    ];
    let whole = [
        Triangle {
            v: [Vec3::new(-0.5, 0.0, -0.5), Vec3::new(0.5, 0.0, -0.5), Vec3::new(0.5, 0.0, 0.5)],
            albedo: Vec3::ONE,
        },
        Triangle {
            v: [Vec3::new(-0.5, 0.0, -0.5), Vec3::new(0.5, 0.0, 0.5), Vec3::new(-0.5, 0.0, 0.5)],
            albedo: Vec3::ONE,
        },
    ];
    let bounds = Scene::new(tris.clone(), vec![]).unwrap().bounds();
    for light in lights {
        for view in views_for_lights(&[light], bounds) {
            let cover = cpu::rsm::coverage(&tris, &view, 256);
            let outline = cpu::rsm::coverage(&whole, &view, 256);
            let mut covered = 0;
            for (t, (&c, &o)) in cover.iter().zip(&outline).enumerate() {
                assert!(c <= 1, "{light:?}: texel {t} covered {c} times (double cover)");
                // Inside the plane's outline every texel must be covered once (no cracks);
                // the outline itself is two triangles sharing one edge.
                assert!(o <= 1, "{light:?}: outline texel {t} covered {o} times");
                assert_eq!(c, o, "{light:?}: texel {t}: tessellated plane covers {c}, outline {o} (crack)");
                covered += c;
            }
            if matches!(light, Light::Spot { .. } | Light::Directional { .. }) {
                assert!(covered > 10_000, "{light:?}: the plane should cover much of the map, covered {covered}");
            }
        }
    }
}
