//! Semi-transparent polygons in the scan-line hider: a second walk, after the
//! opaque one.
//!
//! The opaque polygons are resolved by the span walk as ever (module `span`): per
//! sample, the visible polygon and its depth. The semi-transparent polygons take no
//! part in it; instead, on every sub-scanline, *every* semi-transparent polygon the
//! scan is in contributes its span — from its two edges' intercepts with the line —
//! and each sample of the span that the polygon covers (the oracle's own predicate,
//! `TriSetup::covers`, so coverage is the reference hider's bit for bit) and that
//! lies in front of the opaque depth becomes a layer. A pixel's polygon is shaded
//! once (at its first sample there, as the opaque ones are) or, at shading rates
//! below 1, at every sample; the layers are then composited in depth order in
//! front of the opaque surface ([`crate::hider::transparency`]).
//!
//! Scenes without semi-transparent materials never come here.

use glam::Vec3;

use super::shade::{shade_visible, PolyHit, ShadeScratch};
use super::tables::PolyTable;
use crate::film::SampleBuffer;
use crate::hider::transparency::{composite, Layer};
use crate::hider::HiderContext;
use crate::stats::Stats;

/// Working storage, kept from tile to tile.
#[derive(Default)]
pub(crate) struct Scratch {
    pt: PolyTable,
    /// (sample, polygon, line, x, depth) of every layer found.
    found: Vec<(u32, u32, u32, f64, f32)>,
    hits: Vec<PolyHit>,
    colour: Vec<(Vec3, Vec3)>,
    layers: Vec<Layer>,
}

/// x where the triangle's edges cross the line y: its span [lo, hi] on the line.
fn span(x: &[f64; 3], y: &[f64; 3], line: f64) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..3 {
        let (x0, y0, x1, y1) = (x[k], y[k], x[(k + 1) % 3], y[(k + 1) % 3]);
        if (y0 <= line && line <= y1) || (y1 <= line && line <= y0) {
            let xi = if y0 == y1 {
                lo = lo.min(x0.min(x1));
                hi = hi.max(x0.max(x1));
                continue;
            } else {
                x0 + (line - y0) * (x1 - x0) / (y1 - y0)
            };
            lo = lo.min(xi);
            hi = hi.max(xi);
        }
    }
    (lo <= hi).then_some((lo, hi))
}

/// Finds, shades and composites the layers of the semi-transparent primitives
/// `prims` over the tile's resolved samples (their depth must be the opaque
/// depth, +∞ where none). `lines` are the tile's sub-scanline heights.
#[allow(clippy::too_many_arguments)]
pub(crate) fn composite_layers(
    ctx: &HiderContext,
    prims: &[u32],
    samples: &mut SampleBuffer,
    lines: &[f64],
    per_pixel: bool,
    sc: &mut Scratch,
    shade: &mut ShadeScratch,
    stats: &mut Stats,
) {
    let Scratch {
        pt,
        found,
        hits,
        colour,
        layers,
    } = sc;
    pt.clear();
    found.clear();
    for &pi in prims {
        pt.push(pi, &ctx.table.tris[pi as usize]);
    }
    let r = samples.rect;
    let (spp, sx) = (samples.spp, samples.sx);
    let sy = spp / sx;
    let w = r.width();
    // Edges within this distance of a sample are decided by the exact test anyway;
    // it only widens the columns looked at.
    const SLACK: f64 = 1e-6;
    for p in 0..pt.len() {
        let tri = &ctx.table.tris[pt.prim[p] as usize];
        let setup = &pt.setup[p];
        let (_, by0, _, by1) = tri.bound();
        let l0 = lines.partition_point(|&l| l < by0);
        let l1 = lines.partition_point(|&l| l <= by1);
        for l in l0..l1 {
            let y = lines[l];
            let Some((lo, hi)) = span(&tri.x, &tri.y, y) else {
                continue;
            };
            let c0 = (crate::raster::pixel_of(lo - SLACK) - r.x0).max(0);
            let c1 = (crate::raster::pixel_of(hi + SLACK) - r.x0).min(w as i64 - 1);
            let (row, iy) = (l / sy, l % sy);
            let py = r.y0 + row as i64;
            for col in c0..=c1 {
                let px = r.x0 + col;
                let pixel = (row * w + col as usize) * spp;
                samples.ensure_pixel_offsets(pixel, px, py);
                for k in pixel + iy * sx..pixel + (iy + 1) * sx {
                    let x = px as f64 + f64::from(samples.ox[k]);
                    stats.sample_tests += 1;
                    if !setup.covers(x, y) {
                        continue;
                    }
                    let z = setup.depth(x, y);
                    if z < samples.depth[k] {
                        found.push((k as u32, p as u32, l as u32, x, z));
                    }
                }
            }
        }
    }
    if found.is_empty() {
        return;
    }
    // One shaded point per pixel and polygon (its first sample), or per sample.
    found.sort_unstable_by_key(|f| {
        let pixel = f.0 as usize / spp;
        if per_pixel {
            (pixel, f.1, f.0)
        } else {
            (f.0 as usize, f.1, 0)
        }
    });
    hits.clear();
    let mut of = Vec::with_capacity(found.len());
    for (i, f) in found.iter().enumerate() {
        let same = i > 0 && {
            let g = found[i - 1];
            per_pixel && g.1 == f.1 && g.0 as usize / spp == f.0 as usize / spp
        };
        if !same {
            hits.push(PolyHit {
                sample: hits.len() as u32,
                poly: f.1,
                n: 1,
                line: f.2,
                x: f.3,
            });
        }
        of.push(hits.len() as u32 - 1);
    }
    colour.clear();
    colour.resize(hits.len(), (Vec3::ZERO, Vec3::ZERO));
    shade_visible(ctx, pt, lines, hits, shade, stats, |h, c, o| {
        colour[h.sample as usize] = (c, o);
    });
    layers.clear();
    layers.extend(found.iter().zip(&of).map(|(f, &h)| Layer {
        sample: f.0,
        z: f.4,
        key: u128::from(pt.tie[f.1 as usize]),
        c: colour[h as usize].0,
        o: colour[h as usize].1,
    }));
    composite(samples, layers, ctx.scene.render.othreshold);
}
