//! CPU twin vs OpenCL, stage by stage, each stage fed the same input
//! (tolerances and their reasons: `tests/common/tolerances.rs`).

mod common;

use common::tolerances::{ulps, INJECT_ULPS, PROPAGATE_ABS, PROPAGATE_REL, RSM_ULPS};
use lpv::cpu;
use lpv::propagate::Padded;
use lpv::rsm::{views_for_lights, RsmTexels};
use lpv::{EnergyPolicy, GridSpec, PropagateParams, Scene};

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
fn rsm_cpu_matches_opencl() {
    let Some(mut cl) = common::opencl() else { return };
    for (name, scene, res) in scenes() {
        let views = views_for_lights(&scene.lights, scene.bounds());
        let a = cl.rsm(&scene.triangles, &views, res).unwrap();
        let b = cpu::rsm::render(&scene.triangles, &views, res);
        assert!(b.nrm_flag.iter().filter(|f| f[3] > 0.0).count() > 1000, "{name}: the test must see VPLs");
        compare_rsm(name, &a, &b);
    }
}

#[test]
fn injection_cpu_matches_opencl_bit_for_bit() {
    let Some(mut cl) = common::opencl() else { return };
    for (name, scene, res) in scenes() {
        let views = views_for_lights(&scene.lights, scene.bounds());
        let rsm = cpu::rsm::render(&scene.triangles, &views, res);
        let spec = grid_for(&scene);
        let a = cl.inject(&rsm, &spec).unwrap();
        let b = cpu::inject::inject(&rsm, &spec, &Padded::new(&spec));
        assert_bits(name, "light grid", &a.cur, &b.cur, INJECT_ULPS);
        assert_bits(name, "accumulation", &a.acc, &b.acc, INJECT_ULPS);
        assert_bits(name, "geometry volume", &a.gv, &b.gv, INJECT_ULPS);
        assert_bits(name, "opacity tensors", &a.occ, &b.occ, INJECT_ULPS);
        assert_bits(name, "flux partials", &a.stats, &b.stats, INJECT_ULPS);
        assert_bits(name, "flux sums", &a.counts.sums, &b.counts.sums, INJECT_ULPS);
        assert_eq!(a.counts.counters, b.counts.counters, "{name}: counters");
        assert!(b.gv.iter().any(|&g| g != 0.0) && b.cur.iter().any(|&g| g != 0.0), "{name}: non-trivial input");
    }
}

#[test]
fn propagation_cpu_matches_opencl_after_1_2_8_64_steps() {
    let Some(mut cl) = common::opencl() else { return };
    for (name, scene, res) in scenes() {
        let views = views_for_lights(&scene.lights, scene.bounds());
        let rsm = cpu::rsm::render(&scene.triangles, &views, res);
        let spec = grid_for(&scene);
        let inj = cpu::inject::inject(&rsm, &spec, &Padded::new(&spec));
        let cases = [
            (EnergyPolicy::ClampRescale, lpv::Formulation::Directional),
            (EnergyPolicy::Clamp, lpv::Formulation::Directional),
            (EnergyPolicy::ClampRescale, lpv::Formulation::Corrected),
            (EnergyPolicy::Signed, lpv::Formulation::Corrected),
            (EnergyPolicy::Clamp, lpv::Formulation::Crytek2009),
        ];
        for (policy, formulation) in cases {
            for steps in [1, 2, 8, 64] {
                let p = PropagateParams { steps, occlusion: true, occlusion_first_step: false, policy: policy.id(), formulation, limit_output: true, gather: Default::default() };
                let a = cl.propagate(&spec, &inj, &p).unwrap();
                let b = cpu::propagate::run(&spec, &inj, &p);
                for (what, x, y) in [("last grid", &a.last, &b.last), ("output", &a.out, &b.out)] {
                    let mut worst = 0f32;
                    for (i, (u, v)) in x.iter().zip(y.iter()).enumerate() {
                        let d = (u - v).abs();
                        worst = worst.max(d / (PROPAGATE_ABS + PROPAGATE_REL * v.abs()));
                        assert!(
                            d <= PROPAGATE_ABS + PROPAGATE_REL * v.abs(),
                            "{name} {policy:?} {formulation:?} {steps} steps: {what}[{i}] OpenCL {u} vs CPU {v}"
                        );
                    }
                    eprintln!("{name} {policy:?} {steps} steps {what}: worst {worst:.3} of the tolerance");
                }
            }
        }
    }
}

#[test]
fn gather_cpu_matches_opencl_bit_for_bit() {
    use common::tolerances::GATHER_ULPS;
    let Some(mut cl) = common::opencl() else { return };
    for (name, scene, res) in scenes() {
        let spec = grid_for(&scene);
        let texels = cpu::rsm::render(&scene.triangles, &views_for_lights(&scene.lights, scene.bounds()), res);
        let inj = cpu::inject::inject(&texels, &spec, &Padded::new(&spec));
        assert!(inj.occ.iter().any(|&v| v > 0.0), "{name}: the test must see occluders");
        for levels in [1, 3] {
            let g = lpv::gather::GatherParams { directions: 64, levels, switch_cells: 3, occlusion: true };
            let a = cl.gather(&spec, &inj, &g).unwrap();
            let b = cpu::gather::gather(&[spec], &[(&inj.cur, &inj.occ)], &g).unwrap().remove(0);
            assert!(b.iter().any(|&v| v > 0.0), "{name}: the gather must find light");
            assert_bits(name, &format!("gather (levels {levels})"), &a, &b, GATHER_ULPS);
        }
    }
}
