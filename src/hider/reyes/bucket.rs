//! Buckets (Cook et al. 1987 §4): the screen is processed in small rectangles so
//! only the micropolygons of one bucket are ever resident.
//!
//! Each primitive is filed in the first bucket (in raster order) whose sample region
//! meets its bound — the bucket holding its bound's top-left corner, widened by the
//! filter margin because each bucket resolves its margin samples too. Processing a
//! bucket pops its items nearest first: a primitive is split (children are filed in
//! the first bucket at or after this one that they meet) or diced into a grid; a grid
//! is shaded once, sampled, and forwarded to the next bucket it overlaps. Whatever
//! has no later bucket is freed. A row of buckets is the strip the scheduler asked
//! for.
//!
//! Occlusion culling: an item whose bound lies wholly behind the bucket's z-buffer
//! (every tile's farthest opaque depth is nearer than the item's nearest point) can
//! win no sample there. It is neither split, shaded nor sampled in that bucket, just
//! forwarded. The test is conservative and strict, so the picture is unchanged; the
//! nearest-first order makes it effective.

use std::collections::BinaryHeap;
use std::time::Instant;

use super::grid::{DiceCtx, Grid};
use super::prim::{Decision, Frustum, Prim, View};
use super::ReyesHider;
use super::MAX_GRID;
use crate::film::{Rect, SampleBuffer};
use crate::hider::{Frame, HiderContext, StripPixels};
use crate::shading::ShadeBatch;
use crate::stats::Stats;

use super::zbuffer::ZBuffer;

enum Item {
    Prim(Box<Prim>),
    Grid(Box<Grid>),
}

/// A queued item, ordered nearest first, ties by identity (for determinism of the
/// work done; the picture does not depend on the order at all).
struct Queued {
    z: f32,
    tie: (u32, u64, u8),
    item: Item,
}

impl Queued {
    fn prim(p: Prim, z: f32) -> Queued {
        Queued {
            z,
            tie: (p.src, p.path, 0),
            item: Item::Prim(Box::new(p)),
        }
    }
    fn grid(g: Box<Grid>) -> Queued {
        Queued {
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
        // BinaryHeap pops the greatest: reverse so the nearest comes first.
        o.z.total_cmp(&self.z).then(o.tie.cmp(&self.tie))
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
        let (r, m, b) = (self.rect, self.margin, self.size);
        let bx0 = (x0.floor() as i64 - r.x0 - m).div_euclid(b).max(0);
        let bx1 = (x1.floor() as i64 - r.x0 + m)
            .div_euclid(b)
            .min(self.nbx - 1);
        let by0 = (y0.floor() as i64 - r.y0 - m).div_euclid(b).max(0);
        let by1 = (y1.floor() as i64 - r.y0 + m)
            .div_euclid(b)
            .min(self.nby - 1);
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

/// Renders one strip bucket by bucket and filters each bucket into `out`.
pub fn render_strip(
    h: &ReyesHider,
    ctx: &HiderContext,
    frame: &Frame,
    out: &mut StripPixels,
    stats: &mut Stats,
) {
    let rect = out.rect;
    let m = frame.filter.margin();
    let bg = ctx.scene.image.background;
    let layout = Layout::new(rect, m, i64::from(ctx.scene.render.bucket_size));
    run(
        h,
        ctx,
        &layout,
        |r| SampleBuffer::new(r, frame.pattern, bg),
        |tile, zb, stats| {
            let tf = Instant::now();
            out.commit(frame.filter, &zb.s, tile);
            stats.t_filter += tf.elapsed();
        },
        stats,
    );
}

/// Resolves exactly the samples of `samples` as one bucket.
pub fn render_samples(
    h: &ReyesHider,
    ctx: &HiderContext,
    samples: &mut SampleBuffer,
    stats: &mut Stats,
) {
    let r = samples.rect;
    let size = r.width().max(r.height()).max(1) as i64;
    let layout = Layout::new(r, 0, size);
    let mut template = Some(samples.clone());
    let mut result = None;
    run(
        h,
        ctx,
        &layout,
        |_| template.take().expect("one bucket"),
        |_, zb, _| result = Some(zb.s),
        stats,
    );
    if let Some(s) = result {
        *samples = s;
    }
}

fn run(
    h: &ReyesHider,
    ctx: &HiderContext,
    layout: &Layout,
    mut new_buffer: impl FnMut(Rect) -> SampleBuffer,
    mut finish: impl FnMut(Rect, ZBuffer, &mut Stats),
    stats: &mut Stats,
) {
    let scene = ctx.scene;
    let proj = ctx.projection;
    let view = View {
        proj,
        eye_d: 0.5 * proj.near,
        side: f64::from(scene.render.shading_rate).sqrt(),
    };
    let dcx = DiceCtx {
        view: &view,
        scene,
        sources: &h.sources,
        cam_to_world: h.cam_to_world,
    };
    let culling = scene.render.occlusion_culling;
    let smooth = scene.render.reyes_smooth;
    let (r, m) = (layout.rect, layout.margin);
    if layout.nbx <= 0 || layout.nby <= 0 {
        return;
    }
    // The strip's sample region, as a frustum for culling.
    let frustum = Frustum::new(
        proj,
        (r.x0 - m) as f64,
        (r.y0 - m) as f64,
        (r.x1 + m) as f64,
        (r.y1 + m) as f64,
    );
    let nb = (layout.nbx * layout.nby) as usize;
    let mut queues: Vec<Vec<Queued>> = (0..nb).map(|_| Vec::new()).collect();
    let idx = |bx: i64, by: i64| (by * layout.nbx + bx) as usize;
    let prim_range = |p: &Prim| -> Option<(Range, f32, Option<super::prim::Bound>)> {
        match p.bound(&view) {
            Some(b) => layout
                .range(b.x0, b.y0, b.x1, b.y1)
                .map(|rg| (rg, b.zmin, Some(b))),
            None => Some((layout.all(), f32::NEG_INFINITY, None)),
        }
    };
    let t0 = Instant::now();
    for p in h.prims_for((r.y0 - m) as f64, (r.y1 + m) as f64) {
        if let Some((rg, z, _)) = prim_range(&p) {
            stats.reyes_prims += 1;
            let (bx, by) = (rg.bx0, rg.by0);
            queues[idx(bx, by)].push(Queued::prim(p, z));
        }
    }
    stats.t_reyes_split += t0.elapsed();
    let mut batch = ShadeBatch::default();
    for by in 0..layout.nby {
        for bx in 0..layout.nbx {
            let tile = layout.bucket(bx, by);
            stats.tiles += 1;
            let mut zb = ZBuffer::new(new_buffer(tile.grow(m)), proj.near, proj.far);
            let mut heap: BinaryHeap<Queued> = std::mem::take(&mut queues[idx(bx, by)]).into();
            while let Some(q) = heap.pop() {
                match q.item {
                    Item::Prim(mut p) => {
                        let ts = Instant::now();
                        let mut dice_t = std::time::Duration::ZERO;
                        let Some((rg, _, bound)) = prim_range(&p) else {
                            continue;
                        };
                        if culling {
                            if let Some(b) = bound {
                                if zb.occluded(b.x0, b.y0, b.x1, b.y1, b.zmin) {
                                    stats.reyes_prims_occluded += 1;
                                    if let Some((nx, ny)) = rg.next_from(bx + 1, by) {
                                        queues[idx(nx, ny)].push(Queued::prim(*p, b.zmin));
                                    }
                                    stats.t_reyes_split += ts.elapsed();
                                    continue;
                                }
                            }
                        }
                        match p.decide(&view, &frustum, MAX_GRID) {
                            Decision::Cull => stats.reyes_culled += 1,
                            Decision::EyeDrop => stats.reyes_eye_dropped += 1,
                            Decision::Split { dir, eye } => {
                                stats.reyes_split += 1;
                                stats.reyes_eye_split += u64::from(eye);
                                let (a, b) = p.split(dir, eye);
                                for c in [a, b] {
                                    let Some((crg, z, _)) = prim_range(&c) else {
                                        continue;
                                    };
                                    match crg.next_from(bx, by) {
                                        Some((nx, ny)) if (nx, ny) == (bx, by) => {
                                            heap.push(Queued::prim(c, z))
                                        }
                                        Some((nx, ny)) => {
                                            queues[idx(nx, ny)].push(Queued::prim(c, z))
                                        }
                                        None => {}
                                    }
                                }
                            }
                            Decision::Dice { nu, nv } => {
                                let td = Instant::now();
                                let g = Box::new(Grid::dice(&p, nu, nv, &dcx));
                                stats.reyes_grids += 1;
                                stats.reyes_upolys += g.micropolygons();
                                if let Some(grg) = layout.range(g.x0, g.y0, g.x1, g.y1) {
                                    match grg.next_from(bx, by) {
                                        Some((nx, ny)) if (nx, ny) == (bx, by) => {
                                            heap.push(Queued::grid(g))
                                        }
                                        Some((nx, ny)) => queues[idx(nx, ny)].push(Queued::grid(g)),
                                        None => {}
                                    }
                                }
                                dice_t = td.elapsed();
                                stats.t_reyes_dice += dice_t;
                            }
                        }
                        stats.t_reyes_split += ts.elapsed().saturating_sub(dice_t);
                    }
                    Item::Grid(mut g) => {
                        let Some(grg) = layout.range(g.x0, g.y0, g.x1, g.y1) else {
                            continue;
                        };
                        if culling && zb.occluded(g.x0, g.y0, g.x1, g.y1, g.zmin) {
                            stats.reyes_grids_occluded += 1;
                        } else {
                            if !g.shaded {
                                let tsh = Instant::now();
                                g.shade(scene, proj.eye, &mut batch);
                                stats.reyes_upolys_shaded += g.micropolygons();
                                stats.points_shaded += ((g.nu + 1) * (g.nv + 1)) as u64;
                                stats.t_shade += tsh.elapsed();
                            }
                            let tsm = Instant::now();
                            zb.sample_grid(&g, smooth, stats);
                            stats.t_hide += tsm.elapsed();
                        }
                        if let Some((nx, ny)) = grg.next_from(bx + 1, by) {
                            queues[idx(nx, ny)].push(Queued::grid(g));
                        }
                    }
                }
            }
            zb.resolve(stats);
            finish(tile, zb, stats);
        }
    }
}
