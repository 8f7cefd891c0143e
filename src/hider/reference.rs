//! The reference hider: a deliberately simple per-sample z-buffer.
//!
//! For each triangle, every sample inside its bounding box is tested with the exact
//! edge functions of [`crate::raster`] (top-left rule on edges), its depth computed by
//! perspective-correct interpolation, and the nearest kept. Depths within the tie
//! band go to the smaller stable key (the surface listed first; [`super::depth`]),
//! so the result does not depend on the order triangles are visited (short of three
//! surfaces within two bands of each other). No coherence of any kind: this is the
//! oracle the other hiders are tested against, and it stays obviously correct
//! rather than fast.
//!
//! Semi-transparent surfaces take no part in that z-buffer: every sample of theirs
//! nearer than the opaque depth becomes a layer, shaded at the sample and
//! composited front to back over the opaque surface ([`super::transparency`]).

use std::time::Instant;

use super::depth::depth_wins;
use super::transparency::{composite, Layer};
use super::{shade_hits, shade_points, Hider, HiderContext, Hit};
use crate::film::SampleBuffer;
use crate::raster::TriSetup;
use crate::screen::PrimTable;
use crate::screen::ScreenTri;
use crate::stats::Stats;

pub struct ReferenceHider;

impl Hider for ReferenceHider {
    fn render_tile(
        &self,
        ctx: &HiderContext,
        prims: &[u32],
        samples: &mut SampleBuffer,
        stats: &mut Stats,
    ) {
        let t0 = Instant::now();
        let n = samples.len();
        let see_through = |p: &u32| {
            !ctx.transparent.is_empty()
                && ctx.transparent[ctx.table.tris[*p as usize].object as usize]
        };
        let (clear, opaque): (Vec<u32>, Vec<u32>) = if ctx.transparent.is_empty() {
            (Vec::new(), prims.to_vec())
        } else {
            prims.iter().partition(|p| see_through(p))
        };
        let id = visible_ids(ctx.table, &opaque, samples, stats);
        let mut hits: Vec<Hit> = id
            .iter()
            .enumerate()
            .filter(|(_, &p)| p != u32::MAX)
            .map(|(s, &p)| Hit {
                sample: s as u32,
                prim: p,
            })
            .collect();
        stats.samples += n as u64;
        stats.samples_covered += hits.len() as u64;
        let t1 = Instant::now();
        stats.t_hide += t1 - t0;
        shade_hits(ctx, &mut hits, samples, stats);
        if !clear.is_empty() {
            // Every sample of a semi-transparent triangle in front of the opaque
            // surface, shaded at the sample.
            let (mut hits, mut cov) = (Vec::new(), Vec::new());
            for &pi in &clear {
                let tri = &ctx.table.tris[pi as usize];
                let Some(setup) = TriSetup::new(&tri.x, &tri.y, &tri.z) else {
                    continue;
                };
                for_covered(&setup, tri, samples, stats, &mut cov);
                for &(s, z) in &cov {
                    if z < samples.depth[s] {
                        let sample = s as u32;
                        hits.push((Hit { sample, prim: pi }, z));
                    }
                }
            }
            let mut pts: Vec<Hit> = hits.iter().map(|h| h.0).collect();
            let mut shaded = Vec::with_capacity(pts.len());
            shade_points(ctx, &mut pts, samples, stats, |h, c, o| {
                shaded.push((h.sample, h.prim, c, o));
            });
            // (sample, prim) is unique per layer: match the shaded points back.
            shaded.sort_unstable_by_key(|x| (x.0, x.1));
            hits.sort_unstable_by_key(|(h, _)| (h.sample, h.prim));
            let mut layers: Vec<Layer> = hits
                .iter()
                .zip(&shaded)
                .map(|((h, z), &(_, _, c, o))| Layer {
                    sample: h.sample,
                    z: *z,
                    key: u128::from(ctx.table.tris[h.prim as usize].key),
                    c,
                    o,
                })
                .collect();
            composite(samples, &mut layers, ctx.scene.render.othreshold);
        }
        stats.t_shade += t1.elapsed();
    }
}

/// The visibility pass alone: fills `samples.depth` and returns the visible
/// primitive of every sample (`u32::MAX` for none). Other hiders are tested against
/// this, sample by sample.
#[allow(clippy::needless_range_loop)] // s indexes four parallel buffers
pub fn visible_ids(
    table: &PrimTable,
    prims: &[u32],
    samples: &mut SampleBuffer,
    stats: &mut Stats,
) -> Vec<u32> {
    let n = samples.len();
    let mut id = vec![u32::MAX; n];
    let mut cov = Vec::new();
    for &pi in prims {
        let tri = &table.tris[pi as usize];
        let Some(setup) = TriSetup::new(&tri.x, &tri.y, &tri.z) else {
            continue;
        };
        stats.triangle_tiles += 1;
        for_covered(&setup, tri, samples, stats, &mut cov);
        for &(s, z) in &cov {
            // The tie rule (`depth`): depths within the tie band go to the
            // smaller stable key, whatever order the triangles come in.
            let cur_key = match id[s] {
                u32::MAX => u64::MAX,
                i => table.tris[i as usize].key,
            };
            if depth_wins(z, tri.key, samples.depth[s], cur_key) {
                samples.depth[s] = z;
                id[s] = pi;
            }
        }
    }
    id
}

/// The samples of `samples` that `tri` covers (exact edge functions, top-left
/// rule), with their depths, in sample order, into `out`.
fn for_covered(
    setup: &TriSetup,
    tri: &ScreenTri,
    samples: &SampleBuffer,
    stats: &mut Stats,
    out: &mut Vec<(usize, f32)>,
) {
    out.clear();
    let r = samples.rect;
    let spp = samples.spp;
    let (bx0, by0, bx1, by1) = tri.bound();
    let px = crate::raster::pixel_of;
    let x0 = px(bx0).max(r.x0);
    let x1 = (px(bx1) + 1).min(r.x1);
    let y0 = px(by0).max(r.y0);
    let y1 = (px(by1) + 1).min(r.y1);
    for py in y0..y1 {
        for px in x0..x1 {
            let base = samples.pixel_index(px, py);
            for s in base..base + spp {
                let (x, y) = samples.position(s);
                stats.sample_tests += 1;
                if setup.covers(x, y) {
                    out.push((s, setup.depth(x, y)));
                }
            }
        }
    }
}
