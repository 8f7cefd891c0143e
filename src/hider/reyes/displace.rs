//! True displacement (Cook, "Shade Trees", SIGGRAPH 1984; Cook, Carpenter & Catmull
//! 1987 §3; RenderMan's displacement shaders and `displacementbound`; Foley §16.3).
//!
//! A material's displacement shader runs on every vertex of a grid when it is diced,
//! before anything is bound, bucketed or sampled: the moved points (world space) go
//! back to camera space and are the grid. The surface shader then sees the displaced
//! P and the normal of the displaced grid ([`moved_frame`]), or the displacement
//! shader's own N when it sets one.
//!
//! ## Why cracks stay closed
//!
//! Neighbouring grids share their boundary vertices bit for bit ([`super::prim`]), so
//! displaced, they must move them alike: the displacement must be a pure function of
//! the surface point, never of the grid it happens to be diced in. So every input of
//! the displacement shader at a vertex is computed from the vertex's *source
//! parameters* and its source primitive only ([`vertex_param`]): an interior vertex
//! from the grid's parameter domain, a boundary vertex from its frozen edge, whose
//! vertices carry parameters that every piece holding the edge computes alike.
//! Surface attributes come from the source primitive evaluated at those parameters
//! (the world-space patch or mesh), not from the piece being diced.
//!
//! Where source primitives meet, their own attributes differ (two patches' normals
//! along a shared side agree only to rounding, faceted meshes not at all). At such a
//! vertex N and Ng are the normalised sum of the normals of every source primitive of
//! the object holding the point ([`Adjacency`]: sides matched by their control
//! points, corners by position), summed in a fixed order, so each of them computes the
//! same bits; a mesh's (s, t) there is interpolated along the mesh edge from its
//! canonical end. Patch parameters, dP/du and dP/dv stay each primitive's own (they
//! differ across a patch boundary in any case).
//!
//! Screen derivatives (for `Dx`, `Dy`, `calculatenormal`, `area` and texture
//! footprints) are not taken from grid neighbours, whose spacing depends on the
//! dicing rate: they are differences of the undisplaced source surface at a fixed
//! parametric step [`DERIV_STEP`] (their mean over the source primitives sharing a
//! boundary point), and `du`, `dv` are that step.
//!
//! A displaced point further from where it started than the material's
//! `displacement_bound` (which grew every bound used for culling and bucketing) may
//! have been missed by a bucket: it is counted in `--stats` and warned once.

use std::collections::HashMap;

use glam::{Mat4, Vec2, Vec3};

use super::grid::{
    boundary_edge, mesh_surface, patch_frame, put_all_attrs, quad_corners, quad_opposite, Attrs,
    Derivs, DiceCtx, Grid, ShadeScratch, Source, DERIV_GLOBALS,
};
use super::prim::{Edge, Line, Prim};
use crate::camera::Projection;
use crate::geometry::bicubic::BezierPatch;
use crate::geometry::mesh::TriangleMesh;
use crate::scene::{Scene, Shape};
use crate::shading::program::Operand;
use crate::shading::Global;
use crate::stats::Stats;

/// Parametric step (of a source primitive's [0, 1]² domain) of the differences that
/// give the displacement shader its screen derivatives.
pub const DERIV_STEP: f32 = 1.0 / 1024.0;

/// A source primitive holding a shared side: its side `k` and direction there.
#[derive(Clone, Copy, Debug)]
struct Sharer {
    source: Source,
    /// `Line::Side { k, rev }` of the sharer.
    line: Line,
}

/// The source primitives meeting at a corner point, with their parameters there,
/// and the combined normals.
#[derive(Clone, Debug)]
struct Corner {
    sharers: Vec<(Source, Vec2)>,
    n: Vec3,
    ng: Vec3,
}

const NONE: u32 = u32::MAX;

/// A point of an object, by its camera-space bits.
type PointKey = (u32, [u32; 3]);

fn bits(p: Vec3) -> [u32; 3] {
    [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]
}

/// Which source primitives of the displaced objects share sides and corners.
#[derive(Default)]
pub struct Adjacency {
    /// Per source primitive ([`Source::key`]), per side: its group in `groups`
    /// when another primitive shares it.
    sides: HashMap<(u32, u32), [u32; 4]>,
    groups: Vec<Vec<Sharer>>,
    /// By (object, camera-space position).
    corners: HashMap<PointKey, Corner>,
    pending_sides: HashMap<(u32, [u32; 12]), Vec<Sharer>>,
    pending_corners: HashMap<PointKey, Vec<(Source, Vec2)>>,
}

impl Adjacency {
    /// Registers source primitive `source`, whose camera-space patch is `patch` (the
    /// one the hider dices, so its sides' bits are those of the frozen edges).
    pub fn add(&mut self, patch: &BezierPatch, source: Source) {
        let object = source.object();
        let sides = [patch.row(0), patch.col(3), patch.row(3), patch.col(0)];
        for (k, cp) in sides.into_iter().enumerate() {
            let e = Edge::side(cp, k as u8);
            if e.collapsed() {
                // Its points are all the corner there.
                continue;
            }
            let poly = e.canonical().0;
            let mut key = [0u32; 12];
            for (q, p) in poly.iter().enumerate() {
                key[3 * q..3 * q + 3].copy_from_slice(&bits(*p));
            }
            self.pending_sides
                .entry((object, key))
                .or_default()
                .push(Sharer {
                    source,
                    line: e.line,
                });
        }
        let corners = [(0, 0.0, 0.0), (3, 1.0, 0.0), (15, 1.0, 1.0), (12, 0.0, 1.0)];
        for (c, s, t) in corners {
            self.pending_corners
                .entry((object, bits(patch.cp[c])))
                .or_default()
                .push((source, Vec2::new(s, t)));
        }
    }

    /// Groups what [`Adjacency::add`] registered and combines the corner normals.
    pub fn finish(&mut self, scene: &Scene) {
        for (_, mut v) in self.pending_sides.drain() {
            if v.len() < 2 {
                continue;
            }
            v.sort_by_key(|s| (s.source.key(), side_of(s.line)));
            let g = self.groups.len() as u32;
            for s in &v {
                self.sides.entry(s.source.key()).or_insert([NONE; 4])[side_of(s.line)] = g;
            }
            self.groups.push(v);
        }
        for (key, mut v) in self.pending_corners.drain() {
            v.sort_by_key(|(s, st)| (s.key(), st.x.to_bits(), st.y.to_bits()));
            v.dedup_by_key(|(s, _)| s.key());
            let (mut n, mut ng) = (Vec3::ZERO, Vec3::ZERO);
            for &(s, st) in &v {
                let a = surface_at(scene, s, st);
                n += a.n;
                ng += a.ng;
            }
            let first = surface_at(scene, v[0].0, v[0].1);
            let unit = |x: Vec3, f: Vec3| {
                let u = x.normalize_or_zero();
                if u == Vec3::ZERO {
                    f
                } else {
                    u
                }
            };
            self.corners.insert(
                key,
                Corner {
                    n: unit(n, first.n),
                    ng: unit(ng, first.ng),
                    sharers: v,
                },
            );
        }
    }

    fn group(&self, source: Source, k: usize) -> Option<&[Sharer]> {
        let g = self.sides.get(&source.key())?[k];
        (g != NONE).then(|| self.groups[g as usize].as_slice())
    }
}

fn side_of(l: Line) -> usize {
    match l {
        Line::Side { k, .. } => k as usize,
        _ => 0,
    }
}

/// Where a grid vertex lies on its source primitive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum On {
    Inside,
    /// On side `line` (a `Line::Side`) at its canonical parameter `x`.
    Side {
        line: Line,
        x: f32,
    },
    /// A corner of the source, or a point of a side collapsed to one point.
    Corner,
}

/// The source parameters (s, t) of vertex (i, j) of an nu × nv grid of `prim`, and
/// where on its source it lies. A boundary vertex takes them from its frozen edge
/// (the same bits in every piece holding the edge, and a side's canonical parameter
/// the same in every source holding the side).
pub fn vertex_param(prim: &Prim, i: usize, j: usize, nu: usize, nv: usize) -> (Vec2, On) {
    let Some((ke, q)) = boundary_edge(prim, i, j, nu, nv) else {
        let [s0, s1, t0, t1] = prim.dom;
        let (sl, tl) = (i as f32 / nu as f32, j as f32 / nv as f32);
        return (
            Vec2::new(s0 + (s1 - s0) * sl, t0 + (t1 - t0) * tl),
            On::Inside,
        );
    };
    let p = prim.edges[ke].param(q);
    let on = match p.side {
        None => On::Inside,
        // The piece's edge k is part of source side k (pieces keep orientation).
        Some((k, x)) => match prim.edges[k as usize].line {
            _ if x == 0.0 || x == 1.0 || prim.edges[k as usize].collapsed() => On::Corner,
            line @ Line::Side { .. } => On::Side { line, x },
            _ => On::Inside,
        },
    };
    (p.st, on)
}

fn mesh_of(scene: &Scene, source: Source) -> Option<&TriangleMesh> {
    match &scene.objects[source.object() as usize].shape {
        Shape::Mesh(m) => Some(m),
        Shape::Patches(_) | Shape::Quadric(_) => None,
    }
}

/// Mesh vertex indices at the start and end of side `k` of a mesh source (in its
/// own direction): a triangle is the patch (a, b, c, c), a quad (a, b, c, d).
fn mesh_side(mesh: &TriangleMesh, source: Source, k: usize) -> Option<[u32; 2]> {
    let [a, b, c, d] = match source {
        Source::Tri { tri, .. } => {
            let [a, b, c] = mesh.indices[tri as usize];
            [a, b, c, c]
        }
        Source::Quad { tri, .. } => {
            quad_corners(mesh.indices[tri as usize], mesh.indices[tri as usize + 1])?
        }
        // Clipped pieces belong to undisplaced objects only (super::clip).
        Source::Patch { .. } | Source::Quadric { .. } | Source::Clipped { .. } => return None,
    };
    Some([[a, b], [b, c], [d, c], [a, d]][k])
}

/// The undisplaced surface of `source` at its parameters `st`, in world space: a
/// pure function of the two.
pub(super) fn surface_at(scene: &Scene, source: Source, st: Vec2) -> Attrs {
    let (s, t) = (st.x, st.y);
    match (&scene.objects[source.object() as usize].shape, source) {
        (Shape::Patches(ps), Source::Patch { patch, .. }) => {
            let (p, n, dpdu, dpdv) = patch_frame(&ps[patch as usize], s, t);
            Attrs {
                p,
                n,
                ng: n,
                st,
                uv: st,
                dpdu,
                dpdv,
            }
        }
        (Shape::Mesh(mesh), _) => {
            let corner = |i: u32| mesh.positions[i as usize];
            let (pw, opp) = match source {
                Source::Quad { tri, .. } => {
                    let q =
                        quad_corners(mesh.indices[tri as usize], mesh.indices[tri as usize + 1])
                            .unwrap_or([0; 4])
                            .map(corner);
                    let p = (q[0] * (1.0 - s) + q[1] * s) * (1.0 - t)
                        + (q[3] * (1.0 - s) + q[2] * s) * t;
                    (p, quad_opposite(mesh, tri))
                }
                Source::Tri { tri, .. } => {
                    let [a, b, c] = mesh.indices[tri as usize].map(corner);
                    ((a * (1.0 - s) + b * s) * (1.0 - t) + c * t, 1)
                }
                // Displaced objects are never clipped (super::clip).
                Source::Patch { .. } | Source::Quadric { .. } | Source::Clipped { .. } => {
                    (Vec3::ZERO, 1)
                }
            };
            mesh_surface(mesh, source, st, pw, opp, true)
        }
        _ => Attrs::default(),
    }
}

/// Normals of the sharers of a side at its canonical parameter `x`, summed in their
/// fixed order and normalised (`fallback` where they cancel).
fn side_normals(scene: &Scene, group: &[Sharer], x: f32, fallback: &Attrs) -> (Vec3, Vec3) {
    let (mut n, mut ng) = (Vec3::ZERO, Vec3::ZERO);
    for s in group {
        let a = surface_at(scene, s.source, s.line.st(x));
        n += a.n;
        ng += a.ng;
    }
    let unit = |v: Vec3, f: Vec3| {
        let u = v.normalize_or_zero();
        if u == Vec3::ZERO {
            f
        } else {
            u
        }
    };
    (unit(n, fallback.n), unit(ng, fallback.ng))
}

/// The displacement shader's inputs at a vertex of `source` with parameters `st`,
/// lying `on` its source, at camera-space position `pc` (world `pw`).
fn inputs(cx: &DiceCtx, source: Source, st: Vec2, on: On, pc: Vec3, pw: Vec3) -> Attrs {
    let scene = cx.scene;
    let mut a = surface_at(scene, source, st);
    a.p = pw;
    match on {
        On::Inside => {}
        On::Side { line, x } => {
            let k = side_of(line);
            if let Some(g) = cx.adjacency.group(source, k) {
                (a.n, a.ng) = side_normals(scene, g, x, &a);
            }
            // (s, t) along a mesh edge from its canonical end: the same in both
            // triangles holding it.
            if let Some(mesh) = mesh_of(scene, source) {
                if let (Some(uvs), Some([i0, i1])) = (&mesh.uvs, mesh_side(mesh, source, k)) {
                    let rev = matches!(line, Line::Side { rev: true, .. });
                    let (u0, u1) = if rev {
                        (uvs[i1 as usize], uvs[i0 as usize])
                    } else {
                        (uvs[i0 as usize], uvs[i1 as usize])
                    };
                    a.st = u0 + (u1 - u0) * x;
                    a.uv = a.st;
                }
            }
        }
        On::Corner => {
            if let Some(c) = cx.adjacency.corners.get(&(source.object(), bits(pc))) {
                (a.n, a.ng) = (c.n, c.ng);
            }
        }
    }
    a
}

/// Screen derivatives of `source`'s surface at `st` from differences at the fixed
/// parametric step (forward, backward near s or t = 1).
fn param_derivs(scene: &Scene, proj: &Projection, source: Source, st: Vec2) -> Derivs {
    let h = DERIV_STEP;
    let si = if st.x + h <= 1.0 { 1.0 } else { -1.0 };
    let sj = if st.y + h <= 1.0 { 1.0 } else { -1.0 };
    let a = surface_at(scene, source, st);
    let ai = surface_at(scene, source, st + Vec2::new(h * si, 0.0));
    let aj = surface_at(scene, source, st + Vec2::new(0.0, h * sj));
    let raster = |p: Vec3| proj.camera_to_raster(proj.to_camera(p));
    let (r0, ri, rj) = (raster(a.p), raster(ai.p), raster(aj.p));
    let off = |r: (f64, f64)| (r.0 - r0.0, r.1 - r0.1);
    Derivs::from_differences(&a, (&ai, off(ri), si), (&aj, off(rj), sj)).unwrap_or_default()
}

/// The mean of the derivatives of several (source, parameters), in their order.
fn mean_derivs(scene: &Scene, proj: &Projection, at: &[(Source, Vec2)]) -> Derivs {
    let mut m = Derivs::default();
    for &(s, st) in at {
        let d = param_derivs(scene, proj, s, st);
        for k in 0..2 {
            m.p[k] += d.p[k];
            m.n[k] += d.n[k];
            m.st[k] += d.st[k];
            m.uv[k] += d.uv[k];
        }
    }
    let w = 1.0 / at.len().max(1) as f32;
    for k in 0..2 {
        m.p[k] *= w;
        m.n[k] *= w;
        m.st[k] *= w;
        m.uv[k] *= w;
    }
    m
}

/// The displacement shader's screen derivatives at a vertex (see [`inputs`]).
fn input_derivs(cx: &DiceCtx, source: Source, st: Vec2, on: On, pc: Vec3) -> Derivs {
    let (scene, proj) = (cx.scene, cx.view.proj);
    let shared: Option<Vec<(Source, Vec2)>> = match on {
        On::Inside => None,
        On::Side { line, x } => cx
            .adjacency
            .group(source, side_of(line))
            .map(|g| g.iter().map(|s| (s.source, s.line.st(x))).collect()),
        On::Corner => cx
            .adjacency
            .corners
            .get(&(source.object(), bits(pc)))
            .map(|c| c.sharers.clone()),
    };
    match shared {
        Some(at) => mean_derivs(scene, proj, &at),
        None => param_derivs(scene, proj, source, st),
    }
}

/// Runs the grid's material's displacement shader on every vertex of the freshly
/// diced grid `g` of `prim` and moves the vertices.
pub fn displace_grid(
    g: &mut Grid,
    prim: &Prim,
    cx: &DiceCtx,
    sc: &mut ShadeScratch,
    stats: &mut Stats,
) {
    let obj = &cx.scene.objects[g.object as usize];
    let mat = &cx.scene.materials[obj.material];
    let Some(d) = mat.displacement.as_deref() else {
        return;
    };
    let source = cx.sources[prim.src as usize];
    let (nu, nv, row) = (g.nu, g.nv, g.nu + 1);
    let nvert = g.p.len();
    let mut needs = d.needs.with(Global::P).with(Global::N);
    needs = needs.with(Global::Ng);
    let derivs = needs.any(DERIV_GLOBALS);
    let batch = &mut sc.batch;
    batch.begin(needs, nvert);
    batch.object_to_world = obj.transform;
    batch.set_uniform(Global::Du, Vec3::splat(DERIV_STEP));
    batch.set_uniform(Global::Dv, Vec3::splat(DERIV_STEP));
    sc.attrs.clear();
    for j in 0..=nv {
        for i in 0..=nu {
            let k = j * row + i;
            let (st, on) = vertex_param(prim, i, j, nu, nv);
            let pc = g.p[k];
            let pw = cx.cam_to_world.transform_point3(pc);
            sc.attrs.push(inputs(cx, source, st, on, pc, pw));
            if derivs {
                input_derivs(cx, source, st, on, pc).put(batch, k);
            }
        }
    }
    put_all_attrs(batch, &sc.attrs);
    crate::shading::displace(
        &cx.shading,
        mat,
        batch,
        &mut sc.moved,
        &mut sc.normals,
        &mut sc.shading,
        &mut stats.shading,
    );
    let bound = mat.displacement_bound;
    // `displace` returns the moved points stored relative to the scene's origin
    // (as the grid's own positions are): to camera space through the f64 view.
    let proj = cx.view.proj;
    let mut beyond = 0u64;
    for (k, pc) in g.p.iter_mut().enumerate() {
        let (from, to) = (batch.get(Global::P, k), sc.moved[k]);
        // Beyond the bound by more than rounding.
        let slack = 1e-4 * bound + 1e-6 * from.abs().max_element();
        if (to - from).length() > bound + slack {
            beyond += 1;
        }
        let q = proj.to_camera(to);
        // (A point moved behind the eye plane is kept: the micropolygons using it
        // are culled, as in a grid forced at the eye-split limit.)
        if q.is_finite() {
            *pc = q;
        }
    }
    if d.outputs.get(1) != Some(&Operand::Global(Global::N)) {
        g.n.clear();
        g.n.extend_from_slice(&sc.normals[..nvert]);
    }
    g.displaced = true;
    stats.reyes_displaced += nvert as u64;
    if beyond > 0 {
        stats.reyes_displace_exceeded += beyond;
        stats.warn(&format!(
            "the displacement of material \"{}\" moves points further than its displacement_bound ({}): raise it, or buckets may miss them (holes); --stats counts them",
            mat.name, bound
        ));
    }
}

/// Unit normal of the displaced grid at vertex (i, j) (camera space): the cross
/// product of the position differences across the vertex (central, one-sided on the
/// grid's border; RenderMan's `calculatenormal` on a grid). Zero where the grid is
/// collapsed there.
fn grid_normal(g: &Grid, i: usize, j: usize) -> Vec3 {
    let (nu, nv, row) = (g.nu, g.nv, g.nu + 1);
    let p = &g.p;
    let (i0, i1) = (i.saturating_sub(1), (i + 1).min(nu));
    let (j0, j1) = (j.saturating_sub(1), (j + 1).min(nv));
    let du = p[j * row + i1] - p[j * row + i0];
    let dv = p[j1 * row + i] - p[j0 * row + i];
    let n = du.cross(dv);
    let l = n.length();
    if l > 1e-12 * (du.length() * dv.length()).max(1e-30) && l.is_finite() {
        n / l
    } else {
        Vec3::ZERO
    }
}

/// The shading inputs of vertex (i, j) of a displaced (full, uncropped) grid, from
/// `a`, those of the undisplaced surface there: the displaced position, and as N and
/// Ng the normal of the displaced grid turned to the side of the undisplaced N — or,
/// if the displacement shader set N, that N (Ng stays the grid's).
pub(super) fn moved_frame(a: &mut Attrs, g: &Grid, (i, j): (usize, usize), cam_to_world: Mat4) {
    let k = j * (g.nu + 1) + i;
    a.p = cam_to_world.transform_point3(g.p[k]);
    let n = cam_to_world
        .transform_vector3(grid_normal(g, i, j))
        .normalize_or_zero();
    let n = if n.dot(a.n) < 0.0 { -n } else { n };
    if n != Vec3::ZERO {
        a.ng = n;
    }
    match g.n.get(k) {
        Some(&sn) => a.n = sn,
        None if n != Vec3::ZERO => a.n = n,
        // A collapsed row (a pole): the undisplaced normal.
        None => {}
    }
}

#[cfg(test)]
pub(super) mod tests {
    use std::collections::HashMap;

    use super::*;
    use crate::film::Rect;
    use crate::hider::reyes::prim::{Decision, Frustum, View};
    use crate::hider::reyes::{ReyesHider, MAX_GRID};
    use crate::scene::Object;
    use crate::shading::ShadingContext;

    /// Runs `f` with a dicing context for `scene` (no lights), its hider and view.
    pub(in crate::hider::reyes) fn with_ctx<R>(
        scene: &Scene,
        f: impl FnOnce(&DiceCtx, &ReyesHider, &View) -> R,
    ) -> R {
        let (w, h) = (scene.image.width, scene.image.height);
        let proj = scene.projection(w, h);
        let region = Rect::new(0, 0, i64::from(w), i64::from(h));
        let hider = ReyesHider::new(scene, &proj, region, &[region], 0);
        let view = View {
            proj: &proj,
            eye_d: 0.5 * proj.near,
        };
        let cx = DiceCtx {
            view: &view,
            scene,
            sources: &hider.sources,
            cam_to_world: hider.cam_to_world,
            shading: ShadingContext {
                lights: &[],
                atmosphere: None,
                eye: proj.eye,
                origin: proj.origin.as_vec3(),
                world_to_camera: proj.world_to_camera,
                bump_displacement: false,
                shadows: None,
            },
            adjacency: &hider.adjacency,
        };
        f(&cx, &hider, &view)
    }

    /// Splits and dices every primitive of `scene` (no buckets) and returns the
    /// grids with their vertices' undisplaced positions.
    fn dice_all(scene: &Scene) -> Vec<(Grid, Vec<Vec3>)> {
        with_ctx(scene, |cx, hider, view| dice_with(scene, cx, hider, view))
    }

    /// [`dice_all`] in the context that `with_ctx` gives.
    pub(in crate::hider::reyes) fn dice_with(
        scene: &Scene,
        cx: &DiceCtx,
        hider: &ReyesHider,
        view: &View,
    ) -> Vec<(Grid, Vec<Vec3>)> {
        let proj = view.proj;
        let (w, h) = (scene.image.width, scene.image.height);
        let frustum = Frustum::new(proj, 0.0, 0.0, f64::from(w), f64::from(h));
        let (mut sc, mut stats) = (ShadeScratch::default(), Stats::default());
        let mut out = Vec::new();
        // The test scenes are patches only.
        let mut stack: Vec<Prim> = (0..hider.items())
            .map(|item| hider.top(scene, proj, item))
            .filter_map(|p| match p {
                super::super::piece::Piece::Patch(p) => Some(p),
                super::super::piece::Piece::Quadric(_) => None,
            })
            .collect();
        while let Some(mut p) = stack.pop() {
            let (side, grow) = (hider.side(p.src), hider.grow(p.src));
            match p.decide(view, side, grow, &frustum, MAX_GRID) {
                Decision::Split { dir, eye } => {
                    let (a, b) = p.split(dir, eye);
                    stack.extend([a, b]);
                }
                Decision::Dice { nu, nv } | Decision::Forced { nu, nv, .. } => {
                    let (n, m) = (nu as usize, nv as usize);
                    let before: Vec<Vec3> = (0..=m)
                        .flat_map(|j| (0..=n).map(move |i| (i, j)))
                        .map(|(i, j)| super::super::grid::grid_point(&p, i, j, n, m))
                        .collect();
                    let g = Grid::dice(
                        Box::new(super::super::piece::Piece::Patch(p)),
                        nu,
                        nv,
                        cx,
                        &mut sc,
                        &mut stats,
                    );
                    out.push((g, before));
                }
                Decision::Cull => {}
            }
        }
        assert_eq!(stats.reyes_displace_exceeded, 0);
        out
    }

    /// An undisplaced patch grid's shading inputs from the plain passes of
    /// `put_patch_attrs` are bitwise those of the general per-vertex path: on a
    /// sphere of patches, the same sphere reversed, and a patch with a collapsed
    /// row (an apex, where the normal is the limit normal).
    #[test]
    fn patch_inputs_in_passes_are_the_general_ones() {
        let text = "[image]\nwidth = 160\nheight = 120\n[camera]\neye = [0.4, 0.5, 1.6]\n\
                    look_at = [0.0, 0.0, 0.0]\nfov_y = 70.0\nnear = 0.05\n";
        let mut scene = Scene::from_toml_str(std::path::Path::new("s.toml"), text).unwrap();
        scene
            .materials
            .push(crate::shading::Material::default_named("m"));
        let material = scene.materials.len() - 1;
        let apex: [Vec3; 16] = std::array::from_fn(|k| {
            let (u, v) = ((k % 4) as f32, (k / 4) as f32);
            Vec3::new((u - 1.5) * 0.3 * v / 3.0, 0.3 - 0.2 * v, 0.3 + 0.05 * u * v)
        });
        for (name, shape, reversed) in [
            ("sphere", crate::geometry::sphere::cube_sphere(2), false),
            ("reversed", crate::geometry::sphere::cube_sphere(2), true),
            ("apex", vec![BezierPatch { cp: apex }], false),
        ] {
            scene.objects.push(Object {
                name: name.into(),
                shape: Shape::Patches(shape),
                material,
                two_sided: true,
                shading_rate: None,
                transform: Mat4::IDENTITY,
                parametric: crate::scene::Parametric { reversed, st: None },
            });
        }
        with_ctx(&scene, |cx, hider, view| {
            let grids = dice_with(&scene, cx, hider, view);
            let mut sc = ShadeScratch::default();
            let (mut points, mut objects) = (0, std::collections::HashSet::new());
            for (g, _) in &grids {
                let (fast, general, globals) = g.inputs_both_ways(cx, &mut sc);
                let n = g.p.len();
                for &gl in &globals {
                    let (a, b) = (fast.arg(gl, 0..n).unwrap(), general.arg(gl, 0..n).unwrap());
                    for i in 0..n {
                        for k in 0..gl.lanes() {
                            assert_eq!(
                                a.at(k, i).to_bits(),
                                b.at(k, i).to_bits(),
                                "{gl:?}[{k}] of vertex {i} of a grid of object {}",
                                g.object
                            );
                        }
                    }
                }
                points += g.p.len();
                objects.insert(g.object);
            }
            assert!(
                objects.len() == 3 && points > 1000,
                "{points} points of {objects:?}"
            );
        });
    }

    /// Every vertex that several grids share (the same undisplaced bits) is
    /// displaced to the same bits in all of them — along stitched edges of grids
    /// diced at different rates, and across the sides and corners of source
    /// primitives — for a displacement that reads the screen derivatives (a
    /// trilinear texture lookup's footprint) and the normal. (The texture is looked
    /// up by position: the patches' own (s, t) differ across their sides.)
    #[test]
    fn shared_vertices_are_displaced_to_the_same_bits() {
        let dir = tempfile::tempdir().unwrap();
        image::GrayImage::from_fn(64, 64, |x, y| image::Luma([((x * 7 + y * 13) % 256) as u8]))
            .save(dir.path().join("h.png"))
            .unwrap();
        let text = r#"[image]
width = 160
height = 120
[camera]
eye = [0.4, 0.5, 1.6]
look_at = [0.0, 0.0, 0.0]
fov_y = 70.0
near = 0.05
[[displacement]]
name = "d"
output = "out"
[displacement.nodes]
px  = { type = "comp", v = "P", index = 0 }
py  = { type = "comp", v = "P", index = 1 }
pz  = { type = "comp", v = "P", index = 2 }
ps  = { type = "add", a = "px", b = "pz" }
tex = { type = "ftexture", file = "h.png", s = "ps", t = "py", filter = "trilinear" }
q   = { type = "mul", a = "P", b = 3.0 }
nz  = { type = "noise", P = "q" }
h1  = { type = "mul", a = "tex", b = 0.02 }
h2  = { type = "mul", a = "nz", b = 0.06 }
h   = { type = "add", a = "h1", b = "h2" }
nn  = { type = "normalize", v = "N" }
off = { type = "mul", a = "nn", b = "h" }
np  = { type = "add", a = "P", b = "off" }
out = { type = "displacement", P = "np" }
[[material]]
name = "m"
shader = "constant"
displacement = "d"
displacement_bound = 0.08
"#;
        let mut scene = Scene::from_toml_str(&dir.path().join("s.toml"), text).unwrap();
        let d = scene.materials[0].displacement.clone().unwrap();
        assert!(
            d.needs.any(DERIV_GLOBALS),
            "the footprint reads derivatives"
        );
        // The material is used only by the object added below: open its texture.
        for t in scene.texture_refs() {
            t.open().unwrap();
        }
        scene.objects.push(Object {
            name: "sphere".into(),
            shape: Shape::Patches(crate::geometry::sphere::cube_sphere(2)),
            material: 0,
            two_sided: true,
            shading_rate: None,
            transform: Mat4::IDENTITY,
            parametric: Default::default(),
        });
        let grids = dice_all(&scene);
        let mut moved: HashMap<[u32; 3], ([u32; 3], u32)> = HashMap::new();
        let mut snapped = 0;
        for (g, before) in &grids {
            assert!(g.displaced);
            let super::super::piece::Piece::Patch(prim) = &**g.prim.as_ref().unwrap() else {
                panic!("patches only")
            };
            snapped += prim
                .edges
                .iter()
                .enumerate()
                .filter(|(k, e)| e.count() as usize != if k % 2 == 0 { g.nu } else { g.nv })
                .count();
            for (p0, p1) in before.iter().zip(&g.p) {
                let e = moved.entry(bits(*p0)).or_insert((bits(*p1), 0));
                assert_eq!(e.0, bits(*p1), "vertex {p0} displaced apart");
                e.1 += 1;
            }
        }
        let shared = moved.values().filter(|v| v.1 > 1).count();
        assert!(
            grids.len() > 50 && shared > 1000,
            "{} grids, {shared} shared",
            grids.len()
        );
        assert!(
            snapped > 20,
            "grids diced at different rates meet: {snapped}"
        );
    }
}
