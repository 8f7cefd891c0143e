//! Quadrics for the triangle hiders (scan-line and reference): a uniform (u, v) grid
//! fine enough that every grid edge lies within the flatness tolerance of the true
//! surface on the screen, as flat triangles with the exact surface normals and
//! (s, t) of the quadric at their vertices.
//!
//! The grid starts at one cell per 90° of sweep (and of the sphere's or torus's
//! profile) and doubles along u or v while the screen-space sagitta of some cell
//! edge — the distance between an edge's true midpoint and its chord's — exceeds
//! the tolerance (Foley et al. §11.3.5's flatness test, measured in pixels at the
//! edge's nearest depth). One grid per quadric, so its pieces share their vertices
//! and no crack can open between them; the quadric's own normals are evaluated at
//! the vertices (not averaged from the facets), so shading is that of the smooth
//! surface.

use glam::{DMat3, DMat4, DVec3, Vec3};

use crate::camera::Projection;
use crate::geometry::mesh::TriangleMesh;
use crate::geometry::quadric::Quadric;
use crate::scene::Object;

/// Most grid cells along one parameter.
pub const MAX_SIDE: usize = 4096;
/// Most grid cells of one quadric.
pub const MAX_CELLS: usize = 1 << 21;

/// The cells all the quadrics of a scene may take together for a `pixels`-pixel
/// image: work bounded by the image, not by the input (as [`crate::caps`]). A
/// quadric flat to half a pixel needs cells in proportion to its outline and
/// curvature on the screen, far fewer than the pixels it covers; but one passing
/// just in front of the eye asks for the finest grid, and eight of them at
/// [`MAX_CELLS`] (found by fuzzing: the quadrics scene with the camera moved in)
/// held gigabytes of triangles. Past the budget a quadric keeps the grid it has
/// (coarser than the flatness asks, never missing).
pub fn cell_budget(pixels: u64) -> usize {
    pixels.clamp(1 << 16, 1 << 24) as usize
}

/// Cells per direction before any flatness doubling: one per 90° of angle.
pub fn start_cells(q: &Quadric) -> (usize, usize) {
    use crate::geometry::quadric::QuadricKind as K;
    let quarter = |a: f64| ((a.abs() / std::f64::consts::FRAC_PI_2).ceil() as usize).max(1);
    let nv = match q.kind {
        K::Sphere { phimin, phimax, .. } => quarter(phimax - phimin),
        K::Torus { phimin, phimax, .. } => quarter(phimax - phimin),
        _ => 1,
    };
    (quarter(q.thetamax), nv)
}

/// The grid (nu, nv) for quadric `q` of `obj` seen through `proj`, with edges
/// flat within `flatness` pixels.
/// At most `max_cells` cells (at least the starting grid).
pub fn grid_size(
    obj: &Object,
    q: &Quadric,
    proj: &Projection,
    flatness: f64,
    max_cells: usize,
) -> (usize, usize) {
    let max_cells = max_cells.min(MAX_CELLS);
    let m = proj.world_to_camera.as_dmat4() * obj.transform.as_dmat4();
    let near = f64::from(proj.near);
    let scale = proj.pixel_scale();
    let tol = flatness.max(1e-3);
    // Sagitta of the segment (a, b) with true midpoint c, in pixels at the
    // segment's nearest depth; segments not wholly in front of the near plane are
    // clipped by the hiders and not measured.
    let sag = |a: DVec3, b: DVec3, c: DVec3| -> f64 {
        let d = (-a.z).min(-b.z).min(-c.z);
        if proj.perspective && d < near {
            return 0.0;
        }
        let dev = (c - (a + b) * 0.5).length();
        dev * scale / proj.w_of_depth(d)
    };
    let cam = |u: f64, v: f64| m.transform_point3(q.eval(u, v));
    let (mut nu, mut nv) = start_cells(q);
    loop {
        // Rows (u edges) and columns (v edges), with a probe row and column inside
        // the cells so that a bulge between the grid lines is seen too.
        let mut worst_u: f64 = 0.0;
        let mut worst_v: f64 = 0.0;
        for j in 0..=2 * nv {
            let v = j as f64 / (2 * nv) as f64;
            for i in 0..nu {
                let (u0, u1) = (i as f64 / nu as f64, (i + 1) as f64 / nu as f64);
                worst_u = worst_u.max(sag(cam(u0, v), cam(u1, v), cam(0.5 * (u0 + u1), v)));
            }
        }
        for i in 0..=2 * nu {
            let u = i as f64 / (2 * nu) as f64;
            for j in 0..nv {
                let (v0, v1) = (j as f64 / nv as f64, (j + 1) as f64 / nv as f64);
                worst_v = worst_v.max(sag(cam(u, v0), cam(u, v1), cam(u, 0.5 * (v0 + v1))));
            }
        }
        let split_u = worst_u > tol && nu * 2 <= MAX_SIDE && nu * nv * 2 <= max_cells;
        let split_v = worst_v > tol && nv * 2 <= MAX_SIDE && nu * nv * 2 <= max_cells;
        if !split_u && !split_v {
            return (nu, nv);
        }
        // Refine the worse direction first, so a bounded budget goes where the
        // error is.
        if split_u && (!split_v || worst_u >= worst_v) {
            nu *= 2;
        } else {
            nv *= 2;
        }
    }
}

/// The world-space triangle mesh of quadric `q` of `obj`, of at most `max_cells`
/// cells (two triangles each).
pub fn tessellate(
    obj: &Object,
    q: &Quadric,
    proj: &Projection,
    flatness: f64,
    max_cells: usize,
) -> TriangleMesh {
    let (nu, nv) = grid_size(obj, q, proj, flatness, max_cells);
    mesh(obj, q, nu, nv)
}

/// The nu × nv grid of `q` as a world-space mesh: positions, exact normals (turned
/// to the front the object's orientation gives), (s, t) and the two triangles of
/// each cell wound towards that front.
pub fn mesh(obj: &Object, q: &Quadric, nu: usize, nv: usize) -> TriangleMesh {
    let m = obj.transform.as_dmat4();
    // Normals by the cofactor matrix (det · inverse transpose): the world-space
    // cross product of the transformed derivatives, which is what the triangles'
    // winding gives too.
    let lin = DMat3::from_mat4(m);
    let cof = lin.inverse().transpose() * lin.determinant();
    let sign = if obj.parametric.reversed { -1.0 } else { 1.0 };
    let row = nu + 1;
    let mut mesh = TriangleMesh {
        positions: Vec::with_capacity(row * (nv + 1)),
        normals: Some(Vec::with_capacity(row * (nv + 1))),
        uvs: Some(Vec::with_capacity(row * (nv + 1))),
        ..Default::default()
    };
    for j in 0..=nv {
        let v = j as f64 / nv as f64;
        for i in 0..=nu {
            let u = i as f64 / nu as f64;
            let p = m.transform_point3(q.eval(u, v));
            let n = (cof * q.normal(u, v)).normalize_or_zero() * sign;
            mesh.positions.push(p.as_vec3());
            mesh.normals.as_mut().expect("set").push(n.as_vec3());
            mesh.uvs
                .as_mut()
                .expect("set")
                .push(obj.parametric.st_at(u as f32, v as f32));
        }
    }
    for j in 0..nv {
        for i in 0..nu {
            let v00 = (j * row + i) as u32;
            let (v10, v01, v11) = (v00 + 1, v00 + row as u32, v00 + row as u32 + 1);
            let tris = if obj.parametric.reversed {
                [[v00, v11, v10], [v00, v01, v11]]
            } else {
                [[v00, v10, v11], [v00, v11, v01]]
            };
            for t in tris {
                let [a, b, c] = t.map(|k| mesh.positions[k as usize]);
                // Cells that collapse at a pole leave one zero-area triangle.
                if (b - a).cross(c - a) != Vec3::ZERO {
                    mesh.indices.push(t);
                }
            }
        }
    }
    mesh
}

/// Object → camera for a quadric object (f64).
pub fn object_to_camera(obj: &Object, proj: &Projection) -> DMat4 {
    proj.world_to_camera.as_dmat4() * obj.transform.as_dmat4()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use crate::geometry::quadric::QuadricKind;
    use crate::scene::{Parametric, Shape};
    use glam::Mat4;

    fn sphere_obj(reversed: bool, xf: Mat4) -> (Object, Quadric) {
        let q = Quadric {
            kind: QuadricKind::Sphere {
                radius: 1.0,
                phimin: -std::f64::consts::FRAC_PI_2,
                phimax: std::f64::consts::FRAC_PI_2,
            },
            thetamax: std::f64::consts::TAU,
        };
        (
            Object {
                name: "s".into(),
                shape: Shape::Quadric(q),
                material: 0,
                two_sided: true,
                shading_rate: None,
                transform: xf,
                parametric: Parametric { reversed, st: None },
            },
            q,
        )
    }

    #[test]
    fn a_quadric_at_the_eye_stays_within_its_budget() {
        // The unit sphere just in front of the eye: every edge near the eye is
        // far from flat in pixels.
        let cam = Camera {
            eye: Vec3::new(0.0, 0.0, 1.0001),
            near: 1e-5,
            ..Default::default()
        };
        let proj = cam.projection(16, 12);
        let (o, q) = sphere_obj(false, Mat4::IDENTITY);
        let budget = cell_budget(16 * 12);
        let (nu, nv) = grid_size(&o, &q, &proj, 0.5, budget);
        assert!(
            nu * nv <= budget && nu * nv * 4 > budget,
            "{nu}x{nv} of {budget}"
        );
    }

    #[test]
    fn finer_where_bigger_on_screen_and_wound_to_the_normals() {
        let proj = Camera::default().projection(200, 200);
        let (o, q) = sphere_obj(false, Mat4::IDENTITY);
        let (nu, nv) = grid_size(&o, &q, &proj, 0.5, MAX_CELLS);
        let (o2, q2) = sphere_obj(false, Mat4::from_scale(Vec3::splat(0.1)));
        let (nu2, nv2) = grid_size(&o2, &q2, &proj, 0.5, MAX_CELLS);
        assert!(nu > nu2 && nv >= nv2, "{nu}x{nv} vs {nu2}x{nv2}");
        // Every edge flat: the sagitta of a sphere segment of angle a is
        // r(1 − cos(a/2)); on screen the sphere's radius is about 60 px.
        let a = std::f64::consts::TAU / nu as f64;
        assert!(60.0 * (1.0 - (a / 2.0).cos()) < 0.6, "{nu}");
        for (reversed, mirror) in [(false, false), (true, false), (false, true), (true, true)] {
            let xf = if mirror {
                Mat4::from_scale(Vec3::new(1.0, 1.0, -1.0))
            } else {
                Mat4::IDENTITY
            };
            let (o, q) = sphere_obj(reversed, xf);
            let mesh = mesh(&o, &q, 16, 8);
            let ns = mesh.normals.as_ref().unwrap();
            for t in &mesh.indices {
                let [a, b, c] = t.map(|k| mesh.positions[k as usize]);
                let face = (b - a).cross(c - a);
                let n = ns[t[0] as usize] + ns[t[1] as usize] + ns[t[2] as usize];
                assert!(face.dot(n) > 0.0, "winding against the normals");
                // The formula normal in world space: outward, turned by a mirror
                // (the scene sets `reversed` for that) and by `reversed`.
                let out = (a + b + c).dot(n) > 0.0;
                assert_eq!(out, reversed == mirror);
            }
        }
    }
}
