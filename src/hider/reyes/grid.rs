//! Micropolygon grids: dicing a primitive along (s, t) and shading its vertices.
//!
//! A grid is structure-of-arrays over its (nu+1)·(nv+1) vertices, row-major in t
//! (Cook et al. 1987 §3: "a grid is a two-dimensional array of micropolygons",
//! shaded all at once so the shader runs over plain arrays). Micropolygon (i, j) has
//! corners v00 = (i, j), v10 = (i+1, j), v11, v01; for sampling it is the two
//! triangles (v00, v10, v11) and (v00, v11, v01), which keeps every micropolygon edge
//! a straight line shared exactly by its neighbour.

use glam::{Mat4, Vec2, Vec3};

use super::prim::{Edge, Prim, View};
use crate::shading::{shade, ShadeBatch, ShadingContext};

/// Where a primitive came from, for shading attributes.
#[derive(Clone, Copy, Debug)]
pub enum Source {
    /// Patch `patch` of object `object` (camera-space copy in the prim table).
    Patch { object: u32 },
    /// Triangle `tri` of a mesh object, as the degenerate bilinear patch (a, b, c, c).
    Tri { object: u32, tri: u32 },
}

/// A diced, possibly shaded grid.
#[derive(Clone, Debug)]
pub struct Grid {
    pub nu: usize,
    pub nv: usize,
    /// Raster position and camera depth per vertex.
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f32>,
    /// World-space shading inputs (emptied once shaded).
    pub p: Vec<Vec3>,
    pub n: Vec<Vec3>,
    pub uv: Vec<Vec2>,
    /// Shaded colour per vertex.
    pub c: Vec<Vec3>,
    pub shaded: bool,
    pub src: u32,
    pub path: u64,
    pub object: u32,
    pub two_sided: bool,
    pub opacity: f32,
    /// Raster bound of the vertices and depth range.
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
    pub zmin: f32,
}

/// Everything dicing and shading read.
pub struct DiceCtx<'a> {
    pub view: &'a View<'a>,
    pub scene: &'a crate::scene::Scene,
    pub sources: &'a [Source],
    /// Camera-space source patches (for limit normals at degenerate points).
    pub cam_to_world: Mat4,
}

/// Grid vertex `i` of `n` on a frozen edge with `k ≤ n` segments → edge vertex
/// `round(i·k/n)`: monotone and onto, so the grid's boundary is the edge's polyline.
#[inline]
fn snap(i: usize, n: usize, k: u32) -> u32 {
    ((2 * i * k as usize + n) / (2 * n)) as u32
}

#[inline]
fn edge_point(e: &Edge, i: usize, n: usize) -> Vec3 {
    e.vertex(snap(i, n, e.count()))
}

impl Grid {
    /// Dices `prim` into nu × nv micropolygons.
    pub fn dice(prim: &Prim, nu: u32, nv: u32, cx: &DiceCtx) -> Grid {
        let (nu, nv) = (nu as usize, nv as usize);
        let nvert = (nu + 1) * (nv + 1);
        let src = cx.sources[prim.src as usize];
        let object = match src {
            Source::Patch { object } | Source::Tri { object, .. } => object,
        };
        let obj = &cx.scene.objects[object as usize];
        let mat = &cx.scene.materials[obj.material];
        let mut g = Grid {
            nu,
            nv,
            x: Vec::with_capacity(nvert),
            y: Vec::with_capacity(nvert),
            z: Vec::with_capacity(nvert),
            p: Vec::with_capacity(nvert),
            n: Vec::with_capacity(nvert),
            uv: Vec::with_capacity(nvert),
            c: Vec::new(),
            shaded: false,
            src: prim.src,
            path: prim.path,
            object,
            two_sided: obj.two_sided,
            opacity: mat.opacity,
            x0: f64::INFINITY,
            y0: f64::INFINITY,
            x1: f64::NEG_INFINITY,
            y1: f64::NEG_INFINITY,
            zmin: f32::INFINITY,
        };
        let [s0, s1, t0, t1] = prim.dom;
        let eye = cx.view.proj.eye;
        let m = cx.cam_to_world;
        // Mesh attributes, if the source is a triangle.
        let tri = match src {
            Source::Tri { object, tri } => match &cx.scene.objects[object as usize].shape {
                crate::scene::Shape::Mesh(mesh) => {
                    let idx = mesh.indices[tri as usize].map(|i| i as usize);
                    let pv = idx.map(|i| mesh.positions[i]);
                    let ng = (pv[1] - pv[0]).cross(pv[2] - pv[0]);
                    Some((mesh, idx, ng))
                }
                crate::scene::Shape::Patches(_) => None,
            },
            Source::Patch { .. } => None,
        };
        for j in 0..=nv {
            let tl = j as f32 / nv as f32;
            let tg = t0 + (t1 - t0) * tl;
            for i in 0..=nu {
                let sl = i as f32 / nu as f32;
                let sg = s0 + (s1 - s0) * sl;
                let (mut pc, ps, pt) = prim.patch.eval_derivs(sl, tl);
                // Boundary vertices come from the frozen edges (crack-free).
                if j == 0 {
                    pc = edge_point(&prim.edges[0], i, nu);
                } else if j == nv {
                    pc = edge_point(&prim.edges[2], i, nu);
                } else if i == 0 {
                    pc = edge_point(&prim.edges[3], j, nv);
                } else if i == nu {
                    pc = edge_point(&prim.edges[1], j, nv);
                }
                let (rx, ry) = cx.view.proj.camera_to_raster(pc);
                let d = -pc.z;
                g.x.push(rx);
                g.y.push(ry);
                g.z.push(d);
                g.x0 = g.x0.min(rx);
                g.x1 = g.x1.max(rx);
                g.y0 = g.y0.min(ry);
                g.y1 = g.y1.max(ry);
                g.zmin = g.zmin.min(d);
                let pw = m.transform_point3(pc);
                let (mut n, uv, ng) = match &tri {
                    Some((mesh, idx, ng)) => {
                        // (a, b, c, c): barycentrics ((1−t)(1−s), (1−t)s, t).
                        let w = [(1.0 - tg) * (1.0 - sg), (1.0 - tg) * sg, tg];
                        let n = match &mesh.normals {
                            Some(ns) => (ns[idx[0]] * w[0] + ns[idx[1]] * w[1] + ns[idx[2]] * w[2])
                                .normalize_or_zero(),
                            None => Vec3::ZERO,
                        };
                        let n = if n == Vec3::ZERO {
                            ng.normalize_or_zero()
                        } else {
                            n
                        };
                        let uv = match &mesh.uvs {
                            Some(uv) => uv[idx[0]] * w[0] + uv[idx[1]] * w[1] + uv[idx[2]] * w[2],
                            None => Vec2::new(w[1], w[2]),
                        };
                        (n, uv, *ng)
                    }
                    None => {
                        let nc = ps.cross(pt);
                        let l = nc.length();
                        let nc = if l > 1e-12 * (ps.length() * pt.length()).max(1e-30) {
                            nc / l
                        } else {
                            // Collapsed row (teapot lid, triangle apex): limit normal.
                            prim.patch.normal(sl, tl)
                        };
                        let nw = m.transform_vector3(nc).normalize_or_zero();
                        (nw, Vec2::new(sg, tg), nw)
                    }
                };
                // faceforward(N, I), as the triangle hiders do.
                if ng.dot(pw - eye) > 0.0 {
                    n = -n;
                }
                g.p.push(pw);
                g.n.push(n);
                g.uv.push(uv);
            }
        }
        g
    }

    /// Shades every vertex, one batch for the whole grid.
    pub fn shade(&mut self, scene: &crate::scene::Scene, eye: Vec3, batch: &mut ShadeBatch) {
        if self.shaded {
            return;
        }
        let mat = &scene.materials[scene.objects[self.object as usize].material];
        batch.clear();
        batch.p.append(&mut self.p);
        batch.n.append(&mut self.n);
        batch.uv.append(&mut self.uv);
        self.c = vec![Vec3::ZERO; batch.len()];
        let sctx = ShadingContext {
            lights: &scene.lights,
            eye,
        };
        shade(&sctx, mat, batch, &mut self.c);
        self.p = Vec::new();
        self.n = Vec::new();
        self.uv = Vec::new();
        self.shaded = true;
    }

    pub fn micropolygons(&self) -> u64 {
        (self.nu * self.nv) as u64
    }
}
