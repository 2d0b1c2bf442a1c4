//! Analytic building blocks for test and measurement scenes: axis-aligned rectangles and
//! closed boxes as triangles (used by the tests, `lpv stability` and the closed-form scenes).

use super::Triangle;
use glam::Vec3;

/// Two triangles covering the rectangle `[a, b]` in the plane `axis = c`.
pub fn quad(axis: usize, c: f32, a: [f32; 2], b: [f32; 2], albedo: Vec3) -> [Triangle; 2] {
    let p = |u: f32, v: f32| {
        let mut w = [0f32; 3];
        w[axis] = c;
        w[(axis + 1) % 3] = u;
        w[(axis + 2) % 3] = v;
        Vec3::from_array(w)
    };
    let (p00, p10, p11, p01) = (p(a[0], a[1]), p(b[0], a[1]), p(b[0], b[1]), p(a[0], b[1]));
    [Triangle { v: [p00, p10, p11], albedo }, Triangle { v: [p00, p11, p01], albedo }]
}

/// A closed box `[lo, hi]` as 12 triangles.
pub fn closed_box(lo: Vec3, hi: Vec3, albedo: Vec3) -> Vec<Triangle> {
    let mut t = Vec::new();
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for c in [lo[axis], hi[axis]] {
            t.extend(quad(axis, c, [lo[u], lo[v]], [hi[u], hi[v]], albedo));
        }
    }
    t
}
