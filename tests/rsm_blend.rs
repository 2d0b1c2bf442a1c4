//! The RSM lattice blend (`Tuning::rsm_blend`, `rsm::blended_views`, issue 12): the nodes'
//! weights (per light, per cube face of a point light) are a partition of unity that
//! reproduces the light (bilinear interpolation is exact for linear functions), a rotating
//! spot keeps its view lattice, a view's weight scales its texels' flux and area and nothing
//! else, the kernels and the twin agree on weighted views, and a blended frame differs from
//! the unblended one only as much as the light's displacement to its nodes.

mod common;

use glam::Vec3;
use lpv::rsm::{blended_views, views_for_lights, View, SPOT_VIEW_SNAP};
use lpv::{cpu, Config, Device, GridPlacement, Light, Lpv};

const RES: u32 = 128;

fn spot(position: Vec3) -> Light {
    Light::Spot {
        position,
        direction: Vec3::new(0.1, -1.0, 0.05),
        cutoff_deg: 40.0,
        intensity: Vec3::new(3.0, 2.0, 1.0),
    }
}

fn directional(yaw: f32, elevation: f32) -> Light {
    let d = Vec3::new(elevation.cos() * yaw.sin(), elevation.sin(), elevation.cos() * yaw.cos());
    Light::Directional { direction: d, irradiance: Vec3::splat(5.0) }
}

fn weight_sum(v: &[View]) -> f32 {
    v.iter().map(|v| v.weight).sum()
}

#[test]
fn spot_nodes_are_a_partition_of_unity_that_reproduces_the_position() {
    let bounds = common::cornell().bounds();
    for k in 0..50 {
        let p = Vec3::new(0.3 + 0.00137 * k as f32, 0.5 + 0.0003 * k as f32, 0.25 - 0.00071 * k as f32);
        let base = views_for_lights(&[spot(p)], bounds)[0];
        let v = blended_views(&[spot(p)], bounds, RES);
        assert!((1..=4).contains(&v.len()), "step {k}: {} nodes", v.len());
        assert!((weight_sum(&v) - 1.0).abs() < 1e-6, "step {k}: weights sum to {}", weight_sum(&v));
        let mean: Vec3 = v.iter().map(|n| n.origin * n.weight).sum();
        assert!((mean - p).length() < 1e-5, "step {k}: weighted node position {mean} against the light's {p}");
        for n in &v {
            assert!(n.weight > 0.0, "step {k}: a weight-0 node is left out");
            assert!((n.origin - p).dot(n.forward).abs() < 1e-5, "step {k}: nodes lie in the view's image plane");
            assert!((n.origin - p).length() < 0.05, "step {k}: node {} far from the light {p}", n.origin);
            assert_eq!(
                (n.axis, n.cos_cutoff, n.radiometry),
                (base.forward, base.cos_cutoff, base.radiometry),
                "step {k}: the cone is the spot's"
            );
            let tilt = n.forward.angle_between(base.forward);
            let e = 0.5 * 3f32.sqrt() / SPOT_VIEW_SNAP;
            assert!(tilt <= e / (1.0 - e), "step {k}: view {} tilted {tilt} rad from the spot's axis", n.forward);
            assert!(
                n.sx.atan() >= 40f32.to_radians() + tilt && n.sy == n.sx,
                "step {k}: the frustum (tan {}) must hold the cone",
                n.sx
            );
            assert_eq!(
                (n.forward, n.right, n.up, n.sx),
                (v[0].forward, v[0].right, v[0].up, v[0].sx),
                "step {k}: one view orientation for all nodes"
            );
        }
    }
}

#[test]
fn a_rotating_spot_keeps_its_view_lattice_within_a_snap_cell() {
    // Directions a few hundredths of a degree apart (a slowly rotating spot) share the
    // snapped view (forward, right, up, frustum); only the cone axis turns.
    let bounds = common::cornell().bounds();
    let p = Vec3::new(0.3, 0.5, 0.25);
    let dir = |a: f32| Light::Spot {
        position: p,
        direction: Vec3::new(a.sin(), -a.cos(), 0.0),
        cutoff_deg: 40.0,
        intensity: Vec3::ONE,
    };
    let first = blended_views(&[dir(0.001)], bounds, RES);
    let mut changed = 0;
    let mut prev = first.clone();
    for k in 1..200 {
        let a = 0.001 + k as f32 * 0.05f32.to_radians();
        let v = blended_views(&[dir(a)], bounds, RES);
        assert!((v[0].axis.x - a.sin()).abs() < 1e-6, "step {k}: the cone axis follows the spot");
        if (v[0].forward, v[0].sx) != (prev[0].forward, prev[0].sx) {
            changed += 1;
        } else {
            let origins = |w: &[View]| w.iter().map(|n| (n.origin, n.weight)).collect::<Vec<_>>();
            assert_eq!(
                origins(&v),
                origins(&prev),
                "step {k}: a fixed position keeps its nodes while the view does not change"
            );
        }
        prev = v;
    }
    // 10° of rotation crosses the 1/32 lattice a few times, not every step.
    assert!((1..=12).contains(&changed), "the view changed {changed} times over 200 steps");
    assert_ne!(prev[0].forward, first[0].forward);
}

#[test]
fn directional_nodes_are_a_partition_of_unity_that_reproduces_the_direction() {
    let bounds = common::cornell().bounds();
    for k in 0..50 {
        let (yaw, el) = (0.4 + 0.0021 * k as f32, -0.6 + 0.0009 * k as f32);
        let v = blended_views(&[directional(yaw, el)], bounds, RES);
        assert!((1..=4).contains(&v.len()), "step {k}: {} nodes", v.len());
        assert!((weight_sum(&v) - 1.0).abs() < 1e-6, "step {k}: weights sum to {}", weight_sum(&v));
        let (mut ya, mut ea) = (0f32, 0f32);
        for n in &v {
            ya += n.weight * n.forward.x.atan2(n.forward.z);
            ea += n.weight * n.forward.y.asin();
            // Pitch 8 texels of a 128² view over the diagonal: 1/16 rad, nodes within √2 of it.
            assert!(
                n.forward.angle_between(directional(yaw, el).direction_or_zero()) < 0.09,
                "step {k}: node far from the light"
            );
        }
        assert!(
            (ya - yaw).abs() < 1e-4 && (ea - el).abs() < 1e-4,
            "step {k}: weighted node angles ({ya}, {ea}) against ({yaw}, {el})"
        );
    }
}

trait Dir {
    fn direction_or_zero(&self) -> Vec3;
}
impl Dir for Light {
    fn direction_or_zero(&self) -> Vec3 {
        match *self {
            Light::Directional { direction, .. } => direction.normalize(),
            _ => Vec3::ZERO,
        }
    }
}

#[test]
fn point_light_faces_are_blended_each_in_its_own_image_plane() {
    let bounds = common::cornell().bounds();
    for k in 0..20 {
        let p = Vec3::new(0.31 + 0.0013 * k as f32, 0.47 + 0.0007 * k as f32, 0.22 - 0.0011 * k as f32);
        let l = Light::Point { position: p, intensity: Vec3::ONE };
        let base = views_for_lights(&[l], bounds);
        let v = blended_views(&[l], bounds, RES);
        assert!(v.len() >= 6 && v.len() <= 24, "step {k}: {} views", v.len());
        for face in &base {
            let nodes: Vec<&View> = v.iter().filter(|n| n.forward == face.forward).collect();
            assert!((1..=4).contains(&nodes.len()), "step {k}: {} nodes for face {}", nodes.len(), face.forward);
            let sum: f32 = nodes.iter().map(|n| n.weight).sum();
            assert!((sum - 1.0).abs() < 1e-6, "step {k}: face {} weights sum to {sum}", face.forward);
            let mean: Vec3 = nodes.iter().map(|n| n.origin * n.weight).sum();
            assert!((mean - p).length() < 1e-5, "step {k}: face {} weighted origin {mean} against {p}", face.forward);
            for n in nodes {
                assert!(
                    (n.origin - p).dot(face.forward).abs() < 1e-6,
                    "step {k}: a face's nodes lie in its image plane"
                );
                assert_eq!(
                    View { origin: face.origin, weight: 1.0, ..*n },
                    *face,
                    "step {k}: a node keeps its face's frustum"
                );
            }
        }
    }
}

#[test]
fn a_views_weight_scales_its_flux_and_area_only() {
    let scene = common::cornell();
    let one = views_for_lights(&scene.lights, scene.bounds());
    let quarter: Vec<View> = one.iter().map(|v| View { weight: 0.25, ..*v }).collect();
    let a = cpu::rsm::render(&scene.triangles, &one, RES as usize);
    let b = cpu::rsm::render(&scene.triangles, &quarter, RES as usize);
    assert!(a.nrm_flag.iter().filter(|f| f[3] > 0.0).count() > 1000, "the test must see VPLs");
    for t in 0..a.flux.len() {
        assert_eq!(a.nrm_flag[t], b.nrm_flag[t], "texel {t}: normal and class");
        assert_eq!(a.pos_area[t][..3], b.pos_area[t][..3], "texel {t}: position");
        assert_eq!(a.pos_area[t][3] * 0.25, b.pos_area[t][3], "texel {t}: area");
        for c in 0..3 {
            assert_eq!(a.flux[t][c] * 0.25, b.flux[t][c], "texel {t}: flux[{c}]");
        }
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn weighted_views_agree_on_opencl_and_the_twin() {
    let mut cl = common::opencl();
    let scene = common::cornell();
    let lights = [spot(Vec3::new(0.301, 0.52, 0.263)), directional(0.43, -0.61)];
    let views = blended_views(&lights, scene.bounds(), RES);
    assert!(views.len() > 2, "the test must blend: {} views", views.len());
    let a = cl.rsm(&scene.triangles, &views, RES as usize).unwrap();
    let b = cpu::rsm::render(&scene.triangles, &views, RES as usize);
    assert_eq!(a.nrm_flag, b.nrm_flag, "classes and normals");
    for t in 0..a.flux.len() {
        for c in 0..4 {
            let (x, y) = (a.pos_area[t][c], b.pos_area[t][c]);
            assert!((x - y).abs() <= 4.0 * f32::EPSILON * x.abs().max(y.abs()), "texel {t}: pos_area[{c}] {x} vs {y}");
        }
        for c in 0..3 {
            let (x, y) = (a.flux[t][c], b.flux[t][c]);
            assert!((x - y).abs() <= 4.0 * f32::EPSILON * x.abs().max(y.abs()), "texel {t}: flux[{c}] {x} vs {y}");
        }
    }
}

#[test]
fn blending_changes_the_grid_by_no_more_than_the_light_moves_it() {
    // The frame's grid with and without the blend differ only by the light's displacement
    // to its nodes (at most one lattice pitch, a fraction of a cell): the bands' sums agree
    // within 2 % (measured 0.54 % on the Cornell box at 16³, RSM 128², the spot moved off
    // the lattice as below).
    let mut scene = common::cornell();
    // Off the lattice (the file's spot at x = z = 0 stands on a node).
    if let Light::Spot { position, .. } = &mut scene.lights[0] {
        *position += Vec3::new(0.0123, 0.0, 0.0371);
    }
    let cfg = Config {
        grid: GridPlacement::FitScene { cells: 16 },
        rsm_resolution: RES,
        device: Device::Cpu,
        ..Config::default()
    };
    let blend = |rsm_blend| {
        Lpv::with_tuning(cfg, lpv::Tuning { rsm_blend, ..lpv::Tuning::default() }).unwrap().compute(&scene).unwrap()
    };
    let (a, b) = (blend(false), blend(true));
    assert!(b.stats.vpl_count > a.stats.vpl_count, "the blended frame must have more than one node");
    let band0 = |g: &lpv::ShGrid| g.data.chunks(4).step_by(1).map(|c| c[0] as f64).sum::<f64>();
    let (sa, sb) = (band0(&a), band0(&b));
    assert!((sa - sb).abs() <= 0.02 * sa.abs(), "band-0 sum {sb} blended against {sa}");
    for c in 0..3 {
        let (fa, fb) = (a.stats.rsm_flux[c], b.stats.rsm_flux[c]);
        // 128² texels sample the cone's rim on the walls differently per node: 0.36 % measured.
        assert!((fa - fb).abs() <= 1e-2 * fa, "reflected flux[{c}] {fb} blended against {fa}");
    }
}

/// The blended views of a directional light as (direction, weight), weights of equal
/// directions merged, sorted.
fn dir_nodes(l: Light) -> Vec<([i64; 3], f32)> {
    let bounds = common::cornell().bounds();
    let mut v: Vec<([i64; 3], f32)> = Vec::new();
    for n in blended_views(&[l], bounds, 512) {
        let key = n.forward.to_array().map(|c| (c * 1e5).round() as i64);
        match v.iter_mut().find(|(k, _)| *k == key) {
            Some(e) => e.1 += n.weight,
            None => v.push((key, n.weight)),
        }
    }
    v.sort_by_key(|a| a.0);
    v
}

#[test]
fn a_directional_light_crossing_the_azimuth_seam_or_a_pole_keeps_its_nodes() {
    // Either side of azimuth ±π (a light travelling along −z) and either side of the pole
    // (straight down), the node directions are the same and their weights nearly so.
    let close = |a: &[([i64; 3], f32)], b: &[([i64; 3], f32)], what: &str| {
        let dirs = |v: &[([i64; 3], f32)]| v.iter().filter(|n| n.1 > 1e-3).map(|n| n.0).collect::<Vec<_>>();
        assert_eq!(dirs(a), dirs(b), "{what}: node directions differ");
        for (x, y) in a.iter().zip(b) {
            if x.0 == y.0 {
                assert!((x.1 - y.1).abs() < 1e-3, "{what}: weights {} and {}", x.1, y.1);
            }
        }
    };
    let (el, e) = (-0.6f32, 1e-5f32);
    let at = |az: f32, el: f32| directional(az, el);
    close(&dir_nodes(at(std::f32::consts::PI - e, el)), &dir_nodes(at(-std::f32::consts::PI + e, el)), "azimuth seam");
    // Over the pole: a light tilting through straight down from azimuth 0.3 to 0.3 + π.
    let below = |t: f32, az: f32| at(az, -std::f32::consts::FRAC_PI_2 + t);
    let a = dir_nodes(below(e, 0.3));
    let b = dir_nodes(below(e, 0.3 + std::f32::consts::PI));
    let pole = |v: &[([i64; 3], f32)]| v.iter().filter(|n| n.0 == [0, -100000, 0]).map(|n| n.1).sum::<f32>();
    assert!(pole(&a) > 0.99 && pole(&b) > 0.99, "next to the pole its node carries the light: {a:?} {b:?}");
    let straight = dir_nodes(Light::Directional { direction: Vec3::NEG_Y, irradiance: Vec3::ONE });
    assert_eq!(straight.len(), 1, "straight down is one node: {straight:?}");
}
