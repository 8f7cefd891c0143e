//! Invisibility coherence (Crocker 1984; Foley et al. §15.6).
//!
//! After each sub-scanline the farthest visible depth is kept per block of
//! [`BLOCK`] pixels (+∞ where any sample saw background). A polygon whose *nearest*
//! depth lies behind that profile over its whole x-extent on the next sub-scanline
//! probably stays hidden there: it goes into the invisible table, and the span walk
//! skips its edges, so it costs no depth evaluations and no candidate tests.
//!
//! The guess is then checked against the profile of the line actually computed. If a
//! polygon is not provably hidden there (its occluder ended, as with the clipped
//! front face of the cube in Foley Fig. 15.40(c)), it is promoted back and the line
//! is redone. A polygon that stays in the table is behind every sample it could
//! cover, so leaving it out cannot change a single sample: the image is the same with
//! the coherence off.

use super::tables::PolyTable;
use crate::film::Rect;

/// Pixels per profile block.
pub(crate) const BLOCK: usize = 8;

/// Relative depth margin: far above the rounding of the f64 plane and of the
/// oracle's f32 depths, so "behind by the margin" means behind at every sample.
const MARGIN: f32 = 1e-6;

/// Farthest depth per block of one sub-scanline.
pub(crate) fn profile(
    depth: &[f32],
    rect: Rect,
    spp: usize,
    line_base: usize,
    sx: usize,
    out: &mut Vec<f32>,
) {
    let w = rect.width();
    out.clear();
    for b0 in (0..w).step_by(BLOCK) {
        let mut m = 0f32;
        for col in b0..(b0 + BLOCK).min(w) {
            let k = line_base + col * spp;
            for &d in &depth[k..k + sx] {
                m = m.max(d);
            }
        }
        out.push(m);
    }
}

/// Is polygon `p` (its extent on this line in `pt.xl/xr`) provably behind the
/// profile `prof` everywhere it could cover a sample?
pub(crate) fn hidden(pt: &PolyTable, p: u32, prof: &[f32], rect: Rect) -> bool {
    let pi = p as usize;
    let slack = 1e-6 * (1.0 + pt.xl[pi].abs().max(pt.xr[pi].abs()));
    let (xl, xr) = (
        pt.xl[pi] - slack - rect.x0 as f64,
        pt.xr[pi] + slack - rect.x0 as f64,
    );
    if xl < 0.0 || xr >= rect.width() as f64 {
        // Part of the extent lies outside the tile, where nothing is known.
        return false;
    }
    let (b0, b1) = (xl as usize / BLOCK, xr as usize / BLOCK);
    let far = prof[b0..=b1].iter().copied().fold(0f32, f32::max);
    pt.zmin[pi] * (1.0 - MARGIN) > far
}
