//! `lpv render --from-grid` and `lpv compare-grids` (`lpv_eval::grid_compare`).

#[path = "../../../tests/common/mod.rs"]
mod common;

use glam::Vec3;
use lpv::{GridSpec, ShGrid};
use lpv_eval::grid_compare::{boundary_distance, compare_grids, owned_cells, surface_distance};

#[test]
fn compare_grids_identity_scaling_and_placement() {
    let spec = GridSpec::new([6, 5, 4], Vec3::new(-1.0, 0.0, 2.0), 0.25).unwrap();
    let b = common::random_grid(spec, 9);
    let m = compare_grids(&b, &b, None).unwrap();
    assert_eq!((m.relative_l2, m.relative_l2_band0, m.relative_l2_band1), (0.0, 0.0, Some(0.0)));
    assert_eq!(m.energy_ratio, 1.0);
    assert_eq!(m.energy_ratio_rgb, [Some(1.0); 3]);
    // A = B against 2B: ‖B − 2B‖ / ‖2B‖ = 1/2, energy 1/2; A = 2B against B: 1 and 2.
    let m = compare_grids(&b, &common::scaled(&b, 2.0), None).unwrap();
    for v in [m.relative_l2, m.relative_l2_band0, m.relative_l2_band1.unwrap(), m.energy_ratio] {
        assert!((v - 0.5).abs() < 1e-12, "{m:?}");
    }
    let m = compare_grids(&common::scaled(&b, 2.0), &b, None).unwrap();
    assert!((m.relative_l2 - 1.0).abs() < 1e-12 && (m.energy_ratio - 2.0).abs() < 1e-12, "{m:?}");
    // Rows by distance to the boundary: the shell counts of a 6×5×4 grid.
    assert_eq!(m.distance_to, "boundary");
    let counts: Vec<usize> = m.by_distance.iter().map(|r| r.cells).collect();
    assert_eq!(counts, vec![120 - 24, 24, 0, 0, 0, 0, 0]);
    assert_eq!(m.by_distance[6].distance, ">=6");
    let (sa, sb): (f64, f64) =
        (m.by_distance.iter().map(|r| r.a0_sum).sum(), m.by_distance.iter().map(|r| r.b0_sum).sum());
    assert!((sa / sb - 2.0).abs() < 1e-12);
    // Another placement is an error.
    for other in [
        GridSpec::new([6, 5, 4], Vec3::new(-1.0, 0.0, 2.1), 0.25).unwrap(),
        GridSpec::new([6, 5, 4], Vec3::new(-1.0, 0.0, 2.0), 0.3).unwrap(),
        GridSpec::new([6, 5, 5], Vec3::new(-1.0, 0.0, 2.0), 0.25).unwrap(),
    ] {
        let e = compare_grids(&common::random_grid(other, 1), &b, None).unwrap_err().to_string();
        assert!(e.contains("placements differ"), "{e}");
    }
    assert!(compare_grids(&b, &ShGrid::zeros(spec), None).is_err(), "a zero reference");
}

#[test]
fn compare_grids_owned_cells_are_the_cells_a_reader_of_the_cascades_uses() {
    // Two cascades: a 4×4×2 fine grid (cells 0.5) at (1, 1, 0), inside the 6×6×4 coarse
    // grid (cells 1) at the origin, on its cells 1..3 × 1..3 × 0..1: 8 coarse cells under it.
    let fine = GridSpec::new([4, 4, 2], Vec3::new(1.0, 1.0, 0.0), 0.5).unwrap();
    let coarse = GridSpec::new([6, 6, 4], Vec3::ZERO, 1.0).unwrap();
    let b = ShGrid { coarser: vec![common::random_grid(coarse, 4)], ..common::random_grid(fine, 3) };
    let owned = owned_cells(&b);
    assert_eq!(owned.len(), 32 + 144);
    assert!(owned[..32].iter().all(|&o| o), "every cell of the finest cascade");
    let under = |x: usize, y: usize, z: usize| (1..3).contains(&x) && (1..3).contains(&y) && z < 1;
    for z in 0..4 {
        for y in 0..6 {
            for x in 0..6 {
                assert_eq!(owned[32 + coarse.index(x, y, z)], !under(x, y, z), "coarse cell ({x}, {y}, {z})");
            }
        }
    }
    // A differs from B only in the coarse cells under the fine cascade: pooled and
    // per-cascade errors see it, the owned cells do not.
    let mut a = b.clone();
    for i in (0..144).filter(|&i| !owned[32 + i]) {
        for v in &mut a.coarser[0].data[12 * i..12 * i + 12] {
            *v *= 3.0;
        }
    }
    let m = compare_grids(&a, &b, None).unwrap();
    assert!(m.relative_l2 > 0.1 && m.cascade_relative_l2[1].unwrap() > 0.1, "{m:?}");
    assert_eq!((m.owned_relative_l2, m.owned_energy_ratio), (Some(0.0), Some(1.0)));
    // Twice B in the owned coarse cells only: ‖a − b‖ over the owned cells is ‖b‖ there.
    let mut a = b.clone();
    for i in (0..144).filter(|&i| owned[32 + i]) {
        for v in &mut a.coarser[0].data[12 * i..12 * i + 12] {
            *v *= 2.0;
        }
    }
    let m = compare_grids(&a, &b, None).unwrap();
    let sq = |c: &[f32]| c.iter().map(|&v| (v as f64).powi(2)).sum::<f64>();
    let changed: f64 = (0..144).filter(|&i| owned[32 + i]).map(|i| sq(&b.coarser[0].data[12 * i..12 * i + 12])).sum();
    let expect = (changed / (changed + sq(&b.data))).sqrt();
    assert!((m.owned_relative_l2.unwrap() - expect).abs() < 1e-9, "{:?} against {expect}", m.owned_relative_l2);
    // A single grid: its cells are all owned, the owned figures the pooled ones.
    let m = compare_grids(&common::scaled(&common::random_grid(fine, 3), 2.0), &common::random_grid(fine, 3), None)
        .unwrap();
    assert!((m.owned_relative_l2.unwrap() - m.relative_l2).abs() < 1e-12, "{m:?}");
    assert!((m.owned_energy_ratio.unwrap() - m.energy_ratio).abs() < 1e-12, "{m:?}");
}

#[test]
fn surface_distance_of_planes() {
    let spec = GridSpec::new([4, 8, 4], Vec3::ZERO, 1.0).unwrap();
    // A plane through the middle of layer y = 2, overhanging the grid.
    let plane = common::quad(1, 2.5, [-1.0, -1.0], [5.0, 5.0], Vec3::ONE);
    let d = surface_distance(&plane, &spec);
    for y in 0..8 {
        assert_eq!(d[spec.index(1, y, 3)], (y as i64 - 2).unsigned_abs() as u32, "layer {y}");
    }
    // A plane on the face between layers 2 and 3 marks both; a small triangle one cell.
    let d = surface_distance(&common::quad(1, 3.0, [-1.0, -1.0], [5.0, 5.0], Vec3::ONE), &spec);
    assert_eq!((0..8).map(|y| d[spec.index(0, y, 0)]).collect::<Vec<_>>(), vec![2, 1, 0, 0, 1, 2, 3, 4]);
    let tri = lpv::Triangle {
        v: [Vec3::new(1.2, 5.2, 2.2), Vec3::new(1.8, 5.2, 2.2), Vec3::new(1.2, 5.8, 2.8)],
        albedo: Vec3::ONE,
    };
    let d = surface_distance(&[tri], &spec);
    assert_eq!(d.iter().filter(|&&v| v == 0).count(), 1);
    assert_eq!(d[spec.index(1, 5, 2)], 0);
    assert_eq!(d[spec.index(3, 1, 0)], 4, "Chebyshev: max(2, 4, 2)");
    assert!(surface_distance(&common::quad(1, 50.0, [0.0, 0.0], [1.0, 1.0], Vec3::ONE), &spec)
        .iter()
        .all(|&v| v == u32::MAX));
    assert_eq!(boundary_distance(&spec)[spec.index(1, 3, 2)], 1);
}
