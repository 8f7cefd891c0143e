//! Invisibility coherence (Crocker 1984; Foley et al. §15.6).
//!
//! While each sub-scanline is filled, the farthest visible depth is kept per block of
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

use super::span::{Seg, EXACT, NONE};
use super::tables::PolyTable;
use crate::film::Rect;
use crate::hider::depth::TIE_EPS;

/// Pixels per profile block.
pub(crate) const BLOCK: usize = 8;

/// The larger of two profile depths, which are never NaN: a plain compare, where
/// `f32::max` also handles NaN (several instructions on every block of every line).
#[inline]
pub(crate) fn fmax(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// Relative depth margin: far above the rounding of the f64 plane and of the
/// oracle's f32 depths, so "behind by the margin" means behind at every sample.
const MARGIN: f32 = 1e-6;

/// Folds the pure spans of one sub-scanline into its profile `prof` without
/// per-sample depths: depth along a span is monotone (1/z is affine in x), so the
/// farthest of a span's samples is at most the farther of the plane's depths at
/// the span's ends, which bounds every block the span touches. The plane differs from the
/// samples' f32 depths by far less than [`MARGIN`], so the profile stays an upper
/// bound of what the samples hold. Background spans mark their blocks +∞.
///
/// With `windows` the exact windows' blocks are marked +∞ too (when no per-sample
/// depth of theirs is folded in, as in exact-coverage mode).
pub(crate) fn profile_from_segments(
    pt: &PolyTable,
    segs: &[Seg],
    rect: Rect,
    y: f64,
    windows: bool,
    prof: &mut [f32],
) {
    let (x0, x1) = (rect.x0 as f64, rect.x1 as f64);
    let mut a = x0;
    for seg in segs {
        let b = seg.end.min(x1);
        if b > a {
            let (c0, c1) = (
                (a - x0) as usize / BLOCK,
                ((b - x0) as usize / BLOCK).min(prof.len() - 1),
            );
            if seg.kind == NONE || (windows && seg.kind & EXACT != 0) {
                prof[c0..=c1].fill(f32::INFINITY);
            } else if seg.kind & EXACT == 0 {
                // One bound for the whole span (spans are mostly a block or two
                // long; a bound per block cost more than it tightened).
                let (wl, wh) = (pt.w(seg.kind, a, y), pt.w(seg.kind, b, y));
                let far = if wl > 0.0 && wh > 0.0 {
                    (1.0 / wl.min(wh)) as f32
                } else {
                    f32::INFINITY
                };
                for p in &mut prof[c0..=c1] {
                    *p = fmax(*p, far);
                }
            }
        }
        a = a.max(b);
        if a >= x1 {
            break;
        }
    }
}

/// Is polygon `p` (its extent on this line in `pt.xl/xr`) provably behind the
/// profile `prof` everywhere it could cover a sample?
///
/// Asked for every active polygon on every line (twice for the invisible ones), so
/// it is kept lean: intercepts are never NaN (plain compares), and the first block
/// the polygon is not behind ends the test.
#[inline]
pub(crate) fn hidden(pt: &PolyTable, p: u32, prof: &[f32], rect: Rect) -> bool {
    let pi = p as usize;
    let (l, r) = (pt.xl[pi], pt.xr[pi]);
    let (al, ar) = (l.abs(), r.abs());
    let slack = 1e-6 * (1.0 + if al > ar { al } else { ar });
    let (xl, xr) = (l - slack - rect.x0 as f64, r + slack - rect.x0 as f64);
    if xl < 0.0 || xr >= rect.width() as f64 {
        // Part of the extent lies outside the tile, where nothing is known.
        return false;
    }
    let (b0, b1) = (xl as usize / BLOCK, xr as usize / BLOCK);
    // Depths are positive; the test is "nearest depth behind every block's farthest"
    // by more than the tie band (within it, a smaller key would win).
    let near = pt.zmin[pi] * (1.0 - MARGIN) * (1.0 - TIE_EPS);
    near > 0.0 && prof[b0..=b1].iter().all(|&far| near > far)
}
