//! A bounding volume hierarchy over the scene's triangles for ray casting (the path-traced
//! reference of [`crate::reference`] and the camera's primary visibility).
//!
//! Binned SAH build (16 bins per axis, leaves of ≤ 4 triangles), flattened depth-first
//! (left child follows its parent), f32 throughout; rays are traversed near child first
//! with closest-hit pruning, shadow rays stop at the first hit. Triangles are two-sided
//! (Möller–Trumbore without culling).
//!
//! Why hand-written rather than the `bvh` crate: decision 0019.

use glam::Vec3;
use lpv::scene::Triangle;

/// Triangles per leaf at most.
const LEAF_MAX: usize = 4;
/// SAH bins per axis.
const BINS: usize = 16;

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: Vec3,
    hi: Vec3,
    /// Leaf: first triangle; inner: index of the right child (the left is `self + 1`).
    first_or_right: u32,
    /// Triangles in a leaf; 0 for an inner node.
    count: u32,
    /// Split axis of an inner node (traversal order).
    axis: u8,
}

/// A triangle as stored for intersection: vertex 0, two edges, original index.
#[derive(Clone, Copy, Debug)]
struct Tri {
    v0: Vec3,
    e1: Vec3,
    e2: Vec3,
    id: u32,
}

/// The nearest intersection of a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit or not) ray direction: the hit is `origin + t·dir`.
    pub t: f32,
    /// Index of the triangle in the slice the BVH was built from.
    pub tri: u32,
}

/// BVH over a triangle slice (indices in [`Hit::tri`] refer to that slice).
pub struct Bvh {
    nodes: Vec<Node>,
    tris: Vec<Tri>,
}

fn tri_bounds(t: &Triangle) -> (Vec3, Vec3) {
    (t.v[0].min(t.v[1]).min(t.v[2]), t.v[0].max(t.v[1]).max(t.v[2]))
}

fn half_area(lo: Vec3, hi: Vec3) -> f32 {
    let d = (hi - lo).max(Vec3::ZERO);
    d.x * d.y + d.y * d.z + d.z * d.x
}

struct Build<'a> {
    lo: &'a [Vec3],
    hi: &'a [Vec3],
    centre: &'a [Vec3],
    nodes: Vec<Node>,
}

impl Build<'_> {
    /// Builds the subtree over `idx`, whose first element is at `offset` of the final
    /// order; returns its node index.
    fn build(&mut self, idx: &mut [u32], offset: usize) -> usize {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        let mut clo = lo;
        let mut chi = hi;
        for &i in idx.iter() {
            lo = lo.min(self.lo[i as usize]);
            hi = hi.max(self.hi[i as usize]);
            clo = clo.min(self.centre[i as usize]);
            chi = chi.max(self.centre[i as usize]);
        }
        let me = self.nodes.len();
        self.nodes.push(Node { lo, hi, first_or_right: offset as u32, count: idx.len() as u32, axis: 0 });
        if idx.len() <= LEAF_MAX {
            return me;
        }
        // Binned SAH over the centroid bounds.
        let ext = chi - clo;
        let mut best = (f32::INFINITY, 0usize, 0usize);
        for axis in 0..3 {
            if ext[axis] <= 0.0 {
                continue;
            }
            let scale = BINS as f32 / ext[axis];
            let mut cnt = [0u32; BINS];
            let mut blo = [Vec3::splat(f32::INFINITY); BINS];
            let mut bhi = [Vec3::splat(f32::NEG_INFINITY); BINS];
            for &i in idx.iter() {
                let b = (((self.centre[i as usize][axis] - clo[axis]) * scale) as usize).min(BINS - 1);
                cnt[b] += 1;
                blo[b] = blo[b].min(self.lo[i as usize]);
                bhi[b] = bhi[b].max(self.hi[i as usize]);
            }
            let mut right_cost = [0f32; BINS];
            let (mut rl, mut rh, mut rc) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY), 0u32);
            for b in (1..BINS).rev() {
                rl = rl.min(blo[b]);
                rh = rh.max(bhi[b]);
                rc += cnt[b];
                right_cost[b] = rc as f32 * half_area(rl, rh);
            }
            let (mut ll, mut lh, mut lc) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY), 0u32);
            for b in 0..BINS - 1 {
                ll = ll.min(blo[b]);
                lh = lh.max(bhi[b]);
                lc += cnt[b];
                if lc == 0 || lc as usize == idx.len() {
                    continue;
                }
                let cost = lc as f32 * half_area(ll, lh) + right_cost[b + 1];
                if cost < best.0 {
                    best = (cost, axis, b + 1);
                }
            }
        }
        let mid = if best.0.is_finite() {
            let (axis, split) = (best.1, best.2);
            let scale = BINS as f32 / ext[axis];
            let (c, lo0) = (self.centre, clo[axis]);
            let in_left = |i: &u32| ((((c[*i as usize][axis] - lo0) * scale) as usize).min(BINS - 1)) < split;
            partition(idx, in_left)
        } else {
            // All centroids coincide: split in the middle of the list.
            idx.len() / 2
        };
        let axis = if best.0.is_finite() { best.1 } else { 0 };
        let (l, r) = idx.split_at_mut(mid);
        self.build(l, offset);
        let right = self.build(r, offset + mid);
        self.nodes[me] = Node { lo, hi, first_or_right: right as u32, count: 0, axis: axis as u8 };
        me
    }
}

/// Moves the elements satisfying `pred` to the front; returns how many there are.
fn partition(v: &mut [u32], pred: impl Fn(&u32) -> bool) -> usize {
    let mut k = 0;
    for i in 0..v.len() {
        if pred(&v[i]) {
            v.swap(i, k);
            k += 1;
        }
    }
    k
}

/// Slab test: entry distance of the ray into the box if it enters before `tmax`.
#[inline]
fn slab(lo: Vec3, hi: Vec3, o: Vec3, inv: Vec3, tmax: f32) -> Option<f32> {
    let t0 = (lo - o) * inv;
    let t1 = (hi - o) * inv;
    let tn = t0.min(t1).max_element().max(0.0);
    let tf = t0.max(t1).min_element().min(tmax);
    (tn <= tf).then_some(tn)
}

impl Bvh {
    /// Builds the hierarchy over `tris`.
    pub fn new(tris: &[Triangle]) -> Bvh {
        let lo: Vec<Vec3> = tris.iter().map(|t| tri_bounds(t).0).collect();
        let hi: Vec<Vec3> = tris.iter().map(|t| tri_bounds(t).1).collect();
        let centre: Vec<Vec3> = lo.iter().zip(&hi).map(|(a, b)| 0.5 * (*a + *b)).collect();
        let mut idx: Vec<u32> = (0..tris.len() as u32).collect();
        let mut b =
            Build { lo: &lo, hi: &hi, centre: &centre, nodes: Vec::with_capacity(2 * tris.len() / LEAF_MAX + 1) };
        if !tris.is_empty() {
            b.build(&mut idx, 0);
        }
        let tris = idx
            .iter()
            .map(|&i| {
                let t = &tris[i as usize];
                Tri { v0: t.v[0], e1: t.v[1] - t.v[0], e2: t.v[2] - t.v[0], id: i }
            })
            .collect();
        Bvh { nodes: b.nodes, tris }
    }

    /// Nodes in the hierarchy (diagnostics).
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Möller–Trumbore, two-sided: distance in `(tmin, tmax)` or `None`.
    #[inline]
    fn intersect(t: &Tri, o: Vec3, d: Vec3, tmin: f32, tmax: f32) -> Option<f32> {
        let p = d.cross(t.e2);
        let det = t.e1.dot(p);
        if det == 0.0 {
            return None;
        }
        let inv = 1.0 / det;
        let s = o - t.v0;
        let u = s.dot(p) * inv;
        if !(0.0..=1.0).contains(&u) {
            return None;
        }
        let q = s.cross(t.e1);
        let v = d.dot(q) * inv;
        if v < 0.0 || u + v > 1.0 {
            return None;
        }
        let tt = t.e2.dot(q) * inv;
        (tt > tmin && tt < tmax).then_some(tt)
    }

    /// Walks the tree; `visit(leaf range, tmax) -> new tmax`, stopping when it returns
    /// a negative value.
    #[inline]
    fn walk(&self, o: Vec3, d: Vec3, mut tmax: f32, mut visit: impl FnMut(&[Tri], f32) -> f32) {
        if self.nodes.is_empty() {
            return;
        }
        let inv = Vec3::ONE / d;
        let neg = [d.x < 0.0, d.y < 0.0, d.z < 0.0];
        let mut stack = [0u32; 64];
        let mut sp = 0;
        let mut n = 0usize;
        loop {
            let node = &self.nodes[n];
            if slab(node.lo, node.hi, o, inv, tmax).is_some() {
                if node.count > 0 {
                    let f = node.first_or_right as usize;
                    tmax = visit(&self.tris[f..f + node.count as usize], tmax);
                    if tmax < 0.0 {
                        return;
                    }
                } else {
                    // Near child first: left holds the smaller coordinates on `axis`.
                    let (near, far) = if neg[node.axis as usize] {
                        (node.first_or_right as usize, n + 1)
                    } else {
                        (n + 1, node.first_or_right as usize)
                    };
                    stack[sp] = far as u32;
                    sp += 1;
                    n = near;
                    continue;
                }
            }
            if sp == 0 {
                return;
            }
            sp -= 1;
            n = stack[sp] as usize;
        }
    }

    /// Nearest hit of the ray `o + t·d`, `t ∈ (tmin, tmax)`, ignoring triangle `skip`
    /// (the one the ray leaves; `u32::MAX` for none).
    pub fn closest(&self, o: Vec3, d: Vec3, tmin: f32, tmax: f32, skip: u32) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        self.walk(o, d, tmax, |tris, tm| {
            let mut tm = tm;
            for t in tris {
                if t.id == skip {
                    continue;
                }
                if let Some(h) = Self::intersect(t, o, d, tmin, tm) {
                    tm = h;
                    best = Some(Hit { t: h, tri: t.id });
                }
            }
            tm
        });
        best
    }

    /// Whether anything blocks the ray in `(tmin, tmax)`, ignoring triangle `skip`.
    pub fn occluded(&self, o: Vec3, d: Vec3, tmin: f32, tmax: f32, skip: u32) -> bool {
        let mut hit = false;
        self.walk(o, d, tmax, |tris, tm| {
            for t in tris {
                if t.id != skip && Self::intersect(t, o, d, tmin, tm).is_some() {
                    hit = true;
                    return -1.0;
                }
            }
            tm
        });
        hit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad(z: f32, id_albedo: f32) -> [Triangle; 2] {
        let a = Vec3::splat(id_albedo);
        [
            Triangle { v: [Vec3::new(-1., -1., z), Vec3::new(1., -1., z), Vec3::new(1., 1., z)], albedo: a },
            Triangle { v: [Vec3::new(-1., -1., z), Vec3::new(1., 1., z), Vec3::new(-1., 1., z)], albedo: a },
        ]
    }

    /// Brute force agrees with the BVH on random rays through a pile of random triangles.
    #[test]
    fn matches_brute_force() {
        let mut s = 12345u64;
        let mut r = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 40) as f32) / (1u64 << 24) as f32
        };
        let mut tris = Vec::new();
        for _ in 0..500 {
            let c = Vec3::new(r(), r(), r()) * 4.0 - 2.0;
            let v = [0, 1, 2].map(|_| c + (Vec3::new(r(), r(), r()) - 0.5) * 0.6);
            tris.push(Triangle { v, albedo: Vec3::ONE });
        }
        tris.extend(quad(3.0, 0.5));
        let bvh = Bvh::new(&tris);
        let flat: Vec<Tri> = tris
            .iter()
            .enumerate()
            .map(|(i, t)| Tri { v0: t.v[0], e1: t.v[1] - t.v[0], e2: t.v[2] - t.v[0], id: i as u32 })
            .collect();
        for _ in 0..2000 {
            let o = Vec3::new(r(), r(), r()) * 6.0 - 3.0;
            let d = (Vec3::new(r(), r(), r()) - 0.5).normalize();
            let mut brute: Option<Hit> = None;
            for t in &flat {
                if let Some(h) = Bvh::intersect(t, o, d, 0.0, brute.map_or(f32::INFINITY, |b| b.t)) {
                    brute = Some(Hit { t: h, tri: t.id });
                }
            }
            let got = bvh.closest(o, d, 0.0, f32::INFINITY, u32::MAX);
            assert_eq!(got.map(|h| h.tri), brute.map(|h| h.tri));
            assert_eq!(bvh.occluded(o, d, 0.0, f32::INFINITY, u32::MAX), brute.is_some());
        }
    }

    #[test]
    fn two_sided_and_skip() {
        let tris = quad(1.0, 0.5).to_vec();
        let bvh = Bvh::new(&tris);
        let h = bvh.closest(Vec3::ZERO, Vec3::Z, 0.0, 10.0, u32::MAX).unwrap();
        assert!((h.t - 1.0).abs() < 1e-6);
        let h = bvh.closest(Vec3::new(0.2, 0.5, 2.0), -Vec3::Z, 0.0, 10.0, u32::MAX).unwrap();
        assert!((h.t - 1.0).abs() < 1e-6);
        assert!(bvh.closest(Vec3::new(0.2, 0.5, 2.0), -Vec3::Z, 0.0, 10.0, h.tri).is_none());
        assert!(!bvh.occluded(Vec3::ZERO, Vec3::Z, 0.0, 0.9, u32::MAX));
    }
}
