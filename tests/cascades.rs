//! Cascaded grids (`Config::cascades`, `src/cascade.rs`): placement and snapping, the
//! gather across cascades (twin against OpenCL), the blended read and the output files.

mod common;

use glam::Vec3;
use lpv::cascade::{self, Anchors, BLEND_CELLS};
use lpv::config::CASCADE_PUSH;
use lpv::{
    output, Config, Device, GatherParams, GridPlacement, GridSpec, KernelLayout, Lpv, Read, Scene, ShGrid, Transport,
    TransportParams, Tuning,
};

/// The Cornell box with the camera inside it, looking at the back wall: the inner cascades
/// are centred ahead of it.
fn cornell_inside() -> Scene {
    let mut s = common::cornell();
    let cam = s.camera.as_mut().expect("the Cornell scene has a camera");
    cam.position = Vec3::new(0.1, 0.9, 0.6);
    cam.look_at = Vec3::new(-0.2, 0.8, -1.0);
    s
}

fn config(cells: u32, cascades: u32, device: Device) -> Config {
    Config {
        grid: GridPlacement::FitScene { cells },
        rsm_resolution: 128,
        directions: 32,
        cascades,
        device,
        ..Config::default()
    }
}

/// `config` with the march's work-item layout `march` (a lab setting).
fn with_layout(config: Config, march: KernelLayout) -> Lpv {
    Lpv::with_tuning(config, Tuning { kernel_layout: march, ..Tuning::default() }).unwrap()
}

/// The radiance SH of every cascade of a frame of `cfg` on the cascades `specs` with the
/// gather's stage parameters changed by `tweak` (what no configuration sets: the plain
/// march of every cascade to the scene's edge, volumes in the finest footprint), on the
/// CPU twin (`march` `None`) or on OpenCL with that work-item layout.
fn frame_with(
    scene: &Scene,
    cfg: Config,
    specs: &[GridSpec],
    tweak: impl Fn(&mut GatherParams),
    march: Option<KernelLayout>,
) -> Vec<Vec<f32>> {
    let t = Tuning::default();
    let views = lpv::rsm::frame_views(&scene.lights, scene.bounds(), cfg.rsm_resolution, t.rsm_blend);
    let TransportParams::Gather(mut g) = TransportParams::from_config(&cfg, &t, specs.last().unwrap()) else {
        panic!("the gather")
    };
    tweak(&mut g);
    let (p, res) = (TransportParams::Gather(g), cfg.rsm_resolution as usize);
    let f = match march {
        None => lpv::cpu::frame(&scene.triangles, &views, res, specs, &p, false, &mut Default::default()).unwrap(),
        Some(layout) => {
            let mut cl = common::opencl();
            cl.set_kernel_layout(layout);
            cl.frame(&scene.triangles, &views, res, specs, &p, false).unwrap()
        }
    };
    f.out
}

/// The plain march: every cascade marches to the scene's edge itself, no merged far field.
fn plain(g: &mut GatherParams) {
    g.merge = false;
}

fn outer(scene: &Scene, cells: u32) -> GridSpec {
    let (lo, hi) = scene.bounds();
    GridSpec::fit(lo, hi, cells).unwrap()
}

#[test]
fn cascades_nest_with_doubling_cells_on_the_next_ones_lattice() {
    let scene = cornell_inside();
    let o = outer(&scene, 16);
    let specs = cascade::place(&o, 16, 3, scene.camera.as_ref(), 0.25, &mut Anchors::default()).unwrap();
    assert_eq!(specs.len(), 3);
    assert_eq!(specs[2], o, "the outermost cascade is the fitted grid");
    for k in 0..2 {
        let (f, c) = (&specs[k], &specs[k + 1]);
        assert!((c.cell_size / f.cell_size - 2.0).abs() < 1e-6, "cascade {k}: cell {} vs {}", f.cell_size, c.cell_size);
        assert!(f.dims.iter().all(|&d| d % 2 == 0 && d <= 16), "cascade {k} dims {:?}", f.dims);
        let corner = (f.origin - c.origin) / c.cell_size;
        assert!((corner - corner.round()).abs().max_element() < 1e-4, "cascade {k} corner {corner} not on the lattice");
        assert!(
            f.origin.cmpge(c.origin - 1e-5).all() && f.max_corner().cmple(c.max_corner() + 1e-5).all(),
            "cascade {k} outside {}",
            k + 1
        );
    }
    // The finest cascade is centred near the camera pushed ahead (within a cell pair).
    let ext = specs[0].max_corner() - specs[0].origin;
    let want = cascade::target(scene.camera.as_ref(), 0.25, ext.max_element(), Vec3::ZERO);
    let centre = specs[0].origin + 0.5 * ext;
    let clamped = (want - centre).abs().max_element() > 2.0 * specs[0].cell_size;
    assert!(
        !clamped || !o.origin.cmplt(specs[0].origin).all(),
        "cascade 0 centre {centre} far from {want} without being clamped"
    );
}

#[test]
fn a_camera_creeping_a_hundredth_of_a_cell_per_frame_changes_no_grid_bit() {
    let mut scene = cornell_inside();
    let o = outer(&scene, 16);
    let c = config(16, 3, Device::Cpu);
    let fine = o.cell_size / 4.0;
    let mut lpv = Lpv::new(c).unwrap();
    let first = lpv.compute(&scene).unwrap();
    let mut anchors = Anchors::default();
    let start = cascade::place(&o, 16, 3, scene.camera.as_ref(), CASCADE_PUSH, &mut anchors).unwrap();
    let step = Vec3::new(0.6, 0.3, -0.7).normalize() * (fine / 100.0);
    for _ in 0..99 {
        let cam = scene.camera.as_mut().unwrap();
        cam.position += step;
        cam.look_at += step;
        let now = cascade::place(&o, 16, 3, scene.camera.as_ref(), CASCADE_PUSH, &mut anchors).unwrap();
        assert_eq!(now, start, "a cascade moved after less than one cell of camera motion");
    }
    // The frame after 99 such moves (0.99 of the finest cell) is the first one, bit for bit.
    let last = lpv.compute(&scene).unwrap();
    assert_eq!(last.spec, first.spec);
    for (a, b) in first.cascades().iter().zip(last.cascades()) {
        assert!(
            a.data.iter().zip(&b.data).all(|(x, y)| x.to_bits() == y.to_bits()),
            "cascade at {} changed",
            a.spec.origin
        );
    }
    // Moving on past the hysteresis moves the finest cascade (by whole cells of the next).
    for _ in 0..400 {
        let cam = scene.camera.as_mut().unwrap();
        cam.position += step * 2.0;
        cam.look_at += step * 2.0;
    }
    let moved = cascade::place(&o, 16, 3, scene.camera.as_ref(), CASCADE_PUSH, &mut anchors).unwrap();
    assert_ne!(moved[0].origin, start[0].origin, "the finest cascade never follows the camera");
    let shift = (moved[0].origin - start[0].origin) / (2.0 * fine);
    assert!((shift - shift.round()).abs().max_element() < 1e-3, "moved by {shift} of the next cascade's cells");
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn the_cascaded_gather_twin_matches_opencl_bit_for_bit() {
    let scene = cornell_inside();
    // The frames' merged far field (32, 32 and 128 directions here), through Lpv::compute.
    let cfg = config(12, 3, Device::Cpu);
    let b = Lpv::new(cfg).unwrap().compute(&scene).unwrap();
    let dirs: Vec<u32> = b.cascades().iter().map(|g| g.stats.gather_directions).collect();
    assert_eq!(dirs, vec![32, 32, 128]);
    // Both work-item layouts of the march (the cascades' level corners are not 0 here).
    for march in [KernelLayout::Scalar, KernelLayout::Lanes16] {
        let a = with_layout(Config { device: Device::OpenCl, ..cfg }, march).compute(&scene).unwrap();
        assert_eq!(a.cascades().len(), 3);
        for (k, (x, y)) in a.cascades().iter().zip(b.cascades()).enumerate() {
            let what = format!("{march:?}, cascade {k}");
            assert_eq!(x.spec, y.spec, "{what}");
            assert_eq!(x.stats.injected_flux, y.stats.injected_flux, "{what}: injected flux");
            let diff = common::differing_bits(&x.data, &y.data);
            assert_eq!(diff, 0, "{what}: {diff} of {} values differ between OpenCL and the twin", x.data.len());
            assert!(x.data.iter().any(|&v| v > 0.0), "{what} holds no light");
        }
    }
    // The stage's other marches: every cascade to the scene's edge (the merged far field's
    // reference), and that with rotated directions (each cascade its own rows' rotations).
    let specs = cascade::specs_for(&cfg, &scene).unwrap();
    let rotated = |g: &mut GatherParams| {
        g.merge = false;
        g.rotation = true;
    };
    for (name, tweak) in [("plain", &plain as &dyn Fn(&mut GatherParams)), ("plain, rotated", &rotated)] {
        let twin = frame_with(&scene, cfg, &specs, tweak, None);
        for march in [KernelLayout::Scalar, KernelLayout::Lanes16] {
            let cl = frame_with(&scene, cfg, &specs, tweak, Some(march));
            for (k, (x, y)) in cl.iter().zip(&twin).enumerate() {
                let diff = common::differing_bits(x, y);
                assert_eq!(
                    diff,
                    0,
                    "{name}, {march:?}, cascade {k}: {diff} of {} values differ between OpenCL and the twin",
                    x.len()
                );
                assert!(x.iter().any(|&v| v > 0.0), "{name}, cascade {k} holds no light");
            }
        }
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn sixty_four_cell_cascades_run_on_opencl_and_match_the_twin() {
    // Regression: with 3 cascades of 64 cells PoCL chose work-groups of thousands of
    // gather16 work-items and overflowed its thread stack ("stack smashing detected").
    let scene = common::cornell();
    let c = Config {
        grid: GridPlacement::FitScene { cells: 64 },
        rsm_resolution: 64,
        directions: 8,
        cascades: 3,
        ..Config::default()
    };
    let b = Lpv::new(Config { device: Device::Cpu, ..c }).unwrap().compute(&scene).unwrap();
    for march in [KernelLayout::Scalar, KernelLayout::Lanes16] {
        let a = with_layout(Config { device: Device::OpenCl, ..c }, march).compute(&scene).unwrap();
        for (k, (x, y)) in a.cascades().iter().zip(b.cascades()).enumerate() {
            assert_eq!(x.spec.dims, y.spec.dims);
            let diff = common::differing_bits(&x.data, &y.data);
            assert_eq!(
                diff, 0,
                "{march:?} cascade {k} ({:?}): {diff} values differ between OpenCL and the twin",
                x.spec.dims
            );
        }
    }
}

/// Band 0 of every cell of cascade `k`, summed.
fn band0_sum(g: &ShGrid, k: usize) -> f64 {
    band0_sum_rows(g, k, |_| true)
}

/// [`band0_sum`] over the cells of cascade `k` whose row (y index) passes `keep`.
fn band0_sum_rows(g: &ShGrid, k: usize, keep: impl Fn(usize) -> bool) -> f64 {
    let c = g.cascades()[k];
    let [dx, dy, _] = c.spec.dims.map(|d| d as usize);
    c.data
        .chunks_exact(12)
        .enumerate()
        .filter(|(i, _)| keep((i / dx) % dy))
        .map(|(_, v)| v[0] as f64 + v[4] as f64 + v[8] as f64)
        .sum()
}

/// The cascades `specs` holding `outs` (finest first) as one grid with its coarser ones.
fn as_grid(specs: &[GridSpec], outs: Vec<Vec<f32>>) -> ShGrid {
    let mut all: Vec<ShGrid> =
        specs.iter().zip(outs).map(|(&spec, data)| ShGrid { data, ..ShGrid::zeros(spec) }).collect();
    let mut g = all.remove(0);
    g.coarser = all;
    g
}

/// The twin frames of `cfg` for `scene` with the merged far field and without it, the
/// gather's stage parameters changed by `tweak` in both.
fn merged_and_plain(scene: &Scene, cfg: Config, tweak: impl Fn(&mut GatherParams)) -> (ShGrid, ShGrid) {
    let specs = cascade::specs_for(&cfg, scene).unwrap();
    let merged = frame_with(scene, cfg, &specs, &tweak, None);
    let plain = frame_with(
        scene,
        cfg,
        &specs,
        |g| {
            tweak(g);
            plain(g);
        },
        None,
    );
    (as_grid(&specs, merged), as_grid(&specs, plain))
}

#[test]
fn the_merged_far_field_brings_the_light_the_rays_would_march_to() {
    // The frames' directions (32, 32, 128): merged, each finer cascade reads the coarser
    // one's far part past 2·switch instead of marching there itself. The light its cells
    // receive stays within the interpolation's error of the plain march's.
    let scene = cornell_inside();
    let (merged, plain) = merged_and_plain(&scene, config(12, 3, Device::Cpu), |_| ());
    for k in 0..3 {
        let r = band0_sum(&merged, k) / band0_sum(&plain, k);
        eprintln!("cascade {k}: merged over plain band 0 {r:.4}");
        if k == 2 {
            // The outermost reads no far field: the same rays, split and summed as t1·far.
            assert!((r - 1.0).abs() < 1e-4, "cascade {k}: {r}");
        } else {
            // Measured on this frame (3 cascades of 12 cells, RSM 128², 32 directions):
            // 1.005 (cascade 0) and 1.014 (cascade 1).
            assert!((r - 1.0).abs() < 0.1, "cascade {k}: {r}");
        }
    }
    // The merged march of the outermost cascade is the plain one up to rounding.
    let (a, b) = (&merged.cascades()[2].data, &plain.cascades()[2].data);
    let worst = a.iter().zip(b.iter()).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
    let peak = b.iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(worst <= 1e-4 * peak, "outermost cascade: merged differs by {worst} (peak {peak})");
}

#[test]
fn far_field_sizes_and_the_rotations_limits_are_checked() {
    // 128³ cells × 4096 directions × 3 floats does not fit the kernels' int indices.
    let big = GridSpec::new([128, 128, 128], Vec3::ZERO, 1.0).unwrap();
    let g = GatherParams { directions: 4096, merge: true, ..Default::default() };
    let e = lpv::gather::check_far_field(&[big, big], &g).expect_err("too large a far field").to_string();
    assert!(e.contains("cascade 0") && e.contains("4096 directions"), "{e}");
    assert!(
        lpv::gather::check_far_field(&[big, big], &GatherParams { merge: false, ..g }).is_ok(),
        "no far field without the merge"
    );
    // Rotated directions: the plain march with 2 bands only, refused by the lab's settings
    // and by the gather's own check.
    let rotated = Tuning { rotate_directions: true, ..Tuning::default() };
    let e = Lpv::with_tuning(config(12, 3, Device::Cpu), rotated).err().expect("rotation with cascades").to_string();
    assert!(e.contains("rotated directions with 3 cascades") && e.contains("merged far field"), "{e}");
    let e = Lpv::with_tuning(Config { bands: 3, ..config(12, 1, Device::Cpu) }, Tuning { probes: false, ..rotated })
        .err()
        .expect("rotation with 3 bands")
        .to_string();
    assert!(e.contains("rotated directions with 3 bands"), "{e}");
    // One grid: no far field to merge, but the probe hierarchy's nested tables are not
    // rotated: the full march only.
    let e = Lpv::with_tuning(config(12, 1, Device::Cpu), rotated).err().expect("rotation with probes").to_string();
    assert!(e.contains("rotated directions with the probe hierarchy") && e.contains("probes=off"), "{e}");
    let rotated_full = Tuning { probes: false, ..rotated };
    assert!(Lpv::with_tuning(config(12, 1, Device::Cpu), rotated_full).is_ok(), "one grid: no far field to merge");
    let small = GridSpec::new([8, 8, 8], Vec3::ZERO, 1.0).unwrap();
    let r = GatherParams { directions: 32, merge: true, rotation: true, bands: 2, ..Default::default() };
    assert!(lpv::gather::check_far_field(&[small, small], &r).is_err(), "rotation with the merged far field");
    assert!(
        lpv::gather::check_far_field(&[small, small], &GatherParams { merge: false, ..r }).is_ok(),
        "rotation with the plain march"
    );
    assert!(lpv::gather::check_far_field(&[small], &r).is_ok(), "one grid merges nothing");
    assert!(lpv::gather::check_far_field(&[small], &GatherParams { bands: 3, ..r }).is_err(), "rotation with band 2");
}

#[test]
fn one_cascade_is_the_single_grid_and_propagation_refuses_cascades() {
    let scene = common::cornell();
    let one = Lpv::new(config(12, 1, Device::Cpu)).unwrap().compute(&scene).unwrap();
    assert!(one.coarser.is_empty());
    assert_eq!(one.spec, outer(&scene, 12));
    let bad = Config { transport: Transport::Directional, ..config(12, 2, Device::Cpu) };
    let e = Lpv::new(bad).err().expect("directional propagation with 2 cascades must be refused").to_string();
    assert!(e.contains("cascades") && e.contains("directional"), "{e}");
    let e = Lpv::new(config(12, cascade::MAX_CASCADES + 1, Device::Cpu)).err().expect("too many cascades").to_string();
    assert!(e.contains("cascades"), "{e}");
}

#[test]
fn every_cascade_sees_the_light_inside_it_and_the_far_field_reaches_the_finest() {
    let scene = cornell_inside();
    let g = Lpv::new(config(12, 3, Device::Cpu)).unwrap().compute(&scene).unwrap();
    let all = g.cascades();
    // The outermost holds every VPL; each inner one counts those outside it.
    assert_eq!(all[2].stats.vpls_outside, 0);
    assert!(all[0].stats.vpls_outside > 0, "the finest cascade should not contain the whole box");
    for w in all.windows(2) {
        assert!(
            w[0].stats.injected_flux[1] <= w[1].stats.injected_flux[1] * (1.0 + 1e-6),
            "finer cascade holds more flux"
        );
    }
    // The far field: the finest cascade's mean radiance is within 2× the outer grid's read at
    // the same points (it would be a small fraction if light outside it were lost). Measured
    // 0.91 (Cornell box, camera inside, 3 cascades of 12 cells, RSM 128², 32 directions).
    let (mut fine, mut coarse) = (0f64, 0f64);
    let s = &all[0].spec;
    for z in 0..s.dims[2] as usize {
        for y in 0..s.dims[1] as usize {
            for x in 0..s.dims[0] as usize {
                let p = s.cell_centre(x, y, z);
                fine += all[0].coeffs(x, y, z)[1][0] as f64;
                coarse += all[2].radiance_at(p)[1][0] as f64;
            }
        }
    }
    let r = fine / coarse;
    eprintln!("finest cascade band 0 over the outer grid's at its centres: {r:.3}");
    assert!((0.5..=2.0).contains(&r), "ratio {r}");
}

/// The long room (`scenes/long_room_spot.json`) with the inner cascades pushed far ahead of
/// the camera: both inner cascades then start at the same plane inside the outer one, and
/// the lit floor under the spot lies behind that plane, in the outer cascade only.
fn long_room() -> Scene {
    let p = common::repo().join("scenes/long_room_spot.json");
    Scene::from_json(&p).expect("scenes/long_room_spot.json loads")
}

#[test]
fn a_ray_leaving_two_cascades_through_a_shared_face_continues_in_the_outer_one() {
    let scene = long_room();
    // The inner cascades pushed further ahead of the camera than frames place them (push
    // 0.75 of their extent, CASCADE_PUSH is 0.5): the stage runs on the given placement.
    let c = config(16, 3, Device::Cpu);
    let specs =
        cascade::place(&outer(&scene, 16), 16, 3, scene.camera.as_ref(), 0.75, &mut Anchors::default()).unwrap();
    let g = as_grid(&specs, frame_with(&scene, c, &specs, |_| (), None));
    let all = g.cascades();
    let (f, m) = (&all[0].spec, &all[1].spec);
    assert!(
        (f.origin.x - m.origin.x).abs() < 1e-4 && m.origin.x > all[2].spec.origin.x + 1e-3,
        "the placement this test needs: cascades 0 and 1 share their min-x face inside cascade 2 ({} {} {})",
        f.origin,
        m.origin,
        all[2].spec.origin
    );
    // Light from beyond the shared face reaches the finest cascade as it reaches the outer
    // one: the finest cascade's band 0 summed over its cells is close to the outer grid's
    // read at the same centres (measured on this placement, 3 cascades of 16 cells, RSM 128²,
    // 32 directions: 0.56× when such rays stopped at the face, 0.76× since).
    let (mut fine, mut coarse) = (0f64, 0f64);
    for z in 0..f.dims[2] as usize {
        for y in 0..f.dims[1] as usize {
            for x in 0..f.dims[0] as usize {
                fine += all[0].coeffs(x, y, z)[1][0] as f64;
                coarse += all[2].radiance_at(f.cell_centre(x, y, z))[1][0] as f64;
            }
        }
    }
    let r = fine / coarse;
    eprintln!("finest cascade band 0 over the outer grid's at its centres: {r:.3}");
    assert!((0.7..=1.4).contains(&r), "ratio {r}");
    // The read: a floor point a cell beyond the shared face is read from the outer cascade
    // (not from the finest one's border cells), a point past the blend band inside the
    // finest cascade from the finest.
    let outer = &all[2].spec;
    let (y, z) = (0.5 * (f.origin.y + f.max_corner().y), 0.5 * (f.origin.z + f.max_corner().z));
    let beyond = Vec3::new(f.origin.x - f.cell_size, y, z);
    assert_eq!(cascade::blend_weight(f, outer, beyond), 0.0);
    assert_eq!(cascade::blend_weight(m, outer, beyond), 0.0);
    assert_eq!(g.cascade_at(beyond, Vec3::Y, 0.0), 2);
    let inside = Vec3::new(f.origin.x + (BLEND_CELLS + 1.0) * f.cell_size, y, z);
    assert_eq!(g.cascade_at(inside, Vec3::Y, 0.0), 0);
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn cascades_sharing_a_face_twin_matches_opencl_bit_for_bit() {
    // The placement of `a_ray_leaving_two_cascades_through_a_shared_face_continues_in_the_outer_one`
    // (inner cascades pushed 0.75 of their extent ahead), on OpenCL against the twin.
    let scene = long_room();
    let c = config(16, 3, Device::Cpu);
    let specs =
        cascade::place(&outer(&scene, 16), 16, 3, scene.camera.as_ref(), 0.75, &mut Anchors::default()).unwrap();
    let twin = frame_with(&scene, c, &specs, |_| (), None);
    for march in [KernelLayout::Scalar, KernelLayout::Lanes16] {
        let a = frame_with(&scene, c, &specs, |_| (), Some(march));
        for (k, (x, y)) in a.iter().zip(twin.iter()).enumerate() {
            let diff = common::differing_bits(x, y);
            assert_eq!(diff, 0, "{march:?} cascade {k}: {diff} values differ between OpenCL and the twin");
        }
    }
}

#[test]
fn the_blended_read_is_continuous_across_a_cascade_border() {
    let scene = cornell_inside();
    let g = Lpv::new(config(12, 2, Device::Cpu)).unwrap().compute(&scene).unwrap();
    let (inner, next) = (&g.spec, &g.coarser[0].spec);
    // Walk along x through the inner cascade's border (where it lies inside the outer grid),
    // on a plane facing +y; the read must change by no more than the interior changes.
    let low_side = inner.origin.x > next.origin.x + 1e-4;
    let (start, end) = if low_side {
        (inner.origin.x - 2.0 * inner.cell_size, inner.origin.x + (BLEND_CELLS + 2.0) * inner.cell_size)
    } else {
        (inner.max_corner().x - (BLEND_CELLS + 2.0) * inner.cell_size, inner.max_corner().x + 2.0 * inner.cell_size)
    };
    let (y, z) = (0.5 * (inner.origin.y + inner.max_corner().y), 0.5 * (inner.origin.z + inner.max_corner().z));
    let n = 400;
    let e: Vec<f32> = (0..=n)
        .map(|i| {
            let x = start + (end - start) * i as f32 / n as f32;
            g.irradiance_at_surface(Vec3::new(x, y, z), Vec3::Y, 0.75, Read::default()).y
        })
        .collect();
    let steps: Vec<f32> = e.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
    let mut sorted = steps.clone();
    sorted.sort_by(f32::total_cmp);
    let (worst, typical) = (sorted[n - 1], sorted[n * 9 / 10]);
    let scale = e.iter().copied().fold(0f32, f32::max);
    eprintln!(
        "read along x across the border: largest step {worst:.3e}, 90th percentile {typical:.3e}, max {scale:.3e}"
    );
    // The seam criterion of the issue: no step more than 2× the walk's typical (90th
    // percentile) step. Measured: 1.1× blended; 3.4× with BLEND_CELLS = 0.01 (no blend).
    assert!(worst <= 2.0 * typical, "a jump of {worst} (typical step {typical}, max {scale}) at the cascade border");
    // Reading without blending would jump: the weight is 0 at the border, 1 inside.
    let inside = if low_side {
        inner.origin.x + (BLEND_CELLS + 1.0) * inner.cell_size
    } else {
        inner.max_corner().x - (BLEND_CELLS + 1.0) * inner.cell_size
    };
    assert_eq!(cascade::blend_weight(inner, next, Vec3::new(inside, y, z)), 1.0);
    let border =
        if low_side { inner.origin.x + 0.5 * inner.cell_size } else { inner.max_corner().x - 0.5 * inner.cell_size };
    assert_eq!(cascade::blend_weight(inner, next, Vec3::new(border, y, z)), 0.0);
}

#[test]
fn cascades_are_written_and_read_back_exactly() {
    let scene = cornell_inside();
    let g = Lpv::new(config(10, 3, Device::Cpu)).unwrap().compute(&scene).unwrap();
    let dir = tempfile::tempdir().unwrap();
    output::write_grid(&g, dir.path()).unwrap();
    for k in 0..3 {
        assert!(dir.path().join(output::cascade_exr_file(k)).exists(), "grid_c{k}.exr missing");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("grid.json")).unwrap()).unwrap();
    let cs = json["cascades"].as_array().expect("grid.json has cascades");
    assert_eq!(cs.len(), 3);
    for (c, grid) in cs.iter().zip(g.cascades()) {
        assert_eq!(c["dims"], serde_json::json!(grid.spec.dims));
        assert_eq!(c["cell_size"].as_f64().unwrap() as f32, grid.spec.cell_size);
        assert_eq!(c["steps"], 0);
        for key in ["origin", "exr", "injected_flux", "vpls_outside"] {
            assert!(c.get(key).is_some(), "cascade entry lacks {key}");
        }
    }
    // grid.exr is cascade 0, so single-grid readers keep working.
    let single = output::read_grid_exr(&dir.path().join("grid.exr"), g.spec.dims).unwrap();
    assert_eq!(single, g.data);
    let back: ShGrid = output::read_grid(dir.path()).unwrap();
    assert_eq!(back.cascades().len(), 3);
    for (a, b) in back.cascades().iter().zip(g.cascades()) {
        assert_eq!(a.spec, b.spec);
        assert_eq!(a.data, b.data);
    }
    // A single grid's grid.json has one cascade entry naming grid.exr, and no grid_c files.
    let one = Lpv::new(config(10, 1, Device::Cpu)).unwrap().compute(&scene).unwrap();
    let d1 = tempfile::tempdir().unwrap();
    output::write_grid(&one, d1.path()).unwrap();
    let j1: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d1.path().join("grid.json")).unwrap()).unwrap();
    assert_eq!(j1["cascades"][0]["exr"], "grid.exr");
    assert!(!d1.path().join("grid_c0.exr").exists());
}

#[test]
fn cascades_that_do_not_nest_are_refused_by_the_gather() {
    let o = GridSpec::new([8, 8, 8], Vec3::ZERO, 1.0).unwrap();
    // Off the coarse lattice by half a coarse cell.
    let off = GridSpec::new([8, 8, 8], Vec3::splat(0.5), 0.5).unwrap();
    assert!(lpv::gather::RecordLayout::new(&[off, o], 3).is_err());
    // Odd dims.
    let odd = GridSpec::new([7, 8, 8], Vec3::ZERO, 0.5).unwrap();
    assert!(lpv::gather::RecordLayout::new(&[odd, o], 3).is_err());
    // Sticking out.
    let out = GridSpec::new([8, 8, 8], Vec3::new(5.0, 0.0, 0.0), 0.5).unwrap();
    assert!(lpv::gather::RecordLayout::new(&[out, o], 3).is_err());
    let ok = GridSpec::new([8, 8, 8], Vec3::new(2.0, 1.0, 0.0), 0.5).unwrap();
    assert!(lpv::gather::RecordLayout::new(&[ok, o], 3).is_ok());
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn reusing_unchanged_stages_gives_the_full_frames_bits() {
    let mut scene = cornell_inside();
    let reuse = Config { reuse: true, ..config(12, 3, Device::OpenCl) };
    let mut lpv = Lpv::new(reuse).unwrap();
    let same = |a: &ShGrid, b: &ShGrid| {
        a.cascades().len() == b.cascades().len()
            && a.cascades()
                .iter()
                .zip(b.cascades())
                .all(|(x, y)| x.spec == y.spec && x.data.iter().zip(&y.data).all(|(u, v)| u.to_bits() == v.to_bits()))
    };
    let full = |s: &Scene| Lpv::new(config(12, 3, Device::OpenCl)).unwrap().compute(s).unwrap();
    let first = lpv.compute(&scene).unwrap();
    // Nothing changed: every stage skipped, the same bits.
    let again = lpv.compute(&scene).unwrap();
    assert!(same(&again, &first));
    let t = |g: &ShGrid, k: &str| g.stats.timings_ms.iter().find(|(n, _)| n == k).map(|(_, v)| *v).unwrap();
    assert_eq!(
        (t(&again, "rsm"), t(&again, "inject"), t(&again, "gather")),
        (0.0, 0.0, 0.0),
        "{:?}",
        again.stats.timings_ms
    );
    // The camera moves far enough to move the cascades: the RSM is reused, the cascades
    // re-injected; the grid is a fresh pipeline's.
    let cam = scene.camera.as_mut().unwrap();
    cam.position += Vec3::new(0.35, 0.0, 0.0);
    cam.look_at += Vec3::new(0.35, 0.0, 0.0);
    let moved = lpv.compute(&scene).unwrap();
    assert_ne!(moved.spec.origin, first.spec.origin, "the test must move the finest cascade");
    assert_eq!(t(&moved, "rsm"), 0.0);
    assert!(same(&moved, &full(&scene)), "reused RSM + new cascades differ from a full frame");
    // A light changes: everything is recomputed.
    if let lpv::Light::Spot { intensity, .. } = &mut scene.lights[0] {
        *intensity *= 0.5;
    } else {
        panic!("the Cornell scene's light is a spot");
    }
    let dimmer = lpv.compute(&scene).unwrap();
    assert!(t(&dimmer, "rsm") > 0.0);
    assert!(same(&dimmer, &full(&scene)), "a changed light must recompute the frame");
}

#[test]
fn the_merged_far_field_keeps_the_light_of_surfaces_at_the_switch_distance() {
    // The long room's lit floor lies about one switch distance below the cells under its
    // ceiling. A hard switch between a finer cascade's rays and the coarser far field
    // (interpolated between coarser cell centres up to a cell away along the ray) counted
    // such a surface in neither part for some directions and, in others, in both, where the
    // surface's own opacity hid the second count: light was lost. Over the ramp
    // (config::CASCADE_MERGE_RAMP) the two parts' weights sum to 1 and the merged cascades
    // hold the plain march's light. This tests the ramp alone: with the records
    // downsampled into volumes in the finest cascade's footprint (`footprint_planes` off,
    // a stage parameter), as when it was measured. With those planes (every frame's)
    // merged / plain read 1.106 in the row under the ceiling (all cells 1.003): the planes
    // change the merged far field there more than the plain march, for a reason not
    // isolated (decision 0013).
    let scene = long_room();
    let (merged, plain) = merged_and_plain(&scene, config(32, 3, Device::Cpu), |g| g.footprint_planes = false);
    // The finest cascade's top row of cells inside the room (the ceiling is at y = 4 m).
    let spec = merged.cascades()[0].spec;
    let row =
        (0..spec.dims[1] as usize).rev().find(|&y| spec.cell_centre(0, y, 0).y < 4.0).expect("a row under the ceiling");
    let all = band0_sum(&merged, 0) / band0_sum(&plain, 0);
    let top = band0_sum_rows(&merged, 0, |y| y == row) / band0_sum_rows(&plain, 0, |y| y == row);
    eprintln!("finest cascade, merged over plain band 0: all cells {all:.4}, row {row} under the ceiling {top:.4}");
    // Measured: 0.990 and 1.001 (with the hard switch before the ramp: 0.965 and 0.722).
    assert!((all - 1.0).abs() < 0.02, "all cells: {all}");
    assert!((top - 1.0).abs() < 0.05, "row under the ceiling: {top}");
}

#[test]
fn the_finest_footprints_planes_change_only_the_cascaded_grids() {
    // config::CASCADE_FOOTPRINT_PLANE_COS: a single grid has no footprint (the same bits
    // with or without the footprint's planes); with cascades the long room's coarser cells
    // over the finest cascade keep the floor's and ceiling's planes, which changes the
    // grids (and the twin still equals OpenCL bit for bit, every cascade: the next test).
    let scene = long_room();
    let volumes = |g: &mut GatherParams| g.footprint_planes = false;
    let one = config(16, 1, Device::Cpu);
    let single = cascade::specs_for(&one, &scene).unwrap();
    assert_eq!(
        frame_with(&scene, one, &single, |_| (), None),
        frame_with(&scene, one, &single, volumes, None),
        "a single grid"
    );
    let cfg = config(32, 3, Device::Cpu);
    let specs = cascade::specs_for(&cfg, &scene).unwrap();
    let on = Lpv::new(cfg).unwrap().compute(&scene).unwrap();
    let off = as_grid(&specs, frame_with(&scene, cfg, &specs, volumes, None));
    assert_ne!(on.data, off.data, "the finest cascade reads its footprint's planes");
    // The light the finest cascade holds moves, but stays the same to a few per cent
    // (measured 0.998 on the long room, 3 cascades of 32 cells, RSM 128², 32 directions).
    let r = band0_sum(&on, 0) / band0_sum(&off, 0);
    eprintln!("finest cascade band 0, footprint planes on over off: {r:.4}");
    assert!((r - 1.0).abs() < 0.05, "{r}");
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn with_the_finest_footprints_planes_the_cascades_twin_matches_opencl_bit_for_bit() {
    // The frame of `the_finest_footprints_planes_change_only_the_cascaded_grids` (the long
    // room, 3 cascades of 32 cells, the footprint's planes on), every cascade.
    let scene = long_room();
    let cfg = config(32, 3, Device::Cpu);
    let on = Lpv::new(cfg).unwrap().compute(&scene).unwrap();
    let cl = Lpv::new(Config { device: Device::OpenCl, ..cfg }).unwrap().compute(&scene).unwrap();
    for (k, (x, y)) in cl.cascades().iter().zip(on.cascades()).enumerate() {
        let diff = common::differing_bits(&x.data, &y.data);
        assert_eq!(diff, 0, "cascade {k}: {diff} of {} values differ between OpenCL and the twin", x.data.len());
    }
}
