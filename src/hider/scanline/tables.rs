//! The edge table (ET) and polygon table (PT) of Foley et al. §15.6, built per tile
//! from the primitives the strip scheduler hands over.
//!
//! Everything here is a pure function of one triangle and the tile's sub-scanline
//! positions: an edge's x on a sub-scanline is computed from the edge's own origin
//! (`x0 + (y − y0)·dx/dy`, never by repeated addition), so two strips that share a
//! sub-scanline compute the same bits for it.

use crate::hider::depth::{scales, TIE_EPS};
use crate::raster::TriSetup;
use crate::screen::ScreenTri;

/// Relative slack of the floating intercepts. An edge's intercept and its exact edge
/// function (evaluated in f64, relative error ~1e-16 of the coordinates) can only
/// disagree about a sample within this distance (times the coordinate magnitude) of
/// the intercept; such samples are decided by the exact predicate instead.
const EDGE_SLACK: f64 = 1e-9;

/// Polygon table (§15.6: "plane equation coefficients, shading information, in-out
/// flag"), structure of arrays, one entry per usable triangle of the tile.
#[derive(Default)]
pub(crate) struct PolyTable {
    /// Primitive index in the strip's `PrimTable`.
    pub prim: Vec<u32>,
    /// The primitive's stable key (`ScreenTri::key`): exact depth ties go to the
    /// smaller one, as in the oracle.
    pub tie: Vec<u64>,
    /// Exact coverage and depth, shared with the reference hider.
    pub setup: Vec<TriSetup>,
    /// 1/z as an affine function of raster (x, y): `w = c + a·x + b·y`. 1/z (not z)
    /// is what is affine in screen space, so this is the "plane equation" the depth
    /// comparisons use (Foley §15.4's remark on perspective depth).
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub c: Vec<f64>,
    /// Nearest depth of the triangle (min vertex z), for invisibility coherence.
    pub zmin: Vec<f32>,
    /// Screen bound, for the pairwise depth-order test of depth coherence.
    pub bound: Vec<[f64; 4]>,
    /// The in/out flag of the span walk.
    pub inside: Vec<bool>,
    /// Crocker's invisible-surface table, as a flag per polygon.
    pub invisible: Vec<bool>,
    /// Sub-scanline the extent below was computed for, and the extent itself.
    pub stamp: Vec<u32>,
    pub xl: Vec<f64>,
    pub xr: Vec<f64>,
    /// Random key; the xor of the keys of the polygons the scan is in identifies the
    /// in-set of a span for depth coherence.
    pub key: Vec<u64>,
    /// x where this polygon overtakes the visible one on the current sub-scanline.
    pub cross: Vec<f64>,
    /// Scratch stamp for de-duplicating candidate lists.
    pub mark: Vec<u32>,
}

impl PolyTable {
    pub fn len(&self) -> usize {
        self.prim.len()
    }

    /// Empties the table, keeping its storage for the next tile.
    pub fn clear(&mut self) {
        let PolyTable {
            prim,
            tie,
            setup,
            a,
            b,
            c,
            zmin,
            bound,
            inside,
            invisible,
            stamp,
            xl,
            xr,
            key,
            cross,
            mark,
        } = self;
        prim.clear();
        tie.clear();
        setup.clear();
        a.clear();
        b.clear();
        c.clear();
        zmin.clear();
        bound.clear();
        inside.clear();
        invisible.clear();
        stamp.clear();
        xl.clear();
        xr.clear();
        key.clear();
        cross.clear();
        mark.clear();
    }

    /// Adds triangle `t` (primitive `prim`); returns its polygon index, or `None` if
    /// it has no area (the oracle skips those too).
    pub fn push(&mut self, prim: u32, t: &ScreenTri) -> Option<u32> {
        let setup = TriSetup::new(&t.x, &t.y, &t.z)?;
        let (x, y) = (t.x, t.y);
        // 1/z at the vertices: the set-up has them already (same expression).
        let w = setup.inv_z;
        let area2 = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
        let a = ((w[1] - w[0]) * (y[2] - y[0]) - (w[2] - w[0]) * (y[1] - y[0])) / area2;
        let b = ((x[1] - x[0]) * (w[2] - w[0]) - (x[2] - x[0]) * (w[1] - w[0])) / area2;
        let c = w[0] - a * x[0] - b * y[0];
        let (bx0, by0, bx1, by1) = t.bound();
        let i = self.len() as u32;
        self.prim.push(prim);
        self.tie.push(t.key);
        self.setup.push(setup);
        self.a.push(a);
        self.b.push(b);
        self.c.push(c);
        self.zmin.push(t.z[0].min(t.z[1]).min(t.z[2]));
        self.bound.push([bx0, by0, bx1, by1]);
        self.inside.push(false);
        self.invisible.push(false);
        self.stamp.push(u32::MAX);
        self.xl.push(0.0);
        self.xr.push(0.0);
        self.key.push(splitmix(u64::from(prim)));
        self.cross.push(f64::INFINITY);
        self.mark.push(u32::MAX);
        Some(i)
    }

    /// 1/z of polygon `p` at (x, y) — one "depth evaluation".
    #[inline]
    pub fn w(&self, p: u32, x: f64, y: f64) -> f64 {
        let p = p as usize;
        self.c[p] + self.a[p] * x + self.b[p] * y
    }

    /// Is `p` in front of `q` just to the right of x on line y, by the tie rule
    /// ([`crate::hider::depth`])? The planes are compared scaled by
    /// [`scales`] (the larger key's by 1 − ε, so depths within the tie band go to
    /// the smaller key); then the one approaching faster to the right; then the
    /// smaller stable key.
    #[inline]
    pub fn nearer(&self, p: u32, wp: f64, q: u32, wq: f64) -> bool {
        let (kp, kq) = (self.tie[p as usize], self.tie[q as usize]);
        let (sp, sq) = scales(kp, kq);
        let (wp, wq) = (sp * wp, sq * wq);
        // Values within rounding of each other are exact ties of the scaled
        // planes (they meet at x): the one nearer just right of x wins.
        if (wp - wq).abs() > 1e-12 * wp.abs().max(wq.abs()) {
            return wp > wq;
        }
        let (ap, aq) = (sp * self.a[p as usize], sq * self.a[q as usize]);
        if (ap - aq).abs() > 1e-9 * ap.abs().max(aq.abs()) {
            return ap > aq;
        }
        kp < kq
    }

    /// Where `q` overtakes the visible `v` to the right of `x` on line `y`, or +∞:
    /// where the scaled planes of [`nearer`](Self::nearer) cross. Computed from the
    /// planes alone (not from the walk's history), so the split point of a
    /// penetration is a pure function of the pair and the line.
    #[inline]
    pub fn crossing(&self, v: u32, q: u32, x: f64, y: f64) -> f64 {
        let (vi, qi) = (v as usize, q as usize);
        let (sq, sv) = scales(self.tie[qi], self.tie[vi]);
        let da = sq * self.a[qi] - sv * self.a[vi];
        if da <= 0.0 {
            return f64::INFINITY;
        }
        let d0 = (sv * self.c[vi] - sq * self.c[qi]) + (sv * self.b[vi] - sq * self.b[qi]) * y;
        let xc = d0 / da;
        // q approaches faster, so it overtakes v at xc. A crossing at or before x
        // means q is nearer already — only possible when v was chosen by a rounding
        // of a near tie (e.g. two polygons meeting at a shared vertex right at x):
        // report it as a crossing at x, so the samples there are settled exactly.
        xc.max(x)
    }

    /// Half-width of the window around a penetration split at `xc` inside which the
    /// oracle's f32 depths may order `v` and `q` differently from the f64 planes; the
    /// samples there are resolved exactly.
    #[inline]
    pub fn split_slack(&self, v: u32, q: u32, xc: f64, y: f64) -> f64 {
        let (sq, sv) = scales(self.tie[q as usize], self.tie[v as usize]);
        let da = (sq * self.a[q as usize] - sv * self.a[v as usize]).abs();
        let wv = self.w(v, xc, y).abs();
        (1e-6 * wv / da.max(1e-300)).min(1e6) + EDGE_SLACK * (1.0 + xc.abs())
    }

    /// Does `v` lie in front of `q` by a safe margin everywhere both could be seen
    /// (the intersection of their screen bounds)? Then their order can never change
    /// and a span's visible polygon can be reused on the next sub-scanline (Romney's
    /// depth coherence needs non-penetrating polygons; this is the cheap check).
    pub fn ordered(&self, v: u32, q: u32) -> bool {
        let (bv, bq) = (self.bound[v as usize], self.bound[q as usize]);
        let x0 = bv[0].max(bq[0]);
        let y0 = bv[1].max(bq[1]);
        let x1 = bv[2].min(bq[2]);
        let y1 = bv[3].min(bq[3]);
        let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        let (hx, hy) = ((0.5 * (x1 - x0)).max(0.0), (0.5 * (y1 - y0)).max(0.0));
        let (vi, qi) = (v as usize, q as usize);
        let (wv, wq) = (self.w(v, cx, cy), self.w(q, cx, cy));
        // v is scaled as if it had the larger key: then it wins whatever the keys.
        let s = 1.0 - f64::from(TIE_EPS);
        let dmin = (s * wv - wq)
            - (s * self.a[vi] - self.a[qi]).abs() * hx
            - (s * self.b[vi] - self.b[qi]).abs() * hy;
        // 1e-6 relative is far above both f64 rounding and the f32 rounding of the
        // oracle's depths, so the order is the oracle's too.
        dmin > 1e-6 * (wv.abs() + wq.abs())
    }
}

/// Edge table (§15.6: "bucket-sorted by the smaller y ... x at that y, the other y,
/// Δx per scan line, polygon id"), structure of arrays. y is in sub-scanline units:
/// `first`/`last` index the tile's sub-scanlines, which are the stratum rows of the
/// sample pattern.
#[derive(Default)]
pub(crate) struct EdgeTable {
    /// x at `y0` (the upper endpoint), y of that endpoint, and dx/dy.
    pub x0: Vec<f64>,
    pub y0: Vec<f64>,
    pub dxdy: Vec<f64>,
    /// Half-width of the window around the intercept where samples get the exact test.
    pub eps: Vec<f64>,
    pub poly: Vec<u32>,
    /// First sub-scanline with `y ≥ y0` and first with `y ≥ y1`: active on `first..last`.
    pub first: Vec<u32>,
    pub last: Vec<u32>,
    /// Edge ids bucket-sorted by `first` (the ET proper).
    pub order: Vec<u32>,
    /// Scratch of [`EdgeTable::bucket`]: where each bucket starts in `order`.
    bucket_start: Vec<u32>,
    /// Depth-coherence record of the span that began at this edge on sub-scanline
    /// `span_line`: the edge that ended it, its in-set key and its visible polygon.
    pub span_line: Vec<u32>,
    pub span_right: Vec<u32>,
    pub span_key: Vec<u64>,
    pub span_vis: Vec<u32>,
}

impl EdgeTable {
    pub fn len(&self) -> usize {
        self.x0.len()
    }

    /// Empties the table, keeping its storage for the next tile.
    pub fn clear(&mut self) {
        let EdgeTable {
            x0,
            y0,
            dxdy,
            eps,
            poly,
            first,
            last,
            order,
            bucket_start: _,
            span_line,
            span_right,
            span_key,
            span_vis,
        } = self;
        x0.clear();
        y0.clear();
        dxdy.clear();
        eps.clear();
        poly.clear();
        first.clear();
        last.clear();
        order.clear();
        span_line.clear();
        span_right.clear();
        span_key.clear();
        span_vis.clear();
    }

    /// Adds the non-horizontal edges of polygon `p` (vertices `x`, `y`) that meet at
    /// least one of the sub-scanlines `lines` (sorted). Horizontal edges are left out,
    /// as in §15.6: the coverage of a sample on one is settled by the exact test.
    pub fn push_polygon(&mut self, p: u32, x: &[f64; 3], y: &[f64; 3], lines: &[f64]) {
        for k in 0..3 {
            let (a, b) = ((x[k], y[k]), (x[(k + 1) % 3], y[(k + 1) % 3]));
            if a.1 == b.1 {
                continue;
            }
            let (top, bot) = if a.1 < b.1 { (a, b) } else { (b, a) };
            // Active on sub-scanlines top.y ≤ y < bot.y: with the half-open rule every
            // triangle has exactly two active edges on each line it spans.
            let first = lines.partition_point(|&l| l < top.1) as u32;
            let last = lines.partition_point(|&l| l < bot.1) as u32;
            if first >= last {
                continue;
            }
            self.x0.push(top.0);
            self.y0.push(top.1);
            self.dxdy.push((bot.0 - top.0) / (bot.1 - top.1));
            self.eps
                .push(EDGE_SLACK * (1.0 + top.0.abs() + bot.0.abs() + top.1.abs() + bot.1.abs()));
            self.poly.push(p);
            self.first.push(first);
            self.last.push(last);
            self.span_line.push(u32::MAX);
            self.span_right.push(u32::MAX);
            self.span_key.push(0);
            self.span_vis.push(u32::MAX);
        }
    }

    /// Sorts the edge ids into buckets by first sub-scanline, ids increasing
    /// within a bucket: a counting sort, one bucket per sub-scanline, linear in
    /// the edges where sorting them by (first, id) was n log n (a 32 768-patch
    /// teapot's strips hold 1.6× the edges of the 32-patch one's).
    pub fn bucket(&mut self) {
        let buckets = self.first.iter().max().map_or(0, |&f| f as usize + 1);
        let start = &mut self.bucket_start;
        start.clear();
        start.resize(buckets + 1, 0);
        for &f in &self.first {
            start[f as usize + 1] += 1;
        }
        for k in 1..start.len() {
            start[k] += start[k - 1];
        }
        self.order.clear();
        self.order.resize(self.first.len(), 0);
        for (e, &f) in self.first.iter().enumerate() {
            let at = &mut start[f as usize];
            self.order[*at as usize] = e as u32;
            *at += 1;
        }
    }

    /// The edge's intercept with sub-scanline y, from its own origin.
    #[inline]
    pub fn x_at(&self, e: u32, y: f64) -> f64 {
        let e = e as usize;
        self.x0[e] + (y - self.y0[e]) * self.dxdy[e]
    }
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The counting sort is the (first sub-scanline, edge id) order, on random
    /// triangles over a tile's sub-scanlines, whatever the tile held before.
    #[test]
    fn bucket_sorts_edges_by_first_line_then_id() {
        let mut bits = crate::sampler::test_stream(11);
        let mut next = || (bits() >> 11) as f64 / (1u64 << 53) as f64;
        let lines: Vec<f64> = (0..64).map(|k| k as f64 * 0.25 + 0.125).collect();
        let mut et = EdgeTable::default();
        for polys in [0, 1, 3, 200, 5] {
            et.clear();
            for p in 0..polys {
                let x = [next() * 20.0, next() * 20.0, next() * 20.0];
                // Some vertices on a sub-scanline, some outside the tile.
                let y = [
                    (next() * 16.0).floor() + 0.125,
                    next() * 20.0 - 2.0,
                    next() * 20.0 - 2.0,
                ];
                et.push_polygon(p, &x, &y, &lines);
            }
            et.bucket();
            let mut want: Vec<u32> = (0..et.len() as u32).collect();
            want.sort_by_key(|&e| (et.first[e as usize], e));
            assert_eq!(et.order, want, "{polys} polygons");
        }
    }
}
