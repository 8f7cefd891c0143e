//! Mesh triangles that reach in front of the near plane, clipped there before
//! dicing.
//!
//! Reyes splits a primitive that spans the eye plane until its pieces project
//! ("eye splits", Cook et al. 1987 §4) and drops what still spans it after a limit.
//! For a curved patch that is the only option, but a planar triangle can be cut
//! exactly: Sutherland–Hodgman against the plane at depth `near` (Foley et al.
//! §3.14.1), as the triangle hiders do (`screen.rs`). Without this, a ground plane
//! that runs behind the eye lost all but a sliver to the eye-split limit (a grazing
//! plane and huge triangles through the near plane: tests/stress_degenerate.rs).
//!
//! A cut edge's new vertex is computed from the edge's two endpoints in the order of
//! their vertex indices, so the two triangles sharing that edge get the same point
//! bit for bit and the diced edges still meet without cracks.

use glam::{DVec3, Vec3};

/// The part of triangle (`v`, camera-space `p`) at depth (−z) ≥ `near`, as a
/// convex polygon (0, 3 or 4 vertices, in the triangle's winding).
pub fn clip_near(v: [u32; 3], p: [Vec3; 3], near: f32) -> Vec<Vec3> {
    let inside = |q: Vec3| -q.z >= near;
    let mut out = Vec::with_capacity(4);
    for k in 0..3 {
        let (a, b) = (k, (k + 1) % 3);
        if inside(p[a]) {
            out.push(p[a]);
        }
        if inside(p[a]) != inside(p[b]) {
            out.push(crossing(v[a], p[a], v[b], p[b], near));
        }
    }
    out
}

/// Where the edge (i, p)–(j, q) meets depth `near`, from the endpoint of the smaller
/// index, in f64.
fn crossing(i: u32, p: Vec3, j: u32, q: Vec3, near: f32) -> Vec3 {
    let (p, q) = if i <= j { (p, q) } else { (q, p) };
    let (p, q) = (p.as_dvec3(), q.as_dvec3());
    let t = (f64::from(near) + p.z) / (p.z - q.z);
    let x: DVec3 = p + (q - p) * t;
    Vec3::new(x.x as f32, x.y as f32, -near)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clips_to_the_part_beyond_near_and_shares_cut_points() {
        let p = [
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, -3.0),
            Vec3::new(0.0, 1.0, -3.0),
        ];
        let poly = clip_near([0, 1, 2], p, 1.0);
        assert_eq!(poly.len(), 4);
        assert!(poly.iter().all(|q| -q.z >= 1.0 - 1e-6));
        // The neighbour across edge 0–1, listed the other way round, cuts it at the
        // same point.
        let other = clip_near([1, 0, 7], [p[1], p[0], Vec3::new(1.0, -1.0, -3.0)], 1.0);
        let cut = |poly: &[Vec3]| *poly.iter().find(|q| q.z == -1.0 && q.y == 0.0).unwrap();
        assert_eq!(cut(&poly).to_array(), cut(&other).to_array());
        assert!(clip_near([0, 1, 2], p.map(|q| q.with_z(0.5)), 1.0).is_empty());
        assert_eq!(
            clip_near([0, 1, 2], p.map(|q| q.with_z(-2.0)), 1.0).len(),
            3
        );
    }
}
