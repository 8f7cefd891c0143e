//! The span walk of Foley et al. §15.6, with Romney's depth coherence and the
//! penetration split.
//!
//! The active-edge table is walked left to right. Each edge toggles its polygon's
//! in/out flag; the polygons the scan is "in" are kept in an explicit list. Depth
//! (the 1/z plane) is evaluated only where it can change the answer: when a polygon
//! is entered (against the visible one) and when the *visible* one is left (among
//! those that remain). Leaving an obscured polygon costs nothing.
//!
//! Penetration: 1/z is affine in x along a sub-scanline, so two polygons can swap
//! order at most once inside a span, at the x where their planes cross. That x is
//! computed when a polygon is compared with the visible one; if it falls inside the
//! span the span is split there and the order re-evaluated. No false edges needed.
//!
//! Exactness: the walk works on floating intercepts. Samples within a tiny window of
//! an intercept (or of a split point) are not decided by the walk but by the oracle's
//! own predicate (`TriSetup::covers`, nearest f32 depth, lower primitive on ties)
//! over the polygons the scan is in on either side. Everywhere else the walk's answer
//! provably is the oracle's.
//!
//! Output: a partition of the sub-scanline into segments, each background, one
//! visible polygon, or an exact window with its candidate list.

use super::tables::{EdgeTable, PolyTable};
use crate::stats::Stats;

pub(crate) const NONE: u32 = u32::MAX;
/// Segment kinds with this bit are exact windows (index into `windows`).
pub(crate) const EXACT: u32 = 1 << 31;

#[derive(Clone, Copy, Debug)]
pub(crate) struct Seg {
    /// Segment covers x < end (from the previous segment's end).
    pub end: f64,
    /// NONE (background), a polygon, or EXACT | window index.
    pub kind: u32,
}

/// Span-walk state and output for one sub-scanline; reused across lines.
#[derive(Default)]
pub(crate) struct SpanWalk {
    pub segs: Vec<Seg>,
    pub cands: Vec<u32>,
    pub windows: Vec<(u32, u32)>,
    /// Polygons the scan is in (visible ones only; invisible-table members skipped).
    inset: Vec<u32>,
    key: u64,
    vis: u32,
    /// Nearest crossing x where some in-polygon overtakes `vis`, and which.
    xc: f64,
    qc: u32,
    /// Whether `cross`/`xc` are up to date (false after a span reused by coherence).
    valid: bool,
    /// Depth-coherence record to write once the pending span is emitted.
    pending: Option<(u32, u32, u64)>,
    window_id: u32,
    live: Vec<u32>,
    /// Sub-scanline index and height being walked.
    line: u32,
    y: f64,
}

impl SpanWalk {
    /// Forgets the last tile (keeping storage). Its in-set referred to that tile's
    /// polygon table, so it must not be unflagged in the next one.
    pub fn reset(&mut self) {
        self.inset.clear();
        self.segs.clear();
        self.cands.clear();
        self.windows.clear();
        self.pending = None;
        self.window_id = 0;
    }

    /// Walks the sub-scanline `line` at height `y`, whose sorted active edges are
    /// `ids`/`xs`. `depth_coherence` enables reuse of the previous line's spans.
    #[allow(clippy::too_many_arguments)]
    pub fn walk(
        &mut self,
        pt: &mut PolyTable,
        et: &mut EdgeTable,
        ids: &[u32],
        xs: &[f64],
        line: u32,
        y: f64,
        depth_coherence: bool,
        stats: &mut Stats,
    ) {
        self.segs.clear();
        self.cands.clear();
        self.windows.clear();
        for &p in &self.inset {
            pt.inside[p as usize] = false;
        }
        self.inset.clear();
        self.key = 0;
        self.vis = NONE;
        self.xc = f64::INFINITY;
        self.qc = NONE;
        self.valid = true;
        self.pending = None;
        self.line = line;
        self.y = y;
        // Edges of polygons in the invisible table take no part in the walk.
        let mut live = std::mem::take(&mut self.live);
        live.clear();
        for (k, &e) in ids.iter().enumerate() {
            if pt.invisible[et.poly[e as usize] as usize] {
                stats.depth_evals_saved_invisibility += 1;
            } else {
                live.push(k as u32);
            }
        }
        let n = live.len();
        let mut cur = f64::NEG_INFINITY;
        let mut i = 0;
        while i < n {
            // A cluster: edges whose exact windows overlap are one event.
            let li = live[i] as usize;
            let e = ids[li] as usize;
            let lo = xs[li] - et.eps[e];
            let mut hi = xs[li] + et.eps[e];
            let mut j = i + 1;
            while j < n {
                let lj = live[j] as usize;
                let e2 = ids[lj] as usize;
                if xs[lj] - et.eps[e2] > hi {
                    break;
                }
                hi = hi.max(xs[lj] + et.eps[e2]);
                j += 1;
            }
            let lo = lo.max(cur);
            self.pure(pt, et, cur, lo, stats);
            // The exact window: everything in on either side of the cluster.
            self.window_id = self.window_id.wrapping_add(1);
            let wid = self.window_id;
            let cs = self.cands.len() as u32;
            for &p in &self.inset {
                pt.mark[p as usize] = wid;
                self.cands.push(p);
            }
            let (mut ntog, mut entered, mut left_vis, mut left, mut last_edge) =
                (0, NONE, false, NONE, NONE);
            for &lk in &live[i..j] {
                let p = et.poly[ids[lk as usize] as usize];
                let pi = p as usize;
                if pt.mark[pi] != wid {
                    pt.mark[pi] = wid;
                    self.cands.push(p);
                }
                self.key ^= pt.key[pi];
                if pt.inside[pi] {
                    pt.inside[pi] = false;
                    let at = self
                        .inset
                        .iter()
                        .position(|&q| q == p)
                        .expect("in the list");
                    self.inset.swap_remove(at);
                    if p == self.vis {
                        left_vis = true;
                    }
                    left = p;
                } else {
                    pt.inside[pi] = true;
                    self.inset.push(p);
                    entered = p;
                }
                ntog += 1;
                last_edge = ids[lk as usize];
            }
            self.windows.push((cs, self.cands.len() as u32));
            self.segs.push(Seg {
                end: hi,
                kind: EXACT | (self.windows.len() as u32 - 1),
            });
            // The edge that will end the next span.
            let right_edge = if j < n { ids[live[j] as usize] } else { NONE };
            stats.spans += 1;
            self.decide(
                pt,
                et,
                hi,
                (ntog, entered, left, left_vis, last_edge, right_edge),
                depth_coherence,
                stats,
            );
            cur = hi;
            i = j;
        }
        self.pure(pt, et, cur, f64::INFINITY, stats);
        self.live = live;
    }

    /// Chooses the visible polygon for the span starting at `x` after a cluster of
    /// toggles.
    fn decide(
        &mut self,
        pt: &mut PolyTable,
        et: &mut EdgeTable,
        x: f64,
        (ntog, entered, left, left_vis, last_edge, right_edge): (u32, u32, u32, bool, u32, u32),
        depth_coherence: bool,
        stats: &mut Stats,
    ) {
        let m = self.inset.len();
        if m <= 1 {
            self.vis = self.inset.first().copied().unwrap_or(NONE);
            self.xc = f64::INFINITY;
            self.qc = NONE;
            self.valid = true;
            return;
        }
        // What the evaluating path below would spend.
        let cost = if self.valid && ntog == 1 && entered != NONE {
            2
        } else if self.valid && ntog == 1 && !left_vis {
            0
        } else {
            m as u64
        };
        if depth_coherence {
            let le = last_edge as usize;
            // Romney: the same edges bound this span as on the previous sub-scanline
            // and the same polygons are in it, so the same one is visible (the record
            // is only kept when its order is safe from penetration).
            if self.line > 0
                && et.span_line[le] == self.line - 1
                && et.span_right[le] == right_edge
                && et.span_key[le] == self.key
            {
                let v = et.span_vis[le];
                if pt.inside[v as usize] {
                    self.vis = v;
                    self.xc = f64::INFINITY;
                    self.qc = NONE;
                    self.valid = false;
                    stats.depth_evals_saved_depth_coherence += cost;
                    // Carry the record forward to this line.
                    et.span_line[le] = self.line;
                    return;
                }
            }
            self.pending = Some((last_edge, right_edge, self.key));
        }
        stats.depth_evals += cost;
        let y = self.y;
        if self.valid && ntog == 1 && entered != NONE {
            // Entering: compare with the visible polygon only.
            let v = self.vis;
            let (wq, wv) = (pt.w(entered, x, y), pt.w(v, x, y));
            if pt.nearer(entered, wq, v, wv) {
                self.recompute(pt, x, stats);
            } else {
                let c = pt.crossing(v, entered, x, y);
                pt.cross[entered as usize] = c;
                if c < self.xc {
                    self.xc = c;
                    self.qc = entered;
                }
            }
        } else if self.valid && ntog == 1 && !left_vis {
            // Leaving an obscured polygon: no depth work; forget its crossing.
            if left == self.qc {
                self.xc = f64::INFINITY;
                self.qc = NONE;
                for &q in &self.inset {
                    if q != self.vis && pt.cross[q as usize] < self.xc {
                        self.xc = pt.cross[q as usize];
                        self.qc = q;
                    }
                }
            }
        } else {
            // Leaving the visible polygon (or several events at once): re-evaluate.
            stats.depth_evals -= m as u64;
            self.recompute(pt, x, stats);
        }
    }

    /// The nearest in-polygon just right of `x`, and where each other one would
    /// overtake it.
    fn recompute(&mut self, pt: &mut PolyTable, x: f64, stats: &mut Stats) {
        let y = self.y;
        stats.depth_evals += self.inset.len() as u64;
        let mut best = NONE;
        let mut bw = 0.0;
        for &q in &self.inset {
            let w = pt.w(q, x, y);
            if best == NONE || pt.nearer(q, w, best, bw) {
                best = q;
                bw = w;
            }
        }
        self.vis = best;
        self.xc = f64::INFINITY;
        self.qc = NONE;
        for &q in &self.inset {
            if q == best {
                continue;
            }
            let c = pt.crossing(best, q, x, y);
            pt.cross[q as usize] = c;
            if c < self.xc {
                self.xc = c;
                self.qc = q;
            }
        }
        self.valid = true;
    }

    /// Emits the span [a, b) in which the in-set does not change, splitting it
    /// where polygons penetrate.
    fn pure(&mut self, pt: &mut PolyTable, et: &mut EdgeTable, mut a: f64, b: f64, st: &mut Stats) {
        if self.inset.is_empty() {
            self.segs.push(Seg { end: b, kind: NONE });
            return;
        }
        let mut split = false;
        while self.xc < b {
            split = true;
            let (v, q, xc) = (self.vis, self.qc, self.xc.max(a));
            let slack = pt.split_slack(v, q, xc, self.y);
            let lo = (xc - slack).max(a);
            let hi = (xc + slack).min(b);
            if lo > a {
                self.segs.push(Seg { end: lo, kind: v });
            }
            let cs = self.cands.len() as u32;
            self.cands.extend_from_slice(&self.inset);
            self.windows.push((cs, self.cands.len() as u32));
            self.segs.push(Seg {
                end: hi,
                kind: EXACT | (self.windows.len() as u32 - 1),
            });
            st.spans += 1;
            self.recompute(pt, hi, st);
            a = hi;
        }
        if b > a {
            self.segs.push(Seg {
                end: b,
                kind: self.vis,
            });
        }
        if let Some((le, right, key)) = self.pending.take() {
            let le = le as usize;
            // Keep a record only if the order is safe on the next line: no split,
            // and the visible polygon in front of every other one wherever they meet.
            let v = self.vis;
            let ok = !split && {
                st.depth_evals += self.inset.len() as u64 - 1;
                self.inset.iter().all(|&q| q == v || pt.ordered(v, q))
            };
            if ok {
                et.span_line[le] = self.line;
                et.span_right[le] = right;
                et.span_key[le] = key;
                et.span_vis[le] = v;
            } else {
                et.span_line[le] = u32::MAX;
            }
        }
    }
}
