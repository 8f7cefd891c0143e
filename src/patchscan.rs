//! Lane–Carpenter subdivision of bicubic patches, lazily, as a scan line moves down
//! the image (Lane, Carpenter, Whitted & Blinn, "Scan line methods for displaying
//! parametrically defined surfaces", CACM 23(1), 1980; Foley et al. §15.9,
//! Fig. 15.54).
//!
//! Patches wait in a *patch table* keyed by the y-min of their projected control
//! hull (the convex hull bounds the patch). [`PatchScan::advance`] moves the scan to
//! a new y: every piece the scan has reached is taken out; a piece flat enough in
//! screen space becomes a quadrilateral for the polygon table, the others are split
//! by de Casteljau in the direction(s) that fail, and each half goes back to the
//! table (to be taken out at once if the scan already touches it). Pieces entirely
//! outside the region being rendered are dropped, so only the pieces near the
//! current scan line are ever resident.
//!
//! # No cracks
//!
//! Neighbouring pieces subdivided to different depths meet in T-junctions: the
//! coarse side draws the chord of the shared edge, the fine side has extra vertices
//! on the edge. Following Clark and Lane–Carpenter, once an edge curve is flat it is
//! treated as its chord from then on: every vertex that finer pieces create on it is
//! put *on the chord* (at its parameter), so both sides describe the same straight
//! line. This is consistent across neighbours because every decision is a function
//! of the edge alone:
//!
//! * an edge's control points are the same bits on both sides (shared boundary
//!   control points, and de Casteljau halving at midpoints `(a+b)·½` is symmetric);
//! * the flatness test of an edge ([`edge_flat`]) puts the edge in a canonical order
//!   first, so both sides get the same answer;
//! * pieces only split intervals they have tested, so both sides meet the same
//!   coarsest flat interval, and the chord's end points are the pieces' final corner
//!   positions, which both sides computed identically (by induction from the patch
//!   corners, which are shared control points);
//! * a point on a chord is computed from the chord's canonically ordered ends with
//!   an exact dyadic parameter, the same arithmetic from both sides.
//!
//! All of this is done in f64 camera space, so the only gap left at a T-junction is
//! f64 rounding: around 10⁻¹³ pixels, far below the 2⁻²⁴-pixel spacing of sample
//! positions.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use glam::{DVec2, DVec3};

use crate::camera::Projection;
pub use crate::caps::Caps;
use crate::geometry::bicubic::BezierPatch;

/// Deepest subdivision in each direction (pieces 2⁻²⁰ of the patch).
pub const MAX_DEPTH: u8 = 20;

/// Deepest subdivision, in each direction, of a piece that reaches in front of the
/// near plane (it has no raster flatness to test). Such pieces are emitted as
/// quads and the triangle table clips them at the near plane. Splitting them to
/// [`MAX_DEPTH`] followed the curve where the surface crosses the near plane down
/// to 2⁻²⁰ of the patch: with the eye inside the teapot at a 179.9° field of view
/// (nothing culled by the frustum's sides) that was millions of pieces and
/// gigabytes (tests/stress_camera.rs). At 2⁻¹⁰ a piece of a unit patch departs from
/// its quad by about 10⁻⁶ units, a small fraction of a pixel at the near plane.
pub const MAX_NEAR_DEPTH: u8 = 10;

/// Smallest flatness tolerance used, pixels: a smaller setting is clamped to it
/// (and the render warns). Pieces per patch grow as 1/√tol in each direction, so
/// `flatness = 1e-6` asked for ~700× more pieces per side than the default and
/// exhausted memory; at 1/20 px the chords are already far below a sample spacing
/// at any legal sample count's visible precision.
pub const MIN_FLATNESS: f32 = 0.05;

/// A bicubic Bézier patch in camera space, f64, control points `cp[4v + u]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DPatch {
    pub cp: [DVec3; 16],
}

#[inline]
fn mid(a: DVec3, b: DVec3) -> DVec3 {
    (a + b) * 0.5
}

/// de Casteljau halving of one cubic: (left, right), sharing the middle point.
#[inline]
fn split_curve(p: [DVec3; 4]) -> ([DVec3; 4], [DVec3; 4]) {
    let p01 = mid(p[0], p[1]);
    let p12 = mid(p[1], p[2]);
    let p23 = mid(p[2], p[3]);
    let a = mid(p01, p12);
    let b = mid(p12, p23);
    let m = mid(a, b);
    ([p[0], p01, a, m], [m, b, p23, p[3]])
}

impl DPatch {
    /// Halves in s (u): (left, right).
    pub fn split_s(&self) -> (DPatch, DPatch) {
        let mut l = [DVec3::ZERO; 16];
        let mut r = [DVec3::ZERO; 16];
        for v in 0..4 {
            let row = [
                self.cp[4 * v],
                self.cp[4 * v + 1],
                self.cp[4 * v + 2],
                self.cp[4 * v + 3],
            ];
            let (a, b) = split_curve(row);
            l[4 * v..4 * v + 4].copy_from_slice(&a);
            r[4 * v..4 * v + 4].copy_from_slice(&b);
        }
        (DPatch { cp: l }, DPatch { cp: r })
    }

    /// Halves in t (v): (bottom, top).
    pub fn split_t(&self) -> (DPatch, DPatch) {
        let mut l = [DVec3::ZERO; 16];
        let mut r = [DVec3::ZERO; 16];
        for u in 0..4 {
            let col = [self.cp[u], self.cp[4 + u], self.cp[8 + u], self.cp[12 + u]];
            let (a, b) = split_curve(col);
            for k in 0..4 {
                l[4 * k + u] = a[k];
                r[4 * k + u] = b[k];
            }
        }
        (DPatch { cp: l }, DPatch { cp: r })
    }

    /// The surface point at (s, t), in f64 (Bernstein form).
    pub fn eval(&self, s: f64, t: f64) -> DVec3 {
        let b = |x: f64| {
            let y = 1.0 - x;
            [y * y * y, 3.0 * y * y * x, 3.0 * y * x * x, x * x * x]
        };
        let (bs, bt) = (b(s), b(t));
        let mut acc = DVec3::ZERO;
        for v in 0..4 {
            for u in 0..4 {
                acc += self.cp[4 * v + u] * (bs[u] * bt[v]);
            }
        }
        acc
    }

    /// Control points of edge `e` (0 bottom t=0, 1 right s=1, 2 top t=1, 3 left
    /// s=0), each in increasing parameter order.
    fn edge(&self, e: usize) -> [DVec3; 4] {
        let c = &self.cp;
        match e {
            0 => [c[0], c[1], c[2], c[3]],
            1 => [c[3], c[7], c[11], c[15]],
            2 => [c[12], c[13], c[14], c[15]],
            _ => [c[0], c[4], c[8], c[12]],
        }
    }
}

/// The control points of each edge, as [`DPatch::edge`] orders them.
const EDGE_POINTS: [[usize; 4]; 4] = [
    [0, 1, 2, 3],
    [3, 7, 11, 15],
    [12, 13, 14, 15],
    [0, 4, 8, 12],
];

/// A flat edge, from then on treated as the segment between the corner positions
/// `a` (at parameter `pa`) and `b` (at `pb`) along the edge's own parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Chord {
    a: DVec3,
    b: DVec3,
    pa: f64,
    pb: f64,
}

impl Chord {
    /// The point of the chord at parameter `u` ∈ [pa, pb], computed from the
    /// lexicographically smaller end so that both neighbours (who may see the edge
    /// reversed) get the same bits. `(u − pa)/(pb − pa)` is exact for the dyadic
    /// parameters subdivision produces.
    fn point(&self, u: f64) -> DVec3 {
        let len = self.pb - self.pa;
        if lex_less(self.a, self.b) {
            self.a + (self.b - self.a) * ((u - self.pa) / len)
        } else {
            self.b + (self.a - self.b) * ((self.pb - u) / len)
        }
    }
}

fn lex_less(a: DVec3, b: DVec3) -> bool {
    (a.x, a.y, a.z) < (b.x, b.y, b.z)
}

/// A piece of a patch: its control net, parameter rectangle, final corner
/// positions and the chords its edges lie on.
#[derive(Clone, Debug)]
struct Piece {
    cp: DPatch,
    /// Parameter rectangle [s0, s1] × [t0, t1] in the source patch.
    s: [f64; 2],
    t: [f64; 2],
    /// Corner positions (camera space) as drawn: (s0,t0), (s1,t0), (s1,t1), (s0,t1).
    corner: [DVec3; 4],
    /// Per edge (0 bottom, 1 right, 2 top, 3 left): the chord it lies on, once flat.
    chord: [Option<Chord>; 4],
    patch: u32,
    depth: [u8; 2],
    /// Raster y range of the control hull (−∞..∞ when it cannot be projected).
    ymin: f64,
    ymax: f64,
    /// The control points' raster positions, once [`PatchScan::push`] has
    /// projected them (`None` before, or when one cannot be projected): the
    /// flatness tests read them instead of projecting the points again.
    raster: Option<[DVec2; 16]>,
}

/// A flat piece, ready for the polygon table: a quadrilateral in camera space with
/// the surface parameters of its corners, counter-clockwise as
/// (s0,t0), (s1,t0), (s1,t1), (s0,t1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quad {
    pub p: [DVec3; 4],
    pub st: [DVec2; 4],
    pub patch: u32,
    /// A key unique to this piece within the render (patch, s0, t0), stable
    /// whichever strip produces it: hiders use it to break exact depth ties the same
    /// way everywhere.
    pub key: u64,
}

/// Counters for `--stats`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PatchStats {
    pub splits: u64,
    pub culled: u64,
    pub quads: u64,
    /// Pieces at the depth limit emitted without passing the flatness test.
    pub forced: u64,
    /// Pieces emitted unflat because a [`Caps`] bound was reached (see
    /// [`crate::caps`]).
    pub capped: u64,
    /// Unflat pieces (forced or capped) left out once [`Caps::forced_area`] was
    /// spent.
    pub dropped: u64,
}

/// Heap entry: the piece with the smallest y-min first (ties by insertion order,
/// for determinism).
struct Entry {
    ymin: f64,
    seq: u64,
    piece: Box<Piece>,
}

impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        // BinaryHeap is a max-heap: reverse.
        o.ymin.total_cmp(&self.ymin).then(o.seq.cmp(&self.seq))
    }
}

/// The patch table and the scan's position in it.
pub struct PatchScan<'a> {
    proj: &'a Projection,
    tol: f64,
    /// Raster region that matters: pieces entirely outside are dropped.
    region: [f64; 4],
    heap: BinaryHeap<Entry>,
    /// Whole patches found flat when added, as (y-min, seq, quad): they are
    /// emitted in the same (y-min, seq) order as the heap's pieces, as if they
    /// had been filed there, without building a piece (control net, chords and
    /// raster points: ~1 KB) for each. Most patches are such once a model has
    /// many small ones: at 32 768 teapot patches, boxing and moving those pieces
    /// was a twentieth of the whole render (docs/benchmarks.md, "Scaling").
    ready: Vec<(f64, u64, Quad)>,
    /// `ready[..ready_next]` has been emitted; `ready` is in order when
    /// `ready_sorted`.
    ready_next: usize,
    ready_sorted: bool,
    seq: u64,
    caps: Caps,
    /// Raster area charged by unflat pieces so far (see [`Caps::forced_area`]).
    unflat_area: f64,
    /// Splits made per patch id (only patches that have split).
    splits_of: std::collections::HashMap<u32, u64>,
    pub stats: PatchStats,
}

impl<'a> PatchScan<'a> {
    /// A patch table for `patches` (camera space, with their ids) restricted to the
    /// raster region `[x0, x1) × [y0, y1)`, flatness tolerance `tol` pixels
    /// (at least [`MIN_FLATNESS`]), with the work bounds of [`Caps::for_region`].
    pub fn new(proj: &'a Projection, tol: f64, region: [f64; 4]) -> Self {
        PatchScan {
            proj,
            tol: tol.max(f64::from(MIN_FLATNESS)),
            region,
            heap: BinaryHeap::new(),
            ready: Vec::new(),
            ready_next: 0,
            ready_sorted: true,
            seq: 0,
            caps: Caps::for_region(region),
            unflat_area: 0.0,
            splits_of: std::collections::HashMap::new(),
            stats: PatchStats::default(),
        }
    }

    /// Replaces the work bounds (tests use small ones).
    pub fn with_caps(mut self, caps: Caps) -> Self {
        self.caps = caps;
        self
    }

    /// Has a work bound been reached for splitting a piece of `patch`?
    fn capped(&self, patch: u32) -> bool {
        self.stats.splits >= self.caps.per_strip
            || self.pending() >= self.caps.pending
            || self.splits_of.get(&patch).copied().unwrap_or(0) >= self.caps.per_prim
    }

    /// Adds a patch (camera space) to the table.
    pub fn add(&mut self, cp: DPatch, patch: u32) {
        let c = &cp.cp;
        let corner = [c[0], c[3], c[15], c[12]];
        let Some(place) = self.place(&cp, &corner) else {
            self.stats.culled += 1;
            return;
        };
        if let Some(r) = &place.raster {
            if piece_flatness(r, self.tol) == (true, true) {
                // What `process` would emit for it at once.
                self.seq += 1;
                let quad = whole_quad(corner, patch);
                self.ready.push((place.ymin, self.seq, quad));
                self.ready_sorted = false;
                return;
            }
        }
        let piece = Piece {
            cp,
            s: [0.0, 1.0],
            t: [0.0, 1.0],
            corner,
            chord: [None; 4],
            patch,
            depth: [0, 0],
            ymin: place.ymin,
            ymax: place.ymax,
            raster: place.raster,
        };
        self.file(piece);
    }

    /// Pieces still waiting.
    pub fn pending(&self) -> usize {
        self.heap.len() + self.ready.len() - self.ready_next
    }

    /// Projects a camera-space point to raster, if it is at least half the near
    /// distance in front of the eye (as in Reyes). The hiders clip at the near plane
    /// itself; requiring projection only this far lets a piece that crosses the
    /// near plane become projectable once it is smaller than near/2 — pieces that
    /// still cannot be projected then span from d < near/2 to d ≥ near and so are
    /// larger than near/2, which only a few can be. (With the near plane itself as
    /// the limit, every piece crossing it inside the view was split to the depth
    /// limit: tens of thousands per level for a patch passing through the eye.)
    #[inline]
    fn raster(&self, p: DVec3) -> Option<DVec2> {
        let d = -p.z;
        if d.is_nan() || d < 0.5 * f64::from(self.proj.near) {
            return None;
        }
        let (x, y) = self.proj.camera_to_raster_f64(p);
        Some(DVec2::new(x, y))
    }

    /// Files a piece in the table, or drops it if it cannot be visible in the region.
    ///
    /// The bound is that of the control hull *and* the drawn corners: a corner snapped
    /// onto a chord can lie up to tol/2 outside the piece's own hull (it is on the
    /// chord, not on the curve), and every vertex the piece's descendants draw lies in
    /// the convex hull of the two (their control points are in this hull, their
    /// snapped vertices on chords between these corners). Bounding the hull alone
    /// culled pieces whose drawn quad still reached into the region, leaving holes.
    fn push(&mut self, mut piece: Piece) {
        let Some(place) = self.place(&piece.cp, &piece.corner) else {
            self.stats.culled += 1;
            return;
        };
        (piece.ymin, piece.ymax, piece.raster) = (place.ymin, place.ymax, place.raster);
        self.file(piece);
    }

    /// Where a piece with net `cp` and drawn corners `corner` goes: `None` if it
    /// cannot be visible in the region (see [`push`](Self::push)).
    fn place(&self, cp: &DPatch, corner: &[DVec3; 4]) -> Option<Place> {
        let near = f64::from(self.proj.near);
        let far = f64::from(self.proj.far);
        let mut pts = [DVec3::ZERO; 20];
        pts[..16].copy_from_slice(&cp.cp);
        pts[16..].copy_from_slice(corner);
        if pts.iter().all(|p| -p.z < near) || pts.iter().all(|p| -p.z > far) {
            return None;
        }
        let mut r = [DVec2::ZERO; 20];
        let mut projected = true;
        for (q, &p) in r.iter_mut().zip(&pts) {
            match self.raster(p) {
                Some(x) => *q = x,
                None => {
                    projected = false;
                    break;
                }
            }
        }
        if projected {
            let (mut x0, mut y0, mut x1, mut y1) = (
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            );
            for q in &r {
                x0 = x0.min(q.x);
                x1 = x1.max(q.x);
                y0 = y0.min(q.y);
                y1 = y1.max(q.y);
            }
            let [rx0, ry0, rx1, ry1] = self.region;
            if x1 < rx0 || x0 >= rx1 || y1 < ry0 || y0 >= ry1 {
                return None;
            }
            let mut raster = [DVec2::ZERO; 16];
            raster.copy_from_slice(&r[..16]);
            Some(Place {
                ymin: y0,
                ymax: y1,
                raster: Some(raster),
            })
        } else {
            // Crosses the near plane: cull against the side planes of the view
            // in camera space, else keep it at the top of the table.
            if self.outside_sides(&pts) {
                return None;
            }
            Some(Place {
                ymin: f64::NEG_INFINITY,
                ymax: f64::INFINITY,
                raster: None,
            })
        }
    }

    /// Puts a placed piece in the heap.
    fn file(&mut self, piece: Piece) {
        self.seq += 1;
        self.heap.push(Entry {
            ymin: piece.ymin,
            seq: self.seq,
            piece: Box::new(piece),
        });
    }

    /// Is the hull wholly beyond one of the four side planes of the region's view
    /// pyramid (tested on the raster mapping, which is linear in x/d and y/d)?
    fn outside_sides(&self, c: &[DVec3]) -> bool {
        let [rx0, ry0, rx1, ry1] = self.region;
        // Raster x = cx + k·x/d > rx1  ⇔  cx·d + k·x − rx1·d > 0 for d > 0; the
        // expression is linear in the point, so it is valid for points behind the
        // eye too (where it describes the mirrored half of the plane). Use the
        // homogeneous form and require every point on the outside.
        let lin = |p: &DVec3| {
            let w = self.proj.w(*p);
            let (hx, hy) = self.proj.raster_homogeneous(*p);
            [hx - rx1 * w, rx0 * w - hx, hy - ry1 * w, ry0 * w - hy]
        };
        // (Points behind the eye count too: the four half-spaces through the eye
        // meet in the view pyramid and its mirror image, so a hull wholly outside
        // one of them misses the visible pyramid. Requiring d > 0 kept every piece
        // that crosses the eye plane, and a patch through the eye split without
        // end.)
        (0..4).any(|k| c.iter().all(|p| lin(p)[k] > 0.0))
    }

    /// Moves the scan line to raster `y`: processes every piece whose y-min is at or
    /// above `y`, emitting flat ones into `out`.
    pub fn advance(&mut self, y: f64, out: &mut Vec<Quad>) {
        if !self.ready_sorted {
            self.ready.drain(..self.ready_next);
            self.ready_next = 0;
            // Stable and fast on runs: patches mostly come in y order.
            (self.ready).sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            self.ready_sorted = true;
        }
        loop {
            // The next in (y-min, seq) order of the heap's top and the ready list.
            let heap = self.heap.peek().map(|e| (e.ymin, e.seq));
            let ready = self.ready.get(self.ready_next).map(|r| (r.0, r.1));
            let from_ready = match (heap, ready) {
                (_, Some(r)) if r.0 > y => match heap {
                    Some(h) if h.0 <= y => false,
                    _ => break,
                },
                (Some(h), Some(r)) => h.0.total_cmp(&r.0).then(h.1.cmp(&r.1)).is_gt(),
                (None, Some(_)) => true,
                (Some(h), None) if h.0 <= y => false,
                _ => break,
            };
            if from_ready {
                let quad = self.ready[self.ready_next].2;
                self.ready_next += 1;
                self.stats.quads += 1;
                out.push(quad);
            } else {
                let piece = *self.heap.pop().expect("peeked").piece;
                self.process(piece, out);
            }
        }
        if self.ready_next == self.ready.len() {
            self.ready.clear();
            self.ready_next = 0;
        }
    }

    /// Processes everything left (the scan reaches the bottom).
    pub fn finish(&mut self, out: &mut Vec<Quad>) {
        self.advance(f64::INFINITY, out);
    }

    fn process(&mut self, mut p: Piece, out: &mut Vec<Quad>) {
        // Projected by `push` (the same function of the same points).
        let raster = p.raster;
        let (s_flat, t_flat) = match &raster {
            Some(r) => piece_flatness(r, self.tol),
            None => (false, false),
        };
        if s_flat && t_flat {
            self.emit(&p, out);
            return;
        }
        // Which direction to split: the failing one(s); for pieces that cannot be
        // projected, the longer one in camera space.
        let (split_s, split_t) = match raster {
            Some(_) => (
                !s_flat && p.depth[0] < MAX_DEPTH,
                !t_flat && p.depth[1] < MAX_DEPTH,
            ),
            None => {
                let c = &p.cp.cp;
                let ls = (c[3] - c[0]).length() + (c[15] - c[12]).length();
                let lt = (c[12] - c[0]).length() + (c[15] - c[3]).length();
                let lim = MAX_NEAR_DEPTH;
                let s = (ls >= lt && p.depth[0] < lim) || p.depth[1] >= lim;
                (s && p.depth[0] < lim, !s && p.depth[1] < lim)
            }
        };
        if !split_s && !split_t {
            // At the depth limit in the failing direction(s): draw it as it is.
            self.stats.forced += 1;
            self.emit_unflat(&p, out);
            return;
        }
        if self.capped(p.patch) {
            self.stats.capped += 1;
            self.emit_unflat(&p, out);
            return;
        }
        *self.splits_of.entry(p.patch).or_insert(0) += 1 + u64::from(split_s && split_t);
        // Edges about to be split are tested first, so that a flat one becomes a
        // chord before any vertex is put on it.
        if split_s {
            self.mark_flat_edge(&mut p, 0);
            self.mark_flat_edge(&mut p, 2);
        }
        if split_t {
            self.mark_flat_edge(&mut p, 1);
            self.mark_flat_edge(&mut p, 3);
        }
        self.stats.splits += 1;
        let halves = if split_s {
            split_piece_s(&p)
        } else {
            split_piece_t(&p)
        };
        for mut h in halves {
            if split_s && split_t {
                // Split the halves in t too (both directions failed).
                if h.depth[1] < MAX_DEPTH {
                    self.mark_flat_edge(&mut h, 1);
                    self.mark_flat_edge(&mut h, 3);
                    self.stats.splits += 1;
                    for q in split_piece_t(&h) {
                        self.push(q);
                    }
                    continue;
                }
            }
            self.push(h);
        }
    }

    /// Gives edge `e` of `p` its chord if it has none and is flat now.
    fn mark_flat_edge(&self, p: &mut Piece, e: usize) {
        if p.chord[e].is_some() {
            return;
        }
        let r = match p.raster {
            Some(r) => EDGE_POINTS[e].map(|i| r[i]),
            None => {
                let pts = p.cp.edge(e);
                let mut r = [DVec2::ZERO; 4];
                for (q, &x) in r.iter_mut().zip(&pts) {
                    match self.raster(x) {
                        Some(x) => *q = x,
                        None => return,
                    }
                }
                r
            }
        };
        if edge_flat(r, self.tol) {
            let (pa, pb) = if e == 0 || e == 2 {
                (p.s[0], p.s[1])
            } else {
                (p.t[0], p.t[1])
            };
            let (a, b) = match e {
                0 => (p.corner[0], p.corner[1]),
                1 => (p.corner[1], p.corner[2]),
                2 => (p.corner[3], p.corner[2]),
                _ => (p.corner[0], p.corner[3]),
            };
            p.chord[e] = Some(Chord { a, b, pa, pb });
        }
    }

    /// Emits a piece that is not flat, within [`Caps::forced_area`]: its raster
    /// bound's area within the region (all of the region when a corner cannot be
    /// projected) is charged, and once the budget is spent such pieces are left
    /// out (counted in [`PatchStats::dropped`]).
    fn emit_unflat(&mut self, p: &Piece, out: &mut Vec<Quad>) {
        let [rx0, ry0, rx1, ry1] = self.region;
        let region_area = (rx1 - rx0) * (ry1 - ry0);
        let area = match p
            .corner
            .iter()
            .map(|&c| self.raster(c))
            .collect::<Option<Vec<_>>>()
        {
            Some(r) => {
                let (mut x0, mut y0, mut x1, mut y1) = (rx1, ry1, rx0, ry0);
                for q in &r {
                    (x0, y0, x1, y1) = (x0.min(q.x), y0.min(q.y), x1.max(q.x), y1.max(q.y));
                }
                ((x1.min(rx1) - x0.max(rx0)).max(0.0) + 1.0)
                    * ((y1.min(ry1) - y0.max(ry0)).max(0.0) + 1.0)
            }
            None => region_area,
        };
        if self.unflat_area + area > self.caps.forced_area {
            self.stats.dropped += 1;
            return;
        }
        self.unflat_area += area;
        self.emit(p, out);
    }

    fn emit(&mut self, p: &Piece, out: &mut Vec<Quad>) {
        self.stats.quads += 1;
        out.push(quad(p.corner, p.s, p.t, p.patch));
    }
}

/// Where [`PatchScan::place`] files a piece.
struct Place {
    ymin: f64,
    ymax: f64,
    raster: Option<[DVec2; 16]>,
}

/// The quad of a flat piece: corners `corner`, parameter rectangle `s` × `t`.
fn quad(corner: [DVec3; 4], s: [f64; 2], t: [f64; 2], patch: u32) -> Quad {
    let st = [
        DVec2::new(s[0], t[0]),
        DVec2::new(s[1], t[0]),
        DVec2::new(s[1], t[1]),
        DVec2::new(s[0], t[1]),
    ];
    let q = |v: f64| (v * f64::from(1u32 << MAX_DEPTH)) as u64;
    let key = (u64::from(patch) << 42) | (q(s[0]) << 21) | q(t[0]);
    Quad {
        p: corner,
        st,
        patch,
        key,
    }
}

/// The quad of a whole patch.
fn whole_quad(corner: [DVec3; 4], patch: u32) -> Quad {
    quad(corner, [0.0, 1.0], [0.0, 1.0], patch)
}

/// Largest squared deviation of a cubic's interior control points from the
/// uniform positions on its chord, with the ends in canonical (lexicographic)
/// order so that the value does not depend on the curve's direction.
fn uniform_dev_sq(p: [DVec2; 4]) -> f64 {
    let rev = (p[3].x, p[3].y) < (p[0].x, p[0].y);
    let [a, p1, p2, b] = if rev { [p[3], p[2], p[1], p[0]] } else { p };
    // Relative to the canonical first end: the same bits from both sides.
    let (p1, p2, b) = (p1 - a, p2 - a, b - a);
    let q1 = b / 3.0;
    let q2 = b * (2.0 / 3.0);
    (p1 - q1).length_squared().max((p2 - q2).length_squared())
}

/// Is a projected edge flat: interior control points within tol/2 of their uniform
/// positions on the chord (the per-row criterion of `geometry::bicubic::flatness_2d`,
/// which bounds the *pointwise* distance of the curve from the chord's uniform
/// parameterisation, so snapping vertices to the chord moves them at most tol/2).
pub fn edge_flat(p: [DVec2; 4], tol: f64) -> bool {
    uniform_dev_sq(p) <= 0.25 * tol * tol
}

/// (s flat, t flat) for a projected net: every row (resp. column) passes
/// [`edge_flat`]. Then the patch lies within `tol` of the bilinear quad of its
/// corners at every (s, t) (see `geometry::bicubic::flatness_2d`), and its boundary
/// edges are flat by the very test the neighbours apply.
fn piece_flatness(r: &[DVec2], tol: f64) -> (bool, bool) {
    let lim = 0.25 * tol * tol;
    let mut s_flat = true;
    let mut t_flat = true;
    for k in 0..4 {
        s_flat &= uniform_dev_sq([r[4 * k], r[4 * k + 1], r[4 * k + 2], r[4 * k + 3]]) <= lim;
        t_flat &= uniform_dev_sq([r[k], r[4 + k], r[8 + k], r[12 + k]]) <= lim;
    }
    (s_flat, t_flat)
}

/// Position of a new vertex on edge `e` at parameter `u`: on the chord when the
/// edge has one, else the true curve point `curve_mid` (the split's shared control
/// point).
fn edge_vertex(p: &Piece, e: usize, u: f64, curve_mid: DVec3) -> DVec3 {
    match p.chord[e] {
        Some(c) => c.point(u),
        None => curve_mid,
    }
}

fn split_piece_s(p: &Piece) -> [Piece; 2] {
    let (l, r) = p.cp.split_s();
    let m = 0.5 * (p.s[0] + p.s[1]);
    let mb = edge_vertex(p, 0, m, l.cp[3]);
    let mt = edge_vertex(p, 2, m, l.cp[15]);
    let depth = [p.depth[0] + 1, p.depth[1]];
    let left = Piece {
        cp: l,
        s: [p.s[0], m],
        t: p.t,
        corner: [p.corner[0], mb, mt, p.corner[3]],
        chord: [p.chord[0], None, p.chord[2], p.chord[3]],
        patch: p.patch,
        depth,
        ymin: 0.0,
        ymax: 0.0,
        raster: None,
    };
    let right = Piece {
        cp: r,
        s: [m, p.s[1]],
        t: p.t,
        corner: [mb, p.corner[1], p.corner[2], mt],
        chord: [p.chord[0], p.chord[1], p.chord[2], None],
        patch: p.patch,
        depth,
        ymin: 0.0,
        ymax: 0.0,
        raster: None,
    };
    [left, right]
}

fn split_piece_t(p: &Piece) -> [Piece; 2] {
    let (b, t) = p.cp.split_t();
    let m = 0.5 * (p.t[0] + p.t[1]);
    let ml = edge_vertex(p, 3, m, b.cp[12]);
    let mr = edge_vertex(p, 1, m, b.cp[15]);
    let depth = [p.depth[0], p.depth[1] + 1];
    let bottom = Piece {
        cp: b,
        s: p.s,
        t: [p.t[0], m],
        corner: [p.corner[0], p.corner[1], mr, ml],
        chord: [p.chord[0], p.chord[1], None, p.chord[3]],
        patch: p.patch,
        depth,
        ymin: 0.0,
        ymax: 0.0,
        raster: None,
    };
    let top = Piece {
        cp: t,
        s: p.s,
        t: [m, p.t[1]],
        corner: [ml, mr, p.corner[2], p.corner[3]],
        chord: [None, p.chord[1], p.chord[2], p.chord[3]],
        patch: p.patch,
        depth,
        ymin: 0.0,
        ymax: 0.0,
        raster: None,
    };
    [bottom, top]
}

/// A stored (world-space, origin-relative) patch to camera space, in f64.
pub fn to_camera(patch: &BezierPatch, proj: &Projection) -> DPatch {
    let m = proj.stored_to_camera;
    // A plain loop, as in `BezierPatch::transform_about` (`array::map` of the
    // closure was not inlined; every patch of every strip comes through here).
    let mut cp = [DVec3::ZERO; 16];
    for (q, p) in cp.iter_mut().zip(&patch.cp) {
        *q = m.transform_point3(p.as_dvec3());
    }
    DPatch { cp }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use glam::Vec3;

    fn cam(eye: Vec3, look: Vec3) -> Projection {
        Camera {
            eye,
            look_at: look,
            up: Vec3::Y,
            fov_y: 50.0,
            near: 0.01,
            far: 100.0,
            view: None,
        }
        .projection(320, 240)
    }

    /// Two patches sharing the edge x = 0: a flat one on the left and a strongly
    /// curved one on the right, so they subdivide to very different depths.
    fn pair(bump: f32) -> [BezierPatch; 2] {
        let mut a = [Vec3::ZERO; 16];
        let mut b = [Vec3::ZERO; 16];
        for v in 0..4 {
            for u in 0..4 {
                let y = v as f32 - 1.5;
                // The shared edge (u = 3 of a, u = 0 of b) is curved in z.
                let edge_z = 0.6 * (y * 1.3).sin();
                a[4 * v + u] = Vec3::new(-3.0 + u as f32, y, if u == 3 { edge_z } else { 0.0 });
                let bz = if u == 0 {
                    edge_z
                } else {
                    bump * ((u * 7 + v * 3) % 5) as f32 - bump * 2.0
                };
                b[4 * v + u] = Vec3::new(u as f32, y, bz);
            }
        }
        [BezierPatch { cp: a }, BezierPatch { cp: b }]
    }

    fn quads_of(patches: &[BezierPatch], proj: &Projection, tol: f64) -> Vec<Quad> {
        let mut scan = PatchScan::new(proj, tol, [0.0, 0.0, 320.0, 240.0]);
        for (i, p) in patches.iter().enumerate() {
            scan.add(to_camera(p, proj), i as u32);
        }
        let mut out = Vec::new();
        // Lazily, a few rows at a time, as a scan line would.
        let mut y = -1.0;
        while scan.pending() > 0 {
            scan.advance(y, &mut out);
            y += 3.0;
            if y > 1e4 {
                scan.finish(&mut out);
            }
        }
        out
    }

    /// Distance from point `p` to segment a–b, in raster pixels.
    fn seg_dist(p: DVec2, a: DVec2, b: DVec2) -> f64 {
        let ab = b - a;
        let t = ((p - a).dot(ab) / ab.length_squared().max(1e-300)).clamp(0.0, 1.0);
        (a + ab * t - p).length()
    }

    fn raster(proj: &Projection, p: DVec3) -> DVec2 {
        let (x, y) = proj.camera_to_raster_f64(p);
        DVec2::new(x, y)
    }

    /// The vertices each side puts on the shared edge lie on the other side's
    /// polyline (T-junctions on a common chord), and every vertex both sides have
    /// is the same bits.
    fn check_shared_edge(quads: &[Quad], proj: &Projection) -> (usize, usize) {
        // Side A's edge: patch 0, s = 1; side B's: patch 1, s = 0. Collect the
        // segments (corner pairs) along it, keyed by t.
        let mut sides: [Vec<(f64, f64, DVec3, DVec3)>; 2] = [Vec::new(), Vec::new()];
        for q in quads {
            let s_edge = if q.patch == 0 { 1.0 } else { 0.0 };
            for k in 0..4 {
                let (i, j) = (k, (k + 1) % 4);
                if q.st[i].x == s_edge && q.st[j].x == s_edge {
                    let (ta, tb) = (q.st[i].y, q.st[j].y);
                    let (pa, pb) = if ta < tb {
                        (q.p[i], q.p[j])
                    } else {
                        (q.p[j], q.p[i])
                    };
                    sides[q.patch as usize].push((ta.min(tb), ta.max(tb), pa, pb));
                }
            }
        }
        for s in &mut sides {
            s.sort_by(|a, b| a.0.total_cmp(&b.0));
            // The segments tile [0, 1] exactly.
            assert_eq!(s.first().unwrap().0, 0.0);
            assert_eq!(s.last().unwrap().1, 1.0);
            for w in s.windows(2) {
                assert_eq!(w[0].1, w[1].0);
                assert_eq!(
                    w[0].3, w[1].2,
                    "consecutive segments share their vertex bit for bit"
                );
            }
        }
        for (me, other) in [(0, 1), (1, 0)] {
            for &(t, _, p, _) in &sides[me] {
                // The other side's segment containing t.
                let seg = sides[other].iter().find(|s| s.0 <= t && t <= s.1).unwrap();
                if seg.0 == t {
                    assert_eq!(seg.2, p, "a vertex both sides have is identical");
                } else {
                    let d = seg_dist(raster(proj, p), raster(proj, seg.2), raster(proj, seg.3));
                    assert!(
                        d < 1e-9,
                        "T-junction vertex {d} px off the other side's edge"
                    );
                }
            }
        }
        (sides[0].len(), sides[1].len())
    }

    #[test]
    fn shared_edge_chains_coincide_across_different_depths() {
        let proj = cam(Vec3::new(0.3, 0.5, 6.0), Vec3::ZERO);
        for bump in [0.0, 0.5, 2.0] {
            let patches = pair(bump);
            let quads = quads_of(&patches, &proj, 0.5);
            let (na, nb) = check_shared_edge(&quads, &proj);
            assert!(
                na >= 2 && nb >= 2,
                "both sides subdivided the edge ({na}, {nb})"
            );
        }
    }

    #[test]
    fn flat_pieces_are_within_tolerance_of_the_surface() {
        let proj = cam(Vec3::new(0.3, 0.5, 6.0), Vec3::ZERO);
        let patches = pair(1.0);
        for tol in [2.0, 0.5, 0.1] {
            let quads = quads_of(&patches, &proj, tol);
            let mut worst = 0f64;
            for q in &quads {
                let patch = to_camera(&patches[q.patch as usize], &proj);
                for i in 0..=4 {
                    for j in 0..=4 {
                        let (a, b) = (i as f64 / 4.0, j as f64 / 4.0);
                        let bil = |c: [DVec3; 4]| {
                            (c[0] * (1.0 - a) + c[1] * a) * (1.0 - b)
                                + (c[3] * (1.0 - a) + c[2] * a) * b
                        };
                        let s = q.st[0].x + (q.st[1].x - q.st[0].x) * a;
                        let t = q.st[0].y + (q.st[3].y - q.st[0].y) * b;
                        let truth = eval_d(&patch, s, t);
                        // Compare in raster space: both points projected.
                        let e = (raster(&proj, bil(q.p)) - raster(&proj, truth)).length();
                        worst = worst.max(e);
                    }
                }
            }
            assert!(worst <= tol * 1.05, "tol {tol}: worst {worst}");
        }
    }

    fn eval_d(p: &DPatch, s: f64, t: f64) -> DVec3 {
        p.eval(s, t)
    }

    /// A patch through the eye, with small work bounds: subdivision stops at them
    /// (counted), every bound holds, and what is emitted is still real corners.
    #[test]
    fn work_bounds_stop_subdivision_and_are_counted() {
        let proj = cam(Vec3::ZERO, Vec3::new(0.0, 0.0, -1.0));
        let mut cp = [Vec3::ZERO; 16];
        for v in 0..4 {
            for u in 0..4 {
                // Through the eye, strongly curved so flatness keeps failing.
                let (x, z) = (u as f32 - 1.5, 2.0 - 1.3 * v as f32);
                cp[4 * v + u] = Vec3::new(x, ((u * 5 + v * 3) % 4) as f32 - 1.5, z);
            }
        }
        let patch = BezierPatch { cp };
        for caps in [
            Caps {
                per_prim: 50,
                per_strip: 1 << 20,
                pending: 1 << 20,
                forced_area: 1e12,
            },
            Caps {
                per_prim: 1 << 20,
                per_strip: 30,
                pending: 1 << 20,
                forced_area: 1e12,
            },
            Caps {
                per_prim: 1 << 20,
                per_strip: 1 << 20,
                pending: 8,
                forced_area: 1e12,
            },
            Caps {
                per_prim: 50,
                per_strip: 1 << 20,
                pending: 1 << 20,
                forced_area: 100.0,
            },
        ] {
            let mut scan = PatchScan::new(&proj, 0.05, [0.0, 0.0, 320.0, 240.0]).with_caps(caps);
            scan.add(to_camera(&patch, &proj), 0);
            let mut out = Vec::new();
            scan.finish(&mut out);
            let st = scan.stats;
            assert!(st.capped > 0, "{caps:?}: {st:?}");
            // Unflat pieces beyond the area budget are left out.
            assert_eq!(st.dropped > 0, caps.forced_area < 1e6, "{caps:?}: {st:?}");
            // One split may add up to three pieces beyond a pending bound.
            assert!(
                st.splits <= 2 * caps.per_prim.min(caps.per_strip) + 2,
                "{caps:?}: {st:?}"
            );
            assert!(out.iter().all(|q| q.p.iter().all(|p| p.is_finite())));
        }
        // Without the bounds' pressure (the defaults) the same patch needs none.
        let mut scan = PatchScan::new(&proj, 0.5, [0.0, 0.0, 320.0, 240.0]);
        scan.add(to_camera(&patch, &proj), 0);
        let mut out = Vec::new();
        scan.finish(&mut out);
        assert_eq!(scan.stats.capped, 0, "{:?}", scan.stats);
        assert!(scan.stats.splits < 5000, "{:?}", scan.stats);
    }

    /// Side planes cull pieces that cross the eye plane too (the half-spaces
    /// through the eye bound the view pyramid and its mirror image).
    #[test]
    fn pieces_across_the_eye_plane_outside_a_side_are_culled() {
        let proj = cam(Vec3::ZERO, Vec3::new(0.0, 0.0, -1.0));
        let mut cp = [Vec3::ZERO; 16];
        for v in 0..4 {
            for u in 0..4 {
                // Far to the right, from behind the eye to in front of it.
                cp[4 * v + u] = Vec3::new(50.0 + u as f32, v as f32, 1.0 - v as f32);
            }
        }
        let mut scan = PatchScan::new(&proj, 0.5, [0.0, 0.0, 320.0, 240.0]);
        scan.add(to_camera(&BezierPatch { cp }, &proj), 0);
        let mut out = Vec::new();
        scan.finish(&mut out);
        assert!(out.is_empty());
        assert_eq!((scan.stats.splits, scan.stats.culled), (0, 1));
    }

    #[test]
    fn pieces_outside_the_region_are_culled_and_behind_the_eye_never_emitted() {
        let proj = cam(Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 0.0, -1.0));
        // A patch straddling the eye plane: half behind the camera.
        let mut cp = [Vec3::ZERO; 16];
        for v in 0..4 {
            for u in 0..4 {
                cp[4 * v + u] = Vec3::new(u as f32 - 1.5, -0.5, 3.0 - 2.0 * v as f32);
            }
        }
        let quads = quads_of(&[BezierPatch { cp }], &proj, 0.5);
        assert!(!quads.is_empty());
        for q in &quads {
            // Emitted pieces may cross the near plane (the triangle clipper handles
            // them) but are never wholly behind it.
            assert!(q.p.iter().any(|p| -p.z >= 0.01), "{:?}", q.p);
        }
    }

    /// Whole patches flat when added skip the heap but come out as the heap's
    /// pieces do: at the advance that first reaches their y-min, in (y-min,
    /// insertion) order among everything else taken out, and counted as pending
    /// until then.
    #[test]
    fn flat_patches_come_out_when_the_scan_reaches_them() {
        let proj = cam(Vec3::new(0.0, 0.0, 6.0), Vec3::ZERO);
        // Small planar squares down the view (their hull's y-min is their top
        // corner's), added bottom first, and one curved patch among them that
        // has to be split.
        let square = |x: f32, y: f32| {
            let cp = std::array::from_fn(|k| {
                Vec3::new(x + 0.01 * (k % 4) as f32, y - 0.01 * (k / 4) as f32, 0.0)
            });
            BezierPatch { cp }
        };
        let mut patches: Vec<BezierPatch> = (0..40)
            .map(|k| square(-1.0 + 0.05 * k as f32, -1.0 + 0.05 * k as f32))
            .collect();
        patches.insert(20, pair(2.0)[1]);
        let mut scan = PatchScan::new(&proj, 0.5, [0.0, 0.0, 320.0, 240.0]);
        for (i, p) in patches.iter().enumerate() {
            scan.add(to_camera(p, &proj), i as u32);
        }
        assert_eq!(scan.pending(), patches.len());
        let top = |q: &Quad| {
            (q.p.iter())
                .map(|&p| raster(&proj, p).y)
                .fold(f64::INFINITY, f64::min)
        };
        let mut out = Vec::new();
        let mut y = 0.0;
        let mut seen = vec![false; patches.len()];
        while scan.pending() > 0 {
            let from = out.len();
            scan.advance(y, &mut out);
            for q in &out[from..] {
                if q.patch != 20 {
                    assert!(top(q) <= y, "{} emitted at {y}", top(q));
                    assert!(top(q) > y - 10.0, "{} emitted late, at {y}", top(q));
                    assert!(!std::mem::replace(&mut seen[q.patch as usize], true));
                }
            }
            let flat: Vec<f64> = out[from..]
                .iter()
                .filter(|q| q.patch != 20)
                .map(top)
                .collect();
            assert!(flat.windows(2).all(|w| w[0] <= w[1]), "{flat:?}");
            y += 10.0;
        }
        assert_eq!(scan.stats.quads as usize, out.len());
        assert!(seen.iter().enumerate().all(|(i, &s)| s || i == 20));
        assert!(out.iter().filter(|q| q.patch == 20).count() > 4);
    }
}
