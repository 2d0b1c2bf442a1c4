//! The oracle grid (`lpv::oracle`, `lpv oracle`) against closed forms, its black interior
//! of solids, its determinism across thread counts, and its two-sided cells.

#[path = "../../../tests/common/mod.rs"]
mod common;

use glam::{DVec3, Vec3};
use lpv::{GridSpec, Light, Scene, ShGrid};
use lpv_eval::oracle;
use std::f64::consts::PI;

/// The notes' basis (§2), written out here independently of the library.
fn basis(w: DVec3) -> [f64; 4] {
    let c0 = 1.0 / (2.0 * PI.sqrt());
    let c1 = 3f64.sqrt() / (2.0 * PI.sqrt());
    [c0, -c1 * w.y, c1 * w.z, -c1 * w.x]
}

/// A point light of intensity `I` at `q` over the plane y = 0 (a square of half-size
/// `A`, albedo ρ). The plane point `y` leaves radiance `ρ/π · I·cosθ/r²`, `r = |q − y|`,
/// `cosθ = q.y/r`; seen from `c` (height `c.y > 0`) it arrives along the ray direction
/// `u` (travelling `ω = −u`), so `c_k = ∫ L(u) S_k(−u) dω` over the directions with
/// `u.y < 0` whose hit `c + (c.y/−u.y)·u` lies in the square. The integral is done with the
/// midpoint rule in (`μ = −u.y`, `φ`), `dω = dμ dφ`, 3000 × 2000 points: within 1e-7 of
/// `c0` of the same rule at 9000 × 6000 (measured), far below the oracle's noise.
fn plane_coefficients(c: DVec3, q: DVec3, intensity: f64, half: f64) -> [f64; 4] {
    let (nm, np) = (3000, 2000);
    let mut k = [0f64; 4];
    let dw = (1.0 / nm as f64) * (2.0 * PI / np as f64);
    for i in 0..nm {
        let mu = (i as f64 + 0.5) / nm as f64;
        let s = (1.0 - mu * mu).sqrt();
        for j in 0..np {
            let phi = 2.0 * PI * (j as f64 + 0.5) / np as f64;
            let u = DVec3::new(s * phi.cos(), -mu, s * phi.sin());
            let y = c + u * (c.y / mu);
            if y.x.abs() > half || y.z.abs() > half {
                continue;
            }
            let r = (q - y).length();
            let l = intensity * (q.y / r) / (r * r) / PI; // per unit albedo
            let b = basis(-u);
            for n in 0..4 {
                k[n] += l * b[n] * dw;
            }
        }
    }
    k
}

#[test]
fn a_point_light_over_a_plane_matches_the_quadrature() {
    let half = 20.0f32;
    let albedo = Vec3::new(0.5, 0.6, 0.7);
    let tris = common::quad(1, 0.0, [-half, -half], [half, half], albedo).to_vec();
    let q = Vec3::new(0.3, 1.0, -0.2);
    let scene = Scene::new(tris, vec![Light::Point { position: q, intensity: Vec3::splat(4.0) }]).unwrap();
    // Four cell centres: x ∈ {−0.35, 0.15}, heights 0.4 and 0.9, z = −0.05.
    let spec = GridSpec::new([2, 2, 1], Vec3::new(-0.6, 0.15, -0.3), 0.5).unwrap();
    let o = oracle::compute(&scene, &spec, 4096, 7).unwrap();
    let lobe_up = [PI.sqrt() / 2.0, -(PI / 3.0).sqrt(), 0.0, 0.0]; // lobe(−n) for n = −Y
    for (y, x) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
        let c = spec.cell_centre(x, y, 0);
        let want = plane_coefficients(c.as_dvec3(), q.as_dvec3(), 4.0, half as f64);
        let got = o.grid.coeffs(x, y, 0);
        let i = 12 * spec.index(x, y, 0);
        for ch in 0..3 {
            let a = albedo[ch] as f64;
            let mut e_want = 0.0;
            let mut e_var = 0.0;
            for k in 0..4 {
                let (g, w, se) = (got[ch][k] as f64, a * want[k], o.se[i + 4 * ch + k] as f64);
                assert!(se < 0.01 * a * want[0], "cell ({x},{y}) ch {ch} k {k}: se {se} too large to test");
                assert!(
                    (g - w).abs() <= 4.0 * se + 1e-5 * a * want[0],
                    "cell ({x},{y}) ch {ch} coefficient {k}: oracle {g}, quadrature {w} (se {se})"
                );
                e_want += w * lobe_up[k];
                e_var += (se * lobe_up[k]).powi(2);
            }
            // The irradiance of a surface at the centre facing the plane (normal −Y), read
            // linearly from the cell (notes §5: dot product with the lobe around −n = +Y).
            let e: f64 = (0..4).map(|k| got[ch][k] as f64 * lobe_up[k]).sum();
            assert!(
                (e - e_want).abs() <= 4.0 * e_var.sqrt() + 1e-5 * e_want,
                "cell ({x},{y}) ch {ch}: irradiance {e} W/m², quadrature {e_want} (se {})",
                e_var.sqrt()
            );
        }
    }
    assert!(o.noise.relative_l2 > 0.0 && o.noise.relative_l2 < 0.01, "{:?}", o.noise);
}

/// The projection routine itself on fields with known coefficients: a constant radiance
/// `L` has `c0 = 4π·L·S0 = 2√π·L` and no band 1; `L(ω) = 1 + t·ω` (ω the direction light
/// travels, `−u`) has `c0 = 2√π` and band 1 `4π/3 · (−C1·t_y, C1·t_z, −C1·t_x)`
/// (`∫ ω_a ω_b dω = 4π/3 δ_ab`, `C1 = √3/(2√π)`), which pins the sign convention.
#[test]
fn projection_of_constant_and_linear_radiance() {
    let l = Vec3::new(1.0, 2.0, 3.0);
    let p = oracle::project(1024, 3, 11, |_| l);
    for ch in 0..3 {
        let c0 = 2.0 * PI.sqrt() * l[ch] as f64;
        assert!((p.mean[4 * ch] - c0).abs() < 1e-12 * c0, "c0 {} vs {c0}", p.mean[4 * ch]);
        assert_eq!(p.se[4 * ch], 0.0, "a constant band-0 integrand has no variance");
        for k in 1..4 {
            let (m, se) = (p.mean[4 * ch + k], p.se[4 * ch + k]);
            assert!(m.abs() <= 4.0 * se && se < 0.01 * c0, "ch {ch} k {k}: {m} (se {se})");
        }
    }
    let t = DVec3::new(0.3, -0.5, 0.4);
    let p = oracle::project(4096, 5, 2, |u| Vec3::splat((1.0 - t.dot(u.as_dvec3())) as f32));
    let c1 = 3f64.sqrt() / (2.0 * PI.sqrt());
    let want = [2.0 * PI.sqrt(), -c1 * t.y * 4.0 * PI / 3.0, c1 * t.z * 4.0 * PI / 3.0, -c1 * t.x * 4.0 * PI / 3.0];
    for (k, w) in want.iter().enumerate() {
        let (m, se) = (p.mean[k], p.se[k]);
        assert!((m - w).abs() <= 4.0 * se + 1e-6, "k {k}: {m} vs {w} (se {se})");
        assert!(se < 1e-2, "k {k}: se {se}");
    }
}

#[test]
fn cell_centres_inside_a_solid_box_are_exactly_black() {
    let (lo, hi) = (Vec3::new(-0.5, 0.2, -0.5), Vec3::new(0.5, 1.2, 0.5));
    let mut tris = common::closed_box(lo, hi, Vec3::splat(0.8));
    tris.extend(common::quad(1, 0.0, [-5.0, -5.0], [5.0, 5.0], Vec3::splat(0.5)));
    let lights = vec![
        Light::Point { position: Vec3::new(0.2, 3.0, 0.1), intensity: Vec3::splat(5.0) },
        Light::Directional { direction: Vec3::new(0.4, -1.0, 0.3), irradiance: Vec3::splat(1.0) },
    ];
    let scene = Scene::new(tris, lights).unwrap();
    // 5³ cells of 0.3 around the box centre: offsets −0.6 … 0.6; the inner 3³ are inside.
    let spec = GridSpec::new([5, 5, 5], (lo + hi) * 0.5 - Vec3::splat(0.75), 0.3).unwrap();
    let g: ShGrid = oracle::grid(&scene, &spec, 1024, 1).unwrap();
    let mut lit_outside = 0;
    for z in 0..5 {
        for y in 0..5 {
            for x in 0..5 {
                let c = g.coeffs(x, y, z);
                let inside = [x, y, z].iter().all(|&i| (1..=3).contains(&i));
                if inside {
                    assert!(c.iter().flatten().all(|&v| v.to_bits() == 0), "inside cell ({x},{y},{z}): {c:?}");
                } else if c[0][0] > 0.0 {
                    lit_outside += 1;
                }
            }
        }
    }
    assert_eq!(lit_outside, 125 - 27, "every centre outside the box sees lit surfaces");
}

/// The oracle of more bounces in a closed box of albedo ρ with a point light: one bounce
/// is the grid of before bit for bit; each further bounce adds light; with all of them the
/// band 0 is about 1/(1 − ρ) times the one-bounce grid's (the surfaces' exitant power
/// sums ρΦ + ρ²Φ + …, seen from inside; not exact per cell, so a band; measured
/// 2026-12-24: 385.4, 604.7, 733.0, 925.2 for 1, 2, 3, all bounces, all / 1 = 2.40
/// against 2.5).
#[test]
fn more_bounces_add_the_geometric_series_in_a_closed_box() {
    use lpv_eval::reference::Bounces;
    let rho = 0.6f32;
    let (lo, hi) = (Vec3::ZERO, Vec3::new(2.0, 1.0, 1.5));
    let scene = Scene::new(
        common::closed_box(lo, hi, Vec3::splat(rho)),
        vec![Light::Point { position: Vec3::new(0.7, 0.6, 0.5), intensity: Vec3::splat(2.0) }],
    )
    .unwrap();
    let spec = lpv::GridSpec::new([6, 3, 5], Vec3::splat(0.05), 0.3).unwrap();
    let band0 = |b: Bounces| -> f64 {
        let g = oracle::compute_bounces(&scene, &spec, 512, 7, 2, b).unwrap().grid;
        g.data.chunks_exact(4).map(|c| c[0] as f64).sum()
    };
    let one = oracle::compute(&scene, &spec, 512, 7).unwrap().grid;
    assert_eq!(oracle::compute_bounces(&scene, &spec, 512, 7, 2, Bounces::N(1)).unwrap().grid.data, one.data);
    let (b1, b2, b3, all) = (band0(Bounces::N(1)), band0(Bounces::N(2)), band0(Bounces::N(3)), band0(Bounces::All));
    eprintln!("band 0 over the grid: 1 {b1:.4}, 2 {b2:.4}, 3 {b3:.4}, all {all:.4}; all / 1 = {:.3}", all / b1);
    assert!(b1 < b2 && b2 < b3 && b3 < all, "{b1} {b2} {b3} {all}");
    let series = 1.0 / (1.0 - rho as f64);
    assert!((all / b1 / series - 1.0).abs() < 0.15, "all / one {} against {series}", all / b1);
}

/// A single oracle grid of the Cornell box has the product's two-sided cells (the planes
/// and sites of `lpv::gather::side_planes`), each site the projection at its position
/// exactly as at a cell centre (stream: cell count + site), finite; its cells are
/// `compute_bounces`'s bit for bit; with several cascades it has none.
#[test]
fn a_single_oracle_grid_has_the_products_two_sided_cells() {
    let scene = common::cornell();
    let cfg = lpv::Config { grid: lpv::GridPlacement::FitScene { cells: 8 }, ..Default::default() };
    let specs = lpv::cascade::specs_for(&cfg, &scene).unwrap();
    assert_eq!(specs.len(), 1);
    let spec = specs[0];
    let (rays, seed) = (32, 3);
    for bands in [2u32, 3] {
        let o = oracle::compute_cascades_bounces(&scene, &specs, rays, seed, bands, lpv_eval::reference::Bounces::N(1))
            .unwrap();
        let s = &o.grid.sides;
        let want = lpv::gather::side_planes(&spec, &lpv::voxel::occluders(&scene.triangles, &spec));
        assert!(!s.is_empty() && s.site_count() > 0, "the box's walls cross cells");
        assert_eq!((&s.slot, &s.planes, &s.sites), (&want.slot, &want.planes, &want.sites));
        assert_eq!(s.data.len(), 12 * s.site_count());
        assert_eq!(s.band2.len(), if bands == 3 { 15 * s.site_count() } else { 0 });
        assert!(s.data.iter().chain(&s.band2).all(|v| v.is_finite()));
        assert!(s.data.chunks_exact(4).any(|c| c[0] > 0.0), "some site sees lit walls");
        let cells =
            oracle::compute_bounces(&scene, &spec, rays, seed, bands, lpv_eval::reference::Bounces::N(1)).unwrap();
        assert!(cells.grid.sides.is_empty());
        assert_eq!(cells.grid.data, o.grid.data, "the cells as before");
        assert_eq!(cells.grid.band2, o.grid.band2);
        // Sites against `project` at their positions, directly.
        let tracer = lpv_eval::reference::Tracer::new(&scene);
        let at = lpv::gather::side_positions(&spec, s);
        let n = spec.cell_count() as u64;
        for site in [0, at.len() / 2, at.len() - 1] {
            let c = spec.origin + spec.cell_size * Vec3::from_array(at[site]);
            let p = oracle::project(rays, seed, n + site as u64, |u| match tracer.hit(c, u, u32::MAX) {
                Some(y) => y.albedo / std::f32::consts::PI * tracer.direct_irradiance(&y),
                None => Vec3::ZERO,
            });
            assert_eq!(&s.data[12 * site..][..12], &p.mean.map(|v| v as f32)[..], "site {site}");
            if bands == 3 {
                assert_eq!(&s.band2[15 * site..][..15], &p.band2.map(|v| v as f32)[..], "site {site} band 2");
            }
        }
    }
    // Written as `lpv oracle` writes it and read back: the same sides, the same reads; the
    // same sides on one thread.
    let o = oracle::compute_cascades(&scene, &specs, rays, seed, 2).unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let one = pool.install(|| oracle::compute_cascades(&scene, &specs, rays, seed, 2)).unwrap();
    assert_eq!(one.grid.sides, o.grid.sides, "the sides on one thread");
    let dir = common::Scratch::new("oracle-sides");
    oracle::write_oracle(&o, &dir).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("grid.json")).unwrap()).unwrap();
    assert_eq!(json["sides"]["cells"], o.grid.sides.len());
    assert_eq!(json["sides"]["sites"], o.grid.sides.site_count());
    let back = lpv::output::read_grid(&dir).unwrap();
    assert_eq!(back.sides.planes, o.grid.sides.planes);
    for q in lpv::gather::side_positions(&spec, &o.grid.sides) {
        let p = spec.origin + spec.cell_size * Vec3::from_array(q);
        for n in [Vec3::X, -Vec3::Y, Vec3::Z, Vec3::new(0.6, -0.8, 0.0)] {
            assert_eq!(back.irradiance(p, n), o.grid.irradiance(p, n), "at {p}, n {n}");
        }
    }
    // Several cascades: none.
    let cfg = lpv::Config { grid: lpv::GridPlacement::FitScene { cells: 8 }, cascades: 2, ..Default::default() };
    let specs = lpv::cascade::specs_for(&cfg, &scene).unwrap();
    assert_eq!(specs.len(), 2);
    let o = oracle::compute_cascades(&scene, &specs, 8, seed, 2).unwrap();
    assert!(o.grid.cascades().iter().all(|g| g.sides.is_empty()));
}
