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
fn a_3_band_grid_has_the_2_band_grid_as_its_bands_0_and_1() {
    // Band 2 is only an extra projection of the same march: bands 0–1 are bit-identical.
    let scene = common::cornell();
    let two = Lpv::new(config(12, Transport::Gather)).unwrap().compute(&scene).unwrap();
    let three = Lpv::new(Config { bands: 3, ..config(12, Transport::Gather) }).unwrap().compute(&scene).unwrap();
    assert_eq!(two.data, three.data);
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
    let flat = with(Tuning { levels: 1, ..Tuning::default() });
    // Without opacity every ray sees through all geometry: more light everywhere.
    let sum = |g: &lpv::ShGrid| g.data.chunks_exact(4).map(|c| c[0] as f64).sum::<f64>();
    assert!(sum(&open) > 1.2 * sum(&base), "no occlusion {} vs {}", sum(&open), sum(&base));
    assert_ne!(flat.data, base.data, "the pyramid levels must matter");
    let e =
        Lpv::new(Config { directions: 12, ..Config::default() }).err().expect("12 directions are refused").to_string();
    assert!(e.contains("gather directions 12"), "{e}");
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
/// exact. Returns the grid and the gathered SH.
fn walls(ws: &[(f32, f32, Option<f32>)], planes: bool) -> (lpv::GridSpec, Vec<f32>) {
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
    let g = lpv::gather::GatherParams {
        directions: 256,
        levels: 1,
        occlusion: true,
        planar,
        bands: 2,
        ..Default::default()
    };
    let (out, _) = lpv::cpu::gather::gather(&[spec], &[(&inj.cur, &inj.occ, None)], &g).unwrap().remove(0);
    (spec, out)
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

#[test]
fn a_cell_centre_behind_a_wall_in_its_own_cell_sees_nothing_through_it() {
    // A lit wall at x = 8.3 facing −x and an unlit wall (occluder only) at x = 4.7: cell 4's
    // centre (4.5) lies behind the unlit wall, which crosses its own cell. With planes the
    // start cell blocks where the ray crosses that wall: nothing arrives. Without them (the
    // volume model: the start cell never occludes) the light of the lit wall leaks in.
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
        let r = lpv::cpu::gather::prep(&spec, &cur, &occ, Some(&s), true, 2.0);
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
