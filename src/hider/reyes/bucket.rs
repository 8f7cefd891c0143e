//! Buckets (Cook et al. 1987 §4): the screen is processed in small rectangles so
//! only the micropolygons of one bucket are ever resident.
//!
//! Each primitive is filed in the first bucket (in raster order) whose sample region
//! meets its bound — the bucket holding its bound's top-left corner, widened by the
//! filter margin because each bucket resolves its margin samples too. Processing a
//! bucket pops its items nearest first: a primitive is split (children are filed in
//! the first bucket at or after this one that they meet) or diced into a grid; a grid
//! is shaded once (the part of it this strip can sample), sampled, and forwarded to
//! the next bucket it overlaps. Whatever has no later bucket is freed. A row of
//! buckets is the strip the scheduler asked for. Grids to shade are gathered, in the
//! order popped, into one shading batch per material ([`super::grid::ShadeGroup`]):
//! each is sampled and forwarded once its group is shaded — when the group holds
//! about a chunk of points, before a grid of another material joins, and before the
//! bucket resolves — so the shading runtime's cost per chunk is paid per chunk of
//! points rather than per small grid.
//!
//! Occlusion culling: an item whose bound lies wholly behind the bucket's z-buffer
//! (every tile's farthest opaque depth is nearer than the item's nearest point) can
//! win no sample there. It is neither split, shaded nor sampled in that bucket, just
//! forwarded. The test is conservative and strict, so the picture is unchanged; the
//! nearest-first order makes it effective. (Items popped while grids wait in the
//! shading group are tested without those grids' samples: still conservative, a
//! little less effective — 0.5 % more points shaded on a 32 768-patch teapot.)

use std::cell::RefCell;
use std::collections::{BinaryHeap, HashMap};
use std::time::Instant;

use super::grid::{DiceCtx, Grid, ShadeScratch};
use super::piece::Piece;
use super::prim::{Decision, Frustum, View};
use super::ReyesHider;
use super::MAX_GRID;
use crate::caps::Caps;
use crate::film::{Rect, SampleBuffer};
use crate::hider::{Frame, HiderContext, StripPixels};
use crate::stats::Stats;

use super::zbuffer::ZBuffer;

enum Item {
    /// A top-level piece not yet split: only its name ([`ReyesHider::top`]
    /// rebuilds it when popped), so a strip's queue holds 48 B, not the piece
    /// (~500 B), for each of its source primitives still waiting.
    Top(u32),
    Prim(Box<Piece>),
    Grid(Box<Grid>),
}

/// A queued item: for the bucket with raster index `bucket`, ordered nearest first,
/// ties by identity (for determinism of the work done; the picture does not depend
/// on the order at all).
///
/// One priority queue holds the items of every bucket of the strip, ordered by
/// bucket first: popping it visits the buckets in raster order and, within a bucket,
/// its items nearest first — the same order as one queue per bucket, but without a
/// strip-wide array of queues (whose retained capacity grew with the image width).
struct Queued {
    bucket: u32,
    z: f32,
    tie: (u32, u64, u8),
    item: Item,
}

impl Queued {
    /// Top-level piece `p`, item `item`: ordered exactly as the piece would be.
    fn top(p: &Piece, item: u32, bucket: u32, z: f32) -> Queued {
        Queued {
            bucket,
            z,
            tie: (p.src(), p.path(), 0),
            item: Item::Top(item),
        }
    }
    fn prim(p: Box<Piece>, bucket: u32, z: f32) -> Queued {
        Queued {
            bucket,
            z,
            tie: (p.src(), p.path(), 0),
            item: Item::Prim(p),
        }
    }
    fn grid(g: Box<Grid>, bucket: u32) -> Queued {
        Queued {
            bucket,
            z: g.zmin,
            tie: (g.src, g.path, 1),
            item: Item::Grid(g),
        }
    }
}

impl PartialEq for Queued {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == std::cmp::Ordering::Equal
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Queued {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        // BinaryHeap pops the greatest: reverse so the first bucket, then the
        // nearest item, comes first.
        o.bucket
            .cmp(&self.bucket)
            .then(o.z.total_cmp(&self.z))
            .then(o.tie.cmp(&self.tie))
    }
}

/// Per-worker storage reused by every bucket and strip the worker renders: the
/// queue, the bucket z-buffer and the shading batch. (Recycling grids and primitives
/// as well was measured and dropped: the recycled arrays kept their largest
/// capacity, which cost more peak memory than the allocations it saved.)
#[derive(Default)]
struct Scratch {
    heap: BinaryHeap<Queued>,
    zb: Option<ZBuffer>,
    shade: ShadeScratch,
    /// The grids gathered into `shade.group`, in order, with their bucket ranges,
    /// waiting for the group to be shaded.
    pending: Vec<(Box<Grid>, Range)>,
    /// Raster positions of the grid being sampled.
    xs: Vec<f64>,
    ys: Vec<f64>,
    /// Splits made in this strip per source primitive, for [`Caps::per_prim`].
    splits_of: HashMap<u32, u64>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// Pops the nearest item of bucket `b`, if any is left.
fn pop_for(heap: &mut BinaryHeap<Queued>, b: u32) -> Option<Queued> {
    if heap.peek()?.bucket == b {
        heap.pop()
    } else {
        None
    }
}

/// Inclusive bucket range [bx0, bx1] × [by0, by1].
#[derive(Clone, Copy, Debug)]
struct Range {
    bx0: i64,
    bx1: i64,
    by0: i64,
    by1: i64,
}

impl Range {
    /// The first bucket at or after `(bx, by)` in raster order inside the range.
    fn next_from(&self, bx: i64, by: i64) -> Option<(i64, i64)> {
        if by < self.by0 {
            Some((self.bx0, self.by0))
        } else if by > self.by1 {
            None
        } else if bx <= self.bx1 {
            Some((bx.max(self.bx0), by))
        } else if by < self.by1 {
            Some((self.bx0, by + 1))
        } else {
            None
        }
    }
}

/// The bucket layout of one strip (or one stand-alone tile).
struct Layout {
    rect: Rect,
    margin: i64,
    size: i64,
    nbx: i64,
    nby: i64,
}

impl Layout {
    fn new(rect: Rect, margin: i64, size: i64) -> Layout {
        let size = size.max(1);
        Layout {
            rect,
            margin,
            size,
            nbx: (rect.width() as i64 + size - 1) / size,
            nby: (rect.height() as i64 + size - 1) / size,
        }
    }

    fn all(&self) -> Range {
        Range {
            bx0: 0,
            bx1: self.nbx - 1,
            by0: 0,
            by1: self.nby - 1,
        }
    }

    /// Buckets whose sample region (bucket ± margin) meets the raster bound.
    fn range(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> Option<Range> {
        if x0.is_nan() || y0.is_nan() || x1.is_nan() || y1.is_nan() {
            return None;
        }
        let (r, m, b) = (self.rect, self.margin, self.size);
        // Clamped, so a bound far off screen (a control point at 1e19) cannot
        // overflow the integer arithmetic below.
        let px = crate::raster::pixel_of;
        let bx0 = (px(x0) - r.x0 - m).div_euclid(b).max(0);
        let bx1 = (px(x1) - r.x0 + m).div_euclid(b).min(self.nbx - 1);
        let by0 = (px(y0) - r.y0 - m).div_euclid(b).max(0);
        let by1 = (px(y1) - r.y0 + m).div_euclid(b).min(self.nby - 1);
        (bx0 <= bx1 && by0 <= by1).then_some(Range { bx0, bx1, by0, by1 })
    }

    fn bucket(&self, bx: i64, by: i64) -> Rect {
        let r = self.rect;
        Rect {
            x0: r.x0 + bx * self.size,
            y0: r.y0 + by * self.size,
            x1: (r.x0 + (bx + 1) * self.size).min(r.x1),
            y1: (r.y0 + (by + 1) * self.size).min(r.y1),
        }
    }
}

/// Does a raster bound meet a bucket after (bx, by) in raster order — is
/// `layout.range(bound)` some range with `next_from(bx + 1, by)`? — as six
/// comparisons with thresholds made once per bucket ([`Grid::retain`] asks it of
/// every micropolygon of every grid forwarded). With `px = pixel_of`, monotone and
/// integer-valued, `px(v) ≥ N ⇔ v ≥ N` for an integer N: the range's last bucket
/// column is ≥ K iff `x1 ≥ x0 − m + K·size`, its first ≤ K iff
/// `x0 < x0 + m + (K + 1)·size` (rect origin x0), and likewise in y. NaN compares
/// false, as `range` returns `None` for it.
struct Later {
    /// The bound meets the layout at all: x1 ≥ lo.0, x0 < hi.0, y1 ≥ lo.1, y0 < hi.1.
    lo: (f64, f64),
    hi: (f64, f64),
    /// y1 reaching this threshold reaches the next bucket row (if there is one).
    next_row: f64,
    /// y1 reaching this reaches the current row, and x1 reaching `next_col` the next
    /// bucket in it (if there is one).
    this_row: f64,
    next_col: f64,
}

impl Later {
    fn new(l: &Layout, bx: i64, by: i64) -> Later {
        let (r, m, b) = (l.rect, l.margin, l.size);
        let f = |v: i64| v as f64;
        Later {
            lo: (f(r.x0 - m), f(r.y0 - m)),
            hi: (f(r.x0 + m + l.nbx * b), f(r.y0 + m + l.nby * b)),
            next_row: if by + 1 < l.nby {
                f(r.y0 - m + (by + 1) * b)
            } else {
                f64::INFINITY
            },
            this_row: f(r.y0 - m + by * b),
            next_col: if bx + 1 < l.nbx {
                f(r.x0 - m + (bx + 1) * b)
            } else {
                f64::INFINITY
            },
        }
    }

    #[inline]
    fn meets(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> bool {
        x1 >= self.lo.0
            && x0 < self.hi.0
            && y1 >= self.lo.1
            && y0 < self.hi.1
            && (y1 >= self.next_row || (y1 >= self.this_row && x1 >= self.next_col))
    }
}

/// Renders one strip, from the items the strip scheduler found active in it
/// ([`ReyesHider::bins`]), bucket by bucket and filters each bucket into `out`.
pub fn render_strip(
    h: &ReyesHider,
    ctx: &HiderContext,
    frame: &Frame,
    items: &[u32],
    out: &mut StripPixels,
    stats: &mut Stats,
) {
    let rect = out.rect;
    let m = frame.filter.margin();
    let bg = ctx.scene.image.background;
    let (near, far) = (ctx.projection.near, ctx.projection.far);
    let layout = Layout::new(rect, m, i64::from(ctx.scene.render.bucket()));
    let mut begin = |r: Rect, zb: &mut Option<ZBuffer>| match zb {
        Some(z) => z.reset(r, frame.pattern, bg, near, far),
        None => {
            *zb = Some(ZBuffer::new(
                SampleBuffer::new(r, frame.pattern, bg),
                near,
                far,
            ))
        }
    };
    let mut finish = |tile: Rect, zb: &mut ZBuffer, stats: &mut Stats| {
        let tf = Instant::now();
        out.commit(frame.filter, &zb.s, tile);
        stats.t_filter += tf.elapsed();
    };
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut sc) => run(
            h,
            ctx,
            &layout,
            items,
            &mut sc,
            &mut begin,
            &mut finish,
            stats,
        ),
        // Not reentrant in practice; a fresh scratch keeps it correct regardless.
        Err(_) => run(
            h,
            ctx,
            &layout,
            items,
            &mut Scratch::default(),
            &mut begin,
            &mut finish,
            stats,
        ),
    });
}

/// Resolves exactly the samples of `samples` as one bucket (from every item:
/// those that miss it are dropped as they are filed).
pub fn render_samples(
    h: &ReyesHider,
    ctx: &HiderContext,
    samples: &mut SampleBuffer,
    stats: &mut Stats,
) {
    let r = samples.rect;
    let size = r.width().max(r.height()).max(1) as i64;
    let layout = Layout::new(r, 0, size);
    let (near, far) = (ctx.projection.near, ctx.projection.far);
    let template = samples.clone();
    let mut result = None;
    let items: Vec<u32> = (0..h.items()).collect();
    run(
        h,
        ctx,
        &layout,
        &items,
        &mut Scratch::default(),
        |_, zb| *zb = Some(ZBuffer::new(template.clone(), near, far)),
        |_, zb, _| result = Some(std::mem::replace(&mut zb.s, template.clone())),
        stats,
    );
    if let Some(s) = result {
        *samples = s;
    }
}

#[allow(clippy::too_many_arguments)]
fn run(
    h: &ReyesHider,
    ctx: &HiderContext,
    layout: &Layout,
    items: &[u32],
    sc: &mut Scratch,
    mut begin: impl FnMut(Rect, &mut Option<ZBuffer>),
    mut finish: impl FnMut(Rect, &mut ZBuffer, &mut Stats),
    stats: &mut Stats,
) {
    let scene = ctx.scene;
    let proj = ctx.projection;
    let view = View {
        proj,
        eye_d: 0.5 * proj.near,
    };
    let dcx = DiceCtx {
        view: &view,
        scene,
        sources: &h.sources,
        cam_to_world: h.cam_to_world,
        shading: crate::hider::shading_context(ctx),
        adjacency: &h.adjacency,
    };
    let culling = scene.render.occlusion_culling;
    let smooth = scene.render.reyes_smooth;
    let (r, m) = (layout.rect, layout.margin);
    if layout.nbx <= 0 || layout.nby <= 0 {
        return;
    }
    // The strip's sample region, as a frustum for culling and as the region whose
    // micropolygons get their vertices shaded.
    let (sx0, sy0, sx1, sy1) = (
        (r.x0 - m) as f64,
        (r.y0 - m) as f64,
        (r.x1 + m) as f64,
        (r.y1 + m) as f64,
    );
    let frustum = Frustum::new(proj, sx0, sy0, sx1, sy1);
    let region = [sx0, sy0, sx1, sy1];
    let nb = (layout.nbx * layout.nby) as u32;
    let idx = |(bx, by): (i64, i64)| (by * layout.nbx + bx) as u32;
    let prim_range = |p: &Piece| -> Option<(Range, f32, Option<super::prim::Bound>)> {
        match p.bound(&view, h.grow(p.src())) {
            Some(b) => layout
                .range(b.x0, b.y0, b.x1, b.y1)
                .map(|rg| (rg, b.zmin, Some(b))),
            None => Some((layout.all(), f32::NEG_INFINITY, None)),
        }
    };
    let Scratch {
        heap,
        zb,
        shade,
        pending,
        xs,
        ys,
        splits_of,
    } = sc;
    heap.clear();
    pending.clear();
    shade.group.clear();
    splits_of.clear();
    let caps = Caps::for_region(region);
    let mut strip_splits = 0u64;
    let t0 = Instant::now();
    for &item in items {
        let p = h.top(scene, proj, item);
        if let Some((rg, z, _)) = prim_range(&p) {
            stats.reyes_prims += 1;
            heap.push(Queued::top(&p, item, idx((rg.bx0, rg.by0)), z));
        }
    }
    stats.t_reyes_split += t0.elapsed();
    for b in 0..nb {
        let (bx, by) = (i64::from(b) % layout.nbx, i64::from(b) / layout.nbx);
        let tile = layout.bucket(bx, by);
        stats.tiles += 1;
        begin(tile.grow(m), zb);
        let Some(zb) = zb.as_mut() else {
            continue;
        };
        while let Some(q) = pop_for(heap, b) {
            let (mut p, top) = match q.item {
                Item::Top(item) => (Box::new(h.top(scene, proj, item)), Some(item)),
                Item::Prim(p) => (p, None),
                Item::Grid(mut g) => {
                    let Some(grg) = layout.range(g.x0, g.y0, g.x1, g.y1) else {
                        continue;
                    };
                    let turn = Turn {
                        layout,
                        bx,
                        by,
                        smooth,
                    };
                    if culling && zb.occluded(g.x0, g.y0, g.x1, g.y1, g.zmin) {
                        stats.reyes_grids_occluded += 1;
                        forward(&turn, g, grg, false, xs, ys, heap);
                        continue;
                    }
                    if g.shaded {
                        sample(&turn, &dcx, g, grg, zb, xs, ys, heap, stats);
                        continue;
                    }
                    // Gathered into the shading group and sampled once the group
                    // is shaded: when it is full, before a grid of another
                    // material joins, and before the bucket resolves. (Items
                    // popped meanwhile are tested for occlusion without the
                    // group's samples: the test stays conservative.)
                    let mut tsh = Instant::now();
                    let Some(sel) = g.select(&dcx, region, shade) else {
                        // No micropolygon of it can win a sample in this strip
                        // (outside it, back-facing or degenerate).
                        stats.t_shade += tsh.elapsed();
                        continue;
                    };
                    if !shade.group.accepts(&dcx, &g) {
                        stats.t_shade += tsh.elapsed();
                        flush(&turn, &dcx, pending, shade, zb, xs, ys, heap, stats);
                        tsh = Instant::now();
                    }
                    let done = g.gather(&dcx, sel, shade);
                    stats.reyes_upolys_shaded += done.upolys;
                    stats.points_shaded += done.points;
                    stats.st_points += done.st_points;
                    stats.t_shade += tsh.elapsed();
                    pending.push((g, grg));
                    if shade.group.full() {
                        flush(&turn, &dcx, pending, shade, zb, xs, ys, heap, stats);
                    }
                    continue;
                }
            };
            let ts = Instant::now();
            let mut dice_t = std::time::Duration::ZERO;
            let Some((rg, _, bound)) = prim_range(&p) else {
                continue;
            };
            if culling {
                if let Some(bd) = bound {
                    if zb.occluded(bd.x0, bd.y0, bd.x1, bd.y1, bd.zmin) {
                        stats.reyes_prims_occluded += 1;
                        if let Some(n) = rg.next_from(bx + 1, by) {
                            heap.push(match top {
                                Some(item) => Queued::top(&p, item, idx(n), bd.zmin),
                                None => Queued::prim(p, idx(n), bd.zmin),
                            });
                        }
                        stats.t_reyes_split += ts.elapsed();
                        continue;
                    }
                }
            }
            let side = h.side(p.src());
            let mut decision = p.decide(&view, side, h.grow(p.src()), &frustum, MAX_GRID);
            if let Decision::Split { .. } = decision {
                // Work bounded by the image (crate::caps): past a bound the
                // piece is diced as it is.
                let n = splits_of.entry(p.src()).or_insert(0);
                if strip_splits >= caps.per_strip
                    || *n >= caps.per_prim
                    || heap.len() >= caps.pending
                {
                    decision = if bound.is_some() {
                        p.forced(&view, side, false)
                    } else {
                        // Still spanning the eye plane: dicing it would
                        // make a grid of mostly culled micropolygons (an
                        // object scaled by 1e30 around the eye made 800 000
                        // of them); past a bound it is left out.
                        Decision::Cull
                    };
                    stats.reyes_capped += u64::from(bound.is_none());
                } else {
                    *n += 1;
                    strip_splits += 1;
                }
            }
            if let Decision::Forced { eye, .. } = decision {
                if eye {
                    stats.reyes_eye_diced += 1;
                } else {
                    stats.reyes_capped += 1;
                }
            }
            match decision {
                Decision::Cull => stats.reyes_culled += 1,
                Decision::Split { dir, eye } => {
                    stats.reyes_split += 1;
                    stats.reyes_eye_split += u64::from(eye);
                    let (c0, c1) = p.split(dir, eye);
                    for c in [c0, c1] {
                        let Some((crg, z, _)) = prim_range(&c) else {
                            continue;
                        };
                        // Children go to the first bucket, at or after this
                        // one, that they meet.
                        if let Some(n) = crg.next_from(bx, by) {
                            heap.push(Queued::prim(Box::new(c), idx(n), z));
                        }
                    }
                }
                Decision::Dice { nu, nv } | Decision::Forced { nu, nv, .. } => {
                    let td = Instant::now();
                    let g = Box::new(Grid::dice(p, nu, nv, &dcx, shade, stats));
                    stats.reyes_grids += 1;
                    stats.reyes_upolys += g.micropolygons();
                    if let Some(n) = layout
                        .range(g.x0, g.y0, g.x1, g.y1)
                        .and_then(|grg| grg.next_from(bx, by))
                    {
                        heap.push(Queued::grid(g, idx(n)));
                    }
                    dice_t = td.elapsed();
                    stats.t_reyes_dice += dice_t;
                }
            }
            stats.t_reyes_split += ts.elapsed().saturating_sub(dice_t);
        }
        let turn = Turn {
            layout,
            bx,
            by,
            smooth,
        };
        flush(&turn, &dcx, pending, shade, zb, xs, ys, heap, stats);
        zb.resolve(stats, ctx.scene.render.othreshold);
        finish(tile, zb, stats);
    }
    // Every item is filed in a bucket of the strip, so the queue is empty here.
    debug_assert!(heap.is_empty());
}

/// The bucket (bx, by) being processed, and what sampling it reads.
struct Turn<'a> {
    layout: &'a Layout,
    bx: i64,
    by: i64,
    smooth: bool,
}

/// After its turn in the bucket (`sampled`, or occluded there), forwards grid `g`
/// (bucket range `grg`, of its bound when popped) to the next bucket it overlaps;
/// frees it after its last. (xs, ys): its raster positions, if sampled.
fn forward(
    t: &Turn,
    mut g: Box<Grid>,
    grg: Range,
    sampled: bool,
    xs: &[f64],
    ys: &[f64],
    heap: &mut BinaryHeap<Queued>,
) {
    if grg.next_from(t.bx + 1, t.by).is_none() {
        return;
    }
    // A sampled grid keeps only the micropolygons later buckets meet.
    let later = Later::new(t.layout, t.bx, t.by);
    if sampled && !g.retain(xs, ys, |x0, y0, x1, y1| later.meets(x0, y0, x1, y1)) {
        return;
    }
    if let Some(n) = t
        .layout
        .range(g.x0, g.y0, g.x1, g.y1)
        .and_then(|rg| rg.next_from(t.bx + 1, t.by))
    {
        heap.push(Queued::grid(g, (n.1 * t.layout.nbx + n.0) as u32));
    }
}

/// Samples the shaded grid `g` into the bucket's z-buffer and forwards it.
#[allow(clippy::too_many_arguments)] // the bucket's state
fn sample(
    t: &Turn,
    cx: &DiceCtx,
    g: Box<Grid>,
    grg: Range,
    zb: &mut ZBuffer,
    xs: &mut Vec<f64>,
    ys: &mut Vec<f64>,
    heap: &mut BinaryHeap<Queued>,
    stats: &mut Stats,
) {
    let tsm = Instant::now();
    g.raster(cx.view.proj, xs, ys);
    zb.sample_grid(&g, xs, ys, t.smooth, stats);
    stats.t_hide += tsm.elapsed();
    forward(t, g, grg, true, xs, ys, heap);
}

/// Shades the grids gathered in the shading group (`pending`, in order), then
/// samples and forwards each.
#[allow(clippy::too_many_arguments)] // the bucket's state
fn flush(
    t: &Turn,
    cx: &DiceCtx,
    pending: &mut Vec<(Box<Grid>, Range)>,
    sc: &mut ShadeScratch,
    zb: &mut ZBuffer,
    xs: &mut Vec<f64>,
    ys: &mut Vec<f64>,
    heap: &mut BinaryHeap<Queued>,
    stats: &mut Stats,
) {
    debug_assert_eq!(pending.len(), sc.group.grids());
    if pending.is_empty() {
        return;
    }
    let tsh = Instant::now();
    sc.group.shade(cx, &mut sc.shading, &mut stats.shading);
    for (k, (g, _)) in pending.iter_mut().enumerate() {
        stats.transparent_grids += u64::from(g.take(&sc.group, k));
    }
    sc.group.clear();
    stats.t_shade += tsh.elapsed();
    for (g, grg) in pending.drain(..) {
        sample(t, cx, g, grg, zb, xs, ys, heap, stats);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn later_is_the_range_test() {
        let mut bits = crate::sampler::test_stream(5);
        let mut next = || (bits() >> 11) as f64 / (1u64 << 53) as f64;
        for (rect, m, size) in [
            (Rect::new(0, 32, 100, 96), 1, 16),
            (Rect::new(-7, 0, 45, 13), 2, 8),
            (Rect::new(3, 5, 4, 6), 0, 1),
        ] {
            let l = Layout::new(rect, m, size);
            for _ in 0..20_000 {
                let bx = (next() * l.nbx as f64) as i64;
                let by = (next() * l.nby as f64) as i64;
                let later = Later::new(&l, bx, by);
                // Bounds around the layout, some on integer (bucket) edges, some NaN.
                let v = |n: &mut dyn FnMut() -> f64, lo: i64, hi: i64| {
                    let x = lo as f64 - 20.0 + n() * (hi - lo + 40) as f64;
                    match (n() * 8.0) as u32 {
                        0 => x.floor(),
                        1 => f64::NAN,
                        _ => x,
                    }
                };
                let (a, b) = (
                    v(&mut next, rect.x0, rect.x1),
                    v(&mut next, rect.x0, rect.x1),
                );
                let (c, d) = (
                    v(&mut next, rect.y0, rect.y1),
                    v(&mut next, rect.y0, rect.y1),
                );
                // (f64::min drops a NaN: keep it.)
                let lohi = |a: f64, b: f64| {
                    if a.is_nan() || b.is_nan() {
                        (f64::NAN, b)
                    } else {
                        (a.min(b), a.max(b))
                    }
                };
                let ((x0, x1), (y0, y1)) = (lohi(a, b), lohi(c, d));
                let want = l
                    .range(x0, y0, x1, y1)
                    .and_then(|rg| rg.next_from(bx + 1, by))
                    .is_some();
                assert_eq!(
                    later.meets(x0, y0, x1, y1),
                    want,
                    "{rect:?} {bx},{by}: {x0} {y0} {x1} {y1}"
                );
            }
        }
    }
}
