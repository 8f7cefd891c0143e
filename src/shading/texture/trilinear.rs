//! Williams' trilinear MIP-map lookup ("Pyramidal Parametrics", SIGGRAPH 1983; Foley
//! §17.4.2): bilinear reads in the two pyramid levels around the footprint's size,
//! blended by the fractional level.
//!
//! Lookups run a chunk at a time (the texture node's points): the levels of detail
//! of all points first, in a plain loop, then the texel reads with the texel format
//! dispatched once per chunk rather than per read — the reads of a 1-channel 8-bit
//! texture are then one byte load and one table load per texel.

use super::level::{by_format, decode, srgb_lut, Float, Level, Lin8, Srgb8, StoreOf, Texels};
use super::{ColorSpace, Query};

/// Most points looked up at once (the evaluator's chunk).
const BATCH: usize = crate::shading::eval::CHUNK;

/// Most pyramid levels whose reads are specialised (a 2^31-texel side has 32; a
/// pyramid with more falls back to per-read dispatch).
const MAX_LEVELS: usize = 40;

/// The level of detail of `q` on a `w` × `h` base: log2 of the footprint's longer
/// axis in texels (so that no frequency above the level's aliases), 0 under a texel,
/// `f32::MAX` for a non-finite footprint (the coarsest level).
#[inline]
fn lod(q: &Query, w: f32, h: f32) -> f32 {
    let len = |d: [f32; 2]| ((d[0] * w).powi(2) + (d[1] * h).powi(2)).sqrt();
    let width = len(q.d0).max(len(q.d1));
    if width.is_finite() && width > 1.0 {
        width.log2()
    } else if width.is_finite() {
        0.0
    } else {
        f32::MAX
    }
}

/// The trilinear RGBA of each query over `levels` (finest first), into `out`.
pub(crate) fn lookup(levels: &[Level], qs: &[Query], cs: ColorSpace, out: &mut [[f32; 4]]) {
    for (qs, out) in qs.chunks(BATCH).zip(out.chunks_mut(BATCH)) {
        let (w, h) = (levels[0].w as f32, levels[0].h as f32);
        let lods: Vec<f32> = qs.iter().map(|q| lod(q, w, h)).collect();
        by_format!(levels[0], cs, |v, CH| chunk::<_, CH>(
            v, levels, qs, &lods, cs, out
        ))
    }
}

/// The texel reads of one chunk, for one texel format (`v` reads the base level).
#[inline(always)]
fn chunk<'a, S: StoreOf<'a>, const CH: usize>(
    v: S,
    levels: &'a [Level],
    qs: &[Query],
    lods: &[f32],
    cs: ColorSpace,
    out: &mut [[f32; 4]],
) {
    let mut stores = [None; MAX_LEVELS];
    for (st, l) in stores.iter_mut().zip(levels) {
        *st = v.of(l);
    }
    let top = levels.len() - 1;
    for ((q, &lod), o) in qs.iter().zip(lods).zip(out.iter_mut()) {
        if lod >= top as f32 {
            *o = match stores.get(top).copied().flatten() {
                Some(st) => decode::<S, CH>(st, 0),
                None => levels[top].texel(0, 0, cs),
            };
            continue;
        }
        // 0 ≤ lod < top here, so the conversion is the floor.
        let il = lod as usize;
        let f = lod - il as f32;
        let a = read::<S, CH>(levels, &stores, il, q, cs);
        if f == 0.0 {
            *o = a;
            continue;
        }
        let b = read::<S, CH>(levels, &stores, il + 1, q, cs);
        *o = std::array::from_fn(|i| a[i] + (b[i] - a[i]) * f);
    }
}

/// The bilinear read of `q` in level `il`, specialised when its format is known.
#[inline(always)]
fn read<'a, S: StoreOf<'a>, const CH: usize>(
    levels: &'a [Level],
    stores: &[Option<S>; MAX_LEVELS],
    il: usize,
    q: &Query,
    cs: ColorSpace,
) -> [f32; 4] {
    match stores.get(il).copied().flatten() {
        Some(st) => levels[il].bilinear_in::<S, CH>(st, q.s, q.t, q.swrap, q.twrap),
        None => levels[il].bilinear(q.s, q.t, q.swrap, q.twrap, cs),
    }
}
