//! Williams' trilinear MIP-map lookup ("Pyramidal Parametrics", SIGGRAPH 1983; Foley
//! §17.4.2): bilinear reads in the two pyramid levels around the footprint's size,
//! blended by the fractional level.
//!
//! Lookups run a chunk at a time (the texture node's points), structure of arrays in
//! and out, in two passes:
//!
//! 1. the level of detail of every point, a plain loop over the footprints with no
//!    calls and no branches (the log2 from the float's exponent bits, [`log2`]), which
//!    the compiler vectorises;
//! 2. the texel reads, with the texel format (8-bit sRGB through the 256-entry table,
//!    8-bit linear, float) and channel count dispatched once per chunk, and the wrap
//!    modes once per chunk between the modes that land on texels (periodic, clamp:
//!    nothing tested per texel) and `black`. Only the stored channels are read and
//!    blended (one for a grey texture), and expanded to RGBA once per chunk.

use super::level::{by_format, expand_stored, srgb_lut, Float, Level, Lin8, Srgb8, StoreOf, Texels};
use super::{ColorSpace, Footprints, Wrap};

/// Most pyramid levels read (a 2^31-texel side has 32; the levels of a texture
/// larger than any the loader accepts beyond this are not used).
const MAX_LEVELS: usize = 40;

/// log2 of `x ≥ 1` (finite): the exponent from the bits and the mantissa's log by the
/// series log2 m = (2 / ln 2)·atanh z = (2 / ln 2)(z + z³/3 + z⁵/5 + z⁷/7 + …), z =
/// (m − 1)/(m + 1) (Abramowitz & Stegun 4.1.27), with the mantissa m taken in
/// [√½, √2) so |z| ≤ 0.172 and the first term left out, z⁹/9, is below 2·10⁻⁸ —
/// under f32's rounding. Powers of two (and 1) come out exact. Plain arithmetic,
/// unlike `f32::log2` (a libm call), so the level-of-detail loop vectorises.
#[inline(always)]
fn log2(x: f32) -> f32 {
    const SQRT_HALF: u32 = 0x3f35_04f3;
    const K: f32 = 2.0 / std::f32::consts::LN_2;
    let bits = x.to_bits();
    // The exponent of x / √½, so that x = 2^e·m with m ∈ [√½, √2).
    let e = (bits.wrapping_sub(SQRT_HALF) as i32) >> 23;
    let m = f32::from_bits(bits.wrapping_sub((e as u32) << 23));
    let z = (m - 1.0) / (m + 1.0);
    let z2 = z * z;
    e as f32 + K * z * (1.0 + z2 * (1.0 / 3.0 + z2 * (1.0 / 5.0 + z2 * (1.0 / 7.0))))
}

/// The level of detail of each footprint on a `w` × `h` base, into `lod`: log2 of the
/// footprint's longer axis in texels (so that no frequency above the level's
/// aliases), 0 under a texel, `top` (the coarsest level) at most and for a
/// non-finite footprint. The axes' squared lengths are compared, and the log halved,
/// rather than a square root taken.
fn lods(fp: &Footprints, w: f32, h: f32, top: f32, lod: &mut [f32]) {
    let n = lod.len();
    let (dsx, dtx, dsy, dty) = (&fp.dsx[..n], &fp.dtx[..n], &fp.dsy[..n], &fp.dty[..n]);
    for j in 0..n {
        let a = (dsx[j] * w) * (dsx[j] * w) + (dtx[j] * h) * (dtx[j] * h);
        let b = (dsy[j] * w) * (dsy[j] * w) + (dty[j] * h) * (dty[j] * h);
        // `max` keeps the other axis when one is NaN; both NaN stay NaN.
        let m = a.max(b);
        let l = 0.5 * log2(m.clamp(1.0, f32::MAX));
        lod[j] = if m.is_finite() { l.min(top) } else { top };
    }
}

/// The trilinear RGBA of each footprint over `levels` (finest first) under the wrap
/// modes, into `out` (a plane per channel, each at least as long as the footprints).
pub(crate) fn lookup(
    levels: &[Level],
    fp: &Footprints,
    sw: Wrap,
    tw: Wrap,
    cs: ColorSpace,
    mut out: [&mut [f32]; 4],
) {
    let levels = &levels[..levels.len().min(MAX_LEVELS)];
    let top = levels.len() - 1;
    let n = fp.len();
    for (j0, m) in (0..n)
        .step_by(crate::shading::eval::CHUNK)
        .map(|j0| (j0, (n - j0).min(crate::shading::eval::CHUNK)))
    {
        let fp = fp.range(j0, m);
        let mut lod = [0f32; crate::shading::eval::CHUNK];
        let lod = &mut lod[..m];
        let (w, h) = (levels[0].w as f32, levels[0].h as f32);
        lods(&fp, w, h, top as f32, lod);
        let mut planes = out.each_mut().map(|o| &mut o[j0..j0 + m]);
        by_format!(levels[0], cs, |v, CH| reads::<_, CH>(
            v,
            levels,
            &fp,
            lod,
            sw,
            tw,
            &mut planes
        ));
    }
}

/// The texel reads and blends of one chunk, for one texel format (`v` reads the base
/// level; `CH` stored channels).
#[inline(always)]
fn reads<'a, S: StoreOf<'a>, const CH: usize>(
    v: S,
    levels: &'a [Level],
    fp: &Footprints,
    lod: &[f32],
    sw: Wrap,
    tw: Wrap,
    out: &mut [&mut [f32]; 4],
) {
    let n = lod.len();
    let top = levels.len() - 1;
    let mut stores = [v; MAX_LEVELS];
    for (st, l) in stores.iter_mut().zip(levels) {
        *st = v
            .of(l)
            .expect("a pyramid's levels share their base's texel format");
    }
    let coarsest = Level::stored::<S, CH>(stores[top], 0);
    let (s, t) = (&fp.s[..n], &fp.t[..n]);
    if top == 0 {
        // A 1 × 1 texture: every footprint sees its one texel.
        for (k, o) in out.iter_mut().take(CH).enumerate() {
            o[..n].fill(coarsest[k]);
        }
    } else if sw != Wrap::Black && tw != Wrap::Black {
        for j in 0..n {
            // 0 ≤ lod ≤ top, so the conversion is the floor; at the top the blend is
            // replaced by the coarsest texel below.
            let il = (lod[j] as usize).min(top - 1);
            let f = lod[j] - il as f32;
            let a = levels[il].bilinear_stored::<S, CH>(stores[il], s[j], t[j], sw, tw);
            let b = levels[il + 1].bilinear_stored::<S, CH>(stores[il + 1], s[j], t[j], sw, tw);
            let at_top = lod[j] >= top as f32;
            for k in 0..CH {
                out[k][j] = if at_top {
                    coarsest[k]
                } else {
                    a[k] + (b[k] - a[k]) * f
                };
            }
        }
    } else {
        // `black` outside: texels are tested (and coverage becomes alpha), so the
        // reads return RGBA and nothing is expanded afterwards.
        let coarsest = expand_stored(coarsest);
        for j in 0..n {
            let il = (lod[j] as usize).min(top - 1);
            let f = lod[j] - il as f32;
            let a = levels[il].bilinear_in::<S, CH>(stores[il], s[j], t[j], sw, tw);
            let b = levels[il + 1].bilinear_in::<S, CH>(stores[il + 1], s[j], t[j], sw, tw);
            let at_top = lod[j] >= top as f32;
            for k in 0..4 {
                out[k][j] = if at_top {
                    coarsest[k]
                } else {
                    a[k] + (b[k] - a[k]) * f
                };
            }
        }
        return;
    }
    expand_planes::<CH>(out, n);
}

/// The first `CH` planes (stored channels) as RGBA planes, as [`expand_stored`]
/// expands one texel.
fn expand_planes<const CH: usize>(out: &mut [&mut [f32]; 4], n: usize) {
    let [r, g, b, a] = out;
    match CH {
        1 | 2 => {
            if CH == 2 {
                a[..n].copy_from_slice(&g[..n]);
            } else {
                a[..n].fill(1.0);
            }
            g[..n].copy_from_slice(&r[..n]);
            b[..n].copy_from_slice(&r[..n]);
        }
        3 => a[..n].fill(1.0),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The series against the library's log2 over the range the levels of detail
    /// use (squared widths from 1 to far beyond any texture), to f32 precision.
    #[test]
    fn log2_matches_the_library() {
        let mut x = 1.0f32;
        while x < 1e30 {
            for y in [x, x * 1.000_123, x * 1.414_2, x * 1.999_9] {
                let (a, b) = (log2(y), y.log2());
                assert!((a - b).abs() <= 2.0 * f32::EPSILON * b.abs().max(1.0), "{y}: {a} {b}");
            }
            x *= 2.0;
        }
        for k in 0..100 {
            assert_eq!(log2((2.0f32).powi(k)), k as f32);
        }
    }
}
