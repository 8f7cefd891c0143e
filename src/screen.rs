//! Screen-space primitives and the primitive table.
//!
//! Every triangle of the scene is transformed to camera space once, clipped against
//! the near and far planes (Sutherland–Hodgman, Foley et al. §3.14 / §6.5.4), projected
//! to raster space and stored in a flat structure-of-arrays table, together with its
//! screen-space bound. The table is sorted by the bound's y-min so the strip scheduler
//! can activate primitives when the scan reaches them and retire them after (the
//! surface table / active-surface table of Foley Fig. 15.39).
//!
//! Clipping creates new vertices; each screen vertex keeps its barycentric coordinates
//! in the *source* triangle, so shading interpolates the original attributes.

use std::borrow::Cow;

use glam::{Vec2, Vec3};

use crate::camera::Projection;
use crate::geometry::mesh::TriangleMesh;
use crate::scene::{Object, Scene, Shape};

/// A projected triangle. Raster coordinates in f64 (the exact edge tests read them),
/// depths are camera-space distances along the view axis (> near).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScreenTri {
    pub x: [f64; 3],
    pub y: [f64; 3],
    pub z: [f32; 3],
    /// Barycentric coordinates of each vertex in the source triangle.
    pub bary: [[f32; 3]; 3],
    /// Index of the source object in the scene and of the triangle within it.
    pub object: u32,
    pub tri: u32,
}

impl ScreenTri {
    /// Inclusive raster bound (x0, y0, x1, y1).
    pub fn bound(&self) -> (f64, f64, f64, f64) {
        let (x0, x1) = min_max(&self.x);
        let (y0, y1) = min_max(&self.y);
        (x0, y0, x1, y1)
    }
}

fn min_max(v: &[f64; 3]) -> (f64, f64) {
    (v[0].min(v[1]).min(v[2]), v[0].max(v[1]).max(v[2]))
}

/// World-space triangles the hiders shade from, one list per object (patches are
/// diced uniformly for the triangle hiders).
#[derive(Debug)]
pub struct WorldTriangles<'a> {
    pub meshes: Vec<Cow<'a, TriangleMesh>>,
}

impl<'a> WorldTriangles<'a> {
    pub fn from_scene(scene: &'a Scene) -> Self {
        let meshes = scene
            .objects
            .iter()
            .map(|o| object_mesh(o, scene.render.patch_dice))
            .collect();
        WorldTriangles { meshes }
    }
}

/// The triangle mesh of an object: meshes as they are, patches diced into an
/// n×n grid of quads each (two triangles per quad), with true surface normals.
fn object_mesh(o: &Object, n: u32) -> Cow<'_, TriangleMesh> {
    match &o.shape {
        Shape::Mesh(m) => Cow::Borrowed(m),
        Shape::Patches(patches) => {
            let n = n.max(1);
            let row = n + 1;
            let mut m = TriangleMesh::default();
            let mut normals = Vec::new();
            let mut uvs = Vec::new();
            for p in patches {
                let base = m.positions.len() as u32;
                for j in 0..=n {
                    for i in 0..=n {
                        let (s, t) = (i as f32 / n as f32, j as f32 / n as f32);
                        m.positions.push(p.eval(s, t));
                        normals.push(p.normal(s, t));
                        uvs.push(Vec2::new(s, t));
                    }
                }
                for j in 0..n {
                    for i in 0..n {
                        let a = base + j * row + i;
                        m.indices.push([a, a + 1, a + row + 1]);
                        m.indices.push([a, a + row + 1, a + row]);
                    }
                }
            }
            m.normals = Some(normals);
            m.uvs = Some(uvs);
            Cow::Owned(m)
        }
    }
}

/// The projected, sorted primitive table.
#[derive(Debug, Default)]
pub struct PrimTable {
    /// Sorted by y-min (then by object/triangle, for determinism).
    pub tris: Vec<ScreenTri>,
    /// Triangles dropped entirely (outside near/far, degenerate or back-facing).
    pub culled: u64,
    pub clipped: u64,
}

impl PrimTable {
    /// Projects every triangle of `world` through `proj`. Back faces of one-sided
    /// objects are culled; degenerate (zero-area) projections dropped.
    pub fn build(scene: &Scene, world: &WorldTriangles, proj: &Projection) -> PrimTable {
        let mut table = PrimTable::default();
        for (oi, (obj, mesh)) in scene.objects.iter().zip(&world.meshes).enumerate() {
            let cam: Vec<Vec3> = mesh.positions.iter().map(|&p| proj.to_camera(p)).collect();
            for (ti, t) in mesh.indices.iter().enumerate() {
                let v = t.map(|i| cam[i as usize]);
                table.add(proj, obj.two_sided, oi as u32, ti as u32, v);
            }
        }
        table.tris.sort_by(|a, b| {
            let ka = (a.bound().1, a.object, a.tri);
            let kb = (b.bound().1, b.object, b.tri);
            ka.partial_cmp(&kb).unwrap_or(std::cmp::Ordering::Equal)
        });
        table
    }

    fn add(&mut self, proj: &Projection, two_sided: bool, object: u32, tri: u32, v: [Vec3; 3]) {
        // Depths d = -z. Trivially reject outside [near, far].
        let d = v.map(|p| -p.z);
        if d.iter().all(|&d| d < proj.near) || d.iter().all(|&d| d > proj.far) {
            self.culled += 1;
            return;
        }
        let inside = d.iter().all(|&d| d >= proj.near && d <= proj.far);
        let bary = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        if inside {
            self.push(
                proj,
                two_sided,
                object,
                tri,
                &[(v[0], bary[0]), (v[1], bary[1]), (v[2], bary[2])],
            );
            return;
        }
        self.clipped += 1;
        let mut poly: Vec<(Vec3, [f32; 3])> = (0..3).map(|i| (v[i], bary[i])).collect();
        poly = clip(&poly, |p| -p.z - proj.near);
        poly = clip(&poly, |p| proj.far + p.z);
        if poly.len() < 3 {
            self.culled += 1;
            return;
        }
        for k in 1..poly.len() - 1 {
            self.push(
                proj,
                two_sided,
                object,
                tri,
                &[poly[0], poly[k], poly[k + 1]],
            );
        }
    }

    fn push(
        &mut self,
        proj: &Projection,
        two_sided: bool,
        object: u32,
        tri: u32,
        v: &[(Vec3, [f32; 3]); 3],
    ) {
        let r = v.map(|(p, _)| proj.camera_to_raster(p));
        let x = r.map(|r| r.0);
        let y = r.map(|r| r.1);
        let area2 = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
        // Counter-clockwise in a y-up view is clockwise in raster (y down): area2 < 0
        // means front-facing.
        if area2 == 0.0 || !area2.is_finite() || (!two_sided && area2 > 0.0) {
            self.culled += 1;
            return;
        }
        self.tris.push(ScreenTri {
            x,
            y,
            z: v.map(|(p, _)| -p.z),
            bary: v.map(|(_, b)| b),
            object,
            tri,
        });
    }
}

/// Sutherland–Hodgman against one plane: keeps points with `dist(p) ≥ 0`.
fn clip(poly: &[(Vec3, [f32; 3])], dist: impl Fn(Vec3) -> f32) -> Vec<(Vec3, [f32; 3])> {
    let mut out = Vec::with_capacity(poly.len() + 1);
    for i in 0..poly.len() {
        let (a, ba) = poly[i];
        let (b, bb) = poly[(i + 1) % poly.len()];
        let (da, db) = (dist(a), dist(b));
        if da >= 0.0 {
            out.push((a, ba));
        }
        if (da >= 0.0) != (db >= 0.0) {
            let t = da / (da - db);
            let lerp = |u: f32, v: f32| u + (v - u) * t;
            out.push((
                a.lerp(b, t),
                [lerp(ba[0], bb[0]), lerp(ba[1], bb[1]), lerp(ba[2], bb[2])],
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_keeps_the_part_in_front_of_near() {
        let poly = vec![
            (Vec3::new(0.0, 0.0, -2.0), [1.0, 0.0, 0.0]),
            (Vec3::new(1.0, 0.0, -2.0), [0.0, 1.0, 0.0]),
            (Vec3::new(0.0, 0.0, 2.0), [0.0, 0.0, 1.0]),
        ];
        let out = clip(&poly, |p| -p.z - 1.0);
        assert_eq!(out.len(), 4);
        for (p, b) in &out {
            assert!(-p.z >= 1.0 - 1e-6);
            // Barycentrics reproduce the point.
            let q = poly[0].0 * b[0] + poly[1].0 * b[1] + poly[2].0 * b[2];
            assert!((q - *p).length() < 1e-5);
        }
    }
}
