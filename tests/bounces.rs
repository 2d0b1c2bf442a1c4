//! The bounces after the first (`Config::bounces`, `src/bounce.rs`, decision 0025): the
//! twin against the kernels bit for bit (gathered, propagated, the animated mode), the
//! geometric series of a closed box, the animated mode after a jump, and what refuses
//! them. Their accuracy against the path tracer's bounces is measured by
//! `lpv report` (docs/ACCURACY.md).

mod common;

use glam::Vec3;
use lpv::{Bounces, Config, Device, GridPlacement, Light, Lpv, Scene, Transport};

fn config(bounces: Bounces, bands: u32, device: Device) -> Config {
    Config {
        grid: GridPlacement::FitScene { cells: 12 },
        rsm_resolution: 128,
        bands,
        bounces,
        device,
        ..Config::default()
    }
}

/// Bands 0–1 and band 2, as bits.
fn bits(g: &lpv::ShGrid) -> Vec<u32> {
    g.data.iter().chain(&g.band2).map(|v| v.to_bits()).collect()
}

/// Band 0 summed over the grid's cells and channels.
fn band0(g: &lpv::ShGrid) -> f64 {
    g.data.chunks_exact(4).map(|c| c[0] as f64).sum()
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn the_twins_bounces_are_the_kernels_bit_for_bit() {
    let scene = common::cornell();
    for bands in [2, 3] {
        for b in [Bounces::N(2), Bounces::N(3), Bounces::All] {
            let cpu = Lpv::new(config(b, bands, Device::Cpu)).unwrap().compute(&scene).unwrap();
            let cl = Lpv::new(config(b, bands, Device::OpenCl)).unwrap().compute(&scene).unwrap();
            assert_eq!(bits(&cpu), bits(&cl), "bands {bands}, bounces {}", b.name());
            assert_eq!(cpu.stats.bounces, cl.stats.bounces, "bands {bands}, bounces {}", b.name());
        }
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn the_twins_propagated_bounces_are_the_kernels_bit_for_bit() {
    let scene = common::cornell();
    for steps in [16, 64] {
        for b in [Bounces::N(2), Bounces::All] {
            let transport = Transport::Directional;
            let c = |device| Config { transport, steps, ..config(b, 2, device) };
            let cpu = Lpv::new(c(Device::Cpu)).unwrap().compute(&scene).unwrap();
            let cl = Lpv::new(c(Device::OpenCl)).unwrap().compute(&scene).unwrap();
            assert_eq!(bits(&cpu), bits(&cl), "{steps} steps, bounces {}", b.name());
            assert_eq!(cpu.stats.bounces, cl.stats.bounces, "{steps} steps, bounces {}", b.name());
            assert_eq!(cpu.stats.flux_per_step, cl.stats.flux_per_step, "{steps} steps: the first bounce's");
        }
    }
}

on_each_device! {
    fn propagated_bounces_add_light_and_keep_the_first_bounces_steps(device: Device) {
        let scene = common::cornell();
        let run = |b| {
            let c = Config { transport: Transport::Directional, steps: 16, ..config(b, 2, device) };
            Lpv::new(c).unwrap().compute(&scene).unwrap()
        };
        let (one, two, all) = (run(Bounces::N(1)), run(Bounces::N(2)), run(Bounces::All));
        let (b1, b2, ba) = (band0(&one), band0(&two), band0(&all));
        eprintln!("{device:?}: propagation band 0 {b1:.3} {b2:.3} {ba:.3}; bounce 2 {:?}", two.stats.bounces.flux);
        assert!(b1 < b2 && b2 < ba, "{device:?}: band 0 {b1} {b2} {ba}");
        assert_eq!(two.stats.flux_per_step, one.stats.flux_per_step, "{device:?}: the frame's steps are the first bounce's");
        assert_eq!(two.stats.bounces.gathered, 1);
    }
}

on_each_device! {
    fn every_bounce_adds_light(device: Device) {
        let scene = common::cornell();
        let run = |b| Lpv::new(config(b, 0, device)).unwrap().compute(&scene).unwrap();
        let (one, two, three, all) = (run(Bounces::N(1)), run(Bounces::N(2)), run(Bounces::N(3)), run(Bounces::All));
        assert_eq!(one.stats.bounces, lpv::bounce::BounceStats::default(), "{device:?}: no bounce ran");
        let (b1, b2, b3, ba) = (band0(&one), band0(&two), band0(&three), band0(&all));
        assert!(b1 < b2 && b2 < b3 && b3 < ba, "{device:?}: band 0 {b1} {b2} {b3} {ba}");
        assert_eq!((two.stats.bounces.gathered, three.stats.bounces.gathered), (1, 2), "{device:?}");
        assert_eq!(three.stats.bounces.flux[0], two.stats.bounces.flux[0], "{device:?}: bounce 2 twice");
        assert!(all.stats.bounces.tail.is_some_and(|t| t.iter().all(|&f| f > 1.0)), "{device:?}");
    }
}

/// A closed box of albedo ρ with a point light inside: the walls receive all the light
/// each bounce leaves, so each bounce re-emits ρ times the last one's flux (the grid's
/// read keeps 0.93–0.97 of it, measured 2026-12-24), and all bounces' band 0 is about
/// 1/(1 − ρ) times one bounce's.
#[test]
fn bounces_in_a_closed_box_follow_the_geometric_series() {
    let rho = 0.6;
    let (lo, hi) = (Vec3::ZERO, Vec3::new(2.0, 1.0, 1.5));
    let scene = Scene::new(
        lpv::scene::shapes::closed_box(lo, hi, Vec3::splat(rho as f32)),
        vec![Light::Point { position: Vec3::new(0.7, 0.6, 0.5), intensity: Vec3::splat(2.0) }],
    )
    .unwrap();
    let run = |b| Lpv::new(config(b, 0, Device::Auto)).unwrap().compute(&scene).unwrap();
    let (one, four, all) = (run(Bounces::N(1)), run(Bounces::N(4)), run(Bounces::All));
    let f1: f64 = one.stats.injected_flux.iter().sum();
    let f: Vec<f64> = four.stats.bounces.flux.iter().map(|c| c.iter().sum()).collect();
    eprintln!("re-emitted: bounce 1 {f1:.4}, then {f:.4?}; band 0 one {:.4}, all {:.4}", band0(&one), band0(&all));
    let mut last = f1;
    for (j, &fj) in f.iter().enumerate() {
        let r = fj / last;
        assert!((0.9 * rho..=1.1 * rho).contains(&r), "bounce {}: ratio {r} against ρ = {rho}", j + 2);
        last = fj;
    }
    let series = 1.0 / (1.0 - rho);
    let ratio = band0(&all) / band0(&one);
    assert!((0.9 * series..=1.1 * series).contains(&ratio), "all / one {ratio} against {series}");
}

#[test]
fn bounces_refuse_what_does_not_re_emit() {
    let base = Config { bounces: Bounces::N(2), ..Config::default() };
    for (c, want) in [
        (Config { cascades: 2, ..base }, "bounces re-emit into one grid"),
        (Config { transport: Transport::Corrected, ..base }, "--formulation corrected: its bounces gain energy"),
        (Config { temporal: 4, ..base }, "the animated mode accumulates every bounce"),
        (Config { bounces: Bounces::N(0), ..base }, "bounces 0: must be 1..=16"),
        (Config { bounces: Bounces::N(17), ..base }, "bounces 17"),
    ] {
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains(want), "{e}");
    }
    assert_eq!(Bounces::parse("all"), Ok(Bounces::All));
    assert_eq!(Bounces::parse("3"), Ok(Bounces::N(3)));
    assert!(Bounces::parse("0").is_err() && Bounces::parse("two").is_err());
}

/// The animated mode (`Config::temporal` k > 1) with all bounces, `bands` bands.
fn animated(k: u32, bands: u32, device: Device) -> Config {
    Config { temporal: k, ..config(Bounces::All, bands, device) }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn the_animated_modes_bounces_are_the_twins_bit_for_bit() {
    // Still frames, a jump, still again: the complete first frame (its bounces spread over
    // the partial grids), the feedback after it, and the feedback across the jump.
    let scene = common::cornell();
    let jumped = common::moved(&scene, 0.3);
    for bands in [2, 3] {
        let (mut cpu, mut cl) =
            (Lpv::new(animated(4, bands, Device::Cpu)).unwrap(), Lpv::new(animated(4, bands, Device::OpenCl)).unwrap());
        for f in 0..7 {
            let s = if (2..5).contains(&f) { &jumped } else { &scene };
            let (a, b) = (cpu.compute(s).unwrap(), cl.compute(s).unwrap());
            assert_eq!(bits(&a), bits(&b), "bands {bands}, frame {f}");
            assert_eq!(a.stats.bounces, b.stats.bounces, "bands {bands}, frame {f}");
            assert_eq!(a.stats.bounces.from_previous_frame, f > 0, "bands {bands}, frame {f}");
        }
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn the_animated_modes_coarsened_feedback_is_the_twins_bit_for_bit() {
    // A 32-cell frame, whose feedback gathers on a 16-cell grid (bounce::feedback_spec):
    // the seed and the feedback there, each read back at every row of the frame's grid.
    let scene = common::cornell();
    let c = |device| Config { grid: GridPlacement::FitScene { cells: 32 }, ..animated(4, 3, device) };
    let (mut cpu, mut cl) = (Lpv::new(c(Device::Cpu)).unwrap(), Lpv::new(c(Device::OpenCl)).unwrap());
    for f in 0..3 {
        let (a, b) = (cpu.compute(&scene).unwrap(), cl.compute(&scene).unwrap());
        assert_eq!(a.spec.dims.into_iter().max(), Some(32), "frame {f}");
        assert_eq!(bits(&a), bits(&b), "frame {f}");
        assert_eq!(a.stats.bounces, b.stats.bounces, "frame {f}");
    }
}

on_each_device! {
    fn the_animated_modes_bounces_hold_the_complete_frames_light_and_follow_a_jump(device: Device) {
        // Frame 0 re-emits the read of the seed's bounces; later frames re-emit the last
        // frame's grid, each through the feedback gather. A still light stays within 5 %
        // of the complete frame's band 0 (the feedback's fixed point holds every bounce,
        // the complete frame 3 and a tail: measured +1.2 % to +4.0 %); after a jump the
        // grid settles (within 1 % of its value 10k frames on) in at most 5k frames
        // (measured 1.0 % after 4k, 0.5 % after 5k: the feedback's own rate), within 6 % of
        // the complete frame of the new light (measured +1.8 %).
        let scene = common::cornell();
        let jumped = common::moved(&scene, 0.3);
        let k = 4;
        let complete = |s: &Scene| Lpv::new(config(Bounces::All, 0, device)).unwrap().compute(s).unwrap();
        let (still, after) = (band0(&complete(&scene)), band0(&complete(&jumped)));
        let mut a = Lpv::new(animated(k, 0, device)).unwrap();
        let mut seq = Vec::new();
        for f in 0..12 * k as usize {
            seq.push(band0(&a.compute(if f < 2 * k as usize { &scene } else { &jumped }).unwrap()));
        }
        eprintln!("{device:?}: complete {still:.3} / {after:.3}; animated {seq:.3?}");
        for (f, &b) in seq.iter().enumerate().take(2 * k as usize) {
            assert!((b / still - 1.0).abs() < 0.05, "{device:?}: still frame {f}: {b} against {still}");
        }
        let settled = *seq.last().unwrap();
        assert!((settled / after - 1.0).abs() < 0.06, "{device:?}: settled {settled} against {after}");
        let jump = 2 * k as usize;
        let late = seq[jump + 5 * k as usize..].iter().all(|&b| (b / settled - 1.0).abs() < 0.01);
        assert!(late, "{device:?}: not settled 5k frames after the jump: {:?}", &seq[jump..]);
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn the_animated_modes_seed_starts_at_its_feedbacks_fixed_point() {
    // A 3-band grid (24 cells) whose feedback gathers in 2 bands: the seed is the series of
    // the feedback's own gather (bounce::series), so a still light's first frames hold
    // the band 0 they settle at. Measured: within 0.05 % of frame 8k's over the first 2k
    // frames; seeded with the complete frame's 3-band series they started 1.2–1.4 % low
    // and drifted up over 6k frames (decision 0029).
    let scene = common::cornell();
    let c = Config { grid: GridPlacement::FitScene { cells: 24 }, ..config(Bounces::All, 0, Device::OpenCl) };
    let k = 4;
    let mut a = Lpv::new(Config { temporal: k, ..c }).unwrap();
    let seq: Vec<f64> = (0..8 * k as usize).map(|_| band0(&a.compute(&scene).unwrap())).collect();
    let settled = *seq.last().unwrap();
    for (f, &b) in seq.iter().enumerate().take(2 * k as usize) {
        assert!((b / settled - 1.0).abs() < 0.005, "frame {f}: band 0 {b} against {settled} at frame {}", 8 * k - 1);
    }
}
