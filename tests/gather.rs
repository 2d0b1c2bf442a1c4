//! The gather transport (`Transport::Gather`, the default) against the oracle and its
//! invariants. Twin vs OpenCL: tests/stages.rs.

mod common;

use lpv::{Config, Device, GridPlacement, Lpv, Scene, Transport, Tuning};

fn config(cells: u32, transport: Transport) -> Config {
    Config {
        grid: GridPlacement::FitScene { cells },
        rsm_resolution: 256,
        transport,
        device: Device::Cpu,
        ..Config::default()
    }
}

#[test]
fn automatic_bands_are_3_where_the_probe_hierarchy_gathers_24_cells_or_more_else_2() {
    let (c, t) =
        (Config { grid: GridPlacement::FitScene { cells: 32 }, ..config(12, Transport::Gather) }, Tuning::default());
    assert_eq!(c.bands, 0, "the presets' bands are automatic");
    assert_eq!(c.bands_for(&t), 3);
    let full = Tuning { probes: false, ..t };
    assert_eq!(Config { grid: GridPlacement::FitScene { cells: 24 }, ..c }.bands_for(&t), 3);
    assert_eq!(Config { temporal: 4, ..c }.bands_for(&t), 3, "the animated mode too");
    for (c2, t2) in [
        (c, full),
        (Config { cascades: 2, ..c }, t),
        (config(12, Transport::Directional), t),
        (Config { grid: GridPlacement::FitScene { cells: 23 }, ..c }, t),
        (lpv::Config::preset(lpv::Quality::Fast), t),
    ] {
        assert_eq!(c2.bands_for(&t2), 2, "{c2:?} {t2:?}");
    }
    // An explicit count is kept.
    assert_eq!(Config { bands: 2, ..c }.bands_for(&t), 2);
    assert_eq!(Config { bands: 3, ..c }.bands_for(&full), 3);
    // The grid: band 2 by default.
    let g = Lpv::new(c).unwrap().compute(&common::cornell()).unwrap();
    assert_eq!(g.band2.len(), g.spec.cell_count() * 15);
}

#[test]
fn a_3_band_grid_has_the_2_band_grid_as_its_bands_0_and_1() {
    // Band 2 is only an extra projection of the same rays in the full march: on the grid's
    // own records (no pyramid) and without occluders bands 0–1 are bit-identical to the
    // 2-band grid's (with them a 3-band first bounce weights the unlit surfaces' occluders
    // more, voxel::SCENE_OCCLUDER_WEIGHT_3, decision 0039). A 3-band grid's pyramid has
    // planes (config::pyramid_plane_cos, decision 0027), and the probe hierarchy's 3-band
    // grids hand over further out (config::probe_bounds, decision 0024): there bands 0–1
    // differ a little.
    let scene = common::cornell();
    let full = Tuning { probes: false, ..Tuning::default() };
    let bands = |b, t| Lpv::with_tuning(Config { bands: b, ..config(12, Transport::Gather) }, t).unwrap();
    let flat = Tuning { levels: 1, occlusion: false, ..full };
    let (two_flat, three_flat) = (bands(2, flat).compute(&scene).unwrap(), bands(3, flat).compute(&scene).unwrap());
    assert_eq!(two_flat.data, three_flat.data);
    assert_eq!(three_flat.band2.len(), three_flat.spec.cell_count() * 15);
    let (two_full, three_full) = (bands(2, full).compute(&scene).unwrap(), bands(3, full).compute(&scene).unwrap());
    let band0 = |g: &lpv::ShGrid| g.data.chunks_exact(4).map(|c| c[0] as f64).sum::<f64>();
    let r = band0(&three_full) / band0(&two_full);
    // Measured 0.938 (the more opaque unlit surfaces of decision 0039; within 5 % before).
    assert!(two_full.data != three_full.data && (r - 1.0).abs() < 0.1, "3-band full march's band 0: {r}");
    let two = bands(2, Tuning::default()).compute(&scene).unwrap();
    let three = bands(3, Tuning::default()).compute(&scene).unwrap();
    assert_ne!(two.data, two_full.data, "the probe hierarchy by default");
    let r = band0(&three) / band0(&two);
    // Measured 0.886 (within 10 % before decision 0039's occluder weight).
    assert!(two.data != three.data && (r - 1.0).abs() < 0.15, "3-band probes' band 0: {r} of the 2-band");
    assert!(two.band2.is_empty() && three.band2.len() == three.spec.cell_count() * 15);
    assert!(three.band2.iter().any(|&v| v != 0.0));
    // …and the read adds band 2: the irradiance somewhere differs.
    let (lo, hi) = scene.bounds();
    let p = (lo + hi) * 0.5;
    assert_ne!(two.irradiance(p, glam::Vec3::Y), three.irradiance(p, glam::Vec3::Y));
}

#[test]
fn the_gathered_band_0_is_never_negative_and_no_light_gives_a_zero_grid() {
    for (name, scene) in [("cornell", common::cornell()), ("random", common::random_scene(5, 200))] {
        let g = Lpv::new(config(12, Transport::Gather)).unwrap().compute(&scene).unwrap();
        assert!(g.data.chunks_exact(4).all(|c| c[0] >= 0.0), "{name}: a negative band 0");
        assert!(g.data.iter().any(|&v| v > 0.0), "{name}: no light gathered");
        assert!(g.stats.flux_per_step.is_empty(), "{name}: the gather has no steps");
        let dark = Scene::new(
            scene.triangles.clone(),
            vec![lpv::Light::Point { position: scene.bounds().1, intensity: glam::Vec3::ZERO }],
        )
        .unwrap();
        let z = Lpv::new(config(12, Transport::Gather)).unwrap().compute(&dark).unwrap();
        assert!(z.data.iter().all(|&v| v == 0.0), "{name}: light from a zero light");
    }
}

#[test]
fn occlusion_and_levels_change_the_gather_and_the_settings_are_checked() {
    let scene = common::cornell();
    let base = Lpv::new(config(12, Transport::Gather)).unwrap().compute(&scene).unwrap();
    let with = |t: Tuning| Lpv::with_tuning(config(12, Transport::Gather), t).unwrap().compute(&scene).unwrap();
    let open = with(Tuning { occlusion: false, ..Tuning::default() });
    let full = with(Tuning { probes: false, ..Tuning::default() });
    let flat = with(Tuning { levels: 1, probes: false, ..Tuning::default() });
    // Without opacity every ray sees through all geometry: more light everywhere (measured
    // 2.0× the band-0 sum on the Cornell box at 12³, RSM 256²).
    let sum = |g: &lpv::ShGrid| g.data.chunks_exact(4).map(|c| c[0] as f64).sum::<f64>();
    assert!(sum(&open) > 1.2 * sum(&base), "no occlusion {} vs {}", sum(&open), sum(&base));
    assert_ne!(flat.data, full.data, "the pyramid levels must matter to the full march");
    assert_ne!(full.data, base.data, "the probe hierarchy is not the full march");
    let e =
        Lpv::new(Config { directions: 12, ..Config::default() }).err().expect("12 directions are refused").to_string();
    assert!(e.contains("gather directions 12"), "{e}");
    // The probe hierarchy takes its geodesic tables' counts only; the full march any
    // multiple of 8.
    let e = Lpv::new(Config { directions: 64, ..Config::default() }).err().expect("64 probe directions").to_string();
    assert!(e.contains("gather directions 64") && e.contains("[8, 32, 128, 512]") && e.contains("probes=off"), "{e}");
    assert!(Lpv::with_tuning(
        Config { directions: 64, ..Config::default() },
        Tuning { probes: false, ..Tuning::default() }
    )
    .is_ok());
    let e = Lpv::with_tuning(Config::default(), Tuning { levels: 5, ..Tuning::default() })
        .err()
        .expect("5 levels are refused")
        .to_string();
    assert!(e.contains("gather levels 5"), "{e}");
    for (bad, words) in [
        (Config { bands: 4, ..Config::default() }, "bands 4"),
        (Config { bands: 3, transport: Transport::Directional, ..Config::default() }, "only the gather"),
    ] {
        let e = Lpv::new(bad).err().expect("invalid bands are refused").to_string();
        assert!(e.contains(words), "{e}");
    }
}

/// Walls in planes x = const (grid cells) covering the whole cross-section of a 12 × 8 × 8
/// grid of unit cells, as RSM surfels, 4 × 4 per cell of area 1/16 m² each: `(x, normal
/// sign along x, radiance)`, radiance `None` for a wall that occludes but emits nothing
/// (surfels without a VPL), otherwise a flux giving it a uniform radiance `l` W/m²/sr
/// (Lambertian: Φ = π·l·A). Injected at the gather's VPL offset and gathered along 256
/// directions on one level, so that every ray stays on the level-0 cells, whose planes are
/// exact. Returns the grid and the gathered SH (the twin's, 2 bands).
fn walls(ws: &[(f32, f32, Option<f32>)], planes: bool) -> (lpv::GridSpec, Vec<f32>) {
    let (spec, out, _) = walls_gathered(ws, planes, 2, Device::Cpu);
    (spec, out)
}

/// [`walls`] gathered with `bands` bands on `device` (the twin or the OpenCL pipeline's
/// gather stage): the grid, bands 0–1 (12 floats per cell) and band 2 (15 per cell,
/// `[ch·5 + k − 4]`; empty with 2 bands).
fn walls_gathered(
    ws: &[(f32, f32, Option<f32>)],
    planes: bool,
    bands: u32,
    device: Device,
) -> (lpv::GridSpec, Vec<f32>, Vec<f32>) {
    use lpv::rsm::RsmTexels;
    let spec = lpv::GridSpec::new([12, 8, 8], glam::Vec3::ZERO, 1.0).unwrap();
    let (mut pos_area, mut nrm_flag, mut flux) = (Vec::new(), Vec::new(), Vec::new());
    let a = 1.0 / 16.0;
    for &(x0, sign, l) in ws {
        for j in 0..32 {
            for k in 0..32 {
                let (y, z) = ((j as f32 + 0.5) / 4.0, (k as f32 + 0.5) / 4.0);
                pos_area.push([x0, y, z, a]);
                nrm_flag.push([sign, 0.0, 0.0, if l.is_some() { 1.0 } else { 0.0 }]);
                let phi = std::f32::consts::PI * l.unwrap_or(0.0) * a;
                flux.push([phi, phi, phi, 0.0]);
            }
        }
    }
    let rsm = RsmTexels { pos_area, nrm_flag, flux };
    let inj =
        lpv::cpu::inject::inject(&rsm, &spec, &lpv::propagate::Padded::new(&spec), lpv::inject::VPL_OFFSET_GATHER);
    let planar = if planes { lpv::sh::GATHER_PLANAR } else { 2.0 };
    let g =
        lpv::gather::GatherParams { directions: 256, levels: 1, occlusion: true, planar, bands, ..Default::default() };
    let (out, band2) = match device {
        Device::OpenCl => common::opencl().gather(&spec, &inj, &[], &g).unwrap(),
        _ => lpv::cpu::gather::gather(&[spec], &[(&inj.cur, &inj.occ, None)], &g).unwrap().remove(0),
    };
    (spec, out, band2)
}

#[test]
fn a_lit_wall_is_gathered_with_its_exact_radiance_in_front_and_nothing_behind() {
    // In front of a uniformly lit wall, every ray that hits the wall sees its radiance l
    // exactly once (planar emission where the ray crosses the plane; coverage 1), so a cell
    // gathers Σ l·S_k(−u)·4π/D over the table's directions u whose ray from its centre meets
    // the wall inside the grid: exact up to f32 rounding. Behind it, even from the cell next
    // to the wall's own (wall at x = 4.3 in cell 4, whose centre 4.5 is in front; cell 3's
    // centre 3.5 behind), nothing comes through.
    let l = 2.0f32;
    let (x0, dirs) = (4.3f32, lpv::gather::directions(256));
    let (spec, out) = walls(&[(x0, 1.0, Some(l))], true);
    for x in 4..11 {
        let o = [x as f32 + 0.5, 4.5, 4.5];
        let mut want = [0f64; 4];
        for d in dirs.chunks_exact(lpv::gather::DIRECTION_FLOATS) {
            let t = (x0 - o[0]) / d[0];
            let (y, z) = (o[1] + t * d[1], o[2] + t * d[2]);
            if d[0] < 0.0 && (0.0..=8.0).contains(&y) && (0.0..=8.0).contains(&z) {
                for k in 0..4 {
                    want[k] += (l * d[4 + k]) as f64;
                }
            }
        }
        let i = spec.index(x, 4, 4) * 12;
        for k in 0..4 {
            let tol = 1e-4 * want[0] + 1e-6;
            assert!(
                (out[i + k] as f64 - want[k]).abs() <= tol,
                "x = {x}, coefficient {k}: {} vs {}",
                out[i + k],
                want[k]
            );
        }
        assert!(
            want[0] > 0.1 * (l * std::f32::consts::PI.sqrt()) as f64,
            "x = {x}: the wall must fill a good part of the hemisphere"
        );
    }
    for x in 0..4 {
        let i = spec.index(x, 4, 4) * 12;
        assert!(out[i] <= 1e-6, "x = {x} behind the wall gathers c0 {}", out[i]);
    }
}

/// The real spherical harmonic `Y_l^m` (l ≤ 2) at unit `w`, from its standard definition
/// (written here, independently of `lpv::sh`): `K_l^m·P_l^|m|(cos θ)` times `√2·cos(mφ)`
/// (m > 0), `√2·sin(|m|φ)` (m < 0) or 1 (m = 0), with `K_l^m = √((2l+1)/(4π)·(l−|m|)!/(l+|m|)!)`
/// and the associated Legendre functions `P_l^m` carrying the Condon–Shortley phase
/// `(−1)^m`; θ from +z, φ from +x towards +y. Coefficient `k = l² + l + m`: with this
/// phase, band 1 is the library's `S1 = −c·y, S2 = c·z, S3 = −c·x` (checked against the
/// gather's direction table in the test below) and band 2 its `S4..S8` (`m = −2..2`).
fn real_sh(l: u32, m: i32, w: [f64; 3]) -> f64 {
    use std::f64::consts::{PI, SQRT_2};
    let [x, y, z] = w;
    let (cos_t, sin_t, phi) = (z, (x * x + y * y).sqrt(), y.atan2(x));
    let am = m.unsigned_abs();
    let legendre = match (l, am) {
        (0, 0) => 1.0,
        (1, 0) => cos_t,
        (1, 1) => -sin_t,
        (2, 0) => 0.5 * (3.0 * cos_t * cos_t - 1.0),
        (2, 1) => -3.0 * cos_t * sin_t,
        (2, 2) => 3.0 * sin_t * sin_t,
        _ => unreachable!("l ≤ 2, |m| ≤ l"),
    };
    let factorial = |n: u32| (1..=n).product::<u32>() as f64;
    let k = ((2 * l + 1) as f64 / (4.0 * PI) * factorial(l - am) / factorial(l + am)).sqrt();
    match m.cmp(&0) {
        std::cmp::Ordering::Greater => SQRT_2 * k * (m as f64 * phi).cos() * legendre,
        std::cmp::Ordering::Less => SQRT_2 * k * (am as f64 * phi).sin() * legendre,
        std::cmp::Ordering::Equal => k * legendre,
    }
}

/// `Y_k` (k = l² + l + m, 0..8) at unit `w`: [`real_sh`].
fn sh_k(k: usize, w: [f64; 3]) -> f64 {
    let l = (k as f64).sqrt() as u32;
    real_sh(l, k as i32 - (l * l + l) as i32, w)
}

on_each_device! {
    /// The 3-band gather's band 2 in front of the uniformly lit wall of
    /// `a_lit_wall_is_gathered_with_its_exact_radiance_in_front_and_nothing_behind`: each cell
    /// gathers `Σ l·Y_k(−u)·4π/D` (k = 4..8) over the directions `u` whose ray meets the wall
    /// inside the grid, with `Y_k` the test's own band-2 basis ([`real_sh`]), in every channel.
    fn a_lit_wall_is_gathered_with_its_exact_band_2_radiance_in_front(device: Device) {
        let l = 2.0f64;
        let (x0, dirs) = (4.3f32, lpv::gather::directions(256));
        let w = 4.0 * std::f64::consts::PI / 256.0;
        // The convention check: the table's weights of bands 0–1 are Y_k(−u)·4π/D of real_sh.
        for d in dirs.chunks_exact(lpv::gather::DIRECTION_FLOATS) {
            let minus_u = [-d[0] as f64, -d[1] as f64, -d[2] as f64];
            for k in 0..4 {
                let want = sh_k(k, minus_u) * w;
                assert!(
                    (d[4 + k] as f64 - want).abs() <= 1e-6 * w,
                    "direction {:?}: Y_{k} {} vs {want}",
                    &d[..3],
                    d[4 + k]
                );
            }
        }
        let (spec, out, band2) = walls_gathered(&[(x0, 1.0, Some(l as f32))], true, 3, device);
        assert_eq!(band2.len(), spec.cell_count() * 15);
        for x in 4..11 {
            let o = [x as f32 + 0.5, 4.5, 4.5];
            let mut want = [0f64; 9];
            for d in dirs.chunks_exact(lpv::gather::DIRECTION_FLOATS) {
                let t = (x0 - o[0]) / d[0];
                let (y, z) = (o[1] + t * d[1], o[2] + t * d[2]);
                if d[0] < 0.0 && (0.0..=8.0).contains(&y) && (0.0..=8.0).contains(&z) {
                    let minus_u = [-d[0] as f64, -d[1] as f64, -d[2] as f64];
                    for (k, v) in want.iter_mut().enumerate() {
                        *v += l * sh_k(k, minus_u) * w;
                    }
                }
            }
            let tol = 1e-4 * want[0] + 1e-6;
            let cell = spec.index(x, 4, 4);
            let c0 = out[cell * 12] as f64;
            assert!((c0 - want[0]).abs() <= tol, "{device:?} x = {x}: band 0 {c0} vs {}", want[0]);
            for ch in 0..3 {
                for k in 4..9 {
                    let got = band2[cell * 15 + ch * 5 + k - 4] as f64;
                    assert!(
                        (got - want[k]).abs() <= tol,
                        "{device:?} x = {x}, channel {ch}, coefficient {k}: {got} vs {}",
                        want[k]
                    );
                }
            }
            // Band 2 of a wall to one side is not small: coefficient 6 (3z² − 1, z along the
            // wall) and 8 (x² − y²) carry the wall's shape.
            assert!(want[6].abs() > 1e-3 * want[0] && want[8].abs() > 1e-3 * want[0], "x = {x}: {want:?}");
        }
    }
}

#[test]
fn a_cell_centre_behind_a_wall_in_its_own_cell_sees_nothing_through_it() {
    // A lit wall at x = 8.3 facing −x and an unlit wall (occluder only) at x = 4.7: cell 4's
    // centre (4.5) lies behind the unlit wall, which crosses its own cell. With planes the
    // start cell blocks where the ray crosses that wall: nothing arrives. Without them (the
    // volume model: the start cell never occludes) the light of the lit wall leaks in:
    // measured 0.70 of the c0 between the walls (cell 5) in cell 4.
    let ws = [(8.3f32, -1.0, Some(2.0f32)), (4.7, 1.0, None)];
    let (spec, out) = walls(&ws, true);
    let (_, vol) = walls(&ws, false);
    let c0 = |g: &[f32], x| g[spec.index(x, 4, 4) * 12];
    assert!(c0(&out, 5) > 1.0, "between the walls: c0 {}", c0(&out, 5));
    for x in 0..5 {
        assert!(c0(&out, x) <= 1e-6, "x = {x} behind the unlit wall: c0 {}", c0(&out, x));
    }
    assert!(c0(&vol, 4) > 0.3 * c0(&out, 5), "the volume model was expected to leak into cell 4: {}", c0(&vol, 4));
}

#[test]
fn scene_occluders_fade_out_continuously_as_rsm_surfels_cover_a_cell() {
    // One cell whose scene-triangle occluders are S; its RSM surfels cover a share t of
    // them (occluders t·S). The record's opacity tensor is t·S + w·max(0, 1 − g·t)·S
    // (w = SCENE_OCCLUDER_WEIGHT, g = SCENE_OCCLUDER_COVERAGE_GAIN): w·S with no surfel,
    // the surfels' alone from t = 1/g on, and no jump anywhere (a moving light's surfels
    // entering a cell used to switch it from w·S to t·S at once: a flicker pop).
    use lpv::sh::{OCC_FLOATS, RECORD_FLOATS};
    let spec = lpv::GridSpec::new([1, 1, 1], glam::Vec3::ZERO, 1.0).unwrap();
    let pad = lpv::propagate::Padded::new(&spec);
    let cur = vec![0f32; 15 * pad.pc];
    let s: [f32; OCC_FLOATS] = [0.5, 0.25, 0.125, 0.1, 0.05, 0.02, 0.0, 0.0, 0.0];
    let (w, g) = (lpv::voxel::SCENE_OCCLUDER_WEIGHT, lpv::voxel::SCENE_OCCLUDER_COVERAGE_GAIN);
    let mut prev: Option<f32> = None;
    for k in 0..=400 {
        let t = k as f32 / 400.0;
        let occ: Vec<f32> = s.iter().map(|v| v * t).collect();
        let r = lpv::cpu::gather::prep(&spec, &cur, &occ, Some(&s), true, 2.0, w);
        assert_eq!(r.len(), RECORD_FLOATS);
        let want = t + w * (1.0 - g * t).max(0.0);
        for j in 0..6 {
            assert!(
                (r[9 + j] - want * s[j]).abs() <= 1e-6,
                "t = {t}: tensor[{j}] {} against {}",
                r[9 + j],
                want * s[j]
            );
        }
        let xx = r[9];
        if let Some(p) = prev {
            assert!((xx - p).abs() <= s[0] * (1.0 + w * g) / 400.0 + 1e-6, "t = {t}: jump {p} → {xx}");
        }
        prev = Some(xx);
        if t == 0.0 {
            assert_eq!(xx, w * s[0], "no surfel: the scene's occluders times w");
        }
        if t >= 1.0 / g + 1e-3 {
            assert_eq!(xx, occ[0], "t = {t}: covered, the surfels' alone");
        }
    }
}

/// Large grids run on OpenCL in both work-item layouts (a regression: the probe rays' row
/// copy once ran with the device's own work-group size and overflowed PoCL's stack at 48
/// and 64 cells), and agree with each other bit for bit.
#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn large_grids_compute_on_opencl_in_both_layouts() {
    let scene = common::cornell();
    for cells in [48, 64] {
        let c = Config { device: Device::OpenCl, rsm_resolution: 128, ..config(cells, Transport::Gather) };
        let grids: Vec<lpv::ShGrid> = [lpv::KernelLayout::Lanes16, lpv::KernelLayout::Scalar]
            .into_iter()
            .map(|kernel_layout| {
                Lpv::with_tuning(c, Tuning { kernel_layout, ..Tuning::default() }).unwrap().compute(&scene).unwrap()
            })
            .collect();
        assert!(grids[0].data.iter().any(|&v| v > 0.0), "{cells} cells: light gathered");
        assert!(grids[0].data == grids[1].data && grids[0].band2 == grids[1].band2, "{cells} cells: layouts differ");
    }
}

/// A floor lit by a spot light (x from 0.2 to 1), and, `with_box`, a thick unlit box that
/// spans the floor's depth beside the lit patch (x from −0.15 to 0.15, 1.2 tall): the box
/// hides the lit floor from the space on its −x side, whose cells (below its top, which
/// emits upwards only) see no lit surface.
fn wall_box(with_box: bool) -> Scene {
    use lpv::scene::shapes::{closed_box, quad};
    let albedo = glam::Vec3::splat(0.7);
    let mut triangles = quad(1, 0.0, [-1.0, -1.0], [1.0, 1.0], albedo).to_vec();
    if with_box {
        triangles.extend(closed_box(glam::Vec3::new(-0.15, 0.0, -1.0), glam::Vec3::new(0.15, 1.2, 1.0), albedo));
    }
    let lights = vec![lpv::Light::Spot {
        position: glam::Vec3::new(0.6, 1.5, 0.0),
        direction: glam::Vec3::NEG_Y,
        cutoff_deg: 15.0,
        intensity: glam::Vec3::splat(10.0),
    }];
    Scene { triangles, lights, camera: None, report: Default::default() }
}

on_each_device! {
    fn an_unlit_box_stops_the_light_behind_it(device: Device) {
        // On the box's −x side the exact radiance is 0: each cell's band 0 there is light that
        // came through the box's unlit faces, whose occluders are the scene triangles' alone
        // (weighted by voxel::SCENE_OCCLUDER_WEIGHT_3: a 24-cell grid has 3 bands). Its share
        // of what the same cells gather without the box: measured 0.280 at the weight 0.25
        // of decision 0003, 0.072 at decision 0039's 0.6 (0.004 at 1).
        let band0 = |with_box: bool| -> f64 {
            // The same grid for both scenes: fitted to the scene with the box.
            let (lo, hi) = (glam::Vec3::new(-1.0, 0.0, -1.0), glam::Vec3::new(1.0, 1.2, 1.0));
            let grid = GridPlacement::FitBounds { min: lo, max: hi, cells: 24 };
            let c = Config { grid, device, ..Config::default() };
            let g = Lpv::new(c).unwrap().compute(&wall_box(with_box)).unwrap();
            assert!(!g.band2.is_empty(), "a 24-cell grid of the probe hierarchy has 3 bands");
            let s = g.spec;
            let [nx, ny, nz] = s.dims.map(|d| d as usize);
            let mut sum = 0f64;
            for z in 0..nz {
                for y in 0..ny {
                    for x in 0..nx {
                        let p = s.cell_centre(x, y, z);
                        if p.x < -0.3 && (0.1..1.0).contains(&p.y) && p.z.abs() < 0.7 {
                            sum += (0..3).map(|ch| g.data[s.index(x, y, z) * 12 + 4 * ch] as f64).sum::<f64>();
                        }
                    }
                }
            }
            sum
        };
        let (open, behind) = (band0(false), band0(true));
        let ratio = behind / open;
        eprintln!("{device:?}: band 0 behind the box over the same cells without it {ratio:.4}");
        assert!(open > 0.0 && ratio <= 0.1, "behind the box over without it: {ratio}");
    }
}
