//! The animated mode (`Config::temporal`, decision 0021): the probe hierarchy spread over
//! frames. Its flicker, error against the complete frame and recovery after a jump are
//! measured by `lpv stability` (crates/lpv-eval/tests/stability.rs bounds them).

mod common;

use lpv::{Config, Device, GridPlacement, KernelLayout, Lpv, Tuning};

fn config(temporal: u32, device: Device) -> Config {
    Config { grid: GridPlacement::FitScene { cells: 12 }, rsm_resolution: 128, temporal, device, ..Config::default() }
}

/// Bands 0–1 and, in a 3-band grid, band 2, as bits.
fn bits(g: &lpv::ShGrid) -> Vec<u32> {
    g.data.iter().chain(&g.band2).map(|v| v.to_bits()).collect()
}

on_each_device! {
    fn a_still_light_gives_the_first_frame_again_and_the_complete_frame_up_to_rounding(device: Device) {
        let scene = common::cornell();
        let mut a = Lpv::new(config(4, device)).unwrap();
        let first = a.compute(&scene).unwrap();
        for k in 1..6 {
            let g = a.compute(&scene).unwrap();
            assert_eq!(bits(&g), bits(&first), "{device:?}: frame {k} of a still light");
        }
        // The complete frame sums its directions in one pass, the animated mode per part:
        // only the summation order differs (measured 8.5e-8 relative L2 on the 32³ box).
        let full = Lpv::new(config(1, device)).unwrap().compute(&scene).unwrap();
        let (mut num, mut den) = (0f64, 0f64);
        for (x, y) in first.data.iter().zip(&full.data) {
            num += ((x - y) as f64).powi(2);
            den += (*y as f64).powi(2);
        }
        assert!((num / den).sqrt() < 1e-5, "{device:?}: animated vs complete {}", (num / den).sqrt());
    }
}

on_each_device! {
    fn after_a_jump_the_grid_is_the_complete_frame_of_the_new_light_within_3k_frames(device: Device) {
        // Each frame updates the k-th part of every level; a level reads the coarser
        // level's parts, so after 3k frames every part was computed from the new light's
        // final inputs: the grid is a fresh pipeline's first frame, bit for bit.
        let k = 4;
        let scene = common::cornell();
        let jumped = common::moved(&scene, 0.4);
        let mut a = Lpv::new(config(k, device)).unwrap();
        a.compute(&scene).unwrap();
        a.compute(&scene).unwrap();
        let fresh = Lpv::new(config(k, device)).unwrap().compute(&jumped).unwrap();
        let mut differ_before = false;
        for f in 0..3 * k {
            let g = a.compute(&jumped).unwrap();
            if f + 1 < k {
                differ_before |= bits(&g) != bits(&fresh);
            }
            if f + 1 == 3 * k {
                assert_eq!(bits(&g), bits(&fresh), "{device:?}: {} frames after the jump", f + 1);
            }
        }
        assert!(differ_before, "{device:?}: the animated mode must lag behind a jump");
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn a_moving_light_gives_the_twins_grids_bit_for_bit_in_both_layouts() {
    let scene = common::cornell();
    // The fitted cube, and a box twice as deep along z (the probes then run in the lanes'
    // frame turned to z, gather::row_axis; their paths' blocks refresh in that frame).
    let (lo, hi) = scene.bounds();
    let deep = GridPlacement::FitBounds { min: lo, max: hi + glam::Vec3::Z * (hi.z - lo.z), cells: 16 };
    for (bands, grid) in [(2, None), (3, None), (3, Some(deep))] {
        let c = |device| {
            let base = Config { bands, ..config(4, device) };
            Config { grid: grid.unwrap_or(base.grid), ..base }
        };
        let mut twin = Lpv::new(c(Device::Cpu)).unwrap();
        let layouts = [KernelLayout::Lanes16, KernelLayout::Scalar];
        let mut cl: Vec<Lpv> = layouts
            .iter()
            .map(|&kernel_layout| {
                Lpv::with_tuning(c(Device::OpenCl), Tuning { kernel_layout, ..Tuning::default() }).unwrap()
            })
            .collect();
        for f in 0..7 {
            let sc = common::moved(&scene, 0.01 * f as f32);
            let g = twin.compute(&sc).unwrap();
            assert_eq!(g.band2.len(), if bands == 3 { g.spec.cell_count() * 15 } else { 0 });
            let want = bits(&g);
            for (lpv, layout) in cl.iter_mut().zip(layouts) {
                assert_eq!(bits(&lpv.compute(&sc).unwrap()), want, "{bands} bands, {grid:?}, frame {f}, {layout:?}");
            }
        }
    }
}

#[test]
fn the_animated_mode_is_refused_where_it_cannot_run() {
    let e = |c: Config, t: Tuning| Lpv::with_tuning(c, t).err().expect("refused").to_string();
    let c = config(4, Device::Cpu);
    assert!(e(Config { temporal: 0, ..c }, Tuning::default()).contains("temporal 0: must be 1..=32"));
    assert!(e(Config { temporal: 33, ..c }, Tuning::default()).contains("temporal 33"));
    // At most as many frames as level 0 has directions.
    let msg = e(Config { temporal: 16, directions: 8, ..c }, Tuning::default());
    assert!(msg.contains("spreads 8 directions over at most as many frames"), "{msg}");
    // The probe hierarchy only: not the full march, cascades or propagation.
    for (bad, t) in [
        (c, Tuning { probes: false, ..Tuning::default() }),
        (Config { cascades: 2, ..c }, Tuning::default()),
        (Config { transport: lpv::Transport::Directional, ..c }, Tuning::default()),
    ] {
        let msg = e(bad, t);
        assert!(msg.contains("the animated mode spreads the gather's probe hierarchy"), "{msg}");
    }
    assert!(Lpv::new(config(32, Device::Cpu)).is_ok());
}
