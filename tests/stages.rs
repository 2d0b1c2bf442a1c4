//! CPU twin vs OpenCL, stage by stage, each stage fed the same input
//! (tolerances and their reasons: `tests/common/tolerances.rs`).

mod common;

use common::tolerances::{ulps, INJECT_ULPS, PROPAGATE_ABS, PROPAGATE_REL, RSM_ULPS};
use lpv::cpu;
use lpv::propagate::Padded;
use lpv::rsm::{views_for_lights, RsmTexels};
use lpv::{EnergyPolicy, GridSpec, PropagateParams, Propagation, Scene};

fn scenes() -> Vec<(&'static str, Scene, usize)> {
    vec![("cornell", common::cornell(), 256), ("random", common::random_scene(7, 300), 128)]
}

fn grid_for(scene: &Scene) -> GridSpec {
    let (lo, hi) = scene.bounds();
    GridSpec::fit(lo, hi, 20).unwrap()
}

fn compare_rsm(name: &str, cl: &RsmTexels, cpu: &RsmTexels) {
    assert_eq!(cl.nrm_flag.len(), cpu.nrm_flag.len(), "{name}: texel count");
    let mut worst = 0;
    for t in 0..cpu.nrm_flag.len() {
        assert_eq!(cl.nrm_flag[t][3], cpu.nrm_flag[t][3], "{name}: texel {t} coverage class differs");
        for k in 0..3 {
            assert_eq!(cl.pos_area[t][k], cpu.pos_area[t][k], "{name}: texel {t} position[{k}]");
            assert_eq!(cl.nrm_flag[t][k], cpu.nrm_flag[t][k], "{name}: texel {t} normal[{k}]");
            let u = ulps(cl.flux[t][k], cpu.flux[t][k]);
            worst = worst.max(u);
            assert!(u <= RSM_ULPS, "{name}: texel {t} flux[{k}] {} vs {} ({u} ulp)", cl.flux[t][k], cpu.flux[t][k]);
        }
        let u = ulps(cl.pos_area[t][3], cpu.pos_area[t][3]);
        worst = worst.max(u);
        assert!(u <= RSM_ULPS, "{name}: texel {t} area {} vs {} ({u} ulp)", cl.pos_area[t][3], cpu.pos_area[t][3]);
    }
    eprintln!("{name}: RSM agrees, worst {worst} ulp over {} texels", cpu.nrm_flag.len());
}

fn assert_bits(name: &str, what: &str, a: &[f32], b: &[f32], max_ulps: u32) {
    assert_eq!(a.len(), b.len(), "{name}: {what} length");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(ulps(*x, *y) <= max_ulps, "{name}: {what}[{i}] OpenCL {x} vs CPU {y}");
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn rsm_cpu_matches_opencl() {
    let mut cl = common::opencl();
    for (name, scene, res) in scenes() {
        let views = views_for_lights(&scene.lights, scene.bounds());
        let b = cpu::rsm::render(&scene.triangles, &views, res);
        assert!(b.nrm_flag.iter().filter(|f| f[3] > 0.0).count() > 1000, "{name}: the test must see VPLs");
        // Both binning layouts (16 triangles per work-item in lanes, one per work-item: the
        // GPU one, tested here so it never rots); the triangle counts (36, 300) leave a
        // partial group of lanes.
        for (layout, lanes) in [(lpv::KernelLayout::Lanes16, true), (lpv::KernelLayout::Scalar, false)] {
            cl.set_kernel_layout(layout);
            assert_eq!(cl.is_lanes16(), lanes);
            let a = cl.rsm(&scene.triangles, &views, res).unwrap();
            compare_rsm(&format!("{name} {layout:?}"), &a, &b);
        }
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn injection_cpu_matches_opencl_bit_for_bit() {
    let mut cl = common::opencl();
    for (name, scene, res) in scenes() {
        let views = views_for_lights(&scene.lights, scene.bounds());
        let rsm = cpu::rsm::render(&scene.triangles, &views, res);
        let spec = grid_for(&scene);
        for voff in [lpv::inject::VPL_OFFSET_GATHER, lpv::inject::VPL_OFFSET_PROPAGATION] {
            let a = cl.inject(&rsm, &spec, voff).unwrap();
            let b = cpu::inject::inject(&rsm, &spec, &Padded::new(&spec), voff);
            assert_bits(name, "light grid", &a.cur, &b.cur, INJECT_ULPS);
            assert_bits(name, "accumulation", &a.acc, &b.acc, INJECT_ULPS);
            assert_bits(name, "geometry volume", &a.gv, &b.gv, INJECT_ULPS);
            assert_bits(name, "opacity tensors", &a.occ, &b.occ, INJECT_ULPS);
            assert_bits(name, "flux partials", &a.stats, &b.stats, INJECT_ULPS);
            assert_bits(name, "flux sums", &a.counts.sums, &b.counts.sums, INJECT_ULPS);
            assert_eq!(a.counts.counters, b.counts.counters, "{name}: counters");
        }
        let b = cpu::inject::inject(&rsm, &spec, &Padded::new(&spec), lpv::inject::VPL_OFFSET_GATHER);
        assert!(b.gv.iter().any(|&g| g != 0.0) && b.cur.iter().any(|&g| g != 0.0), "{name}: non-trivial input");
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn atomic_injection_matches_its_twin_bit_for_bit_and_the_privatised_one_within_its_bound() {
    use common::tolerances::{INJECT_ATOMIC_REL_OF_MAX, INJECT_ATOMIC_ULPS};
    let mut cl = common::opencl();
    cl.set_injection(lpv::Injection::Atomic).unwrap();
    assert!(cl.injection_is_atomic());
    for (name, scene, res) in scenes() {
        let views = views_for_lights(&scene.lights, scene.bounds());
        let rsm = cpu::rsm::render(&scene.triangles, &views, res);
        let spec = grid_for(&scene);
        let a = cl.inject(&rsm, &spec, lpv::inject::VPL_OFFSET_GATHER).unwrap();
        let b = cpu::inject::inject_atomic(&rsm, &spec, &Padded::new(&spec), lpv::inject::VPL_OFFSET_GATHER);
        for (what, x, y) in [
            ("light grid", &a.cur, &b.cur),
            ("geometry volume", &a.gv, &b.gv),
            ("opacity tensors", &a.occ, &b.occ),
            ("flux partials", &a.stats, &b.stats),
            ("flux sums", &a.counts.sums, &b.counts.sums),
        ] {
            assert_bits(name, &format!("atomic {what}"), x, y, INJECT_ATOMIC_ULPS);
        }
        assert_eq!(a.counts.counters, b.counts.counters, "{name}: counters");
        assert!(!a.counts.overflowed(), "{name}: overflow flagged");
        let p = cpu::inject::inject(&rsm, &spec, &Padded::new(&spec), lpv::inject::VPL_OFFSET_GATHER);
        for (what, x, y) in
            [("light grid", &a.cur, &p.cur), ("geometry volume", &a.gv, &p.gv), ("opacity tensors", &a.occ, &p.occ)]
        {
            let max = y.iter().fold(0f32, |m, v| m.max(v.abs()));
            let worst = x.iter().zip(y.iter()).map(|(u, v)| (u - v).abs()).fold(0f32, f32::max);
            eprintln!("{name} {what}: atomic vs privatised worst |Δ| {worst:.3e} of max {max:.3e}");
            assert!(worst <= INJECT_ATOMIC_REL_OF_MAX * max, "{name} {what}: |Δ| {worst} > bound of max {max}");
            assert!(worst > 0.0 || max == 0.0 || what != "light grid", "{name}: suspiciously identical sums");
        }
        let (pv, pn, _, pf) = p.counts.totals();
        let (av, an, _, af) = a.counts.totals();
        assert_eq!((av, an), (pv, pn), "{name}: VPL counts");
        assert!((af[1] - pf[1]).abs() <= 1e-5 * pf[1], "{name}: injected flux {af:?} vs {pf:?}");
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn the_atomic_injection_reports_overflow_instead_of_wrapping() {
    // A texel whose flux overflows the fixed-point bound (n·Φ not finite).
    let mut cl = common::opencl();
    cl.set_injection(lpv::Injection::Atomic).unwrap();
    let scene = common::cornell();
    let views = views_for_lights(&scene.lights, scene.bounds());
    let mut rsm = cpu::rsm::render(&scene.triangles, &views, 64);
    let t = rsm.nrm_flag.iter().position(|nf| nf[3] > 0.0).expect("a VPL");
    rsm.flux[t] = [f32::MAX, 1.0, 1.0, 0.0];
    let spec = grid_for(&scene);
    assert!(
        cl.inject(&rsm, &spec, lpv::inject::VPL_OFFSET_GATHER).unwrap().counts.overflowed(),
        "OpenCL did not flag the overflow"
    );
    assert!(
        cpu::inject::inject_atomic(&rsm, &spec, &Padded::new(&spec), lpv::inject::VPL_OFFSET_GATHER)
            .counts
            .overflowed(),
        "the twin did not flag it"
    );
    // The fixed-point scale keeps n·bound·scale below 2^62 and above 2^61.
    for (n, b) in [(262_144f32, 3.7f32), (1.0, 1e-20), (5e6, 12345.0), (7.0, 0.5)] {
        let s = lpv::inject::fixed_scale(n, b) as f64;
        let x = (n * b).max(2f32.powi(-60)) as f64 * s;
        assert!(x < 2f64.powi(62) && x >= 2f64.powi(61), "n {n} bound {b}: scaled {x:e}");
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn propagation_cpu_matches_opencl_after_1_2_8_64_steps() {
    let mut cl = common::opencl();
    for (name, scene, res) in scenes() {
        let views = views_for_lights(&scene.lights, scene.bounds());
        let rsm = cpu::rsm::render(&scene.triangles, &views, res);
        let spec = grid_for(&scene);
        let inj = cpu::inject::inject(&rsm, &spec, &Padded::new(&spec), lpv::inject::VPL_OFFSET_PROPAGATION);
        let cases = [
            (EnergyPolicy::ClampRescale, Propagation::Directional),
            (EnergyPolicy::Clamp, Propagation::Directional),
            (EnergyPolicy::ClampRescale, Propagation::Corrected),
            (EnergyPolicy::Signed, Propagation::Corrected),
            (EnergyPolicy::Clamp, Propagation::Corrected),
        ];
        for (policy, propagation) in cases {
            for steps in [1, 2, 8, 64] {
                let p = PropagateParams {
                    steps,
                    occlusion: true,
                    occlusion_first_step: false,
                    policy,
                    propagation,
                    bounces: lpv::Bounces::N(1),
                };
                let a = cl.propagate(&spec, &inj, &p).unwrap();
                let b = cpu::propagate::run(&spec, &inj, &p);
                for (what, x, y) in [("last grid", &a.last, &b.last), ("output", &a.out, &b.out)] {
                    let mut worst = 0f32;
                    for (i, (u, v)) in x.iter().zip(y.iter()).enumerate() {
                        let d = (u - v).abs();
                        worst = worst.max(d / (PROPAGATE_ABS + PROPAGATE_REL * v.abs()));
                        assert!(
                            d <= PROPAGATE_ABS + PROPAGATE_REL * v.abs(),
                            "{name} {policy:?} {propagation:?} {steps} steps: {what}[{i}] OpenCL {u} vs CPU {v}"
                        );
                    }
                    eprintln!("{name} {policy:?} {steps} steps {what}: worst {worst:.3} of the tolerance");
                }
            }
        }
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn gather_cpu_matches_opencl_bit_for_bit() {
    use common::tolerances::GATHER_ULPS;
    let mut cl = common::opencl();
    for (name, scene, res) in scenes() {
        let spec = grid_for(&scene);
        let texels = cpu::rsm::render(&scene.triangles, &views_for_lights(&scene.lights, scene.bounds()), res);
        let inj = cpu::inject::inject(&texels, &spec, &Padded::new(&spec), lpv::inject::VPL_OFFSET_GATHER);
        assert!(inj.occ.iter().any(|&v| v > 0.0), "{name}: the test must see occluders");
        let scene_occ = lpv::voxel::occluders(&scene.triangles, &spec);
        // 20 cells along x: gather16 marches one full row of 16 lanes and one of 4.
        assert_eq!(spec.dims[0] % 16, 4, "{name}: the test needs a partial row of lanes");
        let (mut unrotated, mut probes_2_bands) = (Vec::new(), Vec::new());
        // The full march (64 directions; 1 or 3 levels, 2 or 3 bands, rotated), then the
        // probe hierarchy (3 levels) at two table sizes, 2 bands, then 3 bands.
        for (levels, bands, rotation, probes, directions) in [
            (1, 2, false, false, 64),
            (3, 2, false, false, 64),
            (3, 3, false, false, 64),
            (3, 2, true, false, 64),
            (3, 2, false, true, 8),
            (3, 2, false, true, 32),
            (3, 3, false, true, 32),
        ] {
            let g = lpv::gather::GatherParams {
                directions,
                levels,
                occlusion: true,
                planar: lpv::sh::GATHER_PLANAR,
                bands,
                rotation,
                probes,
                ..Default::default()
            };
            let (b, b2) =
                cpu::gather::gather(&[spec], &[(&inj.cur, &inj.occ, Some(&scene_occ))], &g).unwrap().remove(0);
            assert!(b.iter().any(|&v| v > 0.0), "{name}: the gather must find light");
            // The probe hierarchy's rows: the cells, then the two-sided cells' sites.
            let rows = if probes {
                lpv::gather::side_rows(&spec, &lpv::gather::side_planes(&spec, &scene_occ))
            } else {
                spec.cell_count()
            };
            assert!(rows > spec.cell_count() || !probes, "{name}: the test must see two-sided cells");
            assert_eq!(b.len(), rows * 12, "{name}: rows");
            let (b_rows, b) = (b.clone(), b[..spec.cell_count() * 12].to_vec());
            if (levels, bands, probes) == (3, 2, false) && !rotation {
                unrotated = b.clone();
            }
            if probes && bands == 3 {
                // 3-band grids hand over further out (config::probe_bounds, decision 0024):
                // bands 0–1 differ from the 2-band hierarchy's.
                assert!(common::differing_bits(&b, &probes_2_bands) > 0, "{name}: 3-band probes' bands 0-1");
            } else if probes {
                probes_2_bands = b.clone();
                // The hierarchy gathers the same light another way: most values differ from
                // the full march, band 0 by a bounded amount (measured 2026-12-24, of the full
                // march's: Cornell box 1.048 / 1.040 at 8 / 32 directions, the random
                // triangles 0.951 / 0.958; with decision 0020's occluder overlap 1.015 /
                // 1.005 and 0.874 / 0.869).
                let differ = common::differing_bits(&b, &unrotated);
                assert!(
                    differ > b.len() / 2,
                    "{name}: the probe hierarchy changed only {differ} of {} values",
                    b.len()
                );
                let band0 = |v: &[f32]| v.chunks_exact(4).map(|c| c[0] as f64).sum::<f64>();
                let ratio = band0(&b) / band0(&unrotated);
                eprintln!("{name}: probes ({directions}) band 0 {ratio:.4} of the full march");
                assert!((ratio - 1.0).abs() < 0.25, "{name}: probe band 0 {ratio} of the full march");
            }
            if rotation {
                // The rotated directions sample the same light differently (two rotations
                // per row here: the partial row of lanes has its own).
                let differ = common::differing_bits(&b, &unrotated);
                assert!(differ > b.len() / 2, "{name}: rotation changed only {differ} of {} values", b.len());
                let band0 = |v: &[f32]| v.chunks_exact(4).map(|c| c[0] as f64).sum::<f64>();
                let ratio = band0(&b) / band0(&unrotated);
                // Measured 1.054 on the Cornell box (64 directions sample its light
                // unevenly either way).
                assert!((ratio - 1.0).abs() < 0.1, "{name}: rotated band 0 {ratio} of the unrotated");
            }
            // Both work-item layouts of the march (the GPU one too: tested on PoCL so it
            // never rots).
            for (march, lanes) in [(lpv::KernelLayout::Scalar, false), (lpv::KernelLayout::Lanes16, true)] {
                cl.set_kernel_layout(march);
                assert_eq!(cl.is_lanes16(), lanes);
                let (a, a2) = cl.gather(&spec, &inj, &scene_occ, &g).unwrap();
                assert_bits(
                    name,
                    &format!("gather {march:?} (levels {levels}, rotation {rotation}, probes {probes})"),
                    &a,
                    &b_rows,
                    GATHER_ULPS,
                );
                assert_eq!((a2.len(), b2.len()), if bands == 3 { (rows * 15, rows * 15) } else { (0, 0) });
                if bands == 3 {
                    assert!(b2.iter().any(|&v| v != 0.0), "{name}: band 2 must see the light's direction");
                    assert_bits(name, &format!("gather {march:?} band 2"), &a2, &b2, GATHER_ULPS);
                }
            }
        }
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn an_atomic_frame_is_the_twins_bit_for_bit() {
    let scene = common::cornell();
    let c = |device| lpv::Config {
        grid: lpv::GridPlacement::FitScene { cells: 16 },
        rsm_resolution: 128,
        directions: 32,
        device,
        ..lpv::Config::default()
    };
    let atomic = lpv::Tuning { injection: lpv::Injection::Atomic, ..lpv::Tuning::default() };
    let a = lpv::Lpv::with_tuning(c(lpv::Device::OpenCl), atomic).unwrap().compute(&scene).unwrap();
    let b = lpv::Lpv::with_tuning(c(lpv::Device::Cpu), atomic).unwrap().compute(&scene).unwrap();
    assert_bits("cornell", "atomic frame", &a.data, &b.data, 0);
    assert_eq!(a.stats.injected_flux, b.stats.injected_flux);
}

/// The probe rays load their records by rows (`gather_rows`, kernels/probe_ray.cl
/// `RAY_WORD`): 16 consecutive cells of a row, two runs of 8 (consecutive, or every other
/// cell where level 2's probes march level 1's records), four runs of 4 (every other
/// cell), or one load a lane; and the
/// coarser probes' far field by rows too where the lanes are a row (kernels/
/// gather_probes.cl `FAR_PATTERN_1..4`: a row's inside, its start, its end, both), else
/// per lane; level 0's paths to the coarser probes as probe rays, one per direction of a
/// row's lanes. Grids whose rows give each way (the 20-cell grid above gives only a whole
/// row at its start and per-lane loads): 32 × 8 × 4 (level 0 and 1 whole rows, level 2's
/// 8 × 2 × 1 probes every other cell in two runs; level 0's far field at a row's start and
/// end, level 1's at both), 16 × 8 × 4 (level 1's rows of 8: two runs), 24 × 8 × 8 (level
/// 0's second work-item of a row: 8 cells, then 8 of the next row; level 1's rows of 12:
/// one load a lane), 48 × 4 × 4 (level 0's far field inside a row), 16 × 8 × 8 (level 2's
/// rows of 4 probes: four runs every other cell); and grids longest along y or z, whose
/// probes run in the lanes' frame turned to that axis (`gather::row_axis`): 8 × 32 × 4,
/// 4 × 8 × 32, 5 × 7 × 20. Twin = OpenCL bit for bit, both layouts, 2 and 3 bands.
#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn probe_rays_read_every_row_layout_as_the_twin() {
    let mut cl = common::opencl();
    let scene = common::cornell();
    let (lo, hi) = scene.bounds();
    let texels = cpu::rsm::render(&scene.triangles, &views_for_lights(&scene.lights, scene.bounds()), 128);
    for dims in [[32, 8, 4], [16, 8, 4], [24, 8, 8], [48, 4, 4], [16, 8, 8], [8, 32, 4], [4, 8, 32], [5, 7, 20]] {
        // Cells that cover the box along every axis.
        let cell = (0..3).map(|a| (hi[a] - lo[a]) / (dims[a] as f32 - 2.0)).fold(0f32, f32::max);
        let spec = GridSpec::new(dims, lo - glam::Vec3::splat(cell), cell).unwrap();
        let inj = cpu::inject::inject(&texels, &spec, &Padded::new(&spec), lpv::inject::VPL_OFFSET_GATHER);
        let scene_occ = lpv::voxel::occluders(&scene.triangles, &spec);
        for bands in [2, 3] {
            let g = lpv::gather::GatherParams {
                directions: 8,
                levels: 3,
                occlusion: true,
                planar: lpv::sh::GATHER_PLANAR,
                bands,
                probes: true,
                ..Default::default()
            };
            let (b, b2) =
                cpu::gather::gather(&[spec], &[(&inj.cur, &inj.occ, Some(&scene_occ))], &g).unwrap().remove(0);
            assert!(b.iter().any(|&v| v > 0.0), "{dims:?}: the gather must find light");
            // The two-sided cells' rows follow the cells' (the walls give some in every grid).
            let sides = lpv::gather::side_planes(&spec, &scene_occ);
            let n = sides.site_count();
            assert!(n > 0 && b.len() == lpv::gather::side_rows(&spec, &sides) * 12, "{dims:?}: {n} sites");
            assert!(b[spec.cell_count() * 12..].iter().any(|&v| v > 0.0), "{dims:?}: the sides must find light");
            for march in [lpv::KernelLayout::Scalar, lpv::KernelLayout::Lanes16] {
                cl.set_kernel_layout(march);
                let (a, a2) = cl.gather(&spec, &inj, &scene_occ, &g).unwrap();
                let what = format!("{dims:?} {bands} bands {march:?}");
                assert_bits("cornell", &what, &a, &b, 0);
                assert_bits("cornell", &format!("{what} band 2"), &a2, &b2, 0);
            }
        }
    }
}
