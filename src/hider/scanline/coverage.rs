//! Exact horizontal coverage: area sampling along each sub-scanline
//! (`coverage = "exact"`).
//!
//! The span walk already partitions a sub-scanline into exact intervals, each with
//! one visible polygon (Foley et al. §15.6). Instead of point-sampling those
//! intervals at jittered x, this mode integrates them over each pixel: a pixel's
//! cell on a sub-scanline receives every visible interval's overlap length as a
//! weight — the 1-D analogue of Catmull's exact-area hidden-surface filter
//! ("A hidden-surface algorithm with anti-aliasing", SIGGRAPH 1978) and of the
//! A-buffer's coverage (Carpenter 1984), with the y direction still point-sampled on
//! jittered, stratified sub-scanlines. Edges that are close to vertical are then
//! antialiased exactly; near-horizontal ones depend on the sub-scanline count.
//!
//! Each cell is stored as one sample at the pixel's centre (`SamplePattern::exact_x`),
//! with premultiplied colour `Σ wᵢ·cᵢ` and alpha `Σ wᵢ` (the filter adds
//! `(1 − Σ wᵢ)·background`), which is what the mean of infinitely many point
//! samples along the cell would give. A polygon is
//! shaded once per pixel (at its first fragment there), as in the point-sampled
//! mode with `shading_rate ≥ 1`.

use std::time::Instant;

use glam::Vec3;

use super::shade::{shade_visible, PolyHit};
use super::span::{SpanWalk, EXACT, NONE};
use super::Scratch;
use crate::film::{Rect, SampleBuffer};
use crate::hider::{opaque_color, HiderContext};
use crate::stats::Stats;

/// A visible interval's share of one pixel's cell on one sub-scanline.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Fragment {
    /// The cell (sample index).
    pub cell: u32,
    pub poly: u32,
    /// Tile column of the pixel.
    pub col: u32,
    /// Overlap length in pixels, and its midpoint.
    pub w: f32,
    pub x: f64,
    pub line: u32,
}

/// Appends the fragments of one sub-scanline (the walk's segments over the tile's
/// columns). `line_base` is the cell index of column 0 on this line.
pub(crate) fn fill_line(
    walk: &SpanWalk,
    rect: Rect,
    spp: usize,
    line_base: usize,
    line: u32,
    frags: &mut Vec<Fragment>,
) {
    let (x0, x1) = (rect.x0 as f64, rect.x1 as f64);
    let w = rect.width();
    let mut a = x0;
    for seg in &walk.segs {
        let b = seg.end.min(x1);
        if b > a {
            // Exact windows (the point-sampling tie zones around intercepts) are
            // ~1e-9 px wide: their weight is below f32 resolution, so they are left
            // out rather than resolved.
            let poly = if seg.kind & EXACT == 0 {
                seg.kind
            } else {
                NONE
            };
            if poly != NONE {
                let c0 = (a - x0).floor() as usize;
                let c1 = ((b - x0).ceil() as usize).min(w);
                for col in c0..c1 {
                    let lo = a.max(x0 + col as f64);
                    let hi = b.min(x0 + col as f64 + 1.0);
                    if hi > lo {
                        let cell = line_base + col * spp;
                        frags.push(Fragment {
                            cell: cell as u32,
                            poly,
                            col: col as u32,
                            w: (hi - lo) as f32,
                            x: 0.5 * (lo + hi),
                            line,
                        });
                    }
                }
            }
        }
        a = a.max(b);
        if a >= x1 {
            break;
        }
    }
}

/// Shades and composites the fragments of a resolved tile (`sc.frags`) into its
/// cells: one shaded point per pixel and polygon, then each cell's weighted sum in
/// the order its fragments lie along the line (so a cell's bits do not depend on the
/// tile).
pub(crate) fn composite(
    ctx: &HiderContext,
    samples: &mut SampleBuffer,
    sc: &mut Scratch,
    t0: Instant,
    stats: &mut Stats,
) {
    let frags = &sc.frags;
    // One hit per (pixel, polygon), at its first fragment in line order. The
    // fragments come line by line, so the polygons already met in a pixel of the
    // current pixel row are kept per column as a short linked list, reset at each
    // new row: linear time (a sort by (pixel, polygon) cost 14 % of the render).
    let sy = samples.spp / samples.sx;
    let w = samples.rect.width();
    let mut head = vec![NONE; w];
    // (polygon, hit, next) per list entry.
    let mut links: Vec<(u32, u32, u32)> = Vec::new();
    let mut group = Vec::with_capacity(frags.len());
    sc.runs.hits.clear();
    let (mut cur_line, mut cur_row) = (NONE, NONE);
    for f in frags {
        if f.line != cur_line {
            cur_line = f.line;
            let row = f.line / sy as u32;
            if row != cur_row {
                cur_row = row;
                head.fill(NONE);
                links.clear();
            }
        }
        let col = f.col as usize;
        let mut e = head[col];
        while e != NONE && links[e as usize].0 != f.poly {
            e = links[e as usize].2;
        }
        let hit = if e != NONE {
            links[e as usize].1
        } else {
            let h = sc.runs.hits.len() as u32;
            sc.runs.hits.push(PolyHit {
                sample: h,
                poly: f.poly,
                n: 1,
                line: f.line,
                x: f.x,
            });
            links.push((f.poly, h, head[col]));
            head[col] = links.len() as u32 - 1;
            h
        };
        group.push(hit);
    }
    let t1 = Instant::now();
    stats.t_hide += t1 - t0;
    let mut colour = vec![Vec3::ZERO; sc.runs.hits.len()];
    shade_visible(
        ctx,
        &sc.pt,
        &sc.lines,
        &mut sc.runs.hits,
        &mut sc.shade,
        stats,
        |h, ci, oi| colour[h.sample as usize] = opaque_color(ci, oi),
    );
    // Semi-transparent layers are composited in front of the cells' depth.
    let depth = ctx.needs_depth || !ctx.transparent.is_empty();
    let mut covered = 0u64;
    let mut i = 0;
    while i < frags.len() {
        let cell = frags[i].cell;
        let (mut acc, mut cov, mut z) = (Vec3::ZERO, 0f32, f32::INFINITY);
        while i < frags.len() && frags[i].cell == cell {
            let f = &frags[i];
            acc += colour[group[i] as usize] * f.w;
            cov += f.w;
            if depth {
                let y = sc.lines[f.line as usize];
                z = z.min(sc.pt.setup[f.poly as usize].depth(f.x, y));
            }
            i += 1;
        }
        // The lengths of a cell's intervals sum to at most 1 up to rounding.
        let cov = cov.min(1.0);
        let k = cell as usize;
        let pixel = k / samples.spp;
        samples.touch(pixel / w, pixel % w);
        // Premultiplied by coverage; the filter composites the background in.
        samples.color[k] = acc;
        samples.alpha[k] = cov;
        if depth {
            samples.depth[k] = z;
        }
        covered += 1;
    }
    stats.samples += samples.len() as u64;
    stats.samples_covered += covered;
    stats.t_shade += t1.elapsed();
}
