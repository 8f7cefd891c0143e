//! Bound / split / dice decisions (Cook, Carpenter & Catmull 1987, §3; Foley et al.
//! §16.14.3).
//!
//! Every primitive is a bicubic Bézier patch in *camera space* (triangles are
//! degree-elevated degenerate bilinear patches, see [`super::ReyesHider::new`]). Bézier
//! patches are affinely invariant, so transforming the control points transforms the
//! surface exactly, and the convex hull of the control points bounds it (Foley §11.2).
//!
//! ## Crack-free dicing: canonical per-edge rates (after DiagSplit)
//!
//! Two neighbours diced at different rates leave cracks unless their shared edge ends
//! up with the *same* vertices on both sides. We guarantee that by making everything
//! that happens to an edge a pure function of the edge's own data, evaluated in a
//! canonical direction (Fisher et al. 2009, "DiagSplit"):
//!
//! 1. An edge is *fine* if its projected control polygon needs ≤ [`MAX_EDGE`] segments
//!    of √shading_rate pixels. Fineness is computed from the edge's four points in a
//!    canonical order (lexicographically smaller endpoint first), so both neighbours
//!    get the same number. The shading rate is the primitive's object's
//!    ([`crate::scene::Object::shading_rate`]), so neighbours of one object use the
//!    same rate; primitives of different objects are separate surfaces and are not
//!    stitched (as in RenderMan, where ShadingRate is an attribute).
//! 2. A fine edge is *frozen* at once, before any split: its tessellation (the curve,
//!    its canonical endpoints and segment count `e`) is fixed. Later splits of the
//!    primitive cut a frozen edge only *at one of its vertices*, so the union of the
//!    pieces' segments is always the frozen polyline.
//! 3. An edge that is not fine forces the primitive to split across it, at the
//!    parametric midpoint (de Casteljau; [`split_curve`] is bitwise symmetric under
//!    reversal). Both neighbours therefore cut it the same way, until it is fine.
//! 4. At dicing, the grid's boundary vertices are *snapped* onto the frozen vertices
//!    (grid vertex `i` of `n` → edge vertex `round(i·k/n)`, `k ≤ n`), which may make
//!    some boundary micropolygons degenerate but makes the grid's boundary exactly
//!    the frozen polyline. Corner points are shared endpoints of frozen edges.
//!
//! The positions along an edge never depend on the interior of either primitive, so
//! the guarantee survives displacement as long as displacement of an edge vertex is
//! computed from that vertex's edge data, not from the primitive it happens to be
//! diced with. For that every edge also carries the *source parameters* of its
//! points ([`Line`]): a frozen edge's vertex `c` has the parameter
//! `fla + (flb − fla)·c/e` of its canonical endpoints' parameters, so the pieces that
//! share it agree on it bit for bit; along a side of the source primitive the
//! parameter is the position on that side in its canonical direction, so two source
//! primitives sharing the side agree too ([`super::displace`]).
//!
//! ## Displacement bounds
//!
//! A displaced surface lies within its material's `displacement_bound` of the
//! undisplaced one. The bound, culling and eye-plane tests of a primitive then use
//! its hull grown by that distance (a ball around each hull point): the frustum and
//! eye-plane tests exactly (half-spaces moved out by the distance), the raster bound
//! through the corners of the hull's bounding box grown by it.

use std::cmp::Ordering;

use glam::{Vec2, Vec3};

use crate::camera::Projection;
use crate::geometry::bicubic::BezierPatch;

/// Most segments a frozen edge may have (√ of the default grid size).
pub const MAX_EDGE: u32 = 16;
/// Splits allowed while a primitive spans the eye plane (RenderMan's eyesplits).
/// A piece spanning the eye plane that is not yet culled lies near the eye (the
/// frustum's half-spaces through the eye cull the rest), so only a few pieces per
/// level keep eye-splitting and a deep limit is cheap: 32 halvings shrink a piece
/// 2^16-fold per side, so a floor 1000 units wide passing 0.01 under the eye is
/// split until its pieces are culled or in front of the eye plane. (At 16, pieces
/// of such a floor reached the limit and were dropped: the floor vanished.) A
/// piece still spanning it at the limit is diced all the same and only its
/// micropolygons that reach behind the eye plane are culled ([`Decision::Forced`]),
/// as RenderMan renderers do.
pub const EYE_SPLIT_LIMIT: u32 = 32;
/// Hard limit on split depth; guarantees termination on pathological input (a
/// piece at the limit is diced as it is). 63 is as deep as a piece's `path`
/// (one bit per split below a leading 1, in a u64) stays unique.
pub const MAX_DEPTH: u32 = 63;

/// Depth below which a point is too close to the eye plane to project (½ near);
/// micropolygons with a vertex there are culled.
#[inline]
pub fn eye_depth(proj: &Projection) -> f32 {
    0.5 * proj.near
}

/// Cubic Bézier point (Bernstein form). Exact at the ends.
#[inline]
pub fn bez(p: &[Vec3; 4], t: f32) -> Vec3 {
    let u = 1.0 - t;
    let b = [u * u * u, 3.0 * u * u * t, 3.0 * u * t * t, t * t * t];
    // Offset form (see `BezierPatch::eval`): a coordinate the four points share
    // comes out exactly.
    p[0] + (p[1] - p[0]) * b[1] + (p[2] - p[0]) * b[2] + (p[3] - p[0]) * b[3]
}

/// de Casteljau split at ½, shared with the patch code (bitwise symmetric under
/// reversal, so neighbours split shared edges identically).
pub use crate::geometry::bicubic::split_curve;

/// Total order on points (for canonical edge directions).
#[inline]
fn cmp_pt(a: Vec3, b: Vec3) -> Ordering {
    a.x.total_cmp(&b.x)
        .then(a.y.total_cmp(&b.y))
        .then(a.z.total_cmp(&b.z))
}

/// The camera bound to the image, with the Reyes depth planes.
pub struct View<'a> {
    pub proj: &'a Projection,
    /// Below this depth a point is too close to the eye plane to project (½ near).
    pub eye_d: f32,
}

impl View<'_> {
    /// Segments of `side` pixels (√shading_rate: the micropolygon side) the
    /// projected polygon `p` needs, or `None` if a point is not safely in front of
    /// the eye.
    pub fn rate(&self, p: &[Vec3; 4], side: f64) -> Option<u32> {
        polyline_rate(p.iter().map(|&q| self.project(q)), side)
    }

    /// The raster position of `q` as [`View::rate`] measures it, or `None` if it
    /// is not safely in front of the eye.
    #[inline]
    pub fn project(&self, q: Vec3) -> Option<(f64, f64)> {
        // NaN-safe: a NaN depth is not projectable either.
        if (-q.z).is_nan() || -q.z < self.eye_d {
            None
        } else {
            Some(self.proj.camera_to_raster(q))
        }
    }
}

/// Segments of `side` pixels a polyline needs, from its points' raster positions
/// in order ([`View::project`]; `None`, not projectable, ends it with `None`):
/// [`View::rate`], and the same arithmetic for points projected already — a
/// patch's rows and columns share its 16 control points, so [`Prim::decide`]
/// projects each once for the eight of them rather than twice (two divisions a
/// point; the rates were 1.2 % of a render's samples for the teapot split into
/// 32 768 patches) — and for a quadric's probes ([`super::qprim`]).
pub fn polyline_rate(r: impl IntoIterator<Item = Option<(f64, f64)>>, side: f64) -> Option<u32> {
    let mut len = 0.0;
    let mut prev = (0.0, 0.0);
    for (k, q) in r.into_iter().enumerate() {
        let r = q?;
        if k > 0 {
            len += ((r.0 - prev.0).powi(2) + (r.1 - prev.1).powi(2)).sqrt();
        }
        prev = r;
    }
    let n = (len / side).ceil();
    Some(if n.is_finite() {
        n.clamp(1.0, 1e6) as u32
    } else {
        1_000_000
    })
}

/// Which line of the source primitive's (s, t) domain an edge lies on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Line {
    /// Side `k` of the source primitive (0: t = 0, 1: s = 1, 2: t = 1, 3: s = 0).
    /// The edge's parameter is the position along the side in the side's canonical
    /// direction (from the endpoint [`cmp_pt`] orders first), so every source
    /// primitive holding the side numbers its points alike; `rev`: that direction
    /// runs against this source's increasing s (sides 0, 2) or t (sides 1, 3).
    Side { k: u8, rev: bool },
    /// The line s = c inside the source (the parameter is t).
    S(f32),
    /// The line t = c inside the source (the parameter is s).
    T(f32),
}

/// Where a point of an edge lies on its source primitive: its parameters (s, t)
/// and, for a point on a side of the source, that side and its canonical parameter
/// there (which every source primitive holding the side agrees on).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Param {
    pub st: Vec2,
    pub side: Option<(u8, f32)>,
}

impl Line {
    /// The point with parameter `x` on the line.
    #[inline]
    pub fn param(self, x: f32) -> Param {
        Param {
            st: self.st(x),
            side: match self {
                Line::Side { k, .. } => Some((k, x)),
                _ => None,
            },
        }
    }

    /// Source parameters (s, t) of the point with parameter `x` on the line.
    #[inline]
    pub fn st(self, x: f32) -> Vec2 {
        match self {
            Line::Side { k, rev } => {
                let l = if rev { 1.0 - x } else { x };
                match k {
                    0 => Vec2::new(l, 0.0),
                    1 => Vec2::new(1.0, l),
                    2 => Vec2::new(l, 1.0),
                    _ => Vec2::new(0.0, l),
                }
            }
            Line::S(c) => Vec2::new(c, x),
            Line::T(c) => Vec2::new(x, c),
        }
    }
}

/// One side of a primitive, oriented along the primitive's increasing parameter.
#[derive(Clone, Copy, Debug)]
pub struct Edge {
    /// The curve: in the primitive's direction while unfrozen, canonical once frozen.
    pub cp: [Vec3; 4],
    /// Endpoints (start, end) in the primitive's direction.
    pub a: Vec3,
    pub b: Vec3,
    pub frozen: bool,
    /// The source line it lies on, and its parameter there at a and b (exact
    /// dyadic numbers: sides and midpoint splits of [0, 1]).
    pub line: Line,
    la: f32,
    lb: f32,
    /// The source parameters of a and b where they are not the line's: an inner
    /// edge ends at the points where its split cut the neighbouring edges, which
    /// are frozen vertices of theirs when those were frozen (not the line's ends).
    ends: [Option<Param>; 2],
    /// Frozen: canonical endpoints, their parameters, segment count, this piece's
    /// canonical vertex range [j0, j1] and whether the primitive runs against the
    /// canonical direction.
    fa: Vec3,
    fb: Vec3,
    fla: f32,
    flb: f32,
    fends: [Option<Param>; 2],
    e: u32,
    j0: u32,
    j1: u32,
    rev: bool,
}

impl Edge {
    /// The curve `cp` on `line`, with the line's parameter `la` at its start and `lb`
    /// at its end.
    pub fn new(cp: [Vec3; 4], line: Line, la: f32, lb: f32) -> Edge {
        Edge {
            cp,
            a: cp[0],
            b: cp[3],
            frozen: false,
            line,
            la,
            lb,
            ends: [None; 2],
            fa: cp[0],
            fb: cp[3],
            fla: la,
            flb: lb,
            fends: [None; 2],
            e: 0,
            j0: 0,
            j1: 0,
            rev: false,
        }
    }

    /// Side `k` of a source primitive, the curve `cp` in the primitive's direction.
    pub fn side(cp: [Vec3; 4], k: u8) -> Edge {
        let mut e = Edge::new(cp, Line::Side { k, rev: false }, 0.0, 1.0);
        let rev = e.reversed();
        e.line = Line::Side { k, rev };
        if rev {
            (e.la, e.lb) = (1.0, 0.0);
        }
        e
    }

    /// Whether every point of the curve is one point (a collapsed side: a triangle's
    /// apex, the teapot lid's centre).
    pub fn collapsed(&self) -> bool {
        self.cp.iter().all(|&p| p == self.cp[0])
    }

    /// Would the canonical direction run from `b` to `a`?
    pub fn reversed(&self) -> bool {
        match cmp_pt(self.b, self.a) {
            Ordering::Less => true,
            Ordering::Greater => false,
            Ordering::Equal => cmp_pt(self.cp[2], self.cp[1]) == Ordering::Less,
        }
    }

    /// The edge's polygon (a, cp1, cp2, b) in canonical order.
    pub fn canonical(&self) -> ([Vec3; 4], bool) {
        let rev = self.reversed();
        if rev {
            ([self.b, self.cp[2], self.cp[1], self.a], true)
        } else {
            ([self.a, self.cp[1], self.cp[2], self.b], false)
        }
    }

    /// Segments of `side` pixels needed (from the canonical polygon); `None` if not
    /// projectable.
    pub fn rate(&self, view: &View, side: f64) -> Option<u32> {
        if self.frozen {
            return Some(self.count());
        }
        view.rate(&self.canonical().0, side)
    }

    /// Freezes a fine edge at `e` segments.
    pub fn freeze(&mut self, e: u32) {
        let (poly, rev) = self.canonical();
        self.cp = [poly[0], poly[1], poly[2], poly[3]];
        self.fa = poly[0];
        self.fb = poly[3];
        (self.fla, self.flb, self.fends) = if rev {
            (self.lb, self.la, [self.ends[1], self.ends[0]])
        } else {
            (self.la, self.lb, self.ends)
        };
        self.e = e;
        self.j0 = 0;
        self.j1 = e;
        self.rev = rev;
        self.frozen = true;
    }

    /// Segments of this (frozen) piece.
    #[inline]
    pub fn count(&self) -> u32 {
        self.j1 - self.j0
    }

    /// Vertex `q` ∈ [0, count] of a frozen edge, in the primitive's direction.
    #[inline]
    pub fn vertex(&self, q: u32) -> Vec3 {
        let c = if self.rev { self.j1 - q } else { self.j0 + q };
        if c == 0 {
            self.fa
        } else if c == self.e {
            self.fb
        } else {
            bez(&self.cp, c as f32 / self.e as f32)
        }
    }

    /// Where vertex `q` of a frozen edge lies on the source: computed from the
    /// canonical endpoints as [`Edge::vertex`] is, so every piece and every
    /// primitive holding the edge gets the same bits.
    #[inline]
    pub fn param(&self, q: u32) -> Param {
        let c = if self.rev { self.j1 - q } else { self.j0 + q };
        if c == 0 {
            self.fends[0].unwrap_or_else(|| self.line.param(self.fla))
        } else if c == self.e {
            self.fends[1].unwrap_or_else(|| self.line.param(self.flb))
        } else {
            let x = self.fla + (self.flb - self.fla) * (c as f32 / self.e as f32);
            self.line.param(x)
        }
    }

    /// Cuts the edge in two (in the primitive's direction) and returns the cut
    /// point and where it lies on the source: at the parametric midpoint while
    /// unfrozen, at the middle vertex once frozen (a one-segment piece gives a
    /// zero-length first half).
    pub fn split(&self) -> (Edge, Edge, Vec3, Param) {
        if self.frozen {
            let k = self.count();
            let q = k / 2;
            let m = self.vertex(q);
            let pm = self.param(q);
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
            (first, second, m, pm)
        } else {
            let (l, r) = split_curve(self.cp);
            let m = l[3];
            // Exact: the ends are dyadic.
            let lm = 0.5 * (self.la + self.lb);
            let mut first = Edge::new(l, self.line, self.la, lm);
            first.a = self.a;
            first.b = m;
            first.ends[0] = self.ends[0];
            let mut second = Edge::new(r, self.line, lm, self.lb);
            second.a = m;
            second.b = self.b;
            second.ends[1] = self.ends[1];
            (first, second, m, self.line.param(lm))
        }
    }
}

/// Split direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dir {
    S,
    T,
}

/// What to do with a primitive.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decision {
    /// Outside the viewing volume (or the strip).
    Cull,
    /// Dice without further splitting, at the frozen edges' rates (at most
    /// [`MAX_EDGE`] a side): a piece still spanning the eye plane at the eye-split
    /// limit (`eye`; its micropolygons reaching behind the eye plane are culled when
    /// sampled), or one at the depth limit or a work bound of [`crate::caps`].
    Forced {
        nu: u32,
        nv: u32,
        eye: bool,
    },
    Split {
        dir: Dir,
        eye: bool,
    },
    Dice {
        nu: u32,
        nv: u32,
    },
}

/// A piece of a source primitive: its camera-space patch over the sub-domain `dom`,
/// its four edges and its identity (source index and binary split path) for
/// deterministic tie-breaking.
#[derive(Clone, Debug)]
pub struct Prim {
    pub patch: BezierPatch,
    /// 0: t = 0 (s increasing), 1: s = 1 (t increasing), 2: t = 1 (s increasing),
    /// 3: s = 0 (t increasing).
    pub edges: [Edge; 4],
    pub src: u32,
    /// [s0, s1, t0, t1] within the source primitive.
    pub dom: [f32; 4],
    pub path: u64,
    pub depth: u32,
    pub eyesplits: u32,
}

/// Screen bound (x0, y0, x1, y1) of raster points, and minimum depth.
#[derive(Clone, Copy, Debug)]
pub struct Bound {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
    pub zmin: f32,
}

/// An axis-aligned raster-space region as four camera-space half-spaces (through
/// the eye for a perspective camera), valid for points on either side of the eye
/// plane.
#[derive(Clone, Copy, Debug)]
pub struct Frustum {
    /// (a, b, c, e): inside iff a·x + b·y + c·d + e ≥ 0 with d = −z
    /// ([`Projection::region_planes`]).
    planes: [[f64; 4]; 4],
    near: f32,
    far: f32,
}

impl Frustum {
    /// The pyramid (a box, for an orthographic camera) through raster region
    /// [x0, x1] × [y0, y1].
    pub fn new(proj: &Projection, x0: f64, y0: f64, x1: f64, y1: f64) -> Frustum {
        Frustum {
            planes: proj.region_planes(x0, y0, x1, y1),
            near: proj.near,
            far: proj.far,
        }
    }

    /// Is the convex hull of `cp`, grown by `grow` (every point within that
    /// distance of it), wholly outside?
    pub fn outside(&self, cp: &[Vec3], grow: f32) -> bool {
        if cp.iter().all(|p| -p.z + grow < self.near) || cp.iter().all(|p| -p.z - grow > self.far) {
            return true;
        }
        let g = f64::from(grow);
        self.planes.iter().any(|pl| {
            // Outside a half-space moved out by `grow` (its normal's length scales
            // the plane function).
            let margin = -g * (pl[0] * pl[0] + pl[1] * pl[1] + pl[2] * pl[2]).sqrt();
            cp.iter().all(|p| {
                pl[0] * f64::from(p.x) + pl[1] * f64::from(p.y) - pl[2] * f64::from(p.z) + pl[3]
                    < margin
            })
        })
    }
}

impl Prim {
    /// A whole source primitive.
    pub fn new(patch: BezierPatch, src: u32) -> Prim {
        let edges = [
            Edge::side(patch.row(0), 0),
            Edge::side(patch.col(3), 1),
            Edge::side(patch.row(3), 2),
            Edge::side(patch.col(0), 3),
        ];
        Prim {
            patch,
            edges,
            src,
            dom: [0.0, 1.0, 0.0, 1.0],
            path: 1,
            depth: 0,
            eyesplits: 0,
        }
    }

    /// Points whose convex hull contains everything this piece can dice into: the
    /// patch's control points plus its edges' endpoints and frozen edge curves.
    /// Snapped boundary vertices lie on frozen edges whose vertex cuts need not
    /// match the patch's parametric splits, so they may fall slightly outside the
    /// patch hull; the bound must still hold them, or a bucket would miss them.
    /// A child's hull set lies inside its parent's, so bounds only shrink.
    #[inline]
    pub fn hull(&self) -> ([Vec3; 40], usize) {
        let mut pts = [Vec3::ZERO; 40];
        pts[..16].copy_from_slice(&self.patch.cp);
        let mut n = 16;
        for e in &self.edges {
            pts[n] = e.a;
            pts[n + 1] = e.b;
            n += 2;
            if e.frozen {
                pts[n..n + 4].copy_from_slice(&e.cp);
                n += 4;
            }
        }
        (pts, n)
    }

    /// Raster bound of [`Prim::hull`] grown by `grow` (the displacement bound);
    /// `None` if it reaches the eye plane.
    pub fn bound(&self, view: &View, grow: f32) -> Option<Bound> {
        let (pts, n) = self.hull();
        hull_bound(view, &pts[..n], grow)
    }

    /// The split/dice decision for micropolygons of `side` pixels (√ of the
    /// primitive's object's shading rate), for a surface that displacement may move
    /// by up to `grow`. A pure function of the primitive and its object (so every
    /// strip that meets it decides alike); freezes the edges that are fine as a
    /// side effect. Rates are those of the undisplaced surface (as in RenderMan).
    pub fn decide(
        &mut self,
        view: &View,
        side: f64,
        grow: f32,
        frustum: &Frustum,
        max_grid: u32,
    ) -> Decision {
        // (Freezing below only adds points already in this set.)
        let (pts, n) = self.hull();
        if frustum.outside(&pts[..n], grow) {
            return Decision::Cull;
        }
        // Freeze fine edges first, so that a fine edge is never cut at a midpoint.
        let rates = freeze_fine(&mut self.edges, |e| e.rate(view, side));
        if pts[..n].iter().any(|p| !p.is_finite()) {
            // Cannot happen with a validated scene (positions are finite in camera
            // space); nothing sensible can be diced from it.
            return Decision::Cull;
        }
        let projectable = pts[..n].iter().all(|p| -p.z - grow >= view.eye_d);
        if !projectable && self.eyesplits >= EYE_SPLIT_LIMIT {
            return self.forced(view, side, true);
        }
        if self.depth >= MAX_DEPTH {
            return self.forced(view, side, false);
        }
        if !projectable {
            // Eye split: halve the longer side (camera-space chords) so the piece
            // shrinks in both directions until it is in front of the eye plane or
            // outside the frustum. Cutting non-fine edges at midpoints is always
            // allowed, so this keeps the edge guarantees.
            let c = &self.patch.cp;
            let d_s = (c[3] - c[0]).length() + (c[15] - c[12]).length();
            let d_t = (c[12] - c[0]).length() + (c[15] - c[3]).length();
            let dir = if d_s >= d_t { Dir::S } else { Dir::T };
            return Decision::Split { dir, eye: true };
        }
        // An edge that is not fine must be cut: split across the worst one.
        let worst = (0..4)
            .filter(|&k| !self.edges[k].frozen)
            .max_by_key(|&k| (rates[k], std::cmp::Reverse(k)));
        if let Some(k) = worst {
            let dir = if k % 2 == 0 { Dir::S } else { Dir::T };
            return Decision::Split { dir, eye: false };
        }
        // Interior rates from every row and column of the control net.
        // (`patch.row(j)`, `patch.col(j)`, from the points projected once.)
        let mut r = [None; 16];
        for (r, &q) in r.iter_mut().zip(&self.patch.cp) {
            *r = view.project(q);
        }
        let mut row_len = [0u32; 4];
        let mut col_len = [0u32; 4];
        for j in 0..4 {
            let row = [r[4 * j], r[4 * j + 1], r[4 * j + 2], r[4 * j + 3]];
            let col = [r[j], r[4 + j], r[8 + j], r[12 + j]];
            row_len[j] = polyline_rate(row, side).unwrap_or(u32::MAX);
            col_len[j] = polyline_rate(col, side).unwrap_or(u32::MAX);
        }
        let counts = self.edges.map(|e| e.count());
        dice_or_split(&row_len, &col_len, counts, max_grid)
    }

    /// Dices as it is ([`force_edges`]).
    pub fn forced(&mut self, view: &View, side: f64, eye: bool) -> Decision {
        force_edges(&mut self.edges, |e| e.rate(view, side), eye)
    }

    /// The two halves (de Casteljau at ½) with their edges: the cut edges split as in
    /// [`Edge::split`], a new shared inner edge between the halves.
    pub fn split(&self, dir: Dir, eye: bool) -> (Prim, Prim) {
        let [e0, e1, e2, e3] = self.edges;
        let [s0, s1, t0, t1] = self.dom;
        let mk = |patch: BezierPatch, edges: [Edge; 4], dom: [f32; 4], bit: u64| Prim {
            patch,
            edges,
            src: self.src,
            dom,
            path: self.path.wrapping_mul(2) | bit,
            depth: self.depth + 1,
            eyesplits: self.eyesplits + u32::from(eye),
        };
        match dir {
            Dir::S => {
                let (l, r) = self.patch.split_s();
                let (b1, b2, mb, pb) = e0.split();
                let (u1, u2, mt, pt) = e2.split();
                let sm = 0.5 * (s0 + s1);
                let mut inner = Edge::new(l.col(3), Line::S(sm), t0, t1);
                inner.a = mb;
                inner.b = mt;
                inner.ends = [Some(pb), Some(pt)];
                (
                    mk(l, [b1, inner, u1, e3], [s0, sm, t0, t1], 0),
                    mk(r, [b2, e1, u2, inner], [sm, s1, t0, t1], 1),
                )
            }
            Dir::T => {
                let (b, t) = self.patch.split_t();
                let (l1, l2, ml, pl) = e3.split();
                let (r1, r2, mr, pr) = e1.split();
                let tm = 0.5 * (t0 + t1);
                let mut inner = Edge::new(b.row(3), Line::T(tm), s0, s1);
                inner.a = ml;
                inner.b = mr;
                inner.ends = [Some(pl), Some(pr)];
                (
                    mk(b, [e0, r1, inner, l1], [s0, s1, t0, tm], 0),
                    mk(t, [inner, r2, e2, l2], [s0, s1, tm, t1], 1),
                )
            }
        }
    }
}

/// What the split/dice steps shared by patch and quadric pieces need of an edge
/// (the crack-free edge discipline: a fine edge is frozen at its rate, and a frozen
/// edge keeps its vertex count).
pub trait DiceEdge {
    fn frozen(&self) -> bool;
    fn count(&self) -> u32;
    fn freeze(&mut self, e: u32);
}

impl DiceEdge for Edge {
    fn frozen(&self) -> bool {
        self.frozen
    }
    fn count(&self) -> u32 {
        Edge::count(self)
    }
    fn freeze(&mut self, e: u32) {
        Edge::freeze(self, e)
    }
}

/// The first step of a decision: each edge's rate (`rate`, `None` where it cannot be
/// projected), freezing the edges that are fine (≤ [`MAX_EDGE`]) so that a fine edge
/// is never cut at a midpoint; frozen edges give their count, unknown rates
/// `u32::MAX`.
pub fn freeze_fine<E: DiceEdge>(
    edges: &mut [E; 4],
    mut rate: impl FnMut(&E) -> Option<u32>,
) -> [u32; 4] {
    let mut rates = [u32::MAX; 4];
    for (k, e) in edges.iter_mut().enumerate() {
        if e.frozen() {
            rates[k] = e.count();
            continue;
        }
        if let Some(r) = rate(e) {
            if r <= MAX_EDGE {
                e.freeze(r);
            }
            rates[k] = r;
        }
    }
    rates
}

/// Dices as it is: every edge not yet frozen is frozen at its rate (or
/// [`MAX_EDGE`] where it cannot be projected), at most [`MAX_EDGE`], and the grid
/// takes the edges' counts, so it is at most MAX_EDGE² micropolygons and its
/// boundary is the frozen edges as always.
pub fn force_edges<E: DiceEdge>(
    edges: &mut [E; 4],
    mut rate: impl FnMut(&E) -> Option<u32>,
    eye: bool,
) -> Decision {
    for e in edges.iter_mut() {
        if !e.frozen() {
            let r = rate(e).unwrap_or(MAX_EDGE);
            e.freeze(r.clamp(1, MAX_EDGE));
        }
    }
    let c = |k: usize| edges[k].count();
    Decision::Forced {
        nu: c(0).max(c(2)).max(1),
        nv: c(1).max(c(3)).max(1),
        eye,
    }
}

/// The last step of a split/dice decision once every edge is frozen (shared by
/// patches and [`super::qprim`] pieces): the grid takes the largest interior rate
/// of its rows (`row_len`) and columns (`col_len`) and at least the frozen edges'
/// segment `counts` (edges 0, 2 along u; 1, 3 along v); a grid over `max_grid`
/// micropolygons splits across its longer direction, and so does one whose
/// micropolygons would differ a lot in size (rows or columns of very different
/// lengths).
pub fn dice_or_split(
    row_len: &[u32; 4],
    col_len: &[u32; 4],
    counts: [u32; 4],
    max_grid: u32,
) -> Decision {
    let longest = |l: &[u32; 4]| *l.iter().max().expect("four");
    let nu = longest(row_len).max(counts[0]).max(counts[2]).max(1);
    let nv = longest(col_len).max(counts[1]).max(counts[3]).max(1);
    if u64::from(nu) * u64::from(nv) > u64::from(max_grid) {
        let dir = if nu >= nv { Dir::S } else { Dir::T };
        return Decision::Split { dir, eye: false };
    }
    let uneven = |l: &[u32; 4]| {
        let (mn, mx) = (*l.iter().min().expect("four"), longest(l));
        mx > 8 && mx > 4 * mn
    };
    if nu * nv > 16 {
        if uneven(row_len) && nv > 1 {
            return Decision::Split {
                dir: Dir::T,
                eye: false,
            };
        }
        if uneven(col_len) && nu > 1 {
            return Decision::Split {
                dir: Dir::S,
                eye: false,
            };
        }
    }
    Decision::Dice { nu, nv }
}

/// Raster bound of the points grown by `grow` (everything within that distance of
/// their convex hull), if all of it lies in front of the eye plane. Grown, the bound
/// is that of the corners of the points' bounding box grown by `grow`.
pub fn hull_bound(view: &View, pts: &[Vec3], grow: f32) -> Option<Bound> {
    let mut b = Bound {
        x0: f64::INFINITY,
        y0: f64::INFINITY,
        x1: f64::NEG_INFINITY,
        y1: f64::NEG_INFINITY,
        zmin: f32::INFINITY,
    };
    for_hull(view, pts, grow, |p, d| {
        let (x, y) = view.proj.camera_to_raster(p);
        b.x0 = b.x0.min(x);
        b.x1 = b.x1.max(x);
        b.y0 = b.y0.min(y);
        b.y1 = b.y1.max(y);
        b.zmin = b.zmin.min(d);
    })?;
    Some(b)
}

/// `(y0, y1)` of [`hull_bound`], the same bits, without the rest: binning pieces
/// by strip needs their rows only, and the x of every point is half the
/// projection's divisions.
pub fn hull_rows(view: &View, pts: &[Vec3], grow: f32) -> Option<(f64, f64)> {
    let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
    for_hull(view, pts, grow, |p, _| {
        let y = view.proj.camera_to_raster(p).1;
        y0 = y0.min(y);
        y1 = y1.max(y);
    })?;
    Some((y0, y1))
}

/// Calls `f(p, depth)` for the points [`hull_bound`] bounds, in order (the
/// corners of the grown box when `grow` > 0); `None` at the first reaching the
/// eye plane. Not recursive (the grown case picks its points first), so that it
/// and `f` inline into both callers: recursive, it took 50 % more instructions.
#[inline(always)]
fn for_hull(view: &View, pts: &[Vec3], grow: f32, mut f: impl FnMut(Vec3, f32)) -> Option<()> {
    let corners: [Vec3; 8];
    let pts = if grow > 0.0 {
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for &p in pts {
            lo = lo.min(p);
            hi = hi.max(p);
        }
        let (lo, hi) = (lo - Vec3::splat(grow), hi + Vec3::splat(grow));
        corners = std::array::from_fn(|k| {
            Vec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            )
        });
        &corners[..]
    } else {
        pts
    };
    for &p in pts {
        let d = -p.z;
        if d.is_nan() || d < view.eye_d {
            return None;
        }
        f(p, d);
    }
    Some(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A piece still spanning the eye plane at the eye-split limit is diced (at
    /// most MAX_EDGE² micropolygons, every edge frozen), not dropped; one with a
    /// non-finite point is culled.
    #[test]
    fn pieces_at_the_eye_split_limit_are_diced() {
        let proj = crate::camera::Camera {
            eye: Vec3::ZERO,
            look_at: Vec3::new(0.0, 0.0, -1.0),
            up: Vec3::Y,
            fov_y: 60.0,
            near: 0.1,
            far: 100.0,
            view: None,
        }
        .projection(64, 48);
        let view = View {
            proj: &proj,
            eye_d: eye_depth(&proj),
        };
        let frustum = Frustum::new(&proj, 0.0, 0.0, 64.0, 48.0);
        // A floor just under the eye, from behind it to in front of it (camera space).
        let mut cp = [Vec3::ZERO; 16];
        for v in 0..4 {
            for u in 0..4 {
                cp[4 * v + u] = Vec3::new(u as f32 - 1.5, -0.01, 1.0 - v as f32);
            }
        }
        let mut p = Prim::new(BezierPatch { cp }, 0);
        assert!(matches!(
            p.decide(&view, 1.0, 0.0, &frustum, 256),
            Decision::Split { eye: true, .. }
        ));
        p.eyesplits = EYE_SPLIT_LIMIT;
        match p.decide(&view, 1.0, 0.0, &frustum, 256) {
            Decision::Forced { nu, nv, eye: true } => {
                assert!((1..=MAX_EDGE).contains(&nu) && (1..=MAX_EDGE).contains(&nv));
                assert!(p.edges.iter().all(|e| e.frozen));
            }
            d => panic!("{d:?}"),
        }
        cp[5].x = f32::NAN;
        let mut p = Prim::new(BezierPatch { cp }, 0);
        assert_eq!(p.decide(&view, 1.0, 0.0, &frustum, 256), Decision::Cull);
    }

    #[test]
    fn reversed_edges_freeze_to_the_same_vertices() {
        let cp = [
            Vec3::new(0.0, 0.0, -3.0),
            Vec3::new(0.3, 0.1, -3.1),
            Vec3::new(0.7, -0.2, -2.9),
            Vec3::new(1.0, 0.05, -3.0),
        ];
        let mut a = Edge::side(cp, 0);
        let mut b = Edge::side([cp[3], cp[2], cp[1], cp[0]], 2);
        a.freeze(7);
        b.freeze(7);
        for q in 0..=7 {
            assert_eq!(a.vertex(q), b.vertex(7 - q));
            // The side parameter (canonical direction) agrees too.
            let x = |e: &Edge, q: u32| e.param(q).side.map(|(_, x)| x.to_bits());
            assert_eq!(x(&a, q), x(&b, 7 - q));
        }
        // Cutting both at their middle vertex yields pieces with matching vertices.
        let (a1, a2, ma, _) = a.split();
        let (b1, b2, mb, _) = b.split();
        assert_eq!(a.vertex(a1.count()), ma);
        let all_a: Vec<Vec3> = (0..=a1.count())
            .map(|q| a1.vertex(q))
            .chain((1..=a2.count()).map(|q| a2.vertex(q)))
            .collect();
        let mut all_b: Vec<Vec3> = (0..=b1.count())
            .map(|q| b1.vertex(q))
            .chain((1..=b2.count()).map(|q| b2.vertex(q)))
            .collect();
        all_b.reverse();
        assert_eq!(all_a, all_b);
        let params = |e1: &Edge, e2: &Edge| -> Vec<u32> {
            (0..=e1.count())
                .map(|q| e1.param(q).side.unwrap().1.to_bits())
                .chain((1..=e2.count()).map(|q| e2.param(q).side.unwrap().1.to_bits()))
                .collect()
        };
        let mut pb = params(&b1, &b2);
        pb.reverse();
        assert_eq!(params(&a1, &a2), pb);
        let _ = mb;
        // Unfrozen edges cut at bitwise-identical midpoints.
        let (_, _, m1, p1) = Edge::side(cp, 0).split();
        let (_, _, m2, p2) = Edge::side([cp[3], cp[2], cp[1], cp[0]], 2).split();
        assert_eq!(p1.side.map(|s| s.1), p2.side.map(|s| s.1));
        assert_eq!(m1, m2);
    }
}
