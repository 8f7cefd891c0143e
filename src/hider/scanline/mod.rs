//! The scan-line hider: the visible-surface algorithm of Foley, van Dam, Feiner &
//! Hughes, *Computer Graphics: Principles and Practice*, §15.6, at sample resolution.
//!
//! ```text
//!  tile prims ─▶ PT + ET (tables) ─▶ per sub-scanline: AET advance (aet)
//!                                      ─▶ invisibility guess (coherence)
//!                                      ─▶ span walk + depth coherence (span)
//!                                      ─▶ samples: id, depth  ─▶ verify guess
//!             ─▶ shade visible samples (hider::shade_hits) ─▶ SampleBuffer
//! ```
//!
//! Sub-scanlines are the stratum rows of the sample pattern ([`crate::sampler`]):
//! every pixel of a row puts its `iy`-th samples on one horizontal line, so one
//! active-edge table serves the whole row, while each sample keeps its own jittered
//! x. Each sample's coverage and depth equal the reference hider's bit for bit (see
//! [`span`] for how); only exact depth ties between different surfaces may resolve
//! differently.
//!
//! Shading: with `shading_rate ≥ 1` a pixel is shaded once per visible triangle (at
//! the first of its samples that triangle wins, like MSAA) and the colour reused for
//! its other samples of that triangle; with `shading_rate < 1` every sample is shaded.

mod aet;
mod coherence;
mod span;
mod tables;

use std::time::Instant;

use super::{shade_hits, Hider, HiderContext, Hit};
use crate::film::SampleBuffer;
use crate::filter::Filter;
use crate::scene::Scene;
use crate::screen::PrimTable;
use crate::stats::Stats;

use aet::ActiveEdges;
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
        let (ids, pt) = resolve(ctx.table, prims, samples, coh, stats);
        let spp = samples.spp;
        let per_pixel = ctx.scene.render.shading_rate >= 1.0;
        let mut hits = Vec::new();
        let mut covered = 0u64;
        for (pix, chunk) in ids.chunks_exact(spp).enumerate() {
            for (i, &p) in chunk.iter().enumerate() {
                if p == NONE {
                    continue;
                }
                covered += 1;
                if per_pixel && chunk[..i].contains(&p) {
                    continue;
                }
                hits.push(Hit {
                    sample: (pix * spp + i) as u32,
                    prim: pt.prim[p as usize],
                });
            }
        }
        stats.samples += ids.len() as u64;
        stats.samples_covered += covered;
        let t1 = Instant::now();
        stats.t_hide += t1 - t0;
        shade_hits(ctx, &mut hits, samples, stats);
        if per_pixel {
            for (pix, chunk) in ids.chunks_exact(spp).enumerate() {
                for (i, &p) in chunk.iter().enumerate() {
                    if p == NONE {
                        continue;
                    }
                    if let Some(j) = chunk[..i].iter().position(|&q| q == p) {
                        let (src, dst) = (pix * spp + j, pix * spp + i);
                        samples.color[dst] = samples.color[src];
                        samples.alpha[dst] = 1.0;
                    }
                }
            }
        }
        stats.t_shade += t1.elapsed();
    }
}

/// Test hook: the visible primitive of every sample of `samples` (`u32::MAX` for
/// none), with depths written to `samples.depth` — the scan-line counterpart of
/// [`super::reference::visible_ids`].
pub fn visible_ids(
    table: &PrimTable,
    prims: &[u32],
    samples: &mut SampleBuffer,
    coherence: Coherence,
    stats: &mut Stats,
) -> Vec<u32> {
    let (mut ids, pt) = resolve(table, prims, samples, coherence, stats);
    for id in &mut ids {
        if *id != NONE {
            *id = pt.prim[*id as usize];
        }
    }
    ids
}

/// Visibility for one tile: per sample the polygon index (into the returned table)
/// or NONE; depths go to `samples.depth`.
fn resolve(
    table: &PrimTable,
    prims: &[u32],
    samples: &mut SampleBuffer,
    coh: Coherence,
    stats: &mut Stats,
) -> (Vec<u32>, PolyTable) {
    let r = samples.rect;
    let (w, spp, sx) = (r.width(), samples.spp, samples.sx);
    let sy = spp / sx;
    // Sub-scanline heights, computed exactly as `SampleBuffer::position` does.
    let mut lines = Vec::with_capacity(r.height() * sy);
    for (row, py) in (r.y0..r.y1).enumerate() {
        for iy in 0..sy {
            lines.push(py as f64 + f64::from(samples.oy[row * sy + iy]));
        }
    }
    let mut pt = PolyTable::default();
    let mut et = EdgeTable::default();
    for &pi in prims {
        let tri = &table.tris[pi as usize];
        if let Some(p) = pt.push(pi, tri) {
            et.push_polygon(p, &tri.x, &tri.y, &lines);
        }
    }
    et.bucket();
    stats.edges += et.len() as u64;
    stats.triangle_tiles += pt.len() as u64;

    let mut ids = vec![NONE; samples.len()];
    let mut aet = ActiveEdges::default();
    let mut walk = SpanWalk::default();
    let mut active: Vec<u32> = Vec::new();
    let (mut prev, mut cur) = (Vec::new(), Vec::new());
    for (l, &y) in lines.iter().enumerate() {
        let line = l as u32;
        let (row, iy) = (l / sy, l % sy);
        let line_base = row * w * spp + iy * sx;
        aet.advance(&et, line, y);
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
                pt.xl[pi] = pt.xl[pi].min(x);
                pt.xr[pi] = pt.xr[pi].max(x);
            }
        }
        // Crocker: guess from the previous line which polygons stay hidden.
        let guess = coh.invisibility && l > 0;
        for &p in &active {
            pt.invisible[p as usize] = guess && coherence::hidden(&pt, p, &prev, r);
        }
        loop {
            walk.walk(
                &mut pt, &mut et, &aet.ids, &aet.xs, line, y, coh.depth, stats,
            );
            fill_line(&walk, &pt, samples, &mut ids, line_base, y);
            if !coh.invisibility {
                break;
            }
            coherence::profile(&samples.depth, r, spp, line_base, sx, &mut cur);
            // Verify the guess on the line actually computed; promote the polygons
            // that could be visible after all and redo the line.
            let mut redo = false;
            for &p in &active {
                let pi = p as usize;
                if pt.invisible[pi] && !coherence::hidden(&pt, p, &cur, r) {
                    pt.invisible[pi] = false;
                    redo = true;
                }
            }
            if !redo {
                break;
            }
            stats.line_redos += 1;
            for col in 0..w {
                let k = line_base + col * spp;
                ids[k..k + sx].fill(NONE);
                samples.depth[k..k + sx].fill(f32::INFINITY);
            }
        }
        if coh.invisibility {
            stats.invisible_polygon_lines +=
                active.iter().filter(|&&p| pt.invisible[p as usize]).count() as u64;
            std::mem::swap(&mut prev, &mut cur);
        }
    }
    (ids, pt)
}

/// Writes the visible polygon and depth of every sample of one sub-scanline from the
/// walk's segments.
fn fill_line(
    walk: &SpanWalk,
    pt: &PolyTable,
    samples: &mut SampleBuffer,
    ids: &mut [u32],
    line_base: usize,
    y: f64,
) {
    let r = samples.rect;
    let (spp, sx) = (samples.spp, samples.sx);
    let segs = &walk.segs;
    let mut s = 0;
    for col in 0..r.width() {
        let px = (r.x0 + col as i64) as f64;
        let base = line_base + col * spp;
        for (k, &ox) in (base..base + sx).zip(&samples.ox[base..base + sx]) {
            let x = px + f64::from(ox);
            while x >= segs[s].end {
                s += 1;
            }
            let kind = segs[s].kind;
            if kind == NONE {
                continue;
            }
            if kind & EXACT == 0 {
                ids[k] = kind;
                samples.depth[k] = pt.setup[kind as usize].depth(x, y);
                continue;
            }
            // Exact window: the oracle's own rule over the candidates.
            let (c0, c1) = walk.windows[(kind & !EXACT) as usize];
            let (mut best, mut bz) = (NONE, f32::INFINITY);
            for &c in &walk.cands[c0 as usize..c1 as usize] {
                let setup = &pt.setup[c as usize];
                if !setup.covers(x, y) {
                    continue;
                }
                let z = setup.depth(x, y);
                if z < bz || (z == bz && pt.tie[c as usize] < pt.tie[best as usize]) {
                    best = c;
                    bz = z;
                }
            }
            if best != NONE {
                ids[k] = best;
                samples.depth[k] = bz;
            }
        }
    }
}
