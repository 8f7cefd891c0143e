//! The scene's surfaces as world-space triangles for ray casting: mesh triangles as
//! they are, bicubic patches diced uniformly, finely enough that the chords lie
//! within a small fraction of the scene's size of the true surface.
//!
//! A uniform n×n dicing of a cubic Bézier patch deviates from the surface by at most
//! h²/8 · max|P''| per parameter step h = 1/n (the chord error of a C² curve), and
//! the second derivative of a cubic is bounded by 6 × the largest second difference
//! of its control points. n is chosen per patch for a deviation of at most
//! [`RAY_TOLERANCE`] × the scene's diagonal.

use glam::Vec3;

use crate::geometry::bicubic::BezierPatch;
use crate::scene::{Scene, Shape};

/// Largest chord deviation of a tessellated patch, as a fraction of the diagonal of
/// the scene's bound.
pub const RAY_TOLERANCE: f32 = 2e-5;

/// Most steps per patch side.
const MAX_DICE: usize = 96;

/// The bound (min, max) of every surface of the scene (patches by their hulls).
pub fn scene_bound(scene: &Scene) -> (Vec3, Vec3) {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for o in &scene.objects {
        match &o.shape {
            Shape::Mesh(m) => {
                for p in m.positions.iter().filter(|p| p.is_finite()) {
                    lo = lo.min(*p);
                    hi = hi.max(*p);
                }
            }
            Shape::Patches(ps) => {
                for p in ps {
                    let (a, b) = p.bound();
                    lo = lo.min(a);
                    hi = hi.max(b);
                }
            }
            Shape::Quadric(q) => {
                let (a, b) = quadric_bound(o, q);
                lo = lo.min(a);
                hi = hi.max(b);
            }
        }
    }
    // World space: the stored positions are relative to the scene's origin.
    let at = scene.origin.as_vec3();
    (lo + at, hi + at)
}

/// World-space bound of a quadric: its pieces' hulls (at most 90° each way, see
/// [`crate::geometry::quadric::Quadric::hull`]) through the object's transform.
fn quadric_bound(o: &crate::scene::Object, q: &crate::geometry::quadric::Quadric) -> (Vec3, Vec3) {
    let (nu, nv) = crate::quadric_mesh::start_cells(q);
    let m = o.transform.as_dmat4();
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for j in 0..nv {
        for i in 0..nu {
            let (u0, u1) = (i as f64 / nu as f64, (i + 1) as f64 / nu as f64);
            let (v0, v1) = (j as f64 / nv as f64, (j + 1) as f64 / nv as f64);
            let (h, n) = q.hull(u0, u1, v0, v1);
            for p in &h[..n] {
                let w = m.transform_point3(*p).as_vec3();
                if w.is_finite() {
                    lo = lo.min(w);
                    hi = hi.max(w);
                }
            }
        }
    }
    (lo, hi)
}

/// The grid of a quadric for ray casting: per 90° of angle, steps whose chords of
/// the quadric's extent `r` lie within `tol` (a chord of angle a on radius r
/// deviates r(1 − cos(a/2)) ≈ r·a²/8), at most [`MAX_DICE`].
fn quadric_dice(
    o: &crate::scene::Object,
    q: &crate::geometry::quadric::Quadric,
    tol: f32,
) -> (usize, usize) {
    let (a, b) = quadric_bound(o, q);
    let r = f64::from((b - a).length());
    let quarter = std::f64::consts::FRAC_PI_2;
    let per_quarter = if tol > 0.0 && r.is_finite() {
        ((quarter * quarter * r / (8.0 * f64::from(tol)))
            .sqrt()
            .ceil() as usize)
            .clamp(1, MAX_DICE)
    } else {
        MAX_DICE
    };
    let (nu, nv) = crate::quadric_mesh::start_cells(q);
    (nu * per_quarter, nv * per_quarter)
}

/// Steps per side for `p` so that its chords stay within `tol` of it.
pub fn patch_dice(p: &BezierPatch, tol: f32) -> usize {
    let mut d2 = 0f32;
    for j in 0..4 {
        for i in 1..3 {
            let (a, b, c) = (p.cp[4 * j + i - 1], p.cp[4 * j + i], p.cp[4 * j + i + 1]);
            d2 = d2.max((a - 2.0 * b + c).length());
            let (a, b, c) = (
                p.cp[4 * (i - 1) + j],
                p.cp[4 * i + j],
                p.cp[4 * (i + 1) + j],
            );
            d2 = d2.max((a - 2.0 * b + c).length());
        }
    }
    if tol.is_nan() || tol <= 0.0 || !d2.is_finite() {
        return MAX_DICE;
    }
    let n = (6.0 * d2 / (8.0 * tol)).sqrt().ceil();
    (n as usize).clamp(2, MAX_DICE)
}

/// Appends the triangles of `p` diced `n`×`n`.
pub fn dice_patch(p: &BezierPatch, n: usize, out: &mut Vec<[Vec3; 3]>) {
    let row = n + 1;
    let pts: Vec<Vec3> = (0..=n)
        .flat_map(|j| (0..=n).map(move |i| (i, j)))
        .map(|(i, j)| p.eval(i as f32 / n as f32, j as f32 / n as f32))
        .collect();
    for j in 0..n {
        for i in 0..n {
            let (a, b) = (pts[j * row + i], pts[j * row + i + 1]);
            let (c, d) = (pts[(j + 1) * row + i + 1], pts[(j + 1) * row + i]);
            out.push([a, b, c]);
            out.push([a, c, d]);
        }
    }
}

/// Quadric `q` of `o` as a world-space mesh whose chords lie within `tol` of it
/// (for rays, and for depth passes that warp positions).
pub fn quadric_world_mesh(
    o: &crate::scene::Object,
    q: &crate::geometry::quadric::Quadric,
    tol: f32,
) -> crate::geometry::mesh::TriangleMesh {
    let (nu, nv) = quadric_dice(o, q, tol);
    crate::quadric_mesh::mesh(o, q, nu, nv)
}

/// The chord tolerance of [`scene_triangles`] for `scene`.
pub fn scene_tolerance(scene: &Scene) -> f32 {
    let (lo, hi) = scene_bound(scene);
    RAY_TOLERANCE * (hi - lo).length()
}

/// Every surface of `scene` as world-space triangles.
pub fn scene_triangles(scene: &Scene) -> Vec<[Vec3; 3]> {
    let (lo, hi) = scene_bound(scene);
    let tol = RAY_TOLERANCE * (hi - lo).length();
    let mut out = Vec::new();
    for o in &scene.objects {
        match &o.shape {
            Shape::Mesh(m) => {
                out.extend(m.indices.iter().map(|t| t.map(|i| m.positions[i as usize])))
            }
            Shape::Patches(ps) => {
                for p in ps {
                    dice_patch(p, patch_dice(p, tol), &mut out);
                }
            }
            Shape::Quadric(q) => {
                let m = quadric_world_mesh(o, q, tol);
                out.extend(m.indices.iter().map(|t| t.map(|i| m.positions[i as usize])));
            }
        }
    }
    if scene.origin != glam::DVec3::ZERO {
        let at = scene.origin;
        for t in &mut out {
            *t = t.map(|p| (p.as_dvec3() + at).as_vec3());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dicing_meets_its_tolerance_on_a_curved_patch() {
        // A bump: the centre control points raised.
        let mut cp = [Vec3::ZERO; 16];
        for j in 0..4 {
            for i in 0..4 {
                let h = if (1..3).contains(&i) && (1..3).contains(&j) {
                    1.0
                } else {
                    0.0
                };
                cp[4 * j + i] = Vec3::new(i as f32, j as f32, h);
            }
        }
        let p = BezierPatch { cp };
        let tol = 1e-3;
        let n = patch_dice(&p, tol);
        let mut tris = Vec::new();
        dice_patch(&p, n, &mut tris);
        assert_eq!(tris.len(), 2 * n * n);
        // Midpoints of the chords against the surface at the same parameters.
        let mut worst = 0f32;
        for j in 0..n {
            for i in 0..n {
                let (s0, t0) = (i as f32 / n as f32, j as f32 / n as f32);
                let h = 0.5 / n as f32;
                let chord = (p.eval(s0, t0) + p.eval(s0 + 2.0 * h, t0)) * 0.5;
                worst = worst.max((chord - p.eval(s0 + h, t0)).length());
            }
        }
        assert!(worst <= tol, "chord error {worst} > {tol} at n = {n}");
        assert!(patch_dice(&p, tol / 4.0) >= 2 * n - 1);
    }
}
