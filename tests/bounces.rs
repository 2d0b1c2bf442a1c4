//! The bounces after the first (`Config::bounces`, `src/bounce.rs`, decision 0025): the
//! twin against the kernels bit for bit, the geometric series of a closed box, and what
//! refuses them. Their accuracy against the path tracer's bounces is measured by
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
        (Config { transport: Transport::Directional, ..base }, "propagating transports carry one bounce"),
        (Config { cascades: 2, ..base }, "bounces re-emit into one grid"),
        (Config { temporal: 4, ..base }, "the animated mode"),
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
