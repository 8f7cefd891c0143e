//! The reference hider: a deliberately simple per-sample z-buffer.
//!
//! For each triangle, every sample inside its bounding box is tested with the exact
//! edge functions of [`crate::raster`] (top-left rule on edges), its depth computed by
//! perspective-correct interpolation, and the nearest kept. Ties in depth go to the
//! lower primitive index, so the result does not depend on the order triangles are
//! visited. No coherence of any kind: this is the oracle the other hiders are tested
//! against, and it stays obviously correct rather than fast.

use std::time::Instant;

use super::{shade_hits, Hider, HiderContext, Hit};
use crate::film::SampleBuffer;
use crate::raster::TriSetup;
use crate::screen::PrimTable;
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
        let id = visible_ids(ctx.table, prims, samples, stats);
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
    let r = samples.rect;
    let spp = samples.spp;
    let n = samples.len();
    let mut id = vec![u32::MAX; n];
    for &pi in prims {
        let tri = &table.tris[pi as usize];
        let Some(setup) = TriSetup::new(&tri.x, &tri.y, &tri.z) else {
            continue;
        };
        stats.triangle_tiles += 1;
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
                    if !setup.covers(x, y) {
                        continue;
                    }
                    let z = setup.depth(x, y);
                    let cur = samples.depth[s];
                    // Exact ties go to the smaller stable key, whatever order
                    // the triangles come in.
                    if z < cur
                        || (z == cur
                            && id[s] != u32::MAX
                            && tri.key < table.tris[id[s] as usize].key)
                    {
                        samples.depth[s] = z;
                        id[s] = pi;
                    }
                }
            }
        }
    }
    id
}
