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
use super::prim::{Bound, Decision, Frustum, View};
use super::ReyesHider;
use super::MAX_GRID;
use crate::caps::Caps;
use crate::film::{Rect, SampleBuffer};
use crate::hider::{Frame, HiderContext, StripPixels};
use crate::stats::Stats;

use super::zbuffer::ZBuffer;

enum Item {
    /// A top-level piece not yet split: its place in the strip's [`Scratch::tops`]
    /// ([`ReyesHider::top`] rebuilds the piece when it is split or diced).
    Top(u32),
    Prim(Box<Piece>),
    Grid(Box<Grid>),
}

/// A top-level piece filed in the strip, as the queue needs it until it is split
/// or diced: its name and raster bound, so that one popped only to be found
/// occluded and forwarded (15 328 of the 35 502 filed for the teapot split into
/// 32 768 patches, most of them more than once) is not rebuilt for it. 48 B a
/// piece for the whole strip, as a queue entry (`memory::REYES_STRIP_PRIM_BYTES`):
/// the bound's fields are laid out flat, as an `Option<Bound>` took 8 B more.
#[derive(Clone, Copy)]
struct Top {
    /// The bucket it is first filed in (raster index).
    bucket: u32,
    item: u32,
    /// [`ReyesHider::top_bound`], unless its hull reaches the eye plane (`eye`).
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
    zmin: f32,
    eye: bool,
}

const _: () = assert!(std::mem::size_of::<Top>() == 48);

impl Top {
    fn new(bucket: u32, item: u32, bound: Option<Bound>) -> Top {
        let b = bound.unwrap_or(Bound {
            x0: f64::NAN,
            y0: f64::NAN,
            x1: f64::NAN,
            y1: f64::NAN,
            zmin: f32::NAN,
        });
        Top {
            bucket,
            item,
            x0: b.x0,
            y0: b.y0,
            x1: b.x1,
            y1: b.y1,
            zmin: b.zmin,
            eye: bound.is_none(),
        }
    }

    fn bound(&self) -> Option<Bound> {
        (!self.eye).then_some(Bound {
            x0: self.x0,
            y0: self.y0,
            x1: self.x1,
            y1: self.y1,
            zmin: self.zmin,
        })
    }

    /// The depth it is ordered by in its buckets (as [`Queued::prim`] orders it).
    fn z(&self) -> f32 {
        if self.eye {
            f32::NEG_INFINITY
        } else {
            self.zmin
        }
    }

    /// Its key in bucket `bucket`: exactly that of the piece ([`Queued::prim`]).
    fn key(&self, h: &ReyesHider, bucket: u32) -> Key {
        let (src, path) = h.top_key(self.item);
        (bucket, self.z(), (src, path, 0))
    }

    /// [`Top::key`] in its first bucket as one integer, which sorts the strip's
    /// tops in the same order: bucket, depth as `f32::total_cmp` orders it (its
    /// bits as a signed integer, the magnitude flipped for negatives, then offset
    /// to unsigned), then the item, as top pieces' identities rise with their
    /// item ([`ReyesHider::top_key`]). Sorted by the key tuple, ~3000 tops a strip
    /// took as many instructions as the heap pushes and pops this replaced.
    fn sort_key(&self) -> u128 {
        let z = self.z().to_bits() as i32;
        let z = (z ^ (((z >> 31) as u32) >> 1) as i32) as u32 ^ 0x8000_0000;
        u128::from(self.bucket) << 64 | u128::from(z) << 32 | u128::from(self.item)
    }
}

/// What orders the queue: bucket, depth, identity.
type Key = (u32, f32, (u32, u64, u8));

/// The order items are processed in: by bucket, nearest first, ties by identity.
#[inline]
fn order(a: &Key, b: &Key) -> std::cmp::Ordering {
    a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2))
}

/// A queued item: for the bucket with raster index `bucket`, ordered nearest first,
/// ties by identity (for determinism of the work done; the picture does not depend
/// on the order at all).
///
/// One priority queue holds the items of every bucket of the strip, ordered by
/// bucket first: popping it visits the buckets in raster order and, within a bucket,
/// its items nearest first — the same order as one queue per bucket, but without a
/// strip-wide array of queues (whose retained capacity grew with the image width).
/// The strip's top-level pieces wait in [`Scratch::tops`] instead, sorted once by
/// the same key, and [`pop_for`] takes whichever of the two comes first.
struct Queued {
    bucket: u32,
    z: f32,
    tie: (u32, u64, u8),
    item: Item,
}

impl Queued {
    /// Top-level piece `tops[k]` = `t`, in bucket `bucket`.
    fn top(h: &ReyesHider, t: &Top, k: u32, bucket: u32) -> Queued {
        let (bucket, z, tie) = t.key(h, bucket);
        Queued {
            bucket,
            z,
            tie,
            item: Item::Top(k),
        }
    }
    fn key(&self) -> Key {
        (self.bucket, self.z, self.tie)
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
        order(&o.key(), &self.key())
    }
}

/// Per-worker storage reused by every bucket and strip the worker renders: the
/// queue, the bucket z-buffer and the shading batch. (Recycling grids and primitives
/// as well was measured and dropped: the recycled arrays kept their largest
/// capacity, which cost more peak memory than the allocations it saved.)
#[derive(Default)]
struct Scratch {
    heap: BinaryHeap<Queued>,
    /// The strip's top-level pieces in the order they are first processed (the
    /// queue's), from the cursor `next` on still to be popped. Filing ~3000 pieces
    /// a strip into the heap made every pop sift through them (pop and push were
    /// 641 of 18 451 perf samples for the teapot split into 32 768 patches); sorted
    /// once, the heap holds only what the strip splits, dices and forwards.
    tops: Vec<Top>,
    next: usize,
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

/// Pops the nearest item of bucket `b`, if any is left: the first, in the queue's
/// order, of the heap's and the strip's waiting top-level pieces — the item one heap
/// holding both would pop (keys are unique).
fn pop_for(
    h: &ReyesHider,
    heap: &mut BinaryHeap<Queued>,
    tops: &[Top],
    next: &mut usize,
    b: u32,
) -> Option<Queued> {
    let top = tops.get(*next).map(|t| t.key(h, t.bucket));
    let from_tops = match (&top, heap.peek()) {
        (Some(t), Some(q)) => order(t, &q.key()).is_lt(),
        (Some(_), None) => true,
        (None, _) => false,
    };
    if from_tops {
        let (bucket, z, tie) = top?;
        if bucket != b {
            return None;
        }
        let k = *next as u32;
        *next += 1;
        Some(Queued {
            bucket,
            z,
            tie,
            item: Item::Top(k),
        })
    } else if heap.peek()?.bucket == b {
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
    // The buckets a bound meets (all for none: the piece reaches the eye plane).
    let bound_range = |b: Option<Bound>| -> Option<(Range, Option<Bound>)> {
        match b {
            Some(b) => layout.range(b.x0, b.y0, b.x1, b.y1).map(|rg| (rg, Some(b))),
            None => Some((layout.all(), None)),
        }
    };
    let prim_range = |p: &Piece| bound_range(p.bound(&view, h.grow(p.src())));
    let z_of = |b: Option<Bound>| b.map_or(f32::NEG_INFINITY, |b| b.zmin);
    let Scratch {
        heap,
        tops,
        next,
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
    tops.clear();
    *next = 0;
    splits_of.clear();
    let caps = Caps::for_region(region);
    let mut strip_splits = 0u64;
    let t0 = Instant::now();
    for &item in items {
        let bound = h.top_bound(scene, proj, &view, item);
        if let Some((rg, bound)) = bound_range(bound) {
            stats.reyes_prims += 1;
            tops.push(Top::new(idx((rg.bx0, rg.by0)), item, bound));
        }
    }
    tops.sort_unstable_by_key(Top::sort_key);
    stats.t_reyes_split += t0.elapsed();
    // Split time (`t_reyes_split`) is taken per run of pieces, not per piece:
    // `mark` is when the pieces' work not yet counted began (with popping them),
    // and the clock is read only where a run ends — at a grid (timed on its own),
    // a dicing (timed as dice) or the bucket's end. Two readings for each of the
    // ~50 000 pieces popped were 1 % of a render's samples for the teapot split
    // into 32 768 patches, and an occluded one takes less time than a reading.
    let mut mark: Option<Instant> = None;
    let end_run = |mark: &mut Option<Instant>, stats: &mut Stats| {
        if let Some(m) = mark.take() {
            stats.t_reyes_split += m.elapsed();
        }
    };
    for b in 0..nb {
        let (bx, by) = (i64::from(b) % layout.nbx, i64::from(b) / layout.nbx);
        let tile = layout.bucket(bx, by);
        stats.tiles += 1;
        begin(tile.grow(m), zb);
        let Some(zb) = zb.as_mut() else {
            continue;
        };
        while let Some(q) = pop_for(h, heap, tops, next, b) {
            if matches!(q.item, Item::Grid(_)) {
                end_run(&mut mark, stats);
            } else if mark.is_none() {
                mark = Some(Instant::now());
            }
            let (mut p, known) = match q.item {
                Item::Top(k) => {
                    let t = tops[k as usize];
                    let Some((rg, bound)) = bound_range(t.bound()) else {
                        continue;
                    };
                    if let Some(bd) = bound.filter(|_| culling) {
                        if zb.occluded(bd.x0, bd.y0, bd.x1, bd.y1, bd.zmin) {
                            // Forwarded as it is, not rebuilt.
                            stats.reyes_prims_occluded += 1;
                            if let Some(n) = rg.next_from(bx + 1, by) {
                                heap.push(Queued::top(h, &t, k, idx(n)));
                            }
                            continue;
                        }
                    }
                    // Split or diced: its bound and range are those of the piece.
                    (Box::new(h.top(scene, proj, t.item)), Some((rg, bound)))
                }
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
            // (A top-level piece was tested for occlusion as it was popped.)
            let is_top = known.is_some();
            let Some((rg, bound)) = known.or_else(|| prim_range(&p)) else {
                continue;
            };
            if let Some(bd) = bound.filter(|_| culling && !is_top) {
                if zb.occluded(bd.x0, bd.y0, bd.x1, bd.y1, bd.zmin) {
                    stats.reyes_prims_occluded += 1;
                    if let Some(n) = rg.next_from(bx + 1, by) {
                        heap.push(Queued::prim(p, idx(n), bd.zmin));
                    }
                    continue;
                }
            }
            let side = h.side(p.src());
            let mut decision = p.decide(&view, side, h.grow(p.src()), &frustum, MAX_GRID);
            if let Decision::Split { .. } = decision {
                // Work bounded by the image (crate::caps): past a bound the
                // piece is diced as it is.
                let n = splits_of.entry(p.src()).or_insert(0);
                // (Pending: the queue's items, the waiting top-level pieces too.)
                if strip_splits >= caps.per_strip
                    || *n >= caps.per_prim
                    || heap.len() + (tops.len() - *next) >= caps.pending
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
                        let Some((crg, cb)) = prim_range(&c) else {
                            continue;
                        };
                        // Children go to the first bucket, at or after this
                        // one, that they meet.
                        if let Some(n) = crg.next_from(bx, by) {
                            heap.push(Queued::prim(Box::new(c), idx(n), z_of(cb)));
                        }
                    }
                }
                Decision::Dice { nu, nv } | Decision::Forced { nu, nv, .. } => {
                    let td = Instant::now();
                    let run = mark.take().unwrap_or(td);
                    stats.t_reyes_split += td.saturating_duration_since(run);
                    let g = Box::new(Grid::dice(p, nu, nv, &dcx, shade, stats));
                    stats.reyes_grids += 1;
                    stats.reyes_upolys += g.micropolygons();
                    if let Some(n) = layout
                        .range(g.x0, g.y0, g.x1, g.y1)
                        .and_then(|grg| grg.next_from(bx, by))
                    {
                        heap.push(Queued::grid(g, idx(n)));
                    }
                    let te = Instant::now();
                    stats.t_reyes_dice += te.saturating_duration_since(td);
                    mark = Some(te);
                }
            }
        }
        end_run(&mut mark, stats);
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
    debug_assert!(heap.is_empty() && *next == tops.len());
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
