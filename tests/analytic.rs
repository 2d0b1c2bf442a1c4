//! Analytic checks of `lpv::sh`: the face solid angles (by numerical integration and by
//! spherical trigonometry), the face directions and the geometry they name, SH
//! orthonormality, the clamped-cosine lobe, VPL flux, the clamping energy trap of
//! `../shared/reference/lpv-notes.md` §4, and the generated OpenCL header.
//!
//! Everything here is computed in f64 from first principles; the only inputs taken from
//! the library are the quantities under test.

use glam::Vec3;
use lpv::sh::*;
use std::f64::consts::PI;

// ---------------------------------------------------------------------------------------
// Quadrature helpers
// ---------------------------------------------------------------------------------------

/// Gauss–Legendre nodes and weights on [-1, 1] (Newton on P_n, f64).
fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    let nf = n as f64;
    for i in 0..n {
        // Tricomi's initial guess for the i-th root (descending).
        let mut z = (PI * (i as f64 + 0.75) / (nf + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            // P_n(z) and P_{n-1}(z) by the three-term recurrence.
            let (mut p0, mut p1) = (1.0f64, z);
            for k in 2..=n {
                let kf = k as f64;
                let p2 = ((2.0 * kf - 1.0) * z * p1 - (kf - 1.0) * p0) / kf;
                p0 = p1;
                p1 = p2;
            }
            let (pn, pnm1) = if n == 1 { (z, 1.0) } else { (p1, p0) };
            dp = nf * (z * pn - pnm1) / (z * z - 1.0);
            let dz = pn / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        x[i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

/// ∫_a^b ∫_c^d f(u, v) dv du with an n×n Gauss–Legendre product rule.
fn gl2(n: usize, (a, b): (f64, f64), (c, d): (f64, f64), f: impl Fn(f64, f64) -> f64) -> f64 {
    let (x, w) = gauss_legendre(n);
    let (hu, mu) = (0.5 * (b - a), 0.5 * (b + a));
    let (hv, mv) = (0.5 * (d - c), 0.5 * (d + c));
    let mut s = 0.0;
    for i in 0..n {
        for j in 0..n {
            s += w[i] * w[j] * f(mu + hu * x[i], mv + hv * x[j]);
        }
    }
    s * hu * hv
}

type V = [f64; 3];
fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V, b: V) -> V {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn norm(a: V) -> f64 {
    dot(a, a).sqrt()
}
fn add(a: V, b: V) -> V {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: V, s: f64) -> V {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn v64(v: Vec3) -> V {
    [v.x as f64, v.y as f64, v.z as f64]
}
fn v32(v: V) -> Vec3 {
    Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32)
}

/// Orthonormal frame (t, b) completing unit `n`.
fn frame(n: V) -> (V, V) {
    let helper = if n[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let t = cross(helper, n);
    let t = scale(t, 1.0 / norm(t));
    let b = cross(n, t);
    (t, b)
}

/// ∫_{S²} f(ω) dω by Gauss–Legendre in μ = cos θ about `axis` (each hemisphere μ<0,
/// μ>0 separately, so a kink on the great circle ⊥ axis is integrated exactly) times the
/// uniform (trapezoidal = exact for trig polynomials) rule in φ.
fn sphere_quad(axis: V, n_mu: usize, n_phi: usize, f: impl Fn(V) -> f64) -> f64 {
    let (x, w) = gauss_legendre(n_mu);
    let (t, b) = frame(axis);
    let dphi = 2.0 * PI / n_phi as f64;
    let mut s = 0.0;
    for (lo, hi) in [(-1.0, 0.0), (0.0, 1.0)] {
        let (h, m) = (0.5 * (hi - lo), 0.5 * (hi + lo));
        for i in 0..n_mu {
            let mu: f64 = m + h * x[i];
            let st = (1.0 - mu * mu).max(0.0).sqrt();
            for j in 0..n_phi {
                let phi = (j as f64 + 0.5) * dphi;
                let om = add(add(scale(t, st * phi.cos()), scale(b, st * phi.sin())), scale(axis, mu));
                s += w[i] * h * dphi * f(om);
            }
        }
    }
    s
}

/// Solid angle of the spherical triangle (a, b, c) seen from the origin
/// (Van Oosterom & Strackee 1983); vertices need not be unit.
fn triangle_solid_angle(a: V, b: V, c: V) -> f64 {
    let (la, lb, lc) = (norm(a), norm(b), norm(c));
    let num = dot(a, cross(b, c)).abs();
    let den = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
    2.0 * num.atan2(den)
}

/// Solid angle of the convex planar quad p0 p1 p2 p3 (in order) seen from the origin,
/// as the sum of the two spherical triangles (p0 p1 p2) and (p0 p2 p3).
fn quad_solid_angle(p: [V; 4]) -> f64 {
    triangle_solid_angle(p[0], p[1], p[2]) + triangle_solid_angle(p[0], p[2], p[3])
}

/// Solid angle (seen from the origin) of the axis-aligned square face of half-size `h`
/// centred at `c` with unit normal `n`, by integrating |n·p|/|p|³ over the square.
fn square_solid_angle_numeric(c: V, n: V, h: f64, gl_n: usize) -> f64 {
    let (t1, t2) = frame(n);
    let dist = dot(n, c).abs();
    gl2(gl_n, (-h, h), (-h, h), |u, v| {
        let p = add(c, add(scale(t1, u), scale(t2, v)));
        let r = norm(p);
        dist / (r * r * r)
    })
}

/// Tiny deterministic LCG → uniform in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn unit_vector(&mut self) -> V {
        loop {
            let v = [2.0 * self.next() - 1.0, 2.0 * self.next() - 1.0, 2.0 * self.next() - 1.0];
            let l = norm(v);
            if l > 0.1 && l <= 1.0 {
                return scale(v, 1.0 / l);
            }
        }
    }
}

fn axes64() -> Vec<V> {
    AXES.iter().map(|a| [a[0] as f64, a[1] as f64, a[2] as f64]).collect()
}

fn test_normals() -> Vec<V> {
    let mut ns = axes64();
    let mut rng = Lcg(0x1234_5678_9abc_def0);
    for _ in 0..6 {
        ns.push(rng.unit_vector());
    }
    ns
}

// ---------------------------------------------------------------------------------------
// 0. The quadrature itself
// ---------------------------------------------------------------------------------------

#[test]
fn gauss_legendre_is_exact_for_polynomials() {
    for n in [1usize, 2, 5, 16, 64] {
        let (x, w) = gauss_legendre(n);
        for k in 0..(2 * n) {
            let got: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(k as i32)).sum();
            let want = if k % 2 == 1 { 0.0 } else { 2.0 / (k as f64 + 1.0) };
            assert!((got - want).abs() < 1e-13, "GL{n}: ∫x^{k} = {got}, expected {want}");
        }
    }
}

// ---------------------------------------------------------------------------------------
// 1. Face solid angles
// ---------------------------------------------------------------------------------------

const TYPO_SIDE: f64 = 0.4234413544;

#[test]
fn far_face_solid_angle_two_derivations() {
    let closed = 4.0 * (11f64.sqrt() / 33.0).atan();
    assert!(
        (far_face_solid_angle_f64() - closed).abs() < 1e-15,
        "far_face_solid_angle_f64() = {}, closed form {closed}",
        far_face_solid_angle_f64()
    );
    // (i) cell size 2: face at distance 3, x, y ∈ [-1, 1].
    let numeric = gl2(64, (-1.0, 1.0), (-1.0, 1.0), |x, y| 3.0 * (x * x + y * y + 9.0).powf(-1.5));
    assert!((numeric - closed).abs() < 1e-7, "far face: GL64² integral {numeric}, closed form {closed}");
    // (ii) spherical trigonometry.
    let sph = quad_solid_angle([[-1.0, -1.0, 3.0], [1.0, -1.0, 3.0], [1.0, 1.0, 3.0], [-1.0, 1.0, 3.0]]);
    assert!((sph - closed).abs() < 1e-7, "far face: Van Oosterom–Strackee {sph}, closed form {closed}");
    // The f32 constant.
    let c = FAR_FACE_SOLID_ANGLE as f64;
    assert!((c - closed).abs() < 1e-7, "FAR_FACE_SOLID_ANGLE = {c}, closed form {closed}");
}

#[test]
fn side_face_solid_angle_two_derivations() {
    let closed = 2.0 * (3.0 * 11f64.sqrt() / 11.0).atan() - PI / 3.0;
    assert!(
        (side_face_solid_angle_f64() - closed).abs() < 1e-15,
        "side_face_solid_angle_f64() = {}, closed form {closed}",
        side_face_solid_angle_f64()
    );
    // (i) cell size 2: side face in the plane x = 1, y ∈ [1, 3], z ∈ [-1, 1].
    let numeric = gl2(64, (1.0, 3.0), (-1.0, 1.0), |y, z| (1.0 + y * y + z * z).powf(-1.5));
    assert!((numeric - closed).abs() < 1e-7, "side face: GL64² integral {numeric}, closed form {closed}");
    // (ii) spherical trigonometry.
    let sph = quad_solid_angle([[1.0, 1.0, -1.0], [1.0, 3.0, -1.0], [1.0, 3.0, 1.0], [1.0, 1.0, 1.0]]);
    assert!((sph - closed).abs() < 1e-7, "side face: Van Oosterom–Strackee {sph}, closed form {closed}");
    // The f32 constant.
    let c = SIDE_FACE_SOLID_ANGLE as f64;
    assert!((c - closed).abs() < 1e-7, "SIDE_FACE_SOLID_ANGLE = {c}, closed form {closed}");
    // The typo common in the wild must fail the same check.
    assert!(
        (TYPO_SIDE - closed).abs() > 1e-6,
        "typo value {TYPO_SIDE} is within 1e-6 of the closed form {closed}: the check cannot catch it"
    );
    // Nor may the two values be swapped.
    assert!(
        (FAR_FACE_SOLID_ANGLE as f64 - closed).abs() > 1e-3,
        "FAR_FACE_SOLID_ANGLE {} equals the side closed form {closed}",
        FAR_FACE_SOLID_ANGLE
    );
}

#[test]
fn faces_cover_the_sphere() {
    let five_closed = far_face_solid_angle_f64() + 4.0 * side_face_solid_angle_f64();
    assert!(
        (five_closed - 2.0 * PI / 3.0).abs() < 1e-12,
        "closed forms: far + 4·side = {five_closed}, expected 2π/3 = {}",
        2.0 * PI / 3.0
    );
    let five = FAR_FACE_SOLID_ANGLE as f64 + 4.0 * SIDE_FACE_SOLID_ANGLE as f64;
    assert!(
        (five - 2.0 * PI / 3.0).abs() < 1e-6,
        "f32 constants: far + 4·side = {five}, expected 2π/3 = {}",
        2.0 * PI / 3.0
    );
    let f = faces();
    assert_eq!(f.len(), 30, "faces() has {} entries, expected 30", f.len());
    let total: f64 = f.iter().map(|f| f.solid_angle as f64).sum();
    assert!((total - 4.0 * PI).abs() < 6e-6, "30 faces sum to {total} sr, expected 4π = {}", 4.0 * PI);
}

#[test]
fn faces_name_the_right_geometry() {
    let f = faces();
    assert_eq!(f.len(), 30, "faces() has {} entries, expected 30", f.len());
    let axes = axes64();
    for di in 0..6 {
        let of_dir: Vec<_> = f.iter().filter(|x| x.dir == di).collect();
        assert_eq!(of_dir.len(), 5, "direction {di}: {} faces, expected 5", of_dir.len());
        let d = axes[di];
        let far: Vec<_> = of_dir.iter().filter(|x| dot(v64(x.normal), d) > 0.5).collect();
        assert_eq!(far.len(), 1, "direction {di}: {} far faces (normal = d), expected 1", far.len());
        let mut side_normals: Vec<usize> = of_dir
            .iter()
            .filter(|x| dot(v64(x.normal), d).abs() < 1e-6)
            .map(|x| {
                axes.iter()
                    .position(|a| norm(add(*a, scale(v64(x.normal), -1.0))) < 1e-6)
                    .expect("side normal is an axis")
            })
            .collect();
        side_normals.sort();
        let mut want: Vec<usize> = (0..6).filter(|&e| dot(axes[e], d).abs() < 0.5).collect();
        want.sort();
        assert_eq!(side_normals, want, "direction {di}: side normals {side_normals:?}, expected axes {want:?}");
    }
    let s = 1.0; // cell size; solid angles are scale-free
    for (k, face) in f.iter().enumerate() {
        let d = axes[face.dir];
        let n = v64(face.normal);
        let is_far = dot(n, d) > 0.5;
        // Central direction: far face → d, side face → (2d + e)/√5.
        let want_c = if is_far { d } else { scale(add(scale(d, 2.0), n), 1.0 / 5f64.sqrt()) };
        let c = v64(face.central);
        assert!(
            norm(add(c, scale(want_c, -1.0))) < 1e-6,
            "face {k} (dir {}, normal {n:?}): central {c:?}, expected {want_c:?}",
            face.dir
        );
        // The face's actual geometry: destination cell centred at d·s, face centre at
        // d·s + n·s/2, half-size s/2, seen from the source centre (origin).
        let centre = add(scale(d, s), scale(n, s / 2.0));
        let towards = scale(centre, 1.0 / norm(centre));
        assert!(
            norm(add(c, scale(towards, -1.0))) < 1e-6,
            "face {k}: central {c:?} does not point at the face centre {centre:?}"
        );
        let omega = square_solid_angle_numeric(centre, n, s / 2.0, 16);
        let got = face.solid_angle as f64;
        assert!(
            (got - omega).abs() < 1e-6,
            "face {k} (dir {}, normal {n:?}): solid_angle {got}, integrated over the face {omega}",
            face.dir
        );
        let want_const = if is_far { FAR_FACE_SOLID_ANGLE } else { SIDE_FACE_SOLID_ANGLE };
        assert_eq!(
            face.solid_angle,
            want_const,
            "face {k}: solid_angle {} is not the {} constant",
            face.solid_angle,
            if is_far { "far" } else { "side" }
        );
    }
}

// ---------------------------------------------------------------------------------------
// 2. SH orthonormality
// ---------------------------------------------------------------------------------------

#[test]
fn sh_basis_is_orthonormal() {
    for i in 0..4 {
        for j in 0..4 {
            let got = sphere_quad([0.0, 0.0, 1.0], 32, 128, |w| {
                let b = basis(v32(w));
                b[i] as f64 * b[j] as f64
            });
            let want = if i == j { 1.0 } else { 0.0 };
            assert!((got - want).abs() < 1e-6, "∫ S{i} S{j} dω = {got}, expected {want}");
        }
    }
    // Band-1 functions are the stated multiples of y, z, x (notes §2 signs).
    let w = Vec3::new(0.36, 0.48, 0.8);
    let b = basis(w);
    let k = 3f64.sqrt() / (2.0 * PI.sqrt());
    let want = [1.0 / (2.0 * PI.sqrt()), -k * 0.48, k * 0.8, -k * 0.36];
    for i in 0..4 {
        assert!((b[i] as f64 - want[i]).abs() < 1e-6, "basis(w)[{i}] = {}, expected {}", b[i], want[i]);
    }
}

// ---------------------------------------------------------------------------------------
// 3. Clamped-cosine lobe
// ---------------------------------------------------------------------------------------

#[test]
fn cosine_lobe_matches_projection() {
    for n in test_normals() {
        let lobe = cosine_lobe(v32(n));
        let nf = v64(v32(n)); // the n the library saw
        for (k, &want) in lobe.iter().enumerate() {
            let got = sphere_quad(n, 32, 64, |w| dot(nf, w).max(0.0) * basis(v32(w))[k] as f64);
            assert!(
                (got - want as f64).abs() < 1e-5,
                "n = {n:?}: ∫⟨n,ω⟩₊ S{k} dω = {got}, cosine_lobe(n)[{k}] = {}",
                want
            );
        }
    }
}

// ---------------------------------------------------------------------------------------
// 4. One VPL
// ---------------------------------------------------------------------------------------

#[test]
fn vpl_flux_is_conserved_by_projection() {
    let phi = 2.5f64;
    for n in test_normals() {
        let exact = sphere_quad(n, 32, 64, |w| phi / PI * dot(n, w).max(0.0));
        assert!(
            (exact - phi).abs() < 1e-9 * phi,
            "n = {n:?}: ∫ (Φ/π)⟨n,ω⟩₊ dω = {exact}, \
             expected Φ = {phi}"
        );
        let c = cosine_lobe(v32(n)).map(|x| x * (phi / PI) as f32);
        let projected = sphere_quad(n, 32, 64, |w| {
            let b = basis(v32(w));
            (0..4).map(|k| c[k] as f64 * b[k] as f64).sum::<f64>()
        });
        assert!(
            (projected - phi).abs() < 1e-6 * phi,
            "n = {n:?}: ∫ Σ c_k S_k dω = {projected}, \
             expected Φ = {phi}"
        );
        let via_c0 = FLUX_FROM_C0 as f64 * c[0] as f64;
        assert!((via_c0 - phi).abs() < 1e-6 * phi, "n = {n:?}: FLUX_FROM_C0·c0 = {via_c0}, expected Φ = {phi}");
        let eval_via_lib = sphere_quad(n, 32, 64, |w| eval(&c, v32(w)) as f64);
        assert!(
            (eval_via_lib - phi).abs() < 1e-6 * phi,
            "n = {n:?}: ∫ eval(c, ω) dω = {eval_via_lib}, expected Φ = {phi}"
        );
    }
}

// ---------------------------------------------------------------------------------------
// 5. Energy trap
// ---------------------------------------------------------------------------------------

#[test]
fn clamping_face_fluxes_adds_energy() {
    let phi = 1.0f64;
    let c = cosine_lobe(Vec3::Z).map(|x| x * (phi / PI) as f32);
    // Behind the lobe the 2-band intensity is −Φ/(4π).
    let back = eval(&c, -Vec3::Z) as f64;
    assert!((back + phi / (4.0 * PI)).abs() < 1e-7, "I(−n) = {back}, expected −Φ/(4π) = {}", -phi / (4.0 * PI));
    let fluxes: Vec<f64> = faces().iter().map(|f| f.solid_angle as f64 * eval(&c, f.central) as f64).collect();
    let total: f64 = fluxes.iter().sum();
    assert!((total - phi).abs() < 1e-6 * phi, "Σ Δω·I(ω_c) over 30 faces = {total}, expected Φ = {phi}");
    let clamped: f64 = fluxes.iter().map(|x| x.max(0.0)).sum();
    let ratio = clamped / phi;
    assert!((1.137..=1.139).contains(&ratio), "Σ max(Δω·I(ω_c), 0) = {ratio}·Φ, expected ≈ 1.138·Φ");
    // Exact value: only the −d faces go negative (far: I = −Φ/(4π); sides: I = Φ(1/4 − 1/√5)/π),
    // so clamping adds (Δω_far/4 + 4·Δω_side·(1/√5 − 1/4))/π.
    let far = far_face_solid_angle_f64();
    let side = side_face_solid_angle_f64();
    let want = 1.0 + (far * 0.25 + 4.0 * side * (1.0 / 5f64.sqrt() - 0.25)) / PI;
    assert!((ratio - want).abs() < 1e-6, "clamped ratio {ratio}, closed form {want}");
}

// ---------------------------------------------------------------------------------------
// 6. OpenCL header
// ---------------------------------------------------------------------------------------

fn parse_f32_literal(tok: &str) -> f32 {
    let body = tok.strip_suffix('f').unwrap_or_else(|| panic!("literal {tok:?} lacks the f suffix"));
    body.parse::<f32>().unwrap_or_else(|e| panic!("literal {tok:?} does not parse: {e}"))
}

/// The literals of `__constant float4 NAME[..] = { ... };` / `__constant float NAME[..]`.
fn table_literals(h: &str, decl: &str) -> Vec<f32> {
    let start = h.find(decl).unwrap_or_else(|| panic!("header lacks {decl:?}"));
    let rest = &h[start + decl.len()..];
    let open = rest.find('{').expect("table opening brace");
    let close = rest.find("};").expect("table closing brace");
    rest[open + 1..close]
        .replace("(float4)", " ")
        .split(|c: char| c == ',' || c == '(' || c == ')' || c.is_whitespace())
        .filter(|t| !t.is_empty())
        .map(parse_f32_literal)
        .collect()
}

#[test]
fn cl_header_round_trips() {
    let h = cl_header();
    let defines = [
        ("SH_C0", SH_C0),
        ("SH_C1", SH_C1),
        ("LOBE_C0", LOBE_C0),
        ("LOBE_C1", LOBE_C1),
        ("FLUX_FROM_C0", FLUX_FROM_C0),
        ("INV_PI", (1.0 / PI) as f32),
        ("SQRT_PI", lpv::sh::SQRT_PI),
        ("SQRT_3PI", lpv::sh::SQRT_3PI),
        ("IRRADIANCE_CONE", lpv::sh::IRRADIANCE_CONE),
        ("FAR_FACE_SOLID_ANGLE", FAR_FACE_SOLID_ANGLE),
        ("SIDE_FACE_SOLID_ANGLE", SIDE_FACE_SOLID_ANGLE),
        ("TWO_OVER_SQRT_PI", lpv::sh::TWO_OVER_SQRT_PI),
        ("GATHER_MIN_T", lpv::sh::GATHER_MIN_T),
        ("GUARD", lpv::sh::RSM_GUARD),
        ("SUBPIX", lpv::sh::RSM_SUBPIX),
    ];
    // Integer layout constants (floats per cell of the shared buffers).
    let ints = [
        ("OCC_FLOATS", lpv::sh::OCC_FLOATS),
        ("RECORD_FLOATS", lpv::sh::RECORD_FLOATS),
        ("MARCH_WORDS", lpv::sh::MARCH_WORDS),
        ("DIRECTION_FLOATS", lpv::sh::DIRECTION_FLOATS),
        ("ROTATION_ROW_CELLS", lpv::sh::ROTATION_ROW_CELLS),
        ("ROTATION_FLOATS", lpv::sh::ROTATION_FLOATS),
        ("VIEW_FLOATS", lpv::sh::VIEW_FLOATS),
        ("TRI_FLOATS", lpv::sh::TRI_FLOATS),
        ("SNAP_INTS", lpv::sh::SNAP_INTS),
        ("CLIP_INTS", lpv::sh::CLIP_INTS),
        ("BAND_ROWS", lpv::sh::BAND_ROWS),
        ("MARCH_PLANE_FLAG", lpv::sh::MARCH_PLANE_FLAG as usize),
        ("MARCH_HIDE_FLAG", lpv::sh::MARCH_HIDE_FLAG as usize),
    ];
    let mut parsed = std::collections::HashMap::new();
    for line in h.lines().filter(|l| l.starts_with("#define ")) {
        let mut it = line.split_whitespace().skip(1);
        let name = it.next().unwrap_or_else(|| panic!("bad define line {line:?}"));
        let val = it.next().unwrap_or_else(|| panic!("define {name} without value"));
        assert!(it.next().is_none(), "define line {line:?} has trailing tokens");
        if let Some((_, want)) = ints.iter().find(|(n, _)| *n == name) {
            assert_eq!(val.parse::<usize>().ok(), Some(*want), "#define {name} {val}");
            continue;
        }
        parsed.insert(name.to_string(), parse_f32_literal(val));
    }
    for (name, _) in ints {
        assert!(h.contains(&format!("#define {name} ")), "header lacks #define {name}");
    }
    for (name, want) in defines {
        let got = *parsed.get(name).unwrap_or_else(|| panic!("header lacks #define {name}\n{h}"));
        assert_eq!(got.to_bits(), want.to_bits(), "#define {name}: parses to {got:e}, the f32 used is {want:e}");
    }
    assert_eq!(
        parsed.len(),
        defines.len(),
        "header defines {:?}, expected exactly {:?}",
        parsed.keys(),
        defines.map(|d| d.0)
    );

    let t = face_tables();
    for (decl, rows) in [
        ("__constant float4 FACE_EVAL[30]", &t.eval),
        ("__constant float4 FACE_EVAL_OCC[30]", &t.eval_occ),
        ("__constant float4 FACE_REPR[30]", &t.repr),
    ] {
        let lits = table_literals(&h, decl);
        let want: Vec<f32> = rows.iter().flatten().copied().collect();
        assert_eq!(lits.len(), 120, "{decl}: {} literals, expected 120", lits.len());
        for (i, (g, w)) in lits.iter().zip(&want).enumerate() {
            assert_eq!(g.to_bits(), w.to_bits(), "{decl}[{}].{}: parses to {g:e}, the f32 used is {w:e}", i / 4, i % 4);
        }
    }
    let lits = table_literals(&h, "__constant float FACE_WEIGHT[30]");
    assert_eq!(lits.len(), 30, "FACE_WEIGHT: {} literals, expected 30", lits.len());
    for (i, (g, w)) in lits.iter().zip(&t.weight).enumerate() {
        assert_eq!(g.to_bits(), w.to_bits(), "FACE_WEIGHT[{i}]: parses to {g:e}, the f32 used is {w:e}");
    }
    // The tables say what they claim (faces() order).
    let f = faces();
    for (k, face) in f.iter().enumerate() {
        assert_eq!(t.eval[k], basis(face.central), "FACE_EVAL[{k}] is not basis(central)");
        assert_eq!(t.eval_occ[k], basis(-face.central), "FACE_EVAL_OCC[{k}] is not basis(−central)");
        let lobe = cosine_lobe(face.normal);
        for (i, &l) in lobe.iter().enumerate() {
            let want = l as f64 / PI;
            assert!(
                (t.repr[k][i] as f64 - want).abs() < 1e-7,
                "FACE_REPR[{k}][{i}] = {}, expected lobe/π = {want}",
                t.repr[k][i]
            );
        }
        assert_eq!(
            t.weight[k], face.solid_angle,
            "FACE_WEIGHT[{k}] = {}, solid_angle {}",
            t.weight[k], face.solid_angle
        );
    }
    // Every f32-looking literal anywhere in the header parses.
    for tok in h.split(|c: char| !(c.is_ascii_alphanumeric() || c == '.' || c == '-' || c == '+')) {
        if tok.ends_with('f') && tok.starts_with(|c: char| c.is_ascii_digit() || c == '-') {
            parse_f32_literal(tok);
        }
    }
}
