//! Quadric pieces in the Reyes hider: bound, split and dice a quadric along its own
//! (u, v), evaluating the exact surface (Cook et al. 1987 §3; quadrics are not
//! polynomial, so they are not turned into Bézier patches).
//!
//! A piece is a rectangle [u0, u1] × [v0, v1] of the quadric's parameter domain.
//! Its bound is the convex hull of at most nine points that contain the surface
//! there ([`Quadric::hull`], which needs pieces of at most 90° of sweep and profile
//! angle; the top level is cut so). Splitting halves the rectangle.
//!
//! Crack-free dicing follows the rules of [`super::prim`] with parameter-space edges
//! instead of Bézier curves: an edge is the segment between two parameter points,
//! held in a canonical order (the smaller (u, v) first); its rate comes from the
//! projection of points evaluated along it in that order, so both neighbours agree;
//! a fine edge is frozen, later cut only at its vertices, and its vertex c of e is
//! the quadric evaluated at the canonical endpoints' interpolation c/e — the same
//! bits for both pieces that hold it. Grid boundary vertices snap onto the frozen
//! vertices as for patches. A full sweep's seam (u = 1) evaluates exactly as u = 0
//! ([`Quadric::eval`]), so the two edges that meet there give the same points too.

use std::cmp::Ordering;

use glam::{DMat4, DVec2, Vec3};

use super::prim::{
    dice_or_split, force_edges, freeze_fine, hull_bound, polyline_rate, Bound, Decision, DiceEdge,
    Dir, Frustum, View, EYE_SPLIT_LIMIT, MAX_DEPTH,
};
use crate::geometry::quadric::Quadric;

/// Points evaluated along an edge (or a row of the piece) to measure its length.
const PROBES: usize = 5;

/// The quadric a piece comes from, placed in camera space.
#[derive(Clone, Copy, Debug)]
pub struct Placed {
    pub q: Quadric,
    /// Object → camera.
    pub m: DMat4,
}

impl Placed {
    /// The camera-space point at (u, v) (f32, as grids store them).
    #[inline]
    pub fn point(&self, uv: DVec2) -> Vec3 {
        self.m.transform_point3(self.q.eval(uv.x, uv.y)).as_vec3()
    }

    /// Segments of `side` pixels the polyline through `n` points from `a` to `b`
    /// needs, or `None` if a point is not safely in front of the eye.
    fn rate(&self, view: &View, a: DVec2, b: DVec2, side: f64) -> Option<u32> {
        // (Lazily: no point is computed past one that cannot be projected.)
        let probe = |k: usize| view.project(self.point(a.lerp(b, k as f64 / (PROBES - 1) as f64)));
        polyline_rate((0..PROBES).map(probe), side)
    }
}

/// One side of a piece in parameter space, oriented along the piece's increasing
/// parameter (see [`super::prim::Edge`] for the Bézier twin).
#[derive(Clone, Copy, Debug)]
pub struct QEdge {
    /// The parameters of the end vertices.
    pub a: DVec2,
    pub b: DVec2,
    /// The parameter line the inner vertices lie on, from `la` (at `a`) to `lb`.
    /// It is the segment a–b except for the inner edge of a split whose cut edges
    /// were frozen: that edge lies at the parametric midpoint, but its ends are the
    /// cut edges' middle vertices, which need not be there (a degenerate edge at a
    /// pole or a disk's centre has one segment, so its "middle vertex" is a corner;
    /// a line from corner to midpoint would fold the grid over itself).
    la: DVec2,
    lb: DVec2,
    pub frozen: bool,
    fa: DVec2,
    fb: DVec2,
    fla: DVec2,
    flb: DVec2,
    e: u32,
    j0: u32,
    j1: u32,
    rev: bool,
}

fn cmp_uv(a: DVec2, b: DVec2) -> Ordering {
    a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y))
}

impl DiceEdge for QEdge {
    fn frozen(&self) -> bool {
        self.frozen
    }
    fn count(&self) -> u32 {
        QEdge::count(self)
    }
    fn freeze(&mut self, e: u32) {
        QEdge::freeze(self, e)
    }
}

impl QEdge {
    pub fn new(a: DVec2, b: DVec2) -> QEdge {
        QEdge::on_line(a, b, a, b)
    }

    /// An edge with end vertices at `a` and `b` whose inner vertices lie on the
    /// parameter line `la`–`lb`.
    pub fn on_line(a: DVec2, b: DVec2, la: DVec2, lb: DVec2) -> QEdge {
        QEdge {
            a,
            b,
            la,
            lb,
            frozen: false,
            fa: a,
            fb: b,
            fla: la,
            flb: lb,
            e: 0,
            j0: 0,
            j1: 0,
            rev: false,
        }
    }

    /// The endpoints and the line in canonical order, and whether that reverses the
    /// piece's.
    fn canonical(&self) -> (DVec2, DVec2, DVec2, DVec2, bool) {
        if cmp_uv(self.b, self.a) == Ordering::Less {
            (self.b, self.a, self.lb, self.la, true)
        } else {
            (self.a, self.b, self.la, self.lb, false)
        }
    }

    pub fn rate(&self, pl: &Placed, view: &View, side: f64) -> Option<u32> {
        if self.frozen {
            return Some(self.count());
        }
        let (_, _, la, lb, _) = self.canonical();
        pl.rate(view, la, lb, side)
    }

    pub fn freeze(&mut self, e: u32) {
        let (a, b, la, lb, rev) = self.canonical();
        self.fa = a;
        self.fb = b;
        self.fla = la;
        self.flb = lb;
        self.e = e;
        self.j0 = 0;
        self.j1 = e;
        self.rev = rev;
        self.frozen = true;
    }

    #[inline]
    pub fn count(&self) -> u32 {
        self.j1 - self.j0
    }

    /// The parameters of vertex `q` ∈ [0, count] of a frozen edge, in the piece's
    /// direction.
    #[inline]
    pub fn vertex_uv(&self, q: u32) -> DVec2 {
        let c = if self.rev { self.j1 - q } else { self.j0 + q };
        if c == 0 {
            self.fa
        } else if c == self.e {
            self.fb
        } else {
            self.fla.lerp(self.flb, f64::from(c) / f64::from(self.e))
        }
    }

    /// Cuts the edge in two (in the piece's direction): at the parametric midpoint
    /// while unfrozen, at the middle vertex once frozen. Returns the halves and the
    /// cut's parameters.
    pub fn split(&self) -> (QEdge, QEdge, DVec2) {
        if self.frozen {
            let q = self.count() / 2;
            let m = self.vertex_uv(q);
            let (mut first, mut second) = (*self, *self);
            if self.rev {
                first.j0 = self.j1 - q;
                second.j1 = self.j1 - q;
            } else {
                first.j1 = self.j0 + q;
                second.j0 = self.j0 + q;
            }
            first.b = m;
            second.a = m;
            (first, second, m)
        } else {
            let m = (self.la + self.lb) * 0.5;
            (
                QEdge::on_line(self.a, m, self.la, m),
                QEdge::on_line(m, self.b, m, self.lb),
                m,
            )
        }
    }
}

/// A piece of a quadric.
#[derive(Clone, Debug)]
pub struct QPrim {
    pub placed: Placed,
    /// [u0, u1, v0, v1].
    pub dom: [f64; 4],
    /// 0: v = v0 (u increasing), 1: u = u1 (v increasing), 2: v = v1, 3: u = u0.
    pub edges: [QEdge; 4],
    pub src: u32,
    pub path: u64,
    pub depth: u32,
    pub eyesplits: u32,
}

impl QPrim {
    /// The top-level pieces of a quadric: a grid of at most 90° of angle each way,
    /// whose shared sides are built from the same parameters.
    pub fn top(placed: Placed, cells: (usize, usize), src: u32) -> Vec<QPrim> {
        let (nu, nv) = cells;
        let us: Vec<f64> = (0..=nu).map(|i| i as f64 / nu as f64).collect();
        let vs: Vec<f64> = (0..=nv).map(|j| j as f64 / nv as f64).collect();
        let mut out = Vec::with_capacity(nu * nv);
        for j in 0..nv {
            for i in 0..nu {
                let (u0, u1, v0, v1) = (us[i], us[i + 1], vs[j], vs[j + 1]);
                let c = |u, v| DVec2::new(u, v);
                out.push(QPrim {
                    placed,
                    dom: [u0, u1, v0, v1],
                    edges: [
                        QEdge::new(c(u0, v0), c(u1, v0)),
                        QEdge::new(c(u1, v0), c(u1, v1)),
                        QEdge::new(c(u0, v1), c(u1, v1)),
                        QEdge::new(c(u0, v0), c(u0, v1)),
                    ],
                    src,
                    // Distinct paths per top piece (for tie-breaking keys).
                    path: ((j * nu + i) as u64) << 40 | 1,
                    depth: 0,
                    eyesplits: 0,
                });
            }
        }
        out
    }

    /// Camera-space points whose hull holds everything the piece dices into: the
    /// surface over the parameter rectangle of its domain and of its edges' ends.
    /// (A frozen edge is cut at a vertex, not at the parametric midpoint where the
    /// domain is cut, so an edge may reach a little beyond the domain; its vertices
    /// must still be inside the bound, or a bucket would miss them.)
    pub fn hull(&self) -> ([Vec3; 9], usize) {
        let [mut u0, mut u1, mut v0, mut v1] = self.dom;
        for e in &self.edges {
            for p in [e.a, e.b] {
                u0 = u0.min(p.x);
                u1 = u1.max(p.x);
                v0 = v0.min(p.y);
                v1 = v1.max(p.y);
            }
        }
        let (h, n) = self.placed.q.hull(u0, u1, v0, v1);
        let mut out = [Vec3::ZERO; 9];
        for k in 0..n {
            out[k] = self.placed.m.transform_point3(h[k]).as_vec3();
        }
        (out, n)
    }

    /// The raster bound, grown by `grow` (a displacement bound: quadric grids are
    /// not displaced, but the bound is the object's, as for patches).
    pub fn bound(&self, view: &View, grow: f32) -> Option<Bound> {
        let (pts, n) = self.hull();
        hull_bound(view, &pts[..n], grow)
    }

    /// The split/dice decision (as [`super::prim::Prim::decide`]).
    pub fn decide(
        &mut self,
        view: &View,
        side: f64,
        grow: f32,
        frustum: &Frustum,
        max_grid: u32,
    ) -> Decision {
        let (pts, n) = self.hull();
        if frustum.outside(&pts[..n], grow) {
            return Decision::Cull;
        }
        let placed = &self.placed;
        let rates = freeze_fine(&mut self.edges, |e| e.rate(placed, view, side));
        if pts[..n].iter().any(|p| !p.is_finite()) {
            return Decision::Cull;
        }
        let projectable = pts[..n].iter().all(|p| -p.z - grow >= view.eye_d);
        if !projectable && self.eyesplits >= EYE_SPLIT_LIMIT {
            return self.forced(view, side, true);
        }
        if self.depth >= MAX_DEPTH {
            return self.forced(view, side, false);
        }
        let [u0, u1, v0, v1] = self.dom;
        if !projectable {
            // Halve the longer side in camera space.
            let pl = &self.placed;
            let c = |u, v| pl.point(DVec2::new(u, v));
            let d_s = (c(u1, v0) - c(u0, v0)).length() + (c(u1, v1) - c(u0, v1)).length();
            let d_t = (c(u0, v1) - c(u0, v0)).length() + (c(u1, v1) - c(u1, v0)).length();
            let dir = if d_s >= d_t { Dir::S } else { Dir::T };
            return Decision::Split { dir, eye: true };
        }
        let worst = (0..4)
            .filter(|&k| !self.edges[k].frozen)
            .max_by_key(|&k| (rates[k], std::cmp::Reverse(k)));
        if let Some(k) = worst {
            let dir = if k % 2 == 0 { Dir::S } else { Dir::T };
            return Decision::Split { dir, eye: false };
        }
        // Interior rates along rows and columns of probe points.
        let mut row_len = [0u32; 4];
        let mut col_len = [0u32; 4];
        for k in 0..4 {
            let f = k as f64 / 3.0;
            let (v, u) = (v0 + (v1 - v0) * f, u0 + (u1 - u0) * f);
            row_len[k] = self
                .placed
                .rate(view, DVec2::new(u0, v), DVec2::new(u1, v), side)
                .unwrap_or(u32::MAX);
            col_len[k] = self
                .placed
                .rate(view, DVec2::new(u, v0), DVec2::new(u, v1), side)
                .unwrap_or(u32::MAX);
        }
        let counts = self.edges.map(|e| e.count());
        dice_or_split(&row_len, &col_len, counts, max_grid)
    }

    /// Dices as it is (as [`super::prim::Prim::forced`], [`force_edges`]): every edge
    /// frozen at its rate, at most `MAX_EDGE`, and the grid takes the edges' counts.
    pub fn forced(&mut self, view: &View, side: f64, eye: bool) -> Decision {
        let placed = &self.placed;
        force_edges(&mut self.edges, |e| e.rate(placed, view, side), eye)
    }

    pub fn split(&self, dir: Dir, eye: bool) -> (QPrim, QPrim) {
        let [e0, e1, e2, e3] = self.edges;
        let [u0, u1, v0, v1] = self.dom;
        let mk = |edges: [QEdge; 4], dom: [f64; 4], bit: u64| QPrim {
            placed: self.placed,
            dom,
            edges,
            src: self.src,
            path: self.path.wrapping_mul(2) | bit,
            depth: self.depth + 1,
            eyesplits: self.eyesplits + u32::from(eye),
        };
        match dir {
            Dir::S => {
                let (b1, b2, mb) = e0.split();
                let (t1, t2, mt) = e2.split();
                let um = 0.5 * (u0 + u1);
                let inner = QEdge::on_line(mb, mt, DVec2::new(um, v0), DVec2::new(um, v1));
                (
                    mk([b1, inner, t1, e3], [u0, um, v0, v1], 0),
                    mk([b2, e1, t2, inner], [um, u1, v0, v1], 1),
                )
            }
            Dir::T => {
                let (l1, l2, ml) = e3.split();
                let (r1, r2, mr) = e1.split();
                let vm = 0.5 * (v0 + v1);
                let inner = QEdge::on_line(ml, mr, DVec2::new(u0, vm), DVec2::new(u1, vm));
                (
                    mk([e0, r1, inner, l1], [u0, u1, v0, vm], 0),
                    mk([inner, r2, e2, l2], [u0, u1, vm, v1], 1),
                )
            }
        }
    }

    /// Grid vertex (i, j) of an nu × nv dicing, camera space: boundary vertices from
    /// the frozen edges, the rest from the surface.
    #[inline]
    pub fn grid_point(&self, i: usize, j: usize, nu: usize, nv: usize) -> Vec3 {
        self.placed.point(self.uv(i, j, nu, nv))
    }

    /// The quadric's (u, v) of grid vertex (i, j): a boundary vertex's is that of
    /// the frozen edge vertex it snaps to (so it is shaded where it lies), an inner
    /// one's the domain's grid point.
    #[inline]
    pub fn uv(&self, i: usize, j: usize, nu: usize, nv: usize) -> DVec2 {
        let edge = |e: &QEdge, k: usize, n: usize| e.vertex_uv(super::grid::snap(k, n, e.count()));
        if j == 0 {
            edge(&self.edges[0], i, nu)
        } else if j == nv {
            edge(&self.edges[2], i, nu)
        } else if i == 0 {
            edge(&self.edges[3], j, nv)
        } else if i == nu {
            edge(&self.edges[1], j, nv)
        } else {
            let [u0, u1, v0, v1] = self.dom;
            DVec2::new(
                u0 + (u1 - u0) * (i as f64 / nu as f64),
                v0 + (v1 - v0) * (j as f64 / nv as f64),
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use crate::geometry::quadric::QuadricKind;

    #[test]
    fn shared_edges_give_the_same_vertices_whichever_side_splits() {
        let q = Quadric {
            kind: QuadricKind::Sphere {
                radius: 1.0,
                phimin: -1.2,
                phimax: 1.3,
            },
            thetamax: std::f64::consts::TAU,
        };
        let cam = Camera::default();
        let proj = cam.projection(320, 240);
        let placed = Placed {
            q,
            m: proj.world_to_camera.as_dmat4(),
        };
        let view = View {
            proj: &proj,
            eye_d: 0.05,
        };
        let top = QPrim::top(placed, (4, 2), 0);
        // Piece 0 and piece 1 share piece 0's edge 1 (u = 1/4) as piece 1's edge 3.
        let (mut a, b) = (top[0].clone(), top[1].clone());
        let fr = Frustum::new(&proj, 0.0, 0.0, 320.0, 240.0);
        let _ = a.decide(&view, 1.0, 0.0, &fr, 256);
        // Split b twice across the shared edge's direction first.
        let (b1, _) = b.split(Dir::T, false);
        let (mut b11, mut b12) = b1.split(Dir::T, false);
        let _ = b11.decide(&view, 1.0, 0.0, &fr, 256);
        let _ = b12.decide(&view, 1.0, 0.0, &fr, 256);
        let ea = a.edges[1];
        // Vertices of b's pieces along u = 1/4, bottom to top, against a's.
        if ea.frozen && b11.edges[3].frozen && b12.edges[3].frozen {
            let mut bs: Vec<Vec3> = (0..=b11.edges[3].count())
                .map(|k| placed.point(b11.edges[3].vertex_uv(k)))
                .collect();
            bs.extend((1..=b12.edges[3].count()).map(|k| placed.point(b12.edges[3].vertex_uv(k))));
            let av: Vec<Vec3> = (0..=ea.count())
                .map(|k| placed.point(ea.vertex_uv(k)))
                .collect();
            // b's vertices are a subset of a's polyline, at the same bits.
            for p in &bs {
                assert!(av.contains(p), "{p:?} not on the frozen edge");
            }
        }
        // Unfrozen halves cut at the same point either way round.
        let e = QEdge::new(DVec2::new(0.25, 0.0), DVec2::new(0.25, 0.5));
        let r = QEdge::new(DVec2::new(0.25, 0.5), DVec2::new(0.25, 0.0));
        assert_eq!(e.split().2, r.split().2);
        // The seam: u = 1 evaluates as u = 0.
        assert_eq!(
            placed.point(DVec2::new(1.0, 0.3)),
            placed.point(DVec2::new(0.0, 0.3))
        );
    }
}
