//! Micropolygon grids: dicing a primitive along (s, t) and shading its vertices.
//!
//! A grid is structure-of-arrays over its (nu+1)·(nv+1) vertices, row-major in t
//! (Cook et al. 1987 §3: "a grid is a two-dimensional array of micropolygons",
//! shaded all at once so the shader runs over plain arrays). Micropolygon (i, j) has
//! corners v00 = (i, j), v10 = (i+1, j), v11, v01; for sampling it is the two
//! triangles (v00, v10, v11) and (v00, v11, v01), which keeps every micropolygon edge
//! a straight line shared exactly by its neighbour.
//!
//! Dicing computes positions only; the grid keeps its primitive until it is shaded.
//! Shading then evaluates the shading inputs (world position, normal, texture
//! coordinates) of just the vertices that the current strip can use — those of
//! micropolygons that meet the strip's sample region and can win a sample there —
//! and gathers them into a batch, which the shader runs over: small grids of one
//! material are gathered into one batch ([`ShadeGroup`]) so that the runtime's cost
//! per chunk is paid per chunk of points, not per grid. A grid straddling a strip
//! boundary is diced by both strips (strips share no state), but each of its
//! vertices is shaded by the strips that need it, not by every strip that meets the
//! grid. A vertex's colour is a pure function of the vertex, so which strip shades
//! it, and which grids share its batch, never shows.
//! The grid is then cropped to the (i, j) range of those micropolygons, so a grid
//! straddling the strip boundary keeps (and is sampled and forwarded with) only its
//! part in this strip.
//!
//! Vertices are stored as their camera-space points (12 bytes) rather than raster
//! x, y in f64 and depth (20 bytes); the raster positions are a pure function of the
//! point and are recomputed, bit for bit, whenever the grid is shaded or sampled.

use glam::{Mat4, Vec2, Vec3};

use super::displace::Adjacency;
use super::piece::Piece;
use super::prim::{Prim, View};
use super::qprim::QPrim;
use crate::camera::Projection;
use crate::geometry::bicubic::{lattice_param, BezierPatch, LatticePoints, LatticeTangents};
use crate::geometry::mesh::TriangleMesh;
use crate::scene::Shape;
use crate::shading::eval::CHUNK;
use crate::shading::{shade, Global, ShadeOut, ShadingBatch, ShadingContext, ShadingStats};

/// Where a primitive came from, for shading attributes.
#[derive(Clone, Copy, Debug)]
pub enum Source {
    /// Patch `patch` of object `object` (camera-space copy in the prim table).
    Patch { object: u32, patch: u32 },
    /// Triangle `tri` of a mesh object, as the degenerate bilinear patch (a, b, c, c).
    Tri { object: u32, tri: u32 },
    /// Mesh triangles `tri` and `tri + 1`, which share an edge and together form a
    /// planar convex quad, as one bilinear patch. Attributes are interpolated in
    /// the triangle the point lies in, as the triangle hiders do.
    Quad { object: u32, tri: u32 },
    /// A piece of mesh triangle `tri` cut at the near plane (module `clip`), as a
    /// degenerate bilinear patch; attributes are interpolated in the whole
    /// triangle at the point's barycentrics.
    Clipped { object: u32, tri: u32 },
    /// The quadric of object `object`, diced along its own (u, v).
    Quadric { object: u32 },
}

impl Source {
    pub fn object(&self) -> u32 {
        match *self {
            Source::Patch { object, .. }
            | Source::Tri { object, .. }
            | Source::Quad { object, .. }
            | Source::Clipped { object, .. }
            | Source::Quadric { object } => object,
        }
    }

    /// (object, patch or first triangle): unique per source primitive, and the
    /// order in which sources sharing a point are combined ([`super::displace`]).
    pub fn key(&self) -> (u32, u32) {
        match *self {
            Source::Patch { object, patch } => (object, patch),
            Source::Tri { object, tri }
            | Source::Quad { object, tri }
            | Source::Clipped { object, tri } => (object, tri),
            Source::Quadric { object } => (object, 0),
        }
    }
}

/// A diced, possibly shaded grid.
#[derive(Clone, Debug)]
pub struct Grid {
    /// Micropolygons (i, j) ∈ [i0, i0 + nu) × [j0, j0 + nv) of the diced
    /// `full_nu` × … grid are stored: all of it until shaded, then the crop.
    pub nu: usize,
    pub nv: usize,
    pub i0: usize,
    pub j0: usize,
    pub full_nu: usize,
    /// Camera-space position per vertex (depth is −z).
    pub p: Vec<Vec3>,
    /// Shaded colour per vertex, premultiplied (only the vertices the strip needed
    /// are meaningful).
    pub c: Vec<Vec3>,
    /// Shaded opacity per vertex; empty when every vertex is opaque.
    pub o: Vec<Vec3>,
    /// The primitive this grid was diced from, kept until the grid is shaded.
    pub prim: Option<Box<Piece>>,
    pub shaded: bool,
    /// Whether `p` holds displaced positions ([`super::displace`]).
    pub displaced: bool,
    /// The displacement shader's normal per vertex (world space), kept until the
    /// grid is shaded when the shader sets N; empty otherwise.
    pub n: Vec<Vec3>,
    pub src: u32,
    pub path: u64,
    pub object: u32,
    /// Which micropolygons are back faces: 0 for a two-sided surface, else the sign
    /// of the raster area (`tri_culled`) a back-facing one has.
    pub back: f64,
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
    /// Camera space → the scene's stored geometry (world less the origin).
    pub cam_to_world: Mat4,
    pub shading: ShadingContext<'a>,
    /// The source primitives sharing points of displaced objects.
    pub adjacency: &'a Adjacency,
}

/// Reusable storage for [`Grid::gather`] and [`Grid::dice`].
#[derive(Default)]
pub struct ShadeScratch {
    pub batch: ShadingBatch,
    xs: Vec<f64>,
    ys: Vec<f64>,
    need: Vec<bool>,
    idx: Vec<u32>,
    /// The shading inputs of the vertices being shaded, and structure-of-arrays
    /// scratch for [`put_patch_attrs`].
    pub(super) attrs: Vec<Attrs>,
    lanes: [Vec<f32>; 7],
    /// The grids gathered for shading ([`Grid::gather`]).
    pub group: ShadeGroup,
    pub(super) shading: crate::shading::ShadeScratch,
    /// Displacement results (world positions and normals).
    pub(super) moved: Vec<Vec3>,
    pub(super) normals: Vec<Vec3>,
    /// The grid's patch over its vertex lattice (positions for dicing, tangents
    /// for shading).
    points: LatticePoints,
    tangents: LatticeTangents,
}

/// The shading inputs of one grid vertex.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Attrs {
    /// World-space position, normal (unit, as the surface is oriented) and
    /// geometric normal.
    pub p: Vec3,
    pub n: Vec3,
    pub ng: Vec3,
    /// Texture coordinates and surface parameters.
    pub st: Vec2,
    pub uv: Vec2,
    pub dpdu: Vec3,
    pub dpdv: Vec3,
}

/// Screen derivatives (per raster pixel in x, y) of a vertex's P, N, (s, t) and
/// (u, v).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Derivs {
    pub p: [Vec3; 2],
    pub n: [Vec3; 2],
    pub st: [Vec2; 2],
    pub uv: [Vec2; 2],
}

impl Derivs {
    /// The derivatives at `a` from the differences to two neighbours, `ai` a step
    /// along the first parameter and `aj` along the second, whose raster offsets
    /// from `a` are `ri` and `rj`; `si`, `sj` (±1) turn a backward step forward.
    /// Through the inverse Jacobian of the raster positions (Cook et al. 1987:
    /// shading on grids). `None` where the raster Jacobian is singular.
    pub fn from_differences(
        a: &Attrs,
        (ai, ri, si): (&Attrs, (f64, f64), f32),
        (aj, rj, sj): (&Attrs, (f64, f64), f32),
    ) -> Option<Derivs> {
        let (xi, yi) = (ri.0 * f64::from(si), ri.1 * f64::from(si));
        let (xj, yj) = (rj.0 * f64::from(sj), rj.1 * f64::from(sj));
        let det = xi * yj - xj * yi;
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        // (∂i/∂x, ∂j/∂x) and (∂i/∂y, ∂j/∂y).
        let (idx, jdx) = ((yj / det) as f32, (-yi / det) as f32);
        let (idy, jdy) = ((-xj / det) as f32, (xi / det) as f32);
        let d3 = |fi: Vec3, fj: Vec3| {
            let (fi, fj) = (fi * si, fj * sj);
            [fi * idx + fj * jdx, fi * idy + fj * jdy]
        };
        let d2 = |fi: Vec2, fj: Vec2| {
            let (fi, fj) = (fi * si, fj * sj);
            [fi * idx + fj * jdx, fi * idy + fj * jdy]
        };
        Some(Derivs {
            p: d3(ai.p - a.p, aj.p - a.p),
            n: d3(ai.n - a.n, aj.n - a.n),
            st: d2(ai.st - a.st, aj.st - a.st),
            uv: d2(ai.uv - a.uv, aj.uv - a.uv),
        })
    }

    /// Writes the derivatives of point `b` into the batch (those it provides).
    pub fn put(&self, batch: &mut ShadingBatch, b: usize) {
        let put = |batch: &mut ShadingBatch, g: Global, v: Vec3| {
            if batch.has(g) {
                batch.set(g, b, v);
            }
        };
        put(batch, Global::DxP, self.p[0]);
        put(batch, Global::DyP, self.p[1]);
        put(batch, Global::DxN, self.n[0]);
        put(batch, Global::DyN, self.n[1]);
        for (g, v) in [
            (Global::DxS, self.st[0].x),
            (Global::DyS, self.st[1].x),
            (Global::DxT, self.st[0].y),
            (Global::DyT, self.st[1].y),
            (Global::DxU, self.uv[0].x),
            (Global::DyU, self.uv[1].x),
            (Global::DxV, self.uv[0].y),
            (Global::DyV, self.uv[1].y),
        ] {
            if batch.has(g) {
                batch.set1(g, b, v);
            }
        }
    }
}

/// The screen-derivative globals (the hider computes them only if a program reads
/// one).
pub(super) use crate::shading::batch::SCREEN_DERIVATIVES as DERIV_GLOBALS;

/// Writes the non-derivative shading inputs of points 0, 1, … into the batch
/// (those it provides), one global at a time, so that each lane is written in one
/// plain loop.
pub(super) fn put_all_attrs(batch: &mut ShadingBatch, attrs: &[Attrs]) {
    put_all_attrs_at(batch, 0, attrs);
}

/// [`put_all_attrs`] into points `at`, `at + 1`, … of the batch (a grid gathered
/// into a [`ShadeGroup`] after others).
fn put_all_attrs_at(batch: &mut ShadingBatch, at: usize, attrs: &[Attrs]) {
    type R = std::ops::Range<usize>;
    fn put3(
        batch: &mut ShadingBatch,
        g: Global,
        r: R,
        attrs: &[Attrs],
        f: impl Fn(&Attrs) -> Vec3,
    ) {
        if batch.has(g) {
            let [x, y, z] = batch.lanes3_mut(g);
            let (x, y, z) = (&mut x[r.clone()], &mut y[r.clone()], &mut z[r]);
            for (b, a) in attrs.iter().enumerate() {
                let v = f(a);
                (x[b], y[b], z[b]) = (v.x, v.y, v.z);
            }
        }
    }
    fn put1(batch: &mut ShadingBatch, g: Global, r: R, attrs: &[Attrs], f: impl Fn(&Attrs) -> f32) {
        if batch.has(g) {
            let x = &mut batch.lane_mut(g, 0)[r];
            for (b, a) in attrs.iter().enumerate() {
                x[b] = f(a);
            }
        }
    }
    let r = at..at + attrs.len();
    put3(batch, Global::P, r.clone(), attrs, |a| a.p);
    put3(batch, Global::N, r.clone(), attrs, |a| a.n);
    put3(batch, Global::Ng, r.clone(), attrs, |a| a.ng);
    put3(batch, Global::DPdu, r.clone(), attrs, |a| a.dpdu);
    put3(batch, Global::DPdv, r.clone(), attrs, |a| a.dpdv);
    put1(batch, Global::S, r.clone(), attrs, |a| a.st.x);
    put1(batch, Global::T, r.clone(), attrs, |a| a.st.y);
    put1(batch, Global::U, r.clone(), attrs, |a| a.uv.x);
    put1(batch, Global::V, r, attrs, |a| a.uv.y);
}

/// A patch grid whose vertices [`put_patch_attrs`] shades.
struct PatchGrid<'a> {
    prim: &'a Prim,
    /// Camera-space vertex positions of the full grid, `row` a row.
    p: &'a [Vec3],
    row: usize,
    nu: usize,
    nv: usize,
    /// Camera space → the scene's world.
    m: Mat4,
    /// The normal is dP/du × dP/dv reversed.
    flip: bool,
    tangents: &'a LatticeTangents,
}

/// The shading inputs of the vertices `idx` of an undisplaced patch grid whose
/// shaders read no screen derivatives, straight into the batch: one global at a
/// time, the normal in plain passes over the points (structure of arrays, which
/// the compiler vectorises; `lanes` is scratch). The values are those of
/// [`Grid::attrs`], bit for bit: the same operations in the same order.
fn put_patch_attrs(
    batch: &mut ShadingBatch,
    g: &PatchGrid,
    idx: &[u32],
    lanes: &mut [Vec<f32>; 7],
    at: usize,
) {
    let n = idx.len();
    let r = at..at + n;
    let (m, row) = (g.m, g.row);
    let ij = |k: u32| (k as usize % row, k as usize / row);
    if batch.has(Global::P) {
        let [x, y, z] = batch.lanes3_mut(Global::P);
        let (x, y, z) = (&mut x[r.clone()], &mut y[r.clone()], &mut z[r.clone()]);
        for (b, &k) in idx.iter().enumerate() {
            let w = m.transform_point3(g.p[k as usize]);
            (x[b], y[b], z[b]) = (w.x, w.y, w.z);
        }
    }
    let normal = if batch.has(Global::N) {
        Some(Global::N)
    } else {
        batch.has(Global::Ng).then_some(Global::Ng)
    };
    let dpduv = batch.has(Global::DPdu);
    if normal.is_some() || dpduv {
        for l in lanes.iter_mut() {
            l.resize(n, 0.0);
        }
        let [psx, psy, psz, ptx, pty, ptz, _] = &mut *lanes;
        for (b, &k) in idx.iter().enumerate() {
            let (i, j) = ij(k);
            let (ps, pt) = g.tangents.tangents(i, j);
            (psx[b], psy[b], psz[b]) = (ps.x, ps.y, ps.z);
            (ptx[b], pty[b], ptz[b]) = (pt.x, pt.y, pt.z);
        }
    }
    if let Some(ng) = normal {
        let [psx, psy, psz, ptx, pty, ptz, fallback] = &mut *lanes;
        let (psx, psy, psz) = (&psx[..n], &psy[..n], &psz[..n]);
        let (ptx, pty, ptz) = (&ptx[..n], &pty[..n], &ptz[..n]);
        let fallback = &mut fallback[..n];
        let [x, y, z] = batch.lanes3_mut(ng);
        let (x, y, z) = (&mut x[r.clone()], &mut y[r.clone()], &mut z[r.clone()]);
        // patch_normal's cross product where it is trustworthy, turned to the
        // front and to world space as Mat4::transform_vector3 does.
        let sign = if g.flip { -1.0 } else { 1.0 };
        let (ax, ay, az) = (m.x_axis, m.y_axis, m.z_axis);
        for b in 0..n {
            let (ps, pt) = (
                Vec3::new(psx[b], psy[b], psz[b]),
                Vec3::new(ptx[b], pty[b], ptz[b]),
            );
            let nc = ps.cross(pt);
            let l = nc.length();
            let ok = l > 1e-12 * (ps.length() * pt.length()).max(1e-30);
            fallback[b] = if ok { 0.0 } else { 1.0 };
            let v = nc / l;
            // Negation is exact: the sign of `-v` without a branch per component.
            let v = Vec3::new(v.x * sign, v.y * sign, v.z * sign);
            x[b] = az.x * v.z + (ay.x * v.y + ax.x * v.x);
            y[b] = az.y * v.z + (ay.y * v.y + ax.y * v.x);
            z[b] = az.z * v.z + (ay.z * v.y + ax.z * v.x);
        }
        for b in 0..n {
            if fallback[b] != 0.0 {
                let (i, j) = ij(idx[b]);
                let (sl, tl) = (lattice_param(i, g.nu), lattice_param(j, g.nv));
                let nc = g.prim.patch.normal(sl, tl);
                let w = m.transform_vector3(if g.flip { -nc } else { nc });
                (x[b], y[b], z[b]) = (w.x, w.y, w.z);
            }
        }
        // Vec3::normalize_or_zero.
        for b in 0..n {
            let rcp = 1.0 / (x[b] * x[b] + y[b] * y[b] + z[b] * z[b]).sqrt();
            let ok = rcp.is_finite() && rcp > 0.0;
            x[b] = if ok { x[b] * rcp } else { 0.0 };
            y[b] = if ok { y[b] * rcp } else { 0.0 };
            z[b] = if ok { z[b] * rcp } else { 0.0 };
        }
        if ng == Global::N && batch.has(Global::Ng) {
            batch.copy_lanes3(Global::N, Global::Ng, r.clone());
        }
    }
    let [s0, s1, t0, t1] = g.prim.dom;
    if dpduv {
        let (ds, dt) = (
            (s1 - s0).max(f32::MIN_POSITIVE),
            (t1 - t0).max(f32::MIN_POSITIVE),
        );
        for (gl, off, d) in [(Global::DPdu, 0, ds), (Global::DPdv, 3, dt)] {
            let [x, y, z] = batch.lanes3_mut(gl);
            let (x, y, z) = (&mut x[r.clone()], &mut y[r.clone()], &mut z[r.clone()]);
            for b in 0..n {
                let t = Vec3::new(lanes[off][b], lanes[off + 1][b], lanes[off + 2][b]);
                let w = m.transform_vector3(t) / d;
                (x[b], y[b], z[b]) = (w.x, w.y, w.z);
            }
        }
    }
    if batch.has(Global::S) {
        for (gl, along_t) in [
            (Global::S, false),
            (Global::T, true),
            (Global::U, false),
            (Global::V, true),
        ] {
            let x = &mut batch.lane_mut(gl, 0)[r.clone()];
            for (b, &k) in idx.iter().enumerate() {
                let (i, j) = ij(k);
                x[b] = if along_t {
                    t0 + (t1 - t0) * lattice_param(j, g.nv)
                } else {
                    s0 + (s1 - s0) * lattice_param(i, g.nu)
                };
            }
        }
    }
}

/// Position, unit normal and derivatives of a patch at (s, t): N = ∂P/∂s × ∂P/∂t,
/// or the limit normal where a row collapses (teapot lid, triangle apex).
pub(super) fn patch_frame(patch: &BezierPatch, s: f32, t: f32) -> (Vec3, Vec3, Vec3, Vec3) {
    let (p, ps, pt) = patch.eval_derivs(s, t);
    (p, patch_normal(patch, s, t, ps, pt), ps, pt)
}

/// The unit normal of a patch at (s, t) from its tangents there: their cross
/// product, or the limit normal where it vanishes (a collapsed row).
#[inline]
fn patch_normal(patch: &BezierPatch, s: f32, t: f32, ps: Vec3, pt: Vec3) -> Vec3 {
    let nc = ps.cross(pt);
    let l = nc.length();
    if l > 1e-12 * (ps.length() * pt.length()).max(1e-30) {
        nc / l
    } else {
        patch.normal(s, t)
    }
}

/// The corners (a, b, c, d) of the quad that mesh triangles `t1` = (a, b, c) and
/// `t2` = (a, c, d) form (in some rotation of each), if they share the edge a–c
/// held in the same orientation.
pub(super) fn quad_corners(t1: [u32; 3], t2: [u32; 3]) -> Option<[u32; 4]> {
    let mut found = None;
    for r in 0..3 {
        let (a, b, c) = (t1[r], t1[(r + 1) % 3], t1[(r + 2) % 3]);
        for q in 0..3 {
            if t2[q] == a && t2[(q + 1) % 3] == c {
                found = Some([a, b, c, t2[(q + 2) % 3]]);
            }
        }
    }
    found
}

/// A quad source's first triangle: the index of its corner off the shared
/// diagonal, whose barycentric is ≥ 0 exactly on that triangle's side of it.
pub(super) fn quad_opposite(mesh: &TriangleMesh, tri: u32) -> usize {
    let (t1, t2) = (mesh.indices[tri as usize], mesh.indices[tri as usize + 1]);
    (0..3).find(|&k| !t2.contains(&t1[k])).unwrap_or(1)
}

/// The shading inputs of mesh source `src` (a triangle or a quad of two) at its
/// parameters `st` (sg, tg) and world point `pw` (a quad picks its triangle and
/// barycentrics by the point, which lies in its plane; `quad_opp` is
/// [`quad_opposite`]). Attributes are interpolated in the triangle as the triangle
/// hiders do; dP/du and dP/dv are the triangle's.
pub(super) fn mesh_surface(
    mesh: &TriangleMesh,
    src: Source,
    st: Vec2,
    pw: Vec3,
    quad_opp: usize,
    read_st: bool,
) -> Attrs {
    let (tri, quad) = match src {
        Source::Tri { tri, .. } => (tri, false),
        Source::Quad { tri, .. } => (tri, true),
        Source::Clipped { tri, .. } => {
            let [a, b, c] = mesh.indices[tri as usize].map(|i| mesh.positions[i as usize]);
            let (n, uv, ng) = mesh_point(mesh, tri, bary(a, b, c, pw), read_st);
            let (dpdu, dpdv) = tri_dpduv(mesh, tri);
            return Attrs {
                p: pw,
                n,
                ng: ng.normalize_or_zero(),
                st: uv,
                uv,
                dpdu,
                dpdv,
            };
        }
        Source::Patch { .. } | Source::Quadric { .. } => (0, false),
    };
    let at = |tri: u32, w: [f32; 3]| {
        let (n, uv, ng) = mesh_point(mesh, tri, w, read_st);
        let (dpdu, dpdv) = tri_dpduv(mesh, tri);
        Attrs {
            p: pw,
            n,
            ng: ng.normalize_or_zero(),
            st: uv,
            uv,
            dpdu,
            dpdv,
        }
    };
    if quad {
        // The point lies in the quad's plane: find its triangle (the side of the
        // diagonal a–c) and interpolate there.
        let [a, b, c] = mesh.indices[tri as usize].map(|i| mesh.positions[i as usize]);
        let w = bary(a, b, c, pw);
        if w[quad_opp] >= 0.0 {
            at(tri, w)
        } else {
            let [a, c, d] = mesh.indices[tri as usize + 1].map(|i| mesh.positions[i as usize]);
            at(tri + 1, bary(a, c, d, pw))
        }
    } else {
        // (a, b, c, c): barycentrics ((1−t)(1−s), (1−t)s, t).
        let (sg, tg) = (st.x, st.y);
        at(tri, [(1.0 - tg) * (1.0 - sg), (1.0 - tg) * sg, tg])
    }
}

/// dP/du and dP/dv of mesh triangle `tri` in its (u, v) (texture coordinates, or
/// barycentrics): constant over the triangle, as the triangle hiders compute them.
fn tri_dpduv(mesh: &TriangleMesh, tri: u32) -> (Vec3, Vec3) {
    let idx = mesh.indices[tri as usize].map(|i| i as usize);
    let pv = idx.map(|i| mesh.positions[i]);
    let uv = match &mesh.uvs {
        Some(uv) => idx.map(|i| uv[i]),
        None => [Vec2::ZERO, Vec2::X, Vec2::Y],
    };
    let (e1, e2) = (pv[1] - pv[0], pv[2] - pv[0]);
    let (d1, d2) = (uv[1] - uv[0], uv[2] - uv[0]);
    let det = d1.x * d2.y - d2.x * d1.y;
    if det != 0.0 && det.is_finite() {
        ((e1 * d2.y - e2 * d1.y) / det, (e2 * d1.x - e1 * d2.x) / det)
    } else {
        (e1, e2)
    }
}

/// What the shading inputs of one grid's vertices are computed from, resolved
/// once per grid.
struct VertexCx<'a> {
    piece: &'a Piece,
    cx: &'a DiceCtx<'a>,
    mesh: Option<&'a TriangleMesh>,
    src: Source,
    quad_opp: usize,
    /// Whether the shaders read texture coordinates, and dP/du, dP/dv.
    st: bool,
    dpduv: bool,
    /// A patch's normal is dP/du × dP/dv reversed (a reversed surface, or a
    /// mirroring camera).
    flip: bool,
    /// The patch's tangents over the grid (patch sources).
    tangents: &'a LatticeTangents,
}

/// The vertices of a grid to shade ([`Grid::select`]; their indices are in the
/// scratch).
pub struct Selected {
    prim: Box<Piece>,
    /// Micropolygons selected, and their (i, j) range [ci0, ci1) × [cj0, cj1).
    upolys: u64,
    crop: [usize; 4],
}

/// What [`Grid::gather`] did.
#[derive(Clone, Copy, Debug, Default)]
pub struct Shaded {
    /// Micropolygons whose vertices were gathered for shading (those that can be
    /// sampled).
    pub upolys: u64,
    /// Vertices gathered.
    pub points: u64,
    /// Vertices whose texture coordinates were interpolated (their shader reads
    /// s, t, u or v).
    pub st_points: u64,
}

/// A group of grids of one material whose vertices are shaded as one batch.
///
/// The shading runtime has a fixed cost per chunk of points (setting up the
/// inputs, every instruction's dispatch, the lights), which a grid of a few dozen
/// vertices — most grids of a finely split model — pays alone. Gathered together,
/// the grids of a bucket pay it once per [`CHUNK`] points. A point's colour is a
/// pure function of its own inputs (every operation of a program is per point,
/// `crate::shading::eval`), so which other points share its chunk never shows;
/// what a grid set for all its points (Du, Dv) is set per point here, and the
/// object space, which the batch has one of, is part of what grids must share.
#[derive(Default)]
pub struct ShadeGroup {
    batch: ShadingBatch,
    out: ShadeOut,
    /// The material and an object of the grids gathered (`None`: the group is
    /// empty).
    key: Option<(usize, u32)>,
    /// Per point gathered: its vertex index in its grid (as cropped).
    dest: Vec<u32>,
    /// Per grid gathered, in order: where its points end in the batch.
    ends: Vec<usize>,
    /// The points the last grid added: the guess at the next grid's.
    last: usize,
}

/// The points a [`ShadeGroup`] gathers before it is shaded (about; see
/// [`ShadeGroup::full`]).
pub const GROUP_POINTS: usize = CHUNK;

impl ShadeGroup {
    /// Points gathered.
    pub fn len(&self) -> usize {
        if self.key.is_some() {
            self.batch.len()
        } else {
            0
        }
    }

    pub fn is_empty(&self) -> bool {
        self.key.is_none()
    }

    /// Grids gathered.
    pub fn grids(&self) -> usize {
        self.ends.len()
    }

    /// Whether grid `g` may join the group: the same material and the same object
    /// space (equal transforms, bit for bit) as the grids gathered.
    pub fn accepts(&self, cx: &DiceCtx, g: &Grid) -> bool {
        let Some((mat, object)) = self.key else {
            return true;
        };
        let objects = &cx.scene.objects;
        let obj = &objects[g.object as usize];
        obj.material == mat
            && (object == g.object
                || obj.transform.to_cols_array().map(f32::to_bits)
                    == objects[object as usize]
                        .transform
                        .to_cols_array()
                        .map(f32::to_bits))
    }

    /// Whether to shade the group now: it has [`GROUP_POINTS`], or would pass them
    /// with another grid as large as the last (grids of a bucket have similar
    /// sizes), so that its chunks are full and not a full one and a sliver.
    pub fn full(&self) -> bool {
        self.len() + self.last > GROUP_POINTS
    }

    /// Shades the points gathered. [`Grid::take`] then gives each grid its
    /// colours, and [`ShadeGroup::clear`] empties the group.
    pub fn shade(
        &mut self,
        cx: &DiceCtx,
        sc: &mut crate::shading::ShadeScratch,
        stats: &mut ShadingStats,
    ) {
        if let Some((mat, _)) = self.key {
            let mat = &cx.scene.materials[mat];
            shade(&cx.shading, mat, &self.batch, &mut self.out, sc, stats);
        }
    }

    pub fn clear(&mut self) {
        self.key = None;
        self.dest.clear();
        self.ends.clear();
        self.last = 0;
    }
}

/// Grid vertex `i` of `n` on a frozen edge with `k ≤ n` segments → edge vertex
/// `round(i·k/n)`: monotone and onto, so the grid's boundary is the edge's polyline.
#[inline]
pub(super) fn snap(i: usize, n: usize, k: u32) -> u32 {
    ((2 * i * k as usize + n) / (2 * n)) as u32
}

/// The frozen edge a boundary vertex (i, j) of an nu × nv grid comes from, and its
/// vertex index there (rows first, so corners come from edges 0 and 2).
#[inline]
pub(super) fn boundary_edge(
    prim: &Prim,
    i: usize,
    j: usize,
    nu: usize,
    nv: usize,
) -> Option<(usize, u32)> {
    let on = |k: usize, x: usize, n: usize| Some((k, snap(x, n, prim.edges[k].count())));
    if j == 0 {
        on(0, i, nu)
    } else if j == nv {
        on(2, i, nu)
    } else if i == 0 {
        on(3, j, nv)
    } else if i == nu {
        on(1, j, nv)
    } else {
        None
    }
}

/// Boundary vertices come from the frozen edges (crack-free, see [`super::prim`]).
#[inline]
fn boundary_point(prim: &Prim, i: usize, j: usize, nu: usize, nv: usize) -> Option<Vec3> {
    boundary_edge(prim, i, j, nu, nv).map(|(k, q)| prim.edges[k].vertex(q))
}

/// The undisplaced camera-space position of vertex (i, j) of an nu × nv grid of
/// `prim`: on its frozen edges, else the patch point (the reference form of what
/// dicing computes through a [`LatticePoints`]).
#[cfg(test)]
pub(super) fn grid_point(prim: &Prim, i: usize, j: usize, nu: usize, nv: usize) -> Vec3 {
    boundary_point(prim, i, j, nu, nv)
        .unwrap_or_else(|| prim.patch.eval(lattice_param(i, nu), lattice_param(j, nv)))
}

/// [`grid_point`] with the patch points from `lattice` (prepared for `prim`'s
/// patch over the nu × nv grid): the same bits.
#[inline]
fn lattice_point(
    prim: &Prim,
    lattice: &LatticePoints,
    i: usize,
    j: usize,
    nu: usize,
    nv: usize,
) -> Vec3 {
    boundary_point(prim, i, j, nu, nv).unwrap_or_else(|| lattice.point(i, j))
}

/// Raster position of a grid vertex, if it lies in front of the eye plane
/// ([`super::prim::eye_depth`]); always, except in grids diced at the eye-split
/// limit.
#[inline]
fn raster_point(proj: &Projection, p: Vec3) -> Option<(f64, f64)> {
    (-p.z >= super::prim::eye_depth(proj)).then(|| proj.camera_to_raster(p))
}

/// Is the micropolygon triangle `tri` of the corner positions (xs, ys) discarded by
/// the sampler: zero or non-finite area, or back-facing on a one-sided surface?
/// Shared by [`Grid::gather`] (which skips vertices only such triangles use) and the
/// z-buffer, so the two agree exactly.
#[inline]
pub fn tri_culled(xs: &[f64; 4], ys: &[f64; 4], tri: [usize; 3], back: f64) -> bool {
    let [a, b, c] = tri;
    let (tx, ty) = ([xs[a], xs[b], xs[c]], [ys[a], ys[b], ys[c]]);
    let area2 = (tx[1] - tx[0]) * (ty[2] - ty[0]) - (tx[2] - tx[0]) * (ty[1] - ty[0]);
    // Raster y points down: area2 < 0 is front-facing (as in screen.rs).
    area2 == 0.0 || !area2.is_finite() || area2 * back > 0.0
}

/// The two triangles of a micropolygon, as corner indices (v00, v10, v11, v01).
pub const UPOLY_TRIS: [[usize; 3]; 2] = [[0, 1, 2], [0, 2, 3]];

/// Micropolygon (i, j) of a grid with `row` vertices a row, at raster positions.
#[derive(Clone, Copy, Debug)]
pub struct Upoly {
    /// Corner vertex indices (v00, v10, v11, v01).
    pub v: [usize; 4],
    pub xs: [f64; 4],
    pub ys: [f64; 4],
    /// Raster bound (x0, y0, x1, y1).
    pub bound: [f64; 4],
}

impl Upoly {
    #[inline]
    pub fn new(i: usize, j: usize, row: usize, gx: &[f64], gy: &[f64]) -> Upoly {
        let v = [
            j * row + i,
            j * row + i + 1,
            (j + 1) * row + i + 1,
            (j + 1) * row + i,
        ];
        let (xs, ys) = (v.map(|k| gx[k]), v.map(|k| gy[k]));
        let bound = [
            xs[0].min(xs[1]).min(xs[2]).min(xs[3]),
            ys[0].min(ys[1]).min(ys[2]).min(ys[3]),
            xs[0].max(xs[1]).max(xs[2]).max(xs[3]),
            ys[0].max(ys[1]).max(ys[2]).max(ys[3]),
        ];
        Upoly { v, xs, ys, bound }
    }

    /// Does the bound meet the sample region [x0, x1) × [y0, y1)? (The z-buffer's
    /// test for a bucket; the shader's for a strip, which contains its buckets.)
    #[inline]
    pub fn meets(&self, [x0, y0, x1, y1]: [f64; 4]) -> bool {
        let [qx0, qy0, qx1, qy1] = self.bound;
        !(qx1 < x0 || qy1 < y0 || qx0 >= x1 || qy0 >= y1)
    }
}

/// Barycentrics of `p` in the triangle (a, b, c) (any point of its plane).
pub(super) fn bary(a: Vec3, b: Vec3, c: Vec3, p: Vec3) -> [f32; 3] {
    let n = (b - a).cross(c - a);
    let nn = n.dot(n);
    if nn <= 0.0 || !nn.is_finite() {
        return [1.0, 0.0, 0.0];
    }
    let wb = (p - a).cross(c - a).dot(n) / nn;
    let wc = (b - a).cross(p - a).dot(n) / nn;
    [1.0 - wb - wc, wb, wc]
}

/// Normal, texture coordinates and geometric normal of mesh triangle `tri` at the
/// barycentrics `w` (the triangle hiders' `surface_point`).
/// The normal, texture coordinates (only `if st`: zero otherwise) and geometric
/// normal of point `w` (barycentric) of mesh triangle `tri`.
fn mesh_point(mesh: &TriangleMesh, tri: u32, w: [f32; 3], st: bool) -> (Vec3, Vec2, Vec3) {
    let idx = mesh.indices[tri as usize].map(|i| i as usize);
    let pv = idx.map(|i| mesh.positions[i]);
    let ng = (pv[1] - pv[0]).cross(pv[2] - pv[0]);
    let n = match &mesh.normals {
        Some(ns) => (ns[idx[0]] * w[0] + ns[idx[1]] * w[1] + ns[idx[2]] * w[2]).normalize_or_zero(),
        None => Vec3::ZERO,
    };
    let n = if n == Vec3::ZERO {
        ng.normalize_or_zero()
    } else {
        n
    };
    let uv = match &mesh.uvs {
        _ if !st => Vec2::ZERO,
        Some(uv) => uv[idx[0]] * w[0] + uv[idx[1]] * w[1] + uv[idx[2]] * w[2],
        None => Vec2::new(w[1], w[2]),
    };
    (n, uv, ng)
}

impl Grid {
    /// Dices `prim` into nu × nv micropolygons (positions only), displaced by its
    /// material's displacement shader if it has one ([`super::displace`]). The grid
    /// keeps `prim` for shading.
    pub fn dice(
        prim: Box<Piece>,
        nu: u32,
        nv: u32,
        cx: &DiceCtx,
        sc: &mut ShadeScratch,
        stats: &mut crate::stats::Stats,
    ) -> Grid {
        let (nu, nv) = (nu as usize, nv as usize);
        let nvert = (nu + 1) * (nv + 1);
        let object = cx.sources[prim.src() as usize].object();
        let obj = &cx.scene.objects[object as usize];
        let mut g = Grid {
            nu,
            nv,
            i0: 0,
            j0: 0,
            full_nu: nu,
            p: Vec::with_capacity(nvert),
            c: Vec::new(),
            o: Vec::new(),
            prim: None,
            shaded: false,
            displaced: false,
            n: Vec::new(),
            src: prim.src(),
            path: prim.path(),
            object,
            back: if obj.two_sided {
                0.0
            } else {
                // The grid runs along (u, v): its front is the side of the camera-space
                // dP/du × dP/dv (negative raster area), unless the surface is
                // reversed, or the camera mirrors (then camera-space cross products
                // point the other way from world-space ones).
                let flip = obj.parametric.reversed != cx.view.proj.mirrored;
                if flip {
                    -1.0
                } else {
                    1.0
                }
            },
            x0: f64::INFINITY,
            y0: f64::INFINITY,
            x1: f64::NEG_INFINITY,
            y1: f64::NEG_INFINITY,
            zmin: f32::INFINITY,
        };
        match &*prim {
            Piece::Patch(p) => {
                sc.points.prepare(&p.patch, nu, nv);
                for j in 0..=nv {
                    for i in 0..=nu {
                        g.p.push(lattice_point(p, &sc.points, i, j, nu, nv));
                    }
                }
            }
            Piece::Quadric(q) => {
                for j in 0..=nv {
                    for i in 0..=nu {
                        g.p.push(q.grid_point(i, j, nu, nv));
                    }
                }
            }
        }
        // Quadric grids are not displaced (docs/rib.md): the crack-free displacement
        // of super::displace works on patch edges.
        if let (Piece::Patch(p), true) = (
            &*prim,
            cx.scene.materials[obj.material].displacement.is_some(),
        ) {
            super::displace::displace_grid(&mut g, p, cx, sc, stats);
        }
        for &pc in &g.p {
            // Vertices behind the eye plane (only in a grid forced at the
            // eye-split limit) have no raster position and no part in the bound.
            let Some((rx, ry)) = raster_point(cx.view.proj, pc) else {
                continue;
            };
            g.x0 = g.x0.min(rx);
            g.x1 = g.x1.max(rx);
            g.y0 = g.y0.min(ry);
            g.y1 = g.y1.max(ry);
            g.zmin = g.zmin.min(-pc.z);
        }
        g.prim = Some(prim);
        g
    }

    /// The shading inputs of vertex (i, j) of the full diced grid, whose
    /// camera-space position is `pc`.
    fn attrs(&self, v: &VertexCx, i: usize, j: usize, pc: Vec3) -> Attrs {
        let (cx, prim) = match v.piece {
            Piece::Patch(p) => (v.cx, p),
            Piece::Quadric(q) => return self.quadric_attrs(q, v.cx, i, j, pc),
        };
        let (sl, tl) = (lattice_param(i, self.nu), lattice_param(j, self.nv));
        let [s0, s1, t0, t1] = prim.dom;
        let (sg, tg) = (s0 + (s1 - s0) * sl, t0 + (t1 - t0) * tl);
        let m = cx.cam_to_world;
        let pw = m.transform_point3(pc);
        match v.mesh {
            Some(mesh) => mesh_surface(mesh, v.src, Vec2::new(sg, tg), pw, v.quad_opp, v.st),
            None => {
                let (ps, pt) = v.tangents.tangents(i, j);
                let nc = patch_normal(&prim.patch, sl, tl, ps, pt);
                // The world-space dP/du × dP/dv, towards the surface's front.
                let nw = m
                    .transform_vector3(if v.flip { -nc } else { nc })
                    .normalize_or_zero();
                let (dpdu, dpdv) = if v.dpduv {
                    let (ds, dt) = (
                        (s1 - s0).max(f32::MIN_POSITIVE),
                        (t1 - t0).max(f32::MIN_POSITIVE),
                    );
                    (m.transform_vector3(ps) / ds, m.transform_vector3(pt) / dt)
                } else {
                    (Vec3::ZERO, Vec3::ZERO)
                };
                Attrs {
                    p: pw,
                    n: nw,
                    ng: nw,
                    st: Vec2::new(sg, tg),
                    uv: Vec2::new(sg, tg),
                    dpdu,
                    dpdv,
                }
            }
        }
    }

    /// The shading inputs of vertex (i, j) of a quadric grid: the exact normal and
    /// derivatives at the vertex's (u, v), in world space, (s, t) from the
    /// object's texture coordinates.
    fn quadric_attrs(&self, q: &QPrim, cx: &DiceCtx, i: usize, j: usize, pc: Vec3) -> Attrs {
        let obj = &cx.scene.objects[self.object as usize];
        let uv = q.uv(i, j, self.nu, self.nv);
        let (_, du, dv) = q.placed.q.derivs(uv.x, uv.y);
        let m = obj.transform.as_dmat4();
        let lin = glam::DMat3::from_mat4(m);
        // The cofactor matrix: the world cross product of the transformed
        // derivatives, as the triangle hiders' winding (crate::quadric_mesh).
        let cof = lin.inverse().transpose() * lin.determinant();
        let sign = if obj.parametric.reversed { -1.0 } else { 1.0 };
        let n = ((cof * q.placed.q.normal(uv.x, uv.y)).normalize_or_zero() * sign).as_vec3();
        let (du, dv) = (lin * du, lin * dv);
        let (u, v) = (uv.x as f32, uv.y as f32);
        Attrs {
            p: cx.cam_to_world.transform_point3(pc),
            n,
            ng: n,
            st: obj.parametric.st_at(u, v),
            uv: Vec2::new(u, v),
            dpdu: du.as_vec3(),
            dpdv: dv.as_vec3(),
        }
    }

    /// Selects the vertices to shade: those of the micropolygons that meet the
    /// sample region `[rx0, rx1) × [ry0, ry1)` (the strip plus filter margin) and
    /// are not discarded by the sampler. `None` if there are none (nothing of the
    /// grid can win a sample in the strip) or the grid was shaded already; the grid
    /// counts as shaded from now on either way, and [`Grid::gather`] takes the
    /// selection.
    pub fn select(
        &mut self,
        cx: &DiceCtx,
        region: [f64; 4],
        sc: &mut ShadeScratch,
    ) -> Option<Selected> {
        if self.shaded {
            return None;
        }
        self.shaded = true;
        let prim = self.prim.take()?;
        self.raster(cx.view.proj, &mut sc.xs, &mut sc.ys);
        let (nu, nv) = (self.nu, self.nv);
        let row = nu + 1;
        let nvert = row * (nv + 1);
        sc.need.clear();
        sc.need.resize(nvert, false);
        let mut upolys = 0;
        let (mut ci0, mut ci1, mut cj0, mut cj1) = (nu, 0, nv, 0);
        for j in 0..nv {
            for i in 0..nu {
                // The z-buffer's own tests, against the whole strip.
                let q = Upoly::new(i, j, row, &sc.xs, &sc.ys);
                if !q.meets(region)
                    || UPOLY_TRIS
                        .iter()
                        .all(|&t| tri_culled(&q.xs, &q.ys, t, self.back))
                {
                    continue;
                }
                upolys += 1;
                for k in q.v {
                    sc.need[k] = true;
                }
                (ci0, ci1, cj0, cj1) = (ci0.min(i), ci1.max(i + 1), cj0.min(j), cj1.max(j + 1));
            }
        }
        if upolys == 0 {
            return None;
        }
        // The vertices to shade, as indices into the full grid (the derivatives
        // difference neighbours of the full grid, whatever this strip crops).
        sc.idx.clear();
        for j in cj0..=cj1 {
            for i in ci0..=ci1 {
                if sc.need[j * row + i] {
                    sc.idx.push((j * row + i) as u32);
                }
            }
        }
        Some(Selected {
            prim,
            upolys,
            crop: [ci0, ci1, cj0, cj1],
        })
    }

    /// Gathers the shading inputs of the vertices `sel` ([`Grid::select`], the
    /// last selection made with `sc`) into the group `sc.group`, which must
    /// [accept](ShadeGroup::accepts) the grid, crops the grid to the micropolygons
    /// selected and frees the primitive. Nothing outside the sample region may be
    /// sampled afterwards. The grid is the group's next; once the group is shaded,
    /// [`Grid::take`] gives it its colours, and only then may it be sampled.
    pub fn gather(&mut self, cx: &DiceCtx, sel: Selected, sc: &mut ShadeScratch) -> Shaded {
        let Selected {
            prim,
            upolys,
            crop: [ci0, ci1, cj0, cj1],
        } = sel;
        let (nu, nv) = (self.nu, self.nv);
        let row = nu + 1;
        let mut done = Shaded {
            upolys,
            points: sc.idx.len() as u64,
            st_points: 0,
        };
        let src = cx.sources[prim.src() as usize];
        let mesh = match src {
            Source::Tri { object, .. }
            | Source::Quad { object, .. }
            | Source::Clipped { object, .. } => match &cx.scene.objects[object as usize].shape {
                Shape::Mesh(mesh) => Some(mesh),
                _ => None,
            },
            Source::Patch { .. } | Source::Quadric { .. } => None,
        };
        let quad_opp = match (src, mesh) {
            (Source::Quad { tri, .. }, Some(mesh)) => quad_opposite(mesh, tri),
            _ => 1,
        };
        let obj = &cx.scene.objects[self.object as usize];
        let mat = &cx.scene.materials[obj.material];
        let needs = cx.shading.needs(mat);
        let derivs = needs.any(DERIV_GLOBALS);
        // Texture coordinates are interpolated only for shaders that read them
        // (the skip audit counts the points that did).
        let st = needs.any(&[
            Global::S,
            Global::T,
            Global::U,
            Global::V,
            Global::DxS,
            Global::DyS,
            Global::DxT,
            Global::DyT,
            Global::DxU,
            Global::DyU,
            Global::DxV,
            Global::DyV,
        ]);
        if st {
            done.st_points = done.points;
        }
        let [s0, s1, t0, t1] = prim.dom().map(|x| x as f32);
        let patch = match &*prim {
            Piece::Patch(p) => Some(p),
            Piece::Quadric(_) => None,
        };
        // The patch's tangents over the grid (mesh sources have their own
        // attributes), and its positions for a displaced grid's undisplaced points.
        if let (Some(p), None) = (patch, mesh) {
            sc.tangents.prepare(&p.patch, nu, nv);
        }
        if let (Some(p), true) = (patch, self.displaced) {
            sc.points.prepare(&p.patch, nu, nv);
        }
        let group = &mut sc.group;
        debug_assert!(group.accepts(cx, self), "a grid of another material");
        if group.key.is_none() {
            group.batch.begin(needs, 0);
            group.batch.object_to_world = obj.transform;
            group.key = Some((obj.material, self.object));
        }
        let batch = &mut group.batch;
        let off = batch.extend(sc.idx.len());
        let r = off..batch.len();
        // The grid's parametric spacing, for each of its points (the value a
        // grid shaded alone gives all its points).
        if batch.has(Global::Du) {
            batch.lane_mut(Global::Du, 0)[r.clone()].fill((s1 - s0) / nu as f32);
            batch.lane_mut(Global::Dv, 0)[r.clone()].fill((t1 - t0) / nv as f32);
        }
        // The shading inputs of vertex (i, j): of the surface at the undisplaced
        // point, then, on a displaced grid, its displaced position and the normal of
        // the displaced grid (super::displace).
        let this = &*self;
        let vcx = VertexCx {
            piece: &prim,
            cx,
            mesh,
            src,
            quad_opp,
            st,
            dpduv: batch.has(Global::DPdu),
            flip: cx.view.proj.mirrored != obj.parametric.reversed,
            tangents: &sc.tangents,
        };
        let points = &sc.points;
        let at = |i: usize, j: usize| -> Attrs {
            let k = j * row + i;
            let patch = match &*prim {
                Piece::Patch(p) if this.displaced => p,
                _ => return this.attrs(&vcx, i, j, this.p[k]),
            };
            let pc = lattice_point(patch, points, i, j, nu, nv);
            let mut a = this.attrs(&vcx, i, j, pc);
            super::displace::moved_frame(&mut a, this, (i, j), cx.cam_to_world);
            a
        };
        // Screen derivatives at (i, j) from differences to the grid neighbours
        // (forward, backward on the last row or column); `None` where the raster
        // Jacobian is singular (a collapsed row: a pole, a triangle's apex).
        let (xs, ys) = (&sc.xs, &sc.ys);
        let derivs_at = |i: usize, j: usize, a: &Attrs| -> Option<Derivs> {
            let (ia, si) = if i < nu { (i + 1, 1.0) } else { (i - 1, -1.0) };
            let (ja, sj) = if j < nv { (j + 1, 1.0) } else { (j - 1, -1.0) };
            let (k, ki, kj) = (j * row + i, j * row + ia, ja * row + i);
            let ri = (xs[ki] - xs[k], ys[ki] - ys[k]);
            let rj = (xs[kj] - xs[k], ys[kj] - ys[k]);
            Derivs::from_differences(a, (&at(ia, j), ri, si), (&at(i, ja), rj, sj))
        };
        match (patch, mesh) {
            // The common case, in plain passes over the points.
            (Some(p), None) if !derivs && !self.displaced => {
                let pg = PatchGrid {
                    prim: p,
                    p: &self.p,
                    row,
                    nu,
                    nv,
                    m: cx.cam_to_world,
                    flip: vcx.flip,
                    tangents: &sc.tangents,
                };
                put_patch_attrs(batch, &pg, &sc.idx, &mut sc.lanes, off);
            }
            _ => {
                sc.attrs.clear();
                for (b, &k) in sc.idx.iter().enumerate() {
                    let (i, j) = (k as usize % row, k as usize / row);
                    let a = at(i, j);
                    sc.attrs.push(a);
                    if !derivs {
                        continue;
                    }
                    // Singular: those of the nearest regular neighbour in the next
                    // or previous row or column (a pole's footprint is its ring's),
                    // else zero.
                    let d = derivs_at(i, j, &a)
                        .or_else(|| {
                            [(0, 1), (0, -1), (1, 0), (-1, 0)]
                                .iter()
                                .find_map(|&(di, dj)| {
                                    let (i2, j2) = (i as isize + di, j as isize + dj);
                                    if i2 < 0 || j2 < 0 || i2 as usize > nu || j2 as usize > nv {
                                        return None;
                                    }
                                    let (i2, j2) = (i2 as usize, j2 as usize);
                                    derivs_at(i2, j2, &at(i2, j2))
                                })
                        })
                        .unwrap_or_default();
                    d.put(batch, off + b);
                }
                put_all_attrs_at(batch, off, &sc.attrs);
            }
        }
        self.n = Vec::new();
        self.crop(ci0, ci1, cj0, cj1, &sc.xs, &sc.ys);
        // Where each point's colour goes in the cropped grid.
        let crow = ci1 - ci0 + 1;
        group.dest.extend(sc.idx.iter().map(|&k| {
            let (i, j) = (k as usize % row, k as usize / row);
            ((j - cj0) * crow + (i - ci0)) as u32
        }));
        group.ends.push(r.end);
        group.last = r.len();
        done
    }

    /// After its group `group` is shaded ([`ShadeGroup::shade`]), gives the grid
    /// gathered `k`-th into it its colours. Returns whether the grid keeps
    /// per-vertex opacity (some vertex has Oi < 1).
    pub fn take(&mut self, group: &ShadeGroup, k: usize) -> bool {
        let start = if k == 0 { 0 } else { group.ends[k - 1] };
        let r = start..group.ends[k];
        let (ci, oi, dest) = (
            &group.out.ci[r.clone()],
            &group.out.oi[r.clone()],
            &group.dest[r],
        );
        self.c.clear();
        self.c.resize(self.p.len(), Vec3::ZERO);
        let opaque = oi.iter().all(|o| o.min_element() >= 1.0);
        self.o.clear();
        if !opaque {
            self.o.resize(self.p.len(), Vec3::ONE);
        }
        for (b, &ck) in dest.iter().enumerate() {
            self.c[ck as usize] = ci[b];
            if !opaque {
                self.o[ck as usize] = oi[b];
            }
        }
        !opaque
    }

    /// Keeps only micropolygons [ci0, ci1) × [cj0, cj1), releasing the storage of
    /// the rest, and bounds what is left. (xs, ys) are the current raster positions.
    fn crop(&mut self, ci0: usize, ci1: usize, cj0: usize, cj1: usize, xs: &[f64], ys: &[f64]) {
        let row = self.nu + 1;
        let (x0, y0, x1, y1, zmin) = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
            f32::INFINITY,
        );
        (self.x0, self.y0, self.x1, self.y1, self.zmin) = (x0, y0, x1, y1, zmin);
        let mut n = 0;
        for j in cj0..=cj1 {
            for i in ci0..=ci1 {
                // n ≤ the source index: compacting in place is safe.
                let k = j * row + i;
                let (x, y, p) = (xs[k], ys[k], self.p[k]);
                self.p[n] = p;
                if !self.c.is_empty() {
                    self.c[n] = self.c[k];
                }
                if !self.o.is_empty() {
                    self.o[n] = self.o[k];
                }
                n += 1;
                self.x0 = self.x0.min(x);
                self.x1 = self.x1.max(x);
                self.y0 = self.y0.min(y);
                self.y1 = self.y1.max(y);
                self.zmin = self.zmin.min(-p.z);
            }
        }
        self.p.truncate(n);
        self.p.shrink_to_fit();
        if !self.c.is_empty() {
            self.c.truncate(n);
            self.c.shrink_to_fit();
        }
        if !self.o.is_empty() {
            self.o.truncate(n);
            self.o.shrink_to_fit();
        }
        self.i0 += ci0;
        self.j0 += cj0;
        self.nu = ci1 - ci0;
        self.nv = cj1 - cj0;
    }

    /// Before forwarding: keeps the (i, j) range of the micropolygons whose raster
    /// bound still `later` needs (some later bucket meets it), given the vertices'
    /// raster positions (xs, ys). Returns false if no micropolygon is needed.
    pub fn retain(
        &mut self,
        xs: &[f64],
        ys: &[f64],
        later: impl Fn(f64, f64, f64, f64) -> bool,
    ) -> bool {
        let (nu, nv) = (self.nu, self.nv);
        let row = nu + 1;
        let (mut ci0, mut ci1, mut cj0, mut cj1) = (nu, 0, nv, 0);
        for j in 0..nv {
            for i in 0..nu {
                let [x0, y0, x1, y1] = Upoly::new(i, j, row, xs, ys).bound;
                if later(x0, y0, x1, y1) {
                    (ci0, ci1, cj0, cj1) = (ci0.min(i), ci1.max(i + 1), cj0.min(j), cj1.max(j + 1));
                }
            }
        }
        if ci1 == 0 {
            return false;
        }
        if (ci0, ci1, cj0, cj1) != (0, nu, 0, nv) {
            self.crop(ci0, ci1, cj0, cj1, xs, ys);
        }
        true
    }

    /// The raster positions of the vertices, exactly as dicing computed them.
    pub fn raster(&self, proj: &Projection, xs: &mut Vec<f64>, ys: &mut Vec<f64>) {
        xs.clear();
        ys.clear();
        for &p in &self.p {
            // NaN for a vertex behind the eye plane: every micropolygon triangle
            // using it then has a non-finite area and is culled by `tri_culled`,
            // in shading and sampling alike (RenderMan culls the micropolygons that
            // cross the eye plane).
            let (x, y) = raster_point(proj, p).unwrap_or((f64::NAN, f64::NAN));
            xs.push(x);
            ys.push(y);
        }
    }

    pub fn micropolygons(&self) -> u64 {
        (self.nu * self.nv) as u64
    }
}

#[cfg(test)]
impl Grid {
    /// The shading inputs of every vertex of this diced, undisplaced patch grid
    /// (not yet shaded), computed by [`put_patch_attrs`] and by the general
    /// per-vertex path ([`Grid::attrs`], [`put_all_attrs`]), as two batches that
    /// provide every non-derivative input.
    pub(super) fn inputs_both_ways(
        &self,
        cx: &DiceCtx,
        sc: &mut ShadeScratch,
    ) -> (ShadingBatch, ShadingBatch, Vec<Global>) {
        let piece = self.prim.as_deref().expect("a grid not yet shaded");
        let Piece::Patch(p) = piece else {
            panic!("a patch grid")
        };
        let (nu, nv, row) = (self.nu, self.nv, self.nu + 1);
        let globals = vec![
            Global::P,
            Global::N,
            Global::Ng,
            Global::DPdu,
            Global::DPdv,
            Global::S,
            Global::T,
            Global::U,
            Global::V,
        ];
        let needs = globals
            .iter()
            .fold(crate::shading::Needs::NONE, |n, &g| n.with(g));
        let idx: Vec<u32> = (0..self.p.len() as u32).collect();
        sc.tangents.prepare(&p.patch, nu, nv);
        let obj = &cx.scene.objects[self.object as usize];
        let flip = cx.view.proj.mirrored != obj.parametric.reversed;
        let mut fast = ShadingBatch::default();
        fast.begin(needs, idx.len());
        let pg = PatchGrid {
            prim: p,
            p: &self.p,
            row,
            nu,
            nv,
            m: cx.cam_to_world,
            flip,
            tangents: &sc.tangents,
        };
        put_patch_attrs(&mut fast, &pg, &idx, &mut sc.lanes, 0);
        let vcx = VertexCx {
            piece,
            cx,
            mesh: None,
            src: cx.sources[p.src as usize],
            quad_opp: 1,
            st: true,
            dpduv: true,
            flip,
            tangents: &sc.tangents,
        };
        let attrs: Vec<Attrs> = idx
            .iter()
            .map(|&k| {
                let k = k as usize;
                self.attrs(&vcx, k % row, k / row, self.p[k])
            })
            .collect();
        let mut general = ShadingBatch::default();
        general.begin(needs, idx.len());
        put_all_attrs(&mut general, &attrs);
        (fast, general, globals)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::{DiceCtx, Grid, ShadeScratch};
    use crate::geometry::bicubic::BezierPatch;
    use crate::hider::reyes::displace::tests::{dice_with, with_ctx};
    use crate::scene::{Object, Scene, Shape};
    use crate::shading::{Light, Material, NodeRegistry, ShadingContext, ShadingStats};
    use glam::{Mat4, Vec3};

    /// A surface that reads what a grid sets for all its points (du, dv), its
    /// texture coordinates, object space, the lights and, with `area`, the screen
    /// derivatives (the per-vertex path; without, the plain passes).
    fn material(name: &str, area: bool) -> Material {
        let text = format!(
            "kind = \"surface\"\noutput = \"out\"\n[nodes]\n\
             Nn = {{ type = \"normalize\", v = \"N\" }}\n\
             Nf = {{ type = \"faceforward\", N = \"Nn\", I = \"I\" }}\n\
             dif = {{ type = \"diffuse\", N = \"Nf\" }}\n\
             po = {{ type = \"transform\", P = \"P\", to = \"object\" }}\n\
             pd = {{ type = \"dot\", a = \"po\", b = \"dPdu\" }}\n\
             ar = {{ {} }}\n\
             duv = {{ type = \"color\", x = \"du\", y = \"dv\", z = \"s\" }}\n\
             a1 = {{ type = \"mul\", a = \"duv\", b = \"pd\" }}\n\
             a2 = {{ type = \"mul\", a = \"a1\", b = \"ar\" }}\n\
             a3 = {{ type = \"add\", a = \"a2\", b = \"dif\" }}\n\
             out = {{ type = \"surface\", Ci = \"a3\", Oi = \"Os\" }}\n",
            if area {
                "type = \"area\""
            } else {
                "type = \"add\", a = \"u\", b = \"v\""
            }
        );
        let g = crate::shading::graph::parse_graph_file(std::path::Path::new("t.toml"), &text)
            .expect("the test graph parses");
        let p = crate::shading::compile::compile(&g, &[], &NodeRegistry::default())
            .expect("the test graph compiles");
        Material {
            surface: Arc::new(p),
            ..Material::default_named(name)
        }
    }

    /// Grids gathered into one shading group get, bit for bit, the colours each
    /// gets gathered alone, wherever they fall in the batch and its chunks: for
    /// patch grids through the plain passes and the per-vertex path, of objects
    /// that share a material but not their object space, lit by a spot light that
    /// some chunks are out of.
    #[test]
    fn grouped_grids_shade_as_alone() {
        let text = "[image]\nwidth = 160\nheight = 120\n[camera]\neye = [0.4, 0.5, 1.6]\n\
                    look_at = [0.0, 0.0, 0.0]\nfov_y = 70.0\nnear = 0.05\n";
        let mut scene = Scene::from_toml_str(std::path::Path::new("s.toml"), text).unwrap();
        let first = scene.materials.len();
        scene.materials.push(material("plain", false));
        scene.materials.push(material("derivs", true));
        for (k, (material, x)) in [(0, -0.3), (0, 0.3), (1, 0.0)].into_iter().enumerate() {
            scene.objects.push(Object {
                name: format!("o{k}"),
                shape: Shape::Patches(crate::geometry::sphere::cube_sphere(2)),
                material: first + material,
                two_sided: false,
                shading_rate: None,
                transform: Mat4::from_translation(Vec3::new(x, 0.0, 0.0))
                    * Mat4::from_scale(Vec3::splat(0.3)),
                parametric: crate::scene::Parametric {
                    reversed: false,
                    st: None,
                },
            });
        }
        let lights = [
            Light::distant(Vec3::new(-0.3, -1.0, -0.5), Vec3::ONE, 0.8),
            Light::from_library(
                "spot",
                "spotlight",
                &[
                    crate::shading::param("from", Vec3::new(0.0, 2.0, 0.0)),
                    crate::shading::param("to", Vec3::new(0.3, 0.0, 0.0)),
                    crate::shading::param("coneangle", 0.15),
                ],
            )
            .unwrap(),
        ];
        with_ctx(&scene, |cx, hider, view| {
            let cx = DiceCtx {
                shading: ShadingContext {
                    lights: &lights,
                    ..cx.shading
                },
                ..*cx
            };
            let grids: Vec<Grid> = dice_with(&scene, &cx, hider, view)
                .into_iter()
                .map(|(g, _)| g)
                .collect();
            let region = [0.0, 0.0, 160.0, 120.0];
            let (mut sc, mut stats) = (ShadeScratch::default(), ShadingStats::default());
            let shade_group = |sc: &mut ShadeScratch, stats: &mut ShadingStats, gs: &mut [Grid]| {
                sc.group.shade(&cx, &mut sc.shading, stats);
                for (k, g) in gs.iter_mut().enumerate() {
                    g.take(&sc.group, k);
                }
                sc.group.clear();
            };
            // Each alone.
            let mut alone = Vec::new();
            for g in &grids {
                let mut g = g.clone();
                if let Some(sel) = g.select(&cx, region, &mut sc) {
                    g.gather(&cx, sel, &mut sc);
                    shade_group(&mut sc, &mut stats, std::slice::from_mut(&mut g));
                    alone.push(g);
                }
            }
            // In groups of up to 700 points: chunk boundaries fall inside grids.
            let (mut together, mut group, mut groups) = (Vec::new(), Vec::new(), 0);
            for g in &grids {
                let mut g = g.clone();
                let Some(sel) = g.select(&cx, region, &mut sc) else {
                    continue;
                };
                if !sc.group.accepts(&cx, &g) || sc.group.len() > 700 {
                    shade_group(&mut sc, &mut stats, &mut group);
                    together.append(&mut group);
                    groups += 1;
                }
                g.gather(&cx, sel, &mut sc);
                group.push(g);
            }
            shade_group(&mut sc, &mut stats, &mut group);
            together.append(&mut group);
            assert_eq!(alone.len(), together.len());
            assert!(
                alone.len() > 50 && groups > 10,
                "{} grids, {groups} groups",
                alone.len()
            );
            let (mut lit, mut off) = (0, 0);
            for (a, b) in alone.iter().zip(&together) {
                assert_eq!((a.object, a.nu, a.nv), (b.object, b.nu, b.nv));
                for (k, (x, y)) in a.c.iter().zip(&b.c).enumerate() {
                    assert_eq!(
                        x.to_array().map(f32::to_bits),
                        y.to_array().map(f32::to_bits),
                        "vertex {k} of a grid of object {}",
                        a.object
                    );
                }
                lit += a.c.iter().filter(|c| c.max_element() > 0.0).count();
            }
            for l in &stats.lights {
                off += l.skipped;
            }
            assert!(lit > 1000 && off > 0, "{lit} lit points, {off} light skips");
        });
    }

    /// Dicing places vertices with `eval`, shading recomputes them with
    /// `eval_derivs`: both must give the same bits, or a vertex would be shaded at a
    /// point other than the one it was sampled at.
    #[test]
    fn eval_and_eval_derivs_agree_bitwise() {
        let mut cp = [Vec3::ZERO; 16];
        for (k, p) in cp.iter_mut().enumerate() {
            let f = k as f32;
            *p = Vec3::new(
                (f * 0.37).sin() * 3.1,
                (f * 1.7).cos() - 0.2,
                -4.0 - (f * 0.91).sin(),
            );
        }
        let patch = BezierPatch { cp };
        for j in 0..=17 {
            for i in 0..=13 {
                let (s, t) = (i as f32 / 13.0, j as f32 / 17.0);
                assert_eq!(patch.eval(s, t), patch.eval_derivs(s, t).0, "at {s}, {t}");
            }
        }
    }
}
