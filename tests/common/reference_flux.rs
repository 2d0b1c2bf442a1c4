//! Independent reference for the flux (W, RGB) that the directly lit surfaces of a
//! triangle scene reflect: the quantity the reflective shadow maps must reproduce
//! (Σ over VPLs of Φ = albedo·I·ω_t, resp. albedo·E⊥·A⊥; lpv-notes §1).
//!
//! Uses nothing of `lpv` but the public [`lpv::Triangle`] and [`lpv::Light`] types:
//! deterministic direction / ray quadratures and brute-force, two-sided Möller–Trumbore
//! ray casting in f64.

use lpv::{Light, Triangle};

type V = [f64; 3];

fn v(a: glam::Vec3) -> V {
    [a.x as f64, a.y as f64, a.z as f64]
}
fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add(a: V, b: V) -> V {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: V, s: f64) -> V {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V, b: V) -> V {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn normalize(a: V) -> V {
    scale(a, 1.0 / dot(a, a).sqrt())
}

/// Orthonormal (t, b) completing unit `n`.
fn frame(n: V) -> (V, V) {
    let helper = if n[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let t = normalize(cross(helper, n));
    (t, cross(n, t))
}

/// Two-sided Möller–Trumbore: ray parameter of the hit, if any (t > tiny).
fn intersect(o: V, d: V, tri: &[V; 3]) -> Option<f64> {
    let e1 = sub(tri[1], tri[0]);
    let e2 = sub(tri[2], tri[0]);
    let p = cross(d, e2);
    let det = dot(e1, p);
    let scale_ref = dot(e1, e1).sqrt() * dot(e2, e2).sqrt() * dot(d, d).sqrt();
    if det.abs() <= 1e-14 * scale_ref {
        return None; // parallel (or degenerate triangle)
    }
    let inv = 1.0 / det;
    let s = sub(o, tri[0]);
    let u = dot(s, p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = cross(s, e1);
    let w = dot(d, q) * inv;
    if w < 0.0 || u + w > 1.0 {
        return None;
    }
    let t = dot(e2, q) * inv;
    (t > 1e-9).then_some(t)
}

/// Albedo (RGB) of the nearest triangle hit by the ray, if any.
fn nearest_albedo(o: V, d: V, tris: &[([V; 3], V)]) -> Option<V> {
    let mut best: Option<(f64, V)> = None;
    for (tri, alb) in tris {
        if let Some(t) = intersect(o, d, tri) {
            if best.map_or(true, |(bt, _)| t < bt) {
                best = Some((t, *alb));
            }
        }
    }
    best.map(|(_, a)| a)
}

/// Sum over `n` equal-area directions (spherical Fibonacci lattice) of the cap
/// `cos θ ∈ [cos_min, 1]` around `axis`, each of solid angle `2π(1 − cos_min)/n`:
/// Σ albedo(hit)·dω (RGB), i.e. the albedo-weighted solid angle seen from `o`.
fn cap_sum(o: V, axis: V, cos_min: f64, n: usize, tris: &[([V; 3], V)]) -> V {
    let (t, b) = frame(axis);
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt()); // golden angle
    let d_omega = 2.0 * std::f64::consts::PI * (1.0 - cos_min) / n as f64;
    let mut acc = [0.0; 3];
    for i in 0..n {
        // Centre of the i-th equal-area band in cos θ: all inside the cap (hard cutoff).
        let c = 1.0 - (i as f64 + 0.5) / n as f64 * (1.0 - cos_min);
        let s = (1.0 - c * c).max(0.0).sqrt();
        let phi = golden * i as f64;
        let dir = add(add(scale(t, s * phi.cos()), scale(b, s * phi.sin())), scale(axis, c));
        if let Some(a) = nearest_albedo(o, dir, tris) {
            acc = add(acc, a);
        }
    }
    scale(acc, d_omega)
}

/// Total flux (W, RGB) reflected by the surfaces the light hits directly, estimated with
/// about `samples` directions (spot, point) or parallel rays (directional).
///
/// - Spot / point: Σ_ω albedo(hit)·I·dω over an equal-area quadrature of the cone
///   (angle to the axis ≤ cutoff) or of the whole sphere; no hit contributes 0.
/// - Directional: Σ over a grid of parallel rays on a plane ⊥ the direction covering the
///   scene's projected bounding rectangle, each carrying E⊥·dA⊥, of albedo(nearest hit).
pub fn reflected_flux(tris: &[Triangle], light: &Light, samples: usize) -> [f64; 3] {
    let samples = samples.max(1);
    let tris: Vec<([V; 3], V)> = tris.iter().map(|t| ([v(t.v[0]), v(t.v[1]), v(t.v[2])], v(t.albedo))).collect();
    let mul = |a: V, b: V| [a[0] * b[0], a[1] * b[1], a[2] * b[2]];
    match *light {
        Light::Spot { position, direction, cutoff_deg, intensity } => {
            let cos_min = (cutoff_deg as f64).to_radians().cos();
            let s = cap_sum(v(position), normalize(v(direction)), cos_min, samples, &tris);
            mul(s, v(intensity))
        }
        Light::Point { position, intensity } => {
            let s = cap_sum(v(position), [0.0, 0.0, 1.0], -1.0, samples, &tris);
            mul(s, v(intensity))
        }
        Light::Directional { direction, irradiance } => {
            if tris.is_empty() {
                return [0.0; 3];
            }
            let d = normalize(v(direction));
            let (t, b) = frame(d);
            // Extent of the scene in (t, b, d) coordinates.
            let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for (tri, _) in &tris {
                for p in tri {
                    let c = [dot(*p, t), dot(*p, b), dot(*p, d)];
                    for k in 0..3 {
                        lo[k] = lo[k].min(c[k]);
                        hi[k] = hi[k].max(c[k]);
                    }
                }
            }
            let (wt, wb) = ((hi[0] - lo[0]).max(1e-12), (hi[1] - lo[1]).max(1e-12));
            // Near-square cells: nt·nb ≈ samples.
            let nt = ((samples as f64 * wt / wb).sqrt().round() as usize).clamp(1, samples);
            let nb = (samples / nt).max(1);
            let (dt, db) = (wt / nt as f64, wb / nb as f64);
            let start = lo[2] - 1.0 - 1e-3 * (hi[2] - lo[2]);
            let mut acc = [0.0; 3];
            for i in 0..nt {
                for j in 0..nb {
                    let u = lo[0] + (i as f64 + 0.5) * dt;
                    let w = lo[1] + (j as f64 + 0.5) * db;
                    let o = add(add(scale(t, u), scale(b, w)), scale(d, start));
                    if let Some(a) = nearest_albedo(o, d, &tris) {
                        acc = add(acc, a);
                    }
                }
            }
            mul(scale(acc, dt * db), v(irradiance))
        }
    }
}
