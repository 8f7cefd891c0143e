//! The scan-line hider: the visible-surface algorithm of Foley, van Dam, Feiner &
//! Hughes, *Computer Graphics: Principles and Practice*, §15.6, at sample resolution.
//!
//! ```text
//!  tile prims ─▶ PT + ET (tables) ─▶ per sub-scanline: AET advance (aet)
//!                                      ─▶ invisibility guess (coherence)
//!                                      ─▶ span walk + depth coherence (span)
//!                                      ─▶ samples: id, depth  ─▶ verify guess
//!             ─▶ shade visible samples (shade: attribute planes) ─▶ SampleBuffer
//! ```
//!
//! Sub-scanlines are the stratum rows of the sample pattern ([`crate::sampler`]):
//! every pixel of a row puts its `iy`-th samples on one horizontal line, so one
//! active-edge table serves the whole row, while each sample keeps its own jittered
//! x. Each sample's coverage and depth equal the reference hider's bit for bit (see
//! module `span` for how); only exact depth ties between different surfaces may resolve
//! differently.
//!
//! Shading: with `shading_rate ≥ 1` a pixel is shaded once per visible triangle (at
//! the first of its samples that triangle wins, like MSAA) and the colour reused for
//! its other samples of that triangle; with `shading_rate < 1` every sample is shaded.
//! Attributes come from per-polygon perspective-correct planes (module `shade`).
//!
//! Work the output does not need is skipped: background runs are passed a pixel at a
//! time, and per-sample depth is only computed when the sink uses depth (EXR, library
//! sinks) — the PNG path takes the invisibility profile from the span planes instead.

mod aet;
mod coherence;
mod coverage;
mod runs;
mod shade;
mod span;
mod tables;
mod transparent;

use std::cell::RefCell;
use std::time::Instant;

use super::depth::depth_wins;
use super::{opaque_color, Hider, HiderContext};
use crate::film::SampleBuffer;
use crate::filter::Filter;
use crate::scene::Scene;
use crate::screen::PrimTable;
use crate::stats::Stats;

use aet::ActiveEdges;
use runs::Runs;
use shade::PolyHit;
use span::{SpanWalk, EXACT, NONE};
use tables::{EdgeTable, PolyTable};

/// Upper bound on the samples of one tile. Each costs ~24 bytes in the sample
/// buffer plus ~32 bytes per stratum-row pixel in the filter's scratch; 32 Ki samples
/// (~2 MB a thread) keeps that in cache and bounds the memory of wide tiles on very
/// wide images (at 4 samples and 16-row strips: tiles of ~450 pixels).
pub const MAX_TILE_SAMPLES: usize = 1 << 15;

/// Which coherences the engine uses (neither changes the image).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Coherence {
    pub depth: bool,
    pub invisibility: bool,
}

#[derive(Clone, Copy, Debug, Default)]
pub struct ScanlineHider;

impl Hider for ScanlineHider {
    /// Wide tiles: the whole strip, so each sub-scanline is walked once per strip,
    /// unless that would exceed [`MAX_TILE_SAMPLES`].
    fn tile_width(&self, scene: &Scene) -> u32 {
        let m = Filter::margin_for(scene.image.filter_width) as usize;
        let rows = scene.render.strip_height as usize + 2 * m;
        let per_col = rows * scene.image.samples as usize;
        let cols = (MAX_TILE_SAMPLES / per_col.max(1))
            .saturating_sub(2 * m)
            .max(16);
        cols.min(scene.image.width as usize) as u32
    }

    /// The fill computes the offsets of the pixels it visits; background runs are
    /// skipped without them.
    fn lazy_offsets(&self) -> bool {
        true
    }

    fn render_tile(
        &self,
        ctx: &HiderContext,
        prims: &[u32],
        samples: &mut SampleBuffer,
        stats: &mut Stats,
    ) {
        let t0 = Instant::now();
        let coh = Coherence {
            depth: ctx.scene.render.depth_coherence,
            invisibility: ctx.scene.render.invisibility_coherence,
        };
        thread_local! {
            // Per-worker buffers reused tile after tile: allocating them afresh
            // cost page faults and copies on every tile.
            static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
        }
        SCRATCH.with(|sc| {
            let sc = &mut *sc.borrow_mut();
            let exact = ctx.scene.render.exact_coverage;
            let mode = Mode {
                coherence: coh,
                // Semi-transparent layers are composited in front of the opaque depth.
                depth: ctx.needs_depth || !ctx.transparent.is_empty(),
                exact,
                // MSAA-style: the pixel's first sample on a polygon is shaded, the
                // others take its colour.
                per_pixel: ctx.scene.render.shading_rate >= 1.0,
            };
            resolve(ctx.table, prims, ctx.transparent, samples, mode, stats, sc);
            if exact {
                coverage::composite(ctx, samples, sc, t0, stats);
                see_through(ctx, samples, mode, sc, stats);
                return;
            }
            // Only covered samples are visited: background ones already hold the
            // background colour, and at typical coverage they are most of the tile.
            let runs = &mut sc.runs;
            if !mode.per_pixel {
                // Every sample shaded at its own position (c.x − ox is the pixel's
                // integer x).
                for c in &runs.covered {
                    let (k, n) = (c.sample as usize, c.n as usize);
                    let px = c.x - f64::from(samples.ox[k]);
                    for i in k..k + n {
                        runs.hits.push(PolyHit {
                            sample: i as u32,
                            poly: sc.ids[k],
                            n: 1,
                            line: c.line,
                            x: px + f64::from(samples.ox[i]),
                        });
                    }
                }
            }
            stats.samples += sc.ids.len() as u64;
            stats.samples_covered += runs.n_covered;
            let t1 = Instant::now();
            stats.t_hide += t1 - t0;
            let lines = &sc.lines;
            shade::shade_visible(
                ctx,
                &sc.pt,
                lines,
                &mut runs.hits,
                &mut sc.shade,
                stats,
                |h, ci, oi| {
                    let run = h.sample as usize..(h.sample + h.n) as usize;
                    samples.color[run.clone()].fill(opaque_color(ci, oi));
                    samples.alpha[run].fill(1.0);
                },
            );
            for &(src, dst, n) in &runs.copies {
                let c = samples.color[src as usize];
                let d = dst as usize..(dst + n) as usize;
                samples.color[d.clone()].fill(c);
                samples.alpha[d].fill(1.0);
            }
            see_through(ctx, samples, mode, sc, stats);
            // Leave `ids` all NONE for the next tile. Only the columns the fill
            // visited (the buffer's written ranges) can hold an id.
            let (w, spp) = (samples.rect.width(), samples.spp);
            for row in 0..samples.rect.height() {
                let (lo, hi) = samples.dirty_columns(row);
                sc.ids[(row * w + lo) * spp..(row * w + hi) * spp].fill(NONE);
            }
            stats.t_shade += t1.elapsed();
        });
    }
}

/// The semi-transparent primitives the resolve set aside, composited over the
/// tile's samples.
fn see_through(
    ctx: &HiderContext,
    samples: &mut SampleBuffer,
    mode: Mode,
    sc: &mut Scratch,
    stats: &mut Stats,
) {
    if sc.clear.is_empty() {
        return;
    }
    let t = Instant::now();
    transparent::composite_layers(
        ctx,
        &sc.clear,
        samples,
        &sc.lines,
        mode.per_pixel || mode.exact,
        &mut sc.transparent,
        &mut sc.shade,
        stats,
    );
    stats.t_shade += t.elapsed();
}

/// Test hook: the visible primitive of every sample of `samples` (`u32::MAX` for
/// none), with depths written to `samples.depth` — the scan-line counterpart of
/// [`super::reference::visible_ids`].
///
/// With `depth` false the engine runs as for an output without depth (PNG): only
/// the samples the exact windows settle get a depth, and the invisibility profile
/// comes from the span planes; the visible primitives must be the same.
pub fn visible_ids(
    table: &PrimTable,
    prims: &[u32],
    samples: &mut SampleBuffer,
    coherence: Coherence,
    depth: bool,
    stats: &mut Stats,
) -> Vec<u32> {
    let mut sc = Scratch::default();
    let mode = Mode {
        coherence,
        depth,
        exact: false,
        // The default fill, whose redone lines also take back hits and copies.
        per_pixel: true,
    };
    resolve(table, prims, &[], samples, mode, stats, &mut sc);
    let (mut ids, pt) = (sc.ids, sc.pt);
    for id in &mut ids {
        if *id != NONE {
            *id = pt.prim[*id as usize];
        }
    }
    ids
}

/// A tile's visibility and the working storage of resolving and shading it.
#[derive(Default)]
struct Scratch {
    /// Per sample, the visible polygon (index into `pt`) or NONE.
    ids: Vec<u32>,
    pt: PolyTable,
    et: EdgeTable,
    /// The covered samples: runs, or shading hits and copies.
    runs: Runs,
    /// Exact coverage: the visible intervals' fragments, line by line.
    frags: Vec<coverage::Fragment>,
    lines: Vec<f64>,
    shade: shade::ShadeScratch,
    /// The AET, the span walk and the per-line lists, kept for their capacity:
    /// growing them afresh on every tile was a visible share of the tile's time.
    aet: ActiveEdges,
    walk: SpanWalk,
    active: Vec<u32>,
    prev: Vec<f32>,
    cur: Vec<f32>,
    /// Semi-transparent primitives of the tile (left out of the walk), and the
    /// storage of compositing them.
    clear: Vec<u32>,
    transparent: transparent::Scratch,
}

/// Visibility for one tile, into `sc`: per sample the polygon index (into `sc.pt`)
/// or NONE, and the covered samples; depths go to `samples.depth` (with
/// `need_depth` false, only those the exact windows computed anyway). Primitives
/// of the objects `see_through` marks (per object; empty: none) are left out and
/// listed in `sc.clear`.
fn resolve(
    table: &PrimTable,
    prims: &[u32],
    see_through: &[bool],
    samples: &mut SampleBuffer,
    mode: Mode,
    stats: &mut Stats,
    sc: &mut Scratch,
) {
    let Mode {
        coherence: coh,
        depth: need_depth,
        exact,
        per_pixel,
    } = mode;
    let r = samples.rect;
    let (w, spp, sx) = (r.width(), samples.spp, samples.sx);
    let sy = spp / sx;
    // Sub-scanline heights, computed exactly as `SampleBuffer::position` does.
    let Scratch {
        ids,
        pt,
        et,
        runs,
        frags,
        lines,
        aet,
        walk,
        active,
        prev,
        cur,
        clear,
        ..
    } = sc;
    lines.clear();
    for (row, py) in (r.y0..r.y1).enumerate() {
        for iy in 0..sy {
            lines.push(py as f64 + f64::from(samples.oy[row * sy + iy]));
        }
    }
    let lines = &*lines;
    pt.clear();
    et.clear();
    clear.clear();
    for &pi in prims {
        let tri = &table.tris[pi as usize];
        if !see_through.is_empty() && see_through[tri.object as usize] {
            clear.push(pi);
            continue;
        }
        if let Some(p) = pt.push(pi, tri) {
            et.push_polygon(p, &tri.x, &tri.y, lines);
        }
    }
    et.bucket();
    stats.edges += et.len() as u64;
    stats.triangle_tiles += pt.len() as u64;

    // `ids` is all NONE here: a fresh scratch, or `render_tile` cleared what the
    // last tile wrote (a full clear per tile was a memset of the whole tile's ids).
    ids.resize(samples.len(), NONE);
    runs.reset(per_pixel);
    frags.clear();
    aet.reset();
    walk.reset();
    prev.clear();
    cur.clear();
    for (l, &y) in lines.iter().enumerate() {
        let line = l as u32;
        let (row, iy) = (l / sy, l % sy);
        let line_base = row * w * spp + iy * sx;
        aet.advance(et, line, y);
        // Each active polygon's extent on this line, from its two active edges.
        active.clear();
        for (&e, &x) in aet.ids.iter().zip(&aet.xs) {
            let p = et.poly[e as usize];
            let pi = p as usize;
            if pt.stamp[pi] != line {
                pt.stamp[pi] = line;
                pt.xl[pi] = x;
                pt.xr[pi] = x;
                active.push(p);
            } else {
                // (Intercepts are never NaN: plain compares, not f64::min/max.)
                if x < pt.xl[pi] {
                    pt.xl[pi] = x;
                }
                if x > pt.xr[pi] {
                    pt.xr[pi] = x;
                }
            }
        }
        // Crocker: guess from the previous line which polygons stay hidden.
        let guess = coh.invisibility && l > 0;
        for &p in active.iter() {
            pt.invisible[p as usize] = guess && coherence::hidden(pt, p, prev, r);
        }
        loop {
            walk.walk(pt, et, &aet.ids, &aet.xs, line, y, coh.depth, stats);
            let (line_start, frag_start) = (runs.mark(), frags.len());
            let prof = coh.invisibility.then_some(&mut *cur);
            if exact {
                if let Some(prof) = prof {
                    prof.clear();
                    prof.resize(w.div_ceil(coherence::BLOCK), 0.0);
                    coherence::profile_from_segments(pt, &walk.segs, r, y, true, prof);
                }
                coverage::fill_line(walk, r, spp, line_base, line, frags);
            } else {
                let py = r.y0 + row as i64;
                stats.depth_samples += fill_line(
                    walk, pt, samples, ids, runs, prof, need_depth, line_base, line, py, y,
                );
            }
            if !coh.invisibility {
                break;
            }
            // Verify the guess on the line actually computed; promote the polygons
            // that could be visible after all and redo the line.
            let mut redo = false;
            for &p in active.iter() {
                let pi = p as usize;
                if pt.invisible[pi] && !coherence::hidden(pt, p, cur, r) {
                    pt.invisible[pi] = false;
                    redo = true;
                }
            }
            if !redo {
                break;
            }
            stats.line_redos += 1;
            runs.rewind(line_start, |run| {
                ids[run.clone()].fill(NONE);
                samples.depth[run].fill(f32::INFINITY);
            });
            frags.truncate(frag_start);
        }
        if coh.invisibility {
            stats.invisible_polygon_lines +=
                active.iter().filter(|&&p| pt.invisible[p as usize]).count() as u64;
            std::mem::swap(prev, cur);
        }
    }
}

/// Writes the visible polygon (and, if `depth`, the depth) of every covered sample
/// of one sub-scanline from the walk's segments, lists the covered samples in
/// `runs`, and, if asked, the line's invisibility profile (farthest depth per
/// block, +∞ where background shows; see [`coherence`]). Returns how many depths
/// it interpolated for the output alone (the pure spans' samples, with `depth`).
///
/// Background runs are skipped a pixel at a time: the samples of a pixel lie in
/// [px, px + 1), so every pixel left of a background segment's floor(end) is
/// background throughout.
#[allow(clippy::too_many_arguments)]
fn fill_line(
    walk: &SpanWalk,
    pt: &PolyTable,
    samples: &mut SampleBuffer,
    ids: &mut [u32],
    runs: &mut Runs,
    mut profile: Option<&mut Vec<f32>>,
    depth: bool,
    line_base: usize,
    line: u32,
    py: i64,
    y: f64,
) -> u64 {
    let r = samples.rect;
    let (spp, sx, w) = (samples.spp, samples.sx, r.width());
    let mut depths = 0;
    // This sub-scanline's offset inside each pixel's samples (iy·sx).
    let iy_off = line_base % spp;
    let segs = &walk.segs;
    if let Some(prof) = profile.as_deref_mut() {
        prof.clear();
        prof.resize(w.div_ceil(coherence::BLOCK), 0.0);
        if !depth {
            // No per-sample depths of the pure spans: bound them from the planes.
            coherence::profile_from_segments(pt, segs, r, y, false, prof);
        }
    }
    let mut s = 0;
    let mut col = 0;
    let row = (py - r.y0) as usize;
    while col < w {
        let px = (r.x0 + col as i64) as f64;
        let base = line_base + col * spp;
        let pixel = (base - iy_off) as u32;
        let mut far = 0f32;
        let mut skip_to = col + 1;
        // Segments ending at or before px hold none of the pixel's samples (x ≥ px).
        while px >= segs[s].end {
            s += 1;
        }
        let seg = segs[s];
        if seg.end >= px + 1.0 && seg.kind != NONE && seg.kind & EXACT == 0 {
            // This pixel and the ones after it whose samples all lie in this pure
            // span (samples are < px + 1): one run each, without testing a sample
            // against the segment ends.
            let kind = seg.kind;
            let last =
                // (Positive, so truncation is the floor, without a libm call.)
                ((seg.end.min(r.x1 as f64) - r.x0 as f64) as usize).clamp(col + 1, w);
            samples.touch(row, col);
            samples.touch(row, last - 1);
            for c in col..last {
                let pxi = r.x0 + c as i64;
                let base = line_base + c * spp;
                let pixel = base - iy_off;
                samples.offsets_of_touched(pixel, pxi, py);
                ids[base..base + sx].fill(kind);
                let x0 = pxi as f64;
                runs.push_run(ids, base, sx, pixel, line, x0 + f64::from(samples.ox[base]));
                if depth {
                    depths += sx as u64;
                    let setup = &pt.setup[kind as usize];
                    let mut far = 0f32;
                    for (k, &ox) in (base..base + sx).zip(&samples.ox[base..base + sx]) {
                        let z = setup.depth(x0 + f64::from(ox), y);
                        samples.depth[k] = z;
                        far = coherence::fmax(far, z);
                    }
                    if let Some(prof) = profile.as_deref_mut() {
                        let b = c / coherence::BLOCK;
                        prof[b] = coherence::fmax(prof[b], far);
                    }
                }
            }
            col = last;
            continue;
        }
        samples.ensure_pixel_offsets(pixel as usize, r.x0 + col as i64, py);
        for (k, &ox) in (base..base + sx).zip(&samples.ox[base..base + sx]) {
            let x = px + f64::from(ox);
            while x >= segs[s].end {
                s += 1;
            }
            let kind = segs[s].kind;
            if kind == NONE {
                far = f32::INFINITY;
                // Whole pixels up to the segment's end are background too.
                let e = segs[s].end.min(r.x1 as f64) - r.x0 as f64;
                // (e > 0: truncation is the floor.)
                skip_to = skip_to.max(e as usize);
                continue;
            }
            if kind & EXACT == 0 {
                ids[k] = kind;
                runs.push_sample(ids, k, pixel as usize, line, x);
                if depth {
                    depths += 1;
                    let z = pt.setup[kind as usize].depth(x, y);
                    samples.depth[k] = z;
                    far = coherence::fmax(far, z);
                }
                continue;
            }
            let (id, z) = exact(walk, pt, kind, x, y);
            if id == NONE {
                far = f32::INFINITY;
                continue;
            }
            ids[k] = id;
            samples.depth[k] = z;
            runs.push_sample(ids, k, pixel as usize, line, x);
            far = coherence::fmax(far, z);
        }
        if let Some(prof) = profile.as_deref_mut() {
            let b = col / coherence::BLOCK;
            prof[b] = coherence::fmax(prof[b], far);
            if skip_to > col + 1 {
                // The skipped pixels' blocks saw background.
                for p in &mut prof[(col + 1) / coherence::BLOCK..=(skip_to - 1) / coherence::BLOCK]
                {
                    *p = f32::INFINITY;
                }
            }
        }
        col = skip_to;
    }
    depths
}

/// How a tile is resolved.
#[derive(Clone, Copy, Debug)]
struct Mode {
    coherence: Coherence,
    /// Whether the output needs per-sample depth.
    depth: bool,
    /// Exact horizontal coverage (fragments) instead of point samples.
    exact: bool,
    /// Shading once per pixel and polygon (shading rate ≥ 1): the fill lists
    /// hits and copies directly (see [`runs`]).
    per_pixel: bool,
}

/// An exact window: the oracle's own rule over the candidates (coverage by the edge
/// functions, f32 depths and the tie rule of [`crate::hider::depth`]).
#[inline(never)]
fn exact(walk: &SpanWalk, pt: &PolyTable, kind: u32, x: f64, y: f64) -> (u32, f32) {
    let (c0, c1) = walk.windows[(kind & !EXACT) as usize];
    let (mut best, mut bz) = (NONE, f32::INFINITY);
    for &c in &walk.cands[c0 as usize..c1 as usize] {
        let setup = &pt.setup[c as usize];
        if !setup.covers(x, y) {
            continue;
        }
        let z = setup.depth(x, y);
        let cur_key = if best == NONE {
            u64::MAX
        } else {
            pt.tie[best as usize]
        };
        if depth_wins(z, pt.tie[c as usize], bz, cur_key) {
            best = c;
            bz = z;
        }
    }
    (best, bz)
}
