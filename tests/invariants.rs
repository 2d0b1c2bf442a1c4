//! Invariants: flux conservation per step, the energy policy, mirror symmetry, no light.

mod common;

/// One bounce, the propagation tests' (the bounces' are tests/bounces.rs).
const ONE: lpv::Bounces = lpv::Bounces::N(1);
use glam::Vec3;
use lpv::cpu::propagate::Propagated;
use lpv::propagate::Padded;
use lpv::rsm::RsmTexels;
use lpv::{
    cpu, Config, Device, EnergyPolicy, GridPlacement, GridSpec, Light, Lpv, PropagateParams, Propagation, Scene,
    Triangle,
};

/// Flux (W, RGB) of each grid in `p.stats` (slot 0 = injected).
fn flux_per_grid(p: &Propagated, pad: &Padded) -> Vec<[f64; 3]> {
    lpv::propagate::flux_per_grid(&p.stats, pad)
}

/// One VPL at the centre of a 48³ grid of unit cells, normal `n`, flux (1, 2, 3) W.
fn one_vpl(n: Vec3) -> (GridSpec, RsmTexels) {
    let spec = GridSpec::new([48, 48, 48], Vec3::splat(-24.0), 1.0).unwrap();
    let n = n.normalize();
    let p = Vec3::new(0.3, -0.2, 0.1) - 0.5 * n; // injected at p + n/2, in the centre cell
    let rsm = RsmTexels {
        pos_area: vec![[p.x, p.y, p.z, 0.01]],
        nrm_flag: vec![[n.x, n.y, n.z, 1.0]],
        flux: vec![[1.0, 2.0, 3.0, 0.0]],
    };
    (spec, rsm)
}

/// The propagation of `rsm` injected into `spec` (the twin's injection, so that both
/// implementations propagate the same light grid) on `device`: the twin's
/// `cpu::propagate::run` or the OpenCL pipeline's. (Not `run`: that is the name of the
/// function `on_each_device!` declares.)
fn run_on(spec: &GridSpec, rsm: &RsmTexels, p: &PropagateParams, device: Device) -> Propagated {
    let inj = cpu::inject::inject(rsm, spec, &Padded::new(spec), lpv::inject::VPL_OFFSET_PROPAGATION);
    match device {
        Device::OpenCl => common::opencl().propagate(spec, &inj, p).unwrap(),
        _ => cpu::propagate::run(spec, &inj, p),
    }
}

on_each_device! {
    fn flux_is_conserved_per_step_without_occlusion(device: Device) {
        for n in [Vec3::Z, Vec3::new(1.0, -2.0, 0.5), Vec3::NEG_Y] {
            let (spec, rsm) = one_vpl(n);
            let pad = Padded::new(&spec);
            // (Signed under the directional transport grows band 1 without bound: not a case.)
            let cases = [
                (EnergyPolicy::ClampRescale, Propagation::Directional),
                (EnergyPolicy::ClampRescale, Propagation::Corrected),
                (EnergyPolicy::Signed, Propagation::Corrected),
            ];
            for (policy, propagation) in cases {
                let p =
                    PropagateParams { steps: 20, occlusion: false, occlusion_first_step: false, policy, propagation, bounces: ONE };
                let r = run_on(&spec, &rsm, &p, device);
                let f = flux_per_grid(&r, &pad);
                assert!((f[0][1] - 2.0).abs() < 1e-6, "{device:?}: injected flux {:?}, expected (1, 2, 3)", f[0]);
                for (k, w) in f.windows(2).enumerate().map(|(i, w)| (i + 1, w)) {
                    for (c, (before, after)) in w[0].iter().zip(&w[1]).enumerate() {
                        let gain = after / before;
                        assert!(
                            (gain - 1.0).abs() <= 1e-6,
                            "{device:?} {policy:?} {propagation:?} n={n}: step {k} channel {c} gain {gain}"
                        );
                    }
                }
            }
        }
    }
}

on_each_device! {
    fn clamping_alone_gains_13_8_percent_per_step_and_the_policy_does_not(device: Device) {
        let (spec, rsm) = one_vpl(Vec3::Z);
        let pad = Padded::new(&spec);
        let p = |policy| PropagateParams {
            steps: 1,
            occlusion: false,
            occlusion_first_step: false,
            policy,
            propagation: Propagation::Corrected,
            bounces: ONE,
        };
        // The closed form (tests/analytic.rs `clamping_face_fluxes_adds_energy`): only the −n
        // faces go negative, the far face at −Φ/(4π), the four side faces at Φ(1/4 − 1/√5)/π,
        // so clamping adds (Δω_far/4 + 4·Δω_side·(1/√5 − 1/4))/π of the flux.
        let (far, side) = (lpv::sh::far_face_solid_angle_f64(), lpv::sh::side_face_solid_angle_f64());
        let want = 1.0 + (0.25 * far + 4.0 * side * (1.0 / 5f64.sqrt() - 0.25)) / std::f64::consts::PI;
        let r = run_on(&spec, &rsm, &p(EnergyPolicy::Clamp), device);
        let f = flux_per_grid(&r, &pad);
        let gain = f[1][0] / f[0][0];
        // f32 face fluxes and partial sums: within 1e-5 of the closed form.
        assert!((gain - want).abs() < 1e-5, "{device:?}: clamp-only gain {gain}, closed form {want}");
        let r = run_on(&spec, &rsm, &p(EnergyPolicy::ClampRescale), device);
        let f = flux_per_grid(&r, &pad);
        assert!((f[1][0] / f[0][0] - 1.0).abs() < 1e-6, "{device:?}: policy gain {}", f[1][0] / f[0][0]);
        // Clamped and rescaled: no face carries negative flux, so no cell of the first
        // step holds a negative c0.
        let last = &r.last;
        assert!(last[..pad.pc].iter().all(|&c0| c0 >= 0.0), "{device:?}: negative c0 after one step");
    }
}

/// Irradiance directions: the 26 neighbours' directions.
fn normals() -> Vec<Vec3> {
    let mut v = Vec::new();
    for x in -1..=1 {
        for y in -1..=1 {
            for z in -1..=1 {
                if (x, y, z) != (0, 0, 0) {
                    v.push(Vec3::new(x as f32, y as f32, z as f32).normalize());
                }
            }
        }
    }
    v
}

/// The propagating transport (directional) on a small Cornell grid: these tests are about
/// propagation steps, their energy policy and the output limiter.
fn cornell_config() -> Config {
    Config {
        grid: GridPlacement::FitScene { cells: 16 },
        rsm_resolution: 128,
        steps: 12,
        transport: lpv::Transport::Directional,
        device: Device::Cpu,
        ..Config::default()
    }
}

on_each_device! {
    fn with_occlusion_no_step_gains_energy_and_irradiance_is_never_negative(device: Device) {
        let scene = common::cornell();
        let mut lpv = Lpv::new(Config { device, ..cornell_config() }).unwrap();
        let g = lpv.compute(&scene).unwrap();
        let mut prev = g.stats.injected_flux;
        for (k, f) in g.stats.flux_per_step.iter().enumerate() {
            for c in 0..3 {
                assert!(
                    f[c] <= prev[c] * (1.0 + 1e-6),
                    "{device:?}: step {} gained energy: {} → {}",
                    k + 1,
                    prev[c],
                    f[c]
                );
            }
            prev = *f;
        }
        let [nx, ny, nz] = g.spec.dims.map(|d| d as usize);
        let mut peak = 0f32;
        let mut lowest = 0f32;
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let p = g.spec.cell_centre(x, y, z);
                    for n in normals() {
                        // The linear read: the output limiter alone must keep it ≥ 0 (the
                        // default read clamps, which would hide a failing limiter).
                        let e = g.irradiance_with(p, n, lpv::Read::Linear);
                        peak = peak.max(e.max_element());
                        lowest = lowest.min(e.min_element());
                    }
                }
            }
        }
        assert!(peak > 0.0, "{device:?}: the grid must hold light");
        assert!(lowest >= -1e-6 * peak, "{device:?}: negative irradiance {lowest} (peak {peak})");
    }
}

#[test]
fn without_the_policy_irradiance_goes_negative() {
    // The check above can fail: the raw 2-band grid does have negative irradiance. Signed
    // propagation (a stage-level policy: frames always clamp and rescale) of the Cornell
    // box under the notes' transport, on the twin.
    let scene = common::cornell();
    let spec = cornell_config().grid_spec(scene.bounds().0, scene.bounds().1).unwrap();
    let rsm = cpu::rsm::render(&scene.triangles, &lpv::rsm::views_for_lights(&scene.lights, scene.bounds()), 128);
    let inj = cpu::inject::inject(&rsm, &spec, &Padded::new(&spec), lpv::inject::VPL_OFFSET_PROPAGATION);
    let p = PropagateParams {
        steps: 12,
        occlusion: true,
        occlusion_first_step: false,
        policy: EnergyPolicy::Signed,
        propagation: Propagation::Corrected,
        bounces: ONE,
    };
    let g = lpv::ShGrid { data: cpu::propagate::run(&spec, &inj, &p).out, ..lpv::ShGrid::zeros(spec) };
    let mut lowest = 0f32;
    for z in 0..g.spec.dims[2] as usize {
        for y in 0..g.spec.dims[1] as usize {
            for x in 0..g.spec.dims[0] as usize {
                for n in normals() {
                    let c = g.spec.cell_centre(x, y, z);
                    lowest = lowest.min(g.irradiance_with(c, n, lpv::Read::Linear).min_element());
                    // The default read never goes negative, whatever the grid holds.
                    assert!(g.irradiance(c, n).min_element() >= 0.0);
                }
            }
        }
    }
    assert!(lowest < 0.0, "signed propagation should produce negative irradiance somewhere");
}

fn c_probes(c: &Config, t: &lpv::Tuning) -> bool {
    c.probes(t)
}

fn mirror_x(t: Triangle) -> Triangle {
    let m = |v: Vec3| Vec3::new(-v.x, v.y, v.z);
    Triangle { v: [m(t.v[0]), m(t.v[2]), m(t.v[1])], albedo: t.albedo }
}

on_each_device! {
    fn a_mirrored_scene_gives_the_mirrored_grid(device: Device) {
        let scene = common::cornell();
        let mirrored =
            Scene::new(scene.triangles.iter().copied().map(mirror_x).collect(), scene.lights.clone()).unwrap();
        // The light sits at x = 0; a grid symmetric about x = 0.
        let s = 2.2 / 20.0;
        let spec = GridSpec::new([20, 20, 20], Vec3::new(-1.1, -0.1, -1.15), s).unwrap();
        let full = lpv::Tuning { probes: false, ..lpv::Tuning::default() };
        for (transport, tuning, tolerance) in [
            (lpv::Transport::Directional, lpv::Tuning::default(), 2e-5),
            (lpv::Transport::Gather, full, 1.5e-4),
            (lpv::Transport::Gather, lpv::Tuning::default(), 6e-3),
        ] {
            let cfg = Config {
                grid: GridPlacement::Fixed(spec),
                rsm_resolution: 256,
                steps: 8,
                transport,
                device,
                ..Config::default()
            };
            let a = Lpv::with_tuning(cfg, tuning).unwrap().compute(&scene).unwrap();
            let b = Lpv::with_tuning(cfg, tuning).unwrap().compute(&mirrored).unwrap();
            let peak = a.data.iter().fold(0f32, |m, v| m.max(v.abs()));
            let mut worst = 0f32;
            for z in 0..20 {
                for y in 0..20 {
                    for x in 0..20 {
                        let (ca, cb) = (a.coeffs(x, y, z), b.coeffs(19 - x, y, z));
                        for c in 0..3 {
                            // Mirroring x flips the sign of the x basis function (S3).
                            let want = [cb[c][0], cb[c][1], cb[c][2], -cb[c][3]];
                            for k in 0..4 {
                                worst = worst.max((ca[c][k] - want[k]).abs());
                            }
                        }
                    }
                }
            }
            // Not bit-exact: texel centres and fixed-point snapping are not mirror-symmetric in
            // floating point, and the edge tie rule picks the other side of a mirrored edge
            // (the directional transport: measured 1.24e-6 of the peak on this 20³ grid, RSM
            // 256², 8 steps).
            // The gather's directions are mirrored into every octant, but a ray's cell-boundary
            // crossings are rounded differently on the mirrored side (a ray grazing a cell
            // corner may take the other cell), and the scene occluders fade with the surfels'
            // coverage (`voxel::SCENE_OCCLUDER_COVERAGE_GAIN` = 4 amplifies a texel's rounding), so
            // its tolerance is 7.5× larger: measured 0.86e-4 of the peak (2026-12-23, with the
            // RSM lattice blend's widened spot frustum; 0.51e-4 without it, before the packed
            // records).
            // The gather's probe hierarchy (the default) weights each coarser probe by
            // transmittances (whether it sees the finer probe, how far it sees along the
            // ray), whose cut-offs (a ray dying under GATHER_MIN_T, a cell's occluders
            // turning planar) switch on these rounding differences, and the weighted mean
            // amplifies them: measured 4.07e-3 of the peak (2026-12-24; 2.8e-3 before the
            // visibility weights), twin = OpenCL.
            let probes = c_probes(&cfg, &tuning);
            assert!(
                worst <= tolerance * peak,
                "{device:?} {transport:?} (probes {probes}): mirrored grid differs by {worst} (peak {peak})"
            );
            eprintln!("{device:?} {transport:?} (probes {probes}): mirror difference {worst:.3e} of peak {peak:.3e}");
        }
    }
}

on_each_device! {
    fn no_light_or_zero_light_gives_a_zero_grid(device: Device) {
        let scene = common::cornell();
        let dark = Scene::new(scene.triangles.clone(), vec![]).unwrap();
        let zero = Scene::new(
            scene.triangles.clone(),
            vec![Light::Point { position: Vec3::new(0.0, 1.0, 0.0), intensity: Vec3::ZERO }],
        )
        .unwrap();
        let mut lpv = Lpv::new(Config {
            device,
            rsm_resolution: 64,
            grid: GridPlacement::FitScene { cells: 12 },
            ..Config::default()
        })
        .unwrap();
        for (what, s) in [("no light", &dark), ("zero intensity", &zero)] {
            let g = lpv.compute(s).unwrap();
            assert!(g.data.iter().all(|&v| v == 0.0), "{device:?} {what}: non-zero coefficient");
            assert_eq!(g.stats.injected_flux, [0.0; 3], "{device:?} {what}");
        }
    }
}

/// A VPL facing +x and a wall of geometry-only surfels across the grid at x = 3 (a
/// light-grid face plane), with normal `wall_normal`.
fn vpl_and_wall(wall_normal: Vec3) -> (GridSpec, RsmTexels) {
    let spec = GridSpec::new([24, 24, 24], Vec3::splat(-12.0), 1.0).unwrap();
    let mut rsm = RsmTexels {
        pos_area: vec![[0.0, 0.3, 0.2, 0.0]],
        nrm_flag: vec![[1.0, 0.0, 0.0, 1.0]],
        flux: vec![[1.0, 1.0, 1.0, 0.0]],
    };
    for y in -12..=12 {
        for z in -12..=12 {
            // One surfel of area s² per geometry-volume cell of the wall: k = A/s² = 1.
            rsm.pos_area.push([3.0, y as f32, z as f32, 1.0]);
            rsm.nrm_flag.push([wall_normal.x, wall_normal.y, wall_normal.z, 0.0]);
            rsm.flux.push([0.0; 4]);
        }
    }
    (spec, rsm)
}

/// Red flux (c0 sum) of the output cells with x ≥ 15, i.e. behind the wall.
fn behind_the_wall(out: &[f32], spec: &GridSpec) -> f64 {
    let mut f = 0.0;
    for z in 0..24 {
        for y in 0..24 {
            for x in 15..24 {
                f += out[spec.index(x, y, z) * 12] as f64;
            }
        }
    }
    f
}

on_each_device! {
    fn the_geometry_volume_blocks_light_hitting_its_front_far_more_than_its_back(device: Device) {
        // Front (normal towards the VPL): the far face sees B = 0.75 (the 2-band cosine peak).
        // Back: B(−ω_c) < 0 → clamped, nothing blocked crossing the wall; what is lost is light
        // running parallel to the wall through faces that touch its GV cells, which the
        // band-0 term of the 2-band blocking lobe (0.25·k in every direction) attenuates.
        // Measured here: front 0.21, back 0.83 transmitted.
        for (normal, lo, hi) in [(Vec3::NEG_X, 0.0, 0.3), (Vec3::X, 0.75, 1.0 + 1e-6)] {
            let (spec, rsm) = vpl_and_wall(normal);
            let p = |occlusion| PropagateParams {
                steps: 10,
                occlusion,
                occlusion_first_step: true,
                policy: EnergyPolicy::ClampRescale,
                propagation: Propagation::Corrected,
                bounces: ONE,
            };
            let a = run_on(&spec, &rsm, &p(false), device);
            let b = run_on(&spec, &rsm, &p(true), device);
            let ratio = behind_the_wall(&b.out, &spec) / behind_the_wall(&a.out, &spec);
            assert!(
                (lo..=hi).contains(&ratio),
                "{device:?}: wall normal {normal}: light behind the wall with/without occlusion = {ratio}, \
                 expected in [{lo}, {hi}]"
            );
            eprintln!("{device:?}: wall normal {normal}: transmitted fraction {ratio:.3}");
        }
    }
}

/// Flux-weighted mean x (cells) of channel 0 of a padded grid, relative to cell `x0`.
fn centroid_x(grid: &[f32], spec: &GridSpec, x0: usize) -> f64 {
    let pad = Padded::new(spec);
    let (mut m, mut w) = (0f64, 0f64);
    for z in 0..pad.nz {
        for y in 0..pad.ny {
            for x in 0..pad.nx {
                let c0 = grid[pad.index(x, y, z)] as f64;
                m += c0 * (x as f64 - x0 as f64);
                w += c0;
            }
        }
    }
    m / w
}

on_each_device! {
    fn the_directional_transport_carries_light_along_its_direction(device: Device) {
        // One VPL facing +x: a beam would carry its light in transit 1 cell per step along +x;
        // a diffusing transport leaves it near the VPL. Measured after 12 steps (twin =
        // OpenCL): the centroid of the step's grid at +3.19 cells with the directional
        // transport, +0.70 with the notes' transport (4.6× further; still far from a beam: the
        // 2-band cells spread light sideways at every step).
        let (spec, rsm) = one_vpl(Vec3::X);
        let p = |propagation| PropagateParams {
            steps: 12,
            occlusion: false,
            occlusion_first_step: false,
            policy: EnergyPolicy::ClampRescale,
            propagation,
            bounces: ONE,
        };
        let d = run_on(&spec, &rsm, &p(Propagation::Directional), device);
        let c = run_on(&spec, &rsm, &p(Propagation::Corrected), device);
        let (xd, xc) = (centroid_x(&d.last, &spec, 24), centroid_x(&c.last, &spec, 24));
        eprintln!("{device:?}: centroid after 12 steps: directional {xd:.3}, corrected {xc:.3}");
        assert!(xd > 2.5 && xd > 3.0 * xc, "{device:?}: directional {xd} vs corrected {xc} cells");
    }
}

on_each_device! {
    fn the_directional_transport_sends_every_channel_the_same_way(device: Device) {
        // A red VPL facing +x and a green one facing +z in one cell. The directional transport
        // distributes each cell's light by the channel sum, so after one step every neighbour
        // holds red and green in the same ratio (no colour blotches); the notes' transport sends
        // red along +x and green along +z.
        let spec = GridSpec::new([9, 9, 9], Vec3::splat(-4.5), 1.0).unwrap();
        let texel = |n: Vec3, f: [f32; 4]| {
            let p = Vec3::splat(0.0) - 0.5 * n;
            ([p.x, p.y, p.z, 0.01], [n.x, n.y, n.z, 1.0], f)
        };
        let (a, b) = (texel(Vec3::X, [1.0, 0.0, 0.0, 0.0]), texel(Vec3::Z, [0.0, 1.0, 0.0, 0.0]));
        let rsm = RsmTexels { pos_area: vec![a.0, b.0], nrm_flag: vec![a.1, b.1], flux: vec![a.2, b.2] };
        let pad = Padded::new(&spec);
        let ratios = |r: &Propagated| -> Vec<f32> {
            let mut v = Vec::new();
            for (x, y, z) in [(5, 4, 4), (3, 4, 4), (4, 5, 4), (4, 3, 4), (4, 4, 5), (4, 4, 3)] {
                let i = pad.index(x, y, z);
                let (red, green) = (r.last[i], r.last[4 * pad.pc + i]);
                if red + green > 0.0 {
                    v.push(green / (red + green));
                }
            }
            v
        };
        let p = |propagation| PropagateParams {
            steps: 1,
            occlusion: false,
            occlusion_first_step: false,
            policy: EnergyPolicy::ClampRescale,
            propagation,
            bounces: ONE,
        };
        let v = ratios(&run_on(&spec, &rsm, &p(Propagation::Directional), device));
        assert!(
            v.len() >= 4 && v.iter().all(|g| (g - 0.5).abs() < 1e-5),
            "{device:?}: green share per neighbour {v:?}"
        );
        let v = ratios(&run_on(&spec, &rsm, &p(Propagation::Corrected), device));
        let spread = v.iter().cloned().fold(0f32, f32::max) - v.iter().cloned().fold(1f32, f32::min);
        assert!(spread > 0.3, "{device:?}: the notes' transport should separate the colours: {v:?}");
    }
}
