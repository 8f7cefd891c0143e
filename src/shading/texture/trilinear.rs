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

use super::level::{
    bilerp, by_format, expand_stored, srgb_lut, Float, Level, Lin8, Srgb8, StoreOf, Texels,
};
use super::{ColorSpace, Footprints, Wrap};

/// Most pyramid levels read (a 2^31-texel side has 32; a power of two, the tables'
/// index mask).
const MAX_LEVELS: usize = 64;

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
    let widths = widths(levels);
    let mut scratch = Scratch::new();
    let n = fp.len();
    for j0 in (0..n).step_by(CHUNK) {
        let m = (n - j0).min(CHUNK);
        let fp = fp.range(j0, m);
        let mut planes = out.each_mut().map(|o| &mut o[j0..j0 + m]);
        by_format!(levels[0], cs, |v, CH| chunk::<_, CH>(
            v,
            levels,
            &widths,
            &fp,
            sw,
            tw,
            &mut scratch,
            &mut planes
        ));
    }
}

/// The points of one pass (the evaluator's chunk).
const CHUNK: usize = crate::shading::eval::CHUNK;

/// The row length of each level, indexed by the level masked to `MAX_LEVELS − 1`.
fn widths(levels: &[Level]) -> [usize; MAX_LEVELS] {
    let mut w = [1; MAX_LEVELS];
    for (w, l) in w.iter_mut().zip(levels) {
        *w = l.w;
    }
    w
}

/// One chunk's per-point arrays: the levels of detail, the finer level and the
/// blend's fraction, and for each of the two levels the texel columns (`x`) and rows
/// (`y`) around each point and the positions between them.
struct Scratch {
    lod: [f32; CHUNK],
    level: [u32; CHUNK],
    frac: [f32; CHUNK],
    x: [[[i32; CHUNK]; 2]; 2],
    y: [[[i32; CHUNK]; 2]; 2],
    fx: [[f32; CHUNK]; 2],
    fy: [[f32; CHUNK]; 2],
}

impl Scratch {
    fn new() -> Box<Scratch> {
        Box::new(Scratch {
            lod: [0.0; CHUNK],
            level: [0; CHUNK],
            frac: [0.0; CHUNK],
            x: [[[0; CHUNK]; 2]; 2],
            y: [[[0; CHUNK]; 2]; 2],
            fx: [[0.0; CHUNK]; 2],
            fy: [[0.0; CHUNK]; 2],
        })
    }
}

/// 1.5·2^52: added to an f64 below 2^51 in magnitude, it leaves the nearest integer
/// (ties to even) in the low bits of the mantissa.
const MAGIC: f64 = 6_755_399_441_055_744.0;

/// ⌊x⌋ for |x| < 2^51 (beyond, a nearby integer) by [`MAGIC`], corrected down: plain
/// arithmetic, where `f64::floor` is a libm call on baseline x86-64 and a conversion
/// to an integer does not vectorise.
#[inline(always)]
fn floor_f64(x: f64) -> f64 {
    let r = (x + MAGIC) - MAGIC;
    if r > x {
        r - 1.0
    } else {
        r
    }
}

/// An integral f64 of magnitude below 2^31 as an i32, from the low mantissa bits
/// after [`MAGIC`] is added (vectorises, unlike `as`, which saturates and maps NaN to 0
/// per lane).
#[inline(always)]
fn to_i32(x: f64) -> i32 {
    (x + MAGIC).to_bits() as u32 as i32
}

/// The texel coordinates around each of `u` (s or t) in `TAPS` levels from the
/// level of each point on, on a base of side `n0`: for each level `i0`, `i0 + 1`
/// wrapped and the position between their centres — as [`Level::bilinear_in`] finds
/// them, the same values, for the modes that land on texels (periodic, clamp).
///
/// A plain loop per mode in f64 (exact: u · n is a 24-bit by at most 31-bit product),
/// which the compiler vectorises. The side of level l is ⌈n0 / 2^l⌉
/// ([`Level::downsample`] halves rounding up, and ⌈⌈n/2⌉/2⌉ = ⌈n/4⌉), from the
/// exponent bits rather than a table; for a power of two (`POW2`) it is n0 / 2^l, at
/// least 1.
fn axis<const TAPS: usize, const POW2: bool>(
    u: &[f32],
    level: &[u32],
    n0: f64,
    mode: Wrap,
    i: &mut [[[i32; CHUNK]; 2]; 2],
    frac: &mut [[f32; CHUNK]; 2],
) {
    /// From here on an f32 is an integer.
    const INTEGRAL: f64 = 16_777_216.0;
    let m = u.len();
    let level = &level[..m];
    let periodic = mode == Wrap::Periodic;
    for j in 0..m {
        let mut side = n0 * f64::from_bits(u64::from(1023 - (level[j] & 63)) << 52);
        let uf = f64::from(u[j]);
        // Periodic: whole periods removed first (exactly: u less its floor), so x is
        // in [−½, n − ½) and differs from u · n − ½ by a multiple of n: the same
        // fraction and the same texels modulo n. Beyond 2^24 (and not finite) u is
        // taken as 0.
        let ur = if !periodic {
            uf
        } else if uf.abs() < INTEGRAL {
            uf - floor_f64(uf)
        } else {
            0.0
        };
        for k in 0..TAPS {
            let n = if POW2 {
                side.max(1.0)
            } else {
                let c = floor_f64(side);
                if c < side {
                    c + 1.0
                } else {
                    c
                }
            };
            side *= 0.5;
            if periodic {
                let x = ur * n - 0.5;
                let x0 = floor_f64(x);
                frac[k][j] = (x - x0) as f32;
                // x0 is −1 … n − 1.
                i[k][0][j] = to_i32(if x0 < 0.0 { n - 1.0 } else { x0 });
                i[k][1][j] = to_i32(if x0 + 1.0 >= n { 0.0 } else { x0 + 1.0 });
            } else {
                // Beyond a texel outside, clamping reads the edge texel whatever the
                // fraction: the coordinate is held there first (NaN goes to −1).
                let x = (ur * n - 0.5).max(-1.0).min(n);
                let x0 = floor_f64(x);
                frac[k][j] = (x - x0) as f32;
                i[k][0][j] = to_i32(x0.max(0.0).min(n - 1.0));
                i[k][1][j] = to_i32((x0 + 1.0).max(0.0).min(n - 1.0));
            }
        }
    }
}

/// [`axis`] for `taps` (1 or 2) levels and a base side `n0`, the specialised loop.
fn axis_of(
    taps: usize,
    u: &[f32],
    level: &[u32],
    n0: usize,
    mode: Wrap,
    i: &mut [[[i32; CHUNK]; 2]; 2],
    frac: &mut [[f32; CHUNK]; 2],
) {
    let f = n0 as f64;
    match (taps, n0.is_power_of_two()) {
        (1, true) => axis::<1, true>(u, level, f, mode, i, frac),
        (1, false) => axis::<1, false>(u, level, f, mode, i, frac),
        (_, true) => axis::<2, true>(u, level, f, mode, i, frac),
        (_, false) => axis::<2, false>(u, level, f, mode, i, frac),
    }
}

/// The lookups of one chunk, for one texel format (`v` reads the base level; `CH`
/// stored channels), into `out`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn chunk<'a, S: StoreOf<'a>, const CH: usize>(
    v: S,
    levels: &'a [Level],
    widths: &[usize; MAX_LEVELS],
    fp: &Footprints,
    sw: Wrap,
    tw: Wrap,
    z: &mut Scratch,
    out: &mut [&mut [f32]; 4],
) {
    let n = fp.len();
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
        return expand_planes::<CH>(out, n);
    }
    let lod = &mut z.lod[..n];
    lods(fp, levels[0].w as f32, levels[0].h as f32, top as f32, lod);
    // The finer level of each point (at the top, the blend is replaced below by the
    // coarsest texel) and the blend's fraction: 0 ≤ lod ≤ top, so the conversion is
    // the floor.
    for ((l, f), &lod) in z.level[..n].iter_mut().zip(&mut z.frac[..n]).zip(&*lod) {
        *l = (lod as u32).min(top as u32 - 1);
        *f = lod - *l as f32;
    }
    if sw == Wrap::Black || tw == Wrap::Black {
        // `black` outside: texels are tested (and coverage becomes alpha), one point
        // at a time; the reads return RGBA and nothing is expanded afterwards.
        let coarsest = expand_stored(coarsest);
        for j in 0..n {
            let (il, f) = (z.level[j] as usize, z.frac[j]);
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
    // The finer level's bilinear reads into `out`, then the coarser level's, blended.
    // A chunk of magnified points (level 0, fraction 0: the near part of a textured
    // surface) blends nothing of the coarser level — a + (b − a)·0 = a — and skips
    // its reads; a chunk all at the top reads nothing.
    let (mut magnified, mut coarse) = (true, true);
    for (&f, &lod) in z.frac[..n].iter().zip(&*lod) {
        magnified &= f == 0.0;
        coarse &= lod >= top as f32;
    }
    let steps = if coarse {
        0
    } else if magnified {
        1
    } else {
        2
    };
    if steps > 0 {
        axis_of(steps, s, &z.level, levels[0].w, sw, &mut z.x, &mut z.fx);
        axis_of(steps, t, &z.level, levels[0].h, tw, &mut z.y, &mut z.fy);
    }
    for step in 0..steps {
        let (x, y, fx, fy) = (&z.x[step], &z.y[step], &z.fx[step], &z.fy[step]);
        for j in 0..n {
            let il = (z.level[j] as usize + step) & (MAX_LEVELS - 1);
            let (st, w) = (stores[il], widths[il]);
            let (xa, xb) = (x[0][j] as usize, x[1][j] as usize);
            let (ra, rb) = (y[0][j] as usize * w, y[1][j] as usize * w);
            let at = |k: usize| Level::stored::<S, CH>(st, k);
            let (a, b) = (at(ra + xa), at(ra + xb));
            let (c, d) = (at(rb + xa), at(rb + xb));
            let v = bilerp(a, b, c, d, fx[j], fy[j]);
            for (k, &v) in v.iter().enumerate() {
                out[k][j] = if step == 0 {
                    v
                } else {
                    let a = out[k][j];
                    a + (v - a) * z.frac[j]
                };
            }
        }
    }
    for (j, &lod) in lod.iter().enumerate() {
        if lod >= top as f32 {
            for k in 0..CH {
                out[k][j] = coarsest[k];
            }
        }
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
    use super::super::{level, Filter, How, Query};
    use super::*;

    /// The series against the library's log2 over the range the levels of detail
    /// use (squared widths from 1 to far beyond any texture), to f32 precision.
    #[test]
    fn log2_matches_the_library() {
        let mut x = 1.0f32;
        while x < 1e30 {
            for y in [x, x * 1.000_123, x * std::f32::consts::SQRT_2, x * 1.999_9] {
                let (a, b) = (log2(y), y.log2());
                assert!(
                    (a - b).abs() <= 2.0 * f32::EPSILON * b.abs().max(1.0),
                    "{y}: {a} {b}"
                );
            }
            x *= 2.0;
        }
        for k in 0..100 {
            assert_eq!(log2((2.0f32).powi(k)), k as f32);
        }
    }

    /// SplitMix64 (Steele, Lea & Flood 2014): a fixed sequence per seed.
    fn rng(mut x: u64) -> impl FnMut() -> u64 {
        move || {
            x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = x;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        }
    }

    /// A pseudo-random texture: `w` × `h`, `ch` channels, 8-bit or float.
    fn texture(w: usize, h: usize, ch: usize, float: bool, seed: u64) -> Level {
        let mut next = rng(seed);
        let k = w * h * ch;
        let data = if float {
            Texels::F32(
                (0..k)
                    .map(|_| (next() % 4096) as f32 / 1024.0 - 1.0)
                    .collect(),
            )
        } else {
            Texels::U8((0..k).map(|_| next() as u8).collect())
        };
        Level { w, h, ch, data }
    }

    /// The lookup one point at a time, as Williams describes it: the level from the
    /// longer axis (library log2), bilinear reads of the two levels around it
    /// ([`Level::bilinear`], the f64 path), blended; the coarsest texel at the top.
    fn reference(levels: &[Level], q: &Query, cs: ColorSpace) -> [f32; 4] {
        let (w, h) = (levels[0].w as f32, levels[0].h as f32);
        let len = |d: [f32; 2]| ((d[0] * w).powi(2) + (d[1] * h).powi(2)).sqrt();
        let width = len(q.d0).max(len(q.d1));
        let top = levels.len() - 1;
        let lod = if !width.is_finite() {
            f32::MAX
        } else if width > 1.0 {
            width.log2()
        } else {
            0.0
        };
        if lod >= top as f32 {
            return levels[top].texel(0, 0, cs);
        }
        let (il, f) = (lod as usize, lod - lod.floor());
        let a = levels[il].bilinear(q.s, q.t, q.swrap, q.twrap, cs);
        let b = levels[il + 1].bilinear(q.s, q.t, q.swrap, q.twrap, cs);
        std::array::from_fn(|k| a[k] + (b[k] - a[k]) * f)
    }

    /// The batched lookup against [`reference`] for every texel format, odd and
    /// power-of-two sizes, every wrap mode, coordinates in and far outside [0, 1]
    /// (tiled to 10^4 periods), footprints from none to wider than the texture and
    /// not finite, in runs longer than a chunk and a chunk of magnified points:
    /// equal but for the level of detail's log2 (a few ulp), most bit for bit.
    #[test]
    fn batched_lookups_match_one_at_a_time() {
        let wraps = [Wrap::Periodic, Wrap::Clamp, Wrap::Black];
        let cases = [
            (64, 64, 1, false, ColorSpace::Srgb),
            (37, 23, 3, false, ColorSpace::Linear),
            (16, 8, 4, true, ColorSpace::Linear),
            (5, 3, 2, false, ColorSpace::Srgb),
            (1, 9, 4, false, ColorSpace::Srgb),
            (1, 1, 1, true, ColorSpace::Linear),
        ];
        for (c, &(w, h, ch, float, cs)) in cases.iter().enumerate() {
            let levels = level::pyramid(&texture(w, h, ch, float, c as u64), cs);
            let n = 700;
            let mut next = rng(100 + c as u64);
            let mut unit = move || (next() >> 40) as f32 / (1u64 << 24) as f32;
            let mut v: [Vec<f32>; 6] = std::array::from_fn(|_| vec![0.0; n]);
            for j in 0..n {
                let far = [1.0, 1.0, 20.0, 1e4][j % 4];
                v[0][j] = (unit() * 2.0 - 1.0) * far + 0.5;
                v[1][j] = (unit() * 2.0 - 1.0) * far + 0.5;
            }
            for d in &mut v[2..] {
                for (j, d) in d.iter_mut().enumerate() {
                    // Log-uniform widths from 1/1000 of a texel to ~100 textures.
                    let e = unit() * 18.0 - 10.0;
                    *d = if j % 97 == 5 {
                        f32::INFINITY
                    } else if j % 50 == 7 {
                        0.0
                    } else {
                        (unit() - 0.5) * e.exp2() / w.max(h) as f32
                    };
                }
                // The second chunk magnified (it skips the coarser level).
                for d in &mut d[256..512] {
                    *d *= 1e-3;
                }
            }
            let fp = Footprints {
                s: &v[0],
                t: &v[1],
                dsx: &v[2],
                dtx: &v[3],
                dsy: &v[4],
                dty: &v[5],
            };
            for swrap in wraps {
                for twrap in wraps {
                    let mut out: [Vec<f32>; 4] = std::array::from_fn(|_| vec![0.0; n]);
                    lookup(
                        &levels,
                        &fp,
                        swrap,
                        twrap,
                        cs,
                        out.each_mut().map(|o| &mut o[..]),
                    );
                    let how = How {
                        filter: Filter::Trilinear,
                        swrap,
                        twrap,
                    };
                    let mut same = 0;
                    for j in 0..n {
                        let r = reference(&levels, &fp.query(j, how), cs);
                        let got: [f32; 4] = std::array::from_fn(|k| out[k][j]);
                        for k in 0..4 {
                            assert!(
                                (got[k] - r[k]).abs() <= 1e-5,
                                "case {c} {swrap:?}/{twrap:?} point {j} channel {k}: {got:?} vs {r:?}"
                            );
                        }
                        same += usize::from(got == r);
                    }
                    assert!(
                        same * 10 >= n * 9,
                        "case {c} {swrap:?}/{twrap:?}: {same} of {n} equal"
                    );
                }
            }
        }
    }
}
