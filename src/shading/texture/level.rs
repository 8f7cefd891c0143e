//! One resolution of a texture: texels as stored (8-bit stays 8-bit), wrap modes,
//! point and bilinear reads, and the next coarser MIP level (Williams, "Pyramidal
//! Parametrics", SIGGRAPH 1983; Foley §17.4.2).

use std::sync::OnceLock;

use super::{ColorSpace, Wrap};

/// Texel storage.
#[derive(Clone, Debug)]
pub(crate) enum Texels {
    /// 8-bit channels: sRGB-encoded colour (alpha linear) or linear data, by the
    /// texture's colour space.
    U8(Vec<u8>),
    /// Linear floats (EXR, HDR, 16-bit sources).
    F32(Vec<f32>),
}

/// One image of the pyramid.
#[derive(Clone, Debug)]
pub(crate) struct Level {
    pub w: usize,
    pub h: usize,
    /// Stored channels: 1 (grey), 2 (grey, alpha), 3 (RGB) or 4 (RGBA).
    pub ch: usize,
    pub data: Texels,
}

/// sRGB transfer function (IEC 61966-2-1) → linear.
fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

fn linear_to_srgb(v: f32) -> f32 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.003_130_8 {
        v * 12.92
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// The 8-bit sRGB encoding of a linear value, `(linear_to_srgb(v) · 255)` rounded, the
/// same byte for every f32, without its `powf`: the least linear value of each byte
/// (found once by bisection over the f32s with the exact function, which is monotone)
/// and a table of the byte at 4096 evenly spaced values; a value's byte is its bin's,
/// stepped up past the thresholds inside the bin (at most two: the encoding's steepest
/// slope, 12.92 · 255 at 0, is 0.8 bytes per bin). The MIP pyramid of an sRGB texture
/// encodes every texel of every level.
pub(crate) struct SrgbEncoder {
    /// `least[k]`: the least f32 whose byte is at least k (`least[0]` unused).
    least: [f32; 256],
    /// The byte at k / BINS.
    bin: [u8; SrgbEncoder::BINS + 1],
}

impl SrgbEncoder {
    /// A power of two, so that v · BINS is exact and its floor is v's bin.
    const BINS: usize = 4096;

    /// The exact encoding (the reference the table reproduces).
    fn exact(v: f32) -> u8 {
        (linear_to_srgb(v) * 255.0).round() as u8
    }

    fn new() -> SrgbEncoder {
        let mut least = [0f32; 256];
        for (k, l) in least.iter_mut().enumerate().skip(1) {
            // Bisection over the bit patterns of [0, 1] (ordered as the values).
            let (mut lo, mut hi) = (0u32, 1f32.to_bits());
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if usize::from(Self::exact(f32::from_bits(mid))) >= k {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            *l = f32::from_bits(lo);
        }
        let bin = std::array::from_fn(|i| Self::exact(i as f32 / Self::BINS as f32));
        SrgbEncoder { least, bin }
    }

    #[inline]
    pub(crate) fn encode(&self, v: f32) -> u8 {
        // NaN and v ≤ 0 give 0 and v ≥ 1 gives 255, as the exact function does.
        if v.is_nan() || v <= 0.0 {
            return 0;
        }
        let v = v.min(1.0);
        let mut b = self.bin[(v * Self::BINS as f32) as usize];
        while b < 255 && v >= self.least[usize::from(b) + 1] {
            b += 1;
        }
        b
    }
}

/// The shared [`SrgbEncoder`].
pub(crate) fn srgb_encoder() -> &'static SrgbEncoder {
    static ENC: OnceLock<SrgbEncoder> = OnceLock::new();
    ENC.get_or_init(SrgbEncoder::new)
}

/// Decoding table of 8-bit sRGB values.
pub(crate) fn srgb_lut() -> &'static [f32; 256] {
    static LUT: OnceLock<[f32; 256]> = OnceLock::new();
    LUT.get_or_init(|| std::array::from_fn(|i| srgb_to_linear(i as f32 / 255.0)))
}

/// ⌊x⌋ as an integer (saturating; NaN → 0, as `f64::floor` then `as` give): inline
/// arithmetic where `f64::floor` is a libm call on baseline x86-64.
#[inline(always)]
fn floor(x: f64) -> i64 {
    let i = x as i64;
    i - i64::from((i as f64) > x)
}

/// A texel coordinate under a wrap mode, or `None` (black outside).
#[inline]
pub(crate) fn wrap(i: i64, n: usize, mode: Wrap) -> Option<usize> {
    let n = n as i64;
    if (0..n).contains(&i) {
        // Inside, every mode agrees (and the division of `rem_euclid` is skipped).
        return Some(i as usize);
    }
    match mode {
        Wrap::Periodic => Some(i.rem_euclid(n) as usize),
        Wrap::Clamp => Some(i.clamp(0, n - 1) as usize),
        Wrap::Black => (0..n).contains(&i).then_some(i as usize),
    }
}

/// One texel format's channel reads: `get(k, alpha)` is stored channel `k`, linear.
pub(crate) trait Store: Copy {
    fn get(self, k: usize, alpha: bool) -> f32;
}

/// A [`Store`] that reads another level in its format.
pub(crate) trait StoreOf<'a>: Store {
    /// The same format's reads of level `l` (`None` if `l` is stored otherwise;
    /// the levels of one pyramid share their base's format).
    fn of(self, l: &'a Level) -> Option<Self>;
}

/// 8-bit sRGB-encoded colour through the decoding table (alpha linear).
#[derive(Clone, Copy)]
pub(crate) struct Srgb8<'a>(pub &'a [u8], pub &'a [f32; 256]);

impl Store for Srgb8<'_> {
    #[inline(always)]
    fn get(self, k: usize, alpha: bool) -> f32 {
        let b = self.0[k];
        if alpha {
            f32::from(b) * (1.0 / 255.0)
        } else {
            self.1[b as usize]
        }
    }
}

impl<'a> StoreOf<'a> for Srgb8<'a> {
    #[inline]
    fn of(self, l: &'a Level) -> Option<Self> {
        match &l.data {
            Texels::U8(d) => Some(Srgb8(d, self.1)),
            Texels::F32(_) => None,
        }
    }
}

/// 8-bit linear data.
#[derive(Clone, Copy)]
pub(crate) struct Lin8<'a>(pub &'a [u8]);

impl Store for Lin8<'_> {
    #[inline(always)]
    fn get(self, k: usize, _alpha: bool) -> f32 {
        f32::from(self.0[k]) * (1.0 / 255.0)
    }
}

impl<'a> StoreOf<'a> for Lin8<'a> {
    #[inline]
    fn of(self, l: &'a Level) -> Option<Self> {
        match &l.data {
            Texels::U8(d) => Some(Lin8(d)),
            Texels::F32(_) => None,
        }
    }
}

/// Linear floats.
#[derive(Clone, Copy)]
pub(crate) struct Float<'a>(pub &'a [f32]);

impl Store for Float<'_> {
    #[inline(always)]
    fn get(self, k: usize, _alpha: bool) -> f32 {
        self.0[k]
    }
}

impl<'a> StoreOf<'a> for Float<'a> {
    #[inline]
    fn of(self, l: &'a Level) -> Option<Self> {
        match &l.data {
            Texels::F32(d) => Some(Float(d)),
            Texels::U8(_) => None,
        }
    }
}

/// Linear RGBA of the texel whose first of `CH` channels is at `k`, expanded as
/// [`Level::texel`] does (grey replicated; alpha 1 when absent).
#[inline(always)]
pub(crate) fn decode<S: Store, const CH: usize>(v: S, k: usize) -> [f32; 4] {
    match CH {
        1 => {
            let g = v.get(k, false);
            [g, g, g, 1.0]
        }
        2 => {
            let g = v.get(k, false);
            [g, g, g, v.get(k + 1, true)]
        }
        3 => [
            v.get(k, false),
            v.get(k + 1, false),
            v.get(k + 2, false),
            1.0,
        ],
        _ => [
            v.get(k, false),
            v.get(k + 1, false),
            v.get(k + 2, false),
            v.get(k + 3, true),
        ],
    }
}

/// `CH` stored channels as RGBA, as [`decode`] expands them (grey replicated; alpha
/// 1 when absent).
#[inline(always)]
pub(crate) fn expand_stored<const CH: usize>(c: [f32; CH]) -> [f32; 4] {
    match CH {
        1 => [c[0], c[0], c[0], 1.0],
        2 => [c[0], c[0], c[0], c[CH - 1]],
        3 => [c[0], c[1], c[2 % CH], 1.0],
        _ => std::array::from_fn(|i| c[i % CH]),
    }
}

/// Bilinear interpolation of four texels' channels: `a`, `b` the upper row, `c`, `d`
/// the lower, `fx` across and `fy` down (the one arithmetic of every bilinear read,
/// so that they agree to the bit).
#[inline(always)]
pub(crate) fn bilerp<const CH: usize>(
    a: [f32; CH],
    b: [f32; CH],
    c: [f32; CH],
    d: [f32; CH],
    fx: f32,
    fy: f32,
) -> [f32; CH] {
    std::array::from_fn(|i| {
        let top = a[i] + (b[i] - a[i]) * fx;
        let bot = c[i] + (d[i] - c[i]) * fx;
        top + (bot - top) * fy
    })
}

/// Runs `$e` with `$v` the level's texels as their [`Store`] and `$ch` the stored
/// channel count as a constant: one match per call, so the expression is compiled
/// per format.
macro_rules! by_format {
    ($l:expr, $cs:expr, |$v:ident, $ch:ident| $e:expr) => {{
        let srgb = $cs == ColorSpace::Srgb;
        match (&$l.data, $l.ch, srgb) {
            (Texels::U8(d), 1, true) => { const $ch: usize = 1; let $v = Srgb8(d, srgb_lut()); $e }
            (Texels::U8(d), 2, true) => { const $ch: usize = 2; let $v = Srgb8(d, srgb_lut()); $e }
            (Texels::U8(d), 3, true) => { const $ch: usize = 3; let $v = Srgb8(d, srgb_lut()); $e }
            (Texels::U8(d), _, true) => { const $ch: usize = 4; let $v = Srgb8(d, srgb_lut()); $e }
            (Texels::U8(d), 1, false) => { const $ch: usize = 1; let $v = Lin8(d); $e }
            (Texels::U8(d), 2, false) => { const $ch: usize = 2; let $v = Lin8(d); $e }
            (Texels::U8(d), 3, false) => { const $ch: usize = 3; let $v = Lin8(d); $e }
            (Texels::U8(d), _, false) => { const $ch: usize = 4; let $v = Lin8(d); $e }
            (Texels::F32(d), 1, _) => { const $ch: usize = 1; let $v = Float(d); $e }
            (Texels::F32(d), 2, _) => { const $ch: usize = 2; let $v = Float(d); $e }
            (Texels::F32(d), 3, _) => { const $ch: usize = 3; let $v = Float(d); $e }
            (Texels::F32(d), _, _) => { const $ch: usize = 4; let $v = Float(d); $e }
        }
    }};
}
pub(crate) use by_format;

/// The texel coordinates `i` and `i + 1` under a wrap mode ([`wrap`] of each), with
/// at most one reduction (see [`wrap2_in`]).
#[inline(always)]
fn wrap2(i: i64, n: usize, mode: Wrap) -> [Option<usize>; 2] {
    if mode == Wrap::Black {
        return [wrap(i, n, mode), wrap(i + 1, n, mode)];
    }
    wrap2_in(i, n, mode).map(Some)
}

/// [`wrap2`] for the modes that land every coordinate on a texel (periodic, clamp;
/// `Black` is taken as clamp here). Periodic coordinates (a tiled texture: most
/// lookups of a repeating pattern fall outside the first tile) reduce `i` alone, by
/// a mask when `n` is a power of two, and step to the next texel modulo `n`.
#[inline(always)]
fn wrap2_in(i: i64, n: usize, mode: Wrap) -> [usize; 2] {
    let m = n as i64;
    if i >= 0 && i + 1 < m {
        return [i as usize, i as usize + 1];
    }
    if mode == Wrap::Periodic {
        let a = if n.is_power_of_two() {
            (i & (m - 1)) as usize
        } else {
            i.rem_euclid(m) as usize
        };
        let b = if a + 1 == n { 0 } else { a + 1 };
        return [a, b];
    }
    [i.clamp(0, m - 1) as usize, (i + 1).clamp(0, m - 1) as usize]
}

/// Whether stored channel `k` of `ch` is alpha (the last of 2 or 4).
#[inline(always)]
const fn is_alpha(k: usize, ch: usize) -> bool {
    ch % 2 == 0 && k == ch - 1
}

impl Level {
    pub fn bytes(&self) -> usize {
        match &self.data {
            Texels::U8(v) => v.len(),
            Texels::F32(v) => v.len() * 4,
        }
    }

    /// Linear RGBA of texel (x, y) (in range).
    #[inline]
    pub fn texel(&self, x: usize, y: usize, cs: ColorSpace) -> [f32; 4] {
        let k = (y * self.w + x) * self.ch;
        by_format!(self, cs, |v, CH| decode::<_, CH>(v, k))
    }

    /// Texel (x, y) under the wrap modes: black (0, with alpha 0) outside for
    /// `Wrap::Black`.
    #[inline]
    pub fn fetch(&self, x: i64, y: i64, sw: Wrap, tw: Wrap, cs: ColorSpace) -> [f32; 4] {
        match (wrap(x, self.w, sw), wrap(y, self.h, tw)) {
            (Some(x), Some(y)) => self.texel(x, y, cs),
            _ => [0.0; 4],
        }
    }

    /// The nearest texel to (s, t) ∈ [0, 1]² (s right, t down the image).
    pub fn point(&self, s: f32, t: f32, sw: Wrap, tw: Wrap, cs: ColorSpace) -> [f32; 4] {
        let x = (f64::from(s) * self.w as f64).floor() as i64;
        let y = (f64::from(t) * self.h as f64).floor() as i64;
        self.fetch(x, y, sw, tw, cs)
    }

    /// Bilinear interpolation between the four texels around (s, t).
    ///
    /// The texel format is dispatched once here and the read below is compiled per
    /// format ([`Store`] × channel count), so each texel is one load (and one table
    /// load for sRGB) without per-texel matches; this is the inner loop of trilinear
    /// and EWA.
    #[inline]
    pub fn bilinear(&self, s: f32, t: f32, sw: Wrap, tw: Wrap, cs: ColorSpace) -> [f32; 4] {
        by_format!(self, cs, |v, CH| self.bilinear_in::<_, CH>(v, s, t, sw, tw))
    }

    /// [`Level::bilinear`] for one texel format: `CH` stored channels read through `v`.
    #[inline(always)]
    pub(crate) fn bilinear_in<S: Store, const CH: usize>(
        &self,
        v: S,
        s: f32,
        t: f32,
        sw: Wrap,
        tw: Wrap,
    ) -> [f32; 4] {
        if sw != Wrap::Black && tw != Wrap::Black {
            return expand_stored(self.bilinear_stored::<S, CH>(v, s, t, sw, tw));
        }
        let (x0, y0, fx, fy) = self.corner(s, t);
        let (xs, ys) = (wrap2(x0, self.w, sw), wrap2(y0, self.h, tw));
        let at = |x: Option<usize>, y: Option<usize>| match (x, y) {
            (Some(x), Some(y)) => decode::<S, CH>(v, (y * self.w + x) * CH),
            _ => [0.0; 4],
        };
        let (a, b) = (at(xs[0], ys[0]), at(xs[1], ys[0]));
        let (c, d) = (at(xs[0], ys[1]), at(xs[1], ys[1]));
        bilerp(a, b, c, d, fx, fy)
    }

    /// The texel whose centre is the top-left of the four around (s, t), and the
    /// position of (s, t) between their centres. In f64: a tiled texture's
    /// coordinates reach many times the side, where f32 would lose the fraction.
    #[inline(always)]
    fn corner(&self, s: f32, t: f32) -> (i64, i64, f32, f32) {
        let x = f64::from(s) * self.w as f64 - 0.5;
        let y = f64::from(t) * self.h as f64 - 0.5;
        let (x0, y0) = (floor(x), floor(y));
        (x0, y0, (x - x0 as f64) as f32, (y - y0 as f64) as f32)
    }

    /// The bilinear read of the `CH` stored channels (linear, not expanded to RGBA)
    /// under wrap modes that land on texels (periodic or clamp; see [`wrap2_in`]):
    /// every texel read is in range, so no texel is tested ([`Level::bilinear_in`] in
    /// those modes).
    #[inline(always)]
    pub(crate) fn bilinear_stored<S: Store, const CH: usize>(
        &self,
        v: S,
        s: f32,
        t: f32,
        sw: Wrap,
        tw: Wrap,
    ) -> [f32; CH] {
        let (x0, y0, fx, fy) = self.corner(s, t);
        let [xa, xb] = wrap2_in(x0, self.w, sw);
        let [ya, yb] = wrap2_in(y0, self.h, tw);
        let (ra, rb) = (ya * self.w, yb * self.w);
        let at = |k: usize| Self::stored::<S, CH>(v, k);
        let (a, b) = (at(ra + xa), at(ra + xb));
        let (c, d) = (at(rb + xa), at(rb + xb));
        bilerp(a, b, c, d, fx, fy)
    }

    /// The `CH` stored channels of texel `k` (in texels from the start), linear.
    #[inline(always)]
    pub(crate) fn stored<S: Store, const CH: usize>(v: S, k: usize) -> [f32; CH] {
        std::array::from_fn(|c| v.get(k * CH + c, is_alpha(c, CH)))
    }

    /// The next coarser level: each texel the mean of (up to) 2 × 2 texels, averaged
    /// in linear space and stored back in this level's form.
    pub fn downsample(&self, cs: ColorSpace) -> Level {
        let (w, h) = (self.w.div_ceil(2).max(1), self.h.div_ceil(2).max(1));
        let ch = self.ch;
        let lin = by_format!(self, cs, |v, CH| self.box_2x2::<_, CH>(v, w, h));
        let data = match self.data {
            Texels::F32(_) => Texels::F32(lin),
            Texels::U8(_) => Texels::U8(
                lin.iter()
                    .enumerate()
                    .map(|(k, &v)| {
                        let alpha = ch % 2 == 0 && k % ch == ch - 1;
                        if cs == ColorSpace::Srgb && !alpha {
                            srgb_encoder().encode(v)
                        } else {
                            (v.clamp(0.0, 1.0) * 255.0).round() as u8
                        }
                    })
                    .collect(),
            ),
        };
        Level { w, h, ch, data }
    }

    /// The linear 2 × 2 box means of [`Level::downsample`] for one texel format
    /// (`CH` stored channels read through `v`), `w` × `h` of them.
    fn box_2x2<S: Store, const CH: usize>(&self, v: S, w: usize, h: usize) -> Vec<f32> {
        let mut lin = vec![0f32; w * h * CH];
        // Columns whose 2 × 2 block lies inside (all but the last of an odd width).
        let inner = self.w / 2;
        for y in 0..h {
            if 2 * y + 1 < self.h {
                // A row of whole blocks: the four texels read without tests, summed
                // in the order (and from the 0) of the general case below, so the
                // same bits.
                let (r0, r1) = (2 * y * self.w, (2 * y + 1) * self.w);
                let row = &mut lin[y * w * CH..][..inner * CH];
                for (x, o) in row.chunks_exact_mut(CH).enumerate() {
                    let at = |k: usize| Self::stored::<S, CH>(v, k);
                    let (a, b) = (at(r0 + 2 * x), at(r0 + 2 * x + 1));
                    let (c, d) = (at(r1 + 2 * x), at(r1 + 2 * x + 1));
                    for i in 0..CH {
                        o[i] = (0.0 + a[i] + b[i] + c[i] + d[i]) / 4.0;
                    }
                }
            }
            let x0 = if 2 * y + 1 < self.h { inner } else { 0 };
            for x in x0..w {
                let mut sum = [0f32; CH];
                let mut n = 0.0;
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let (sx, sy) = (2 * x + dx, 2 * y + dy);
                    if sx < self.w && sy < self.h {
                        let k = (sy * self.w + sx) * CH;
                        for (i, s) in sum.iter_mut().enumerate() {
                            // Alpha: the last of 2 or 4 channels.
                            *s += v.get(k + i, is_alpha(i, CH));
                        }
                        n += 1.0;
                    }
                }
                for (l, s) in lin[(y * w + x) * CH..][..CH].iter_mut().zip(sum) {
                    *l = s / n;
                }
            }
        }
        lin
    }

    /// Rows `y0 .. y0 + rows` as a level of their own (a cube map's face).
    pub fn rows(&self, y0: usize, rows: usize) -> Level {
        let (a, b) = (y0 * self.w * self.ch, (y0 + rows) * self.w * self.ch);
        let data = match &self.data {
            Texels::U8(v) => Texels::U8(v[a..b].to_vec()),
            Texels::F32(v) => Texels::F32(v[a..b].to_vec()),
        };
        Level {
            w: self.w,
            h: rows,
            ch: self.ch,
            data,
        }
    }

    /// The stored channels of texel (x, y), linear (not expanded to RGBA).
    pub fn raw(&self, x: usize, y: usize, cs: ColorSpace) -> [f32; 4] {
        let k = (y * self.w + x) * self.ch;
        let mut c = [0f32; 4];
        match &self.data {
            Texels::U8(v) => {
                let lut = srgb_lut();
                for i in 0..self.ch {
                    let alpha = self.ch % 2 == 0 && i == self.ch - 1;
                    c[i] = if cs == ColorSpace::Srgb && !alpha {
                        lut[v[k + i] as usize]
                    } else {
                        f32::from(v[k + i]) / 255.0
                    };
                }
            }
            Texels::F32(v) => c[..self.ch].copy_from_slice(&v[k..k + self.ch]),
        }
        c
    }
}

/// The MIP pyramid from `base` down to 1 × 1.
pub(crate) fn pyramid(base: &Level, cs: ColorSpace) -> Vec<Level> {
    let mut levels = vec![base.clone()];
    while levels.last().is_some_and(|l| l.w > 1 || l.h > 1) {
        let next = levels.last().expect("non-empty").downsample(cs);
        levels.push(next);
    }
    levels
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grey(w: usize, h: usize, f: impl Fn(usize, usize) -> u8) -> Level {
        let mut v = Vec::new();
        for y in 0..h {
            for x in 0..w {
                v.push(f(x, y));
            }
        }
        Level {
            w,
            h,
            ch: 1,
            data: Texels::U8(v),
        }
    }

    #[test]
    fn srgb_round_trips_every_byte() {
        for b in 0..=255u8 {
            let l = srgb_lut()[b as usize];
            assert_eq!((linear_to_srgb(l) * 255.0).round() as u8, b);
        }
    }

    /// The table encoder gives the exact function's byte for every f32 in [0, 1]
    /// (every 61st bit pattern: all exponents, mantissas dense around each byte's
    /// threshold) and outside it, NaN included.
    #[test]
    fn srgb_encoder_is_exact() {
        let enc = srgb_encoder();
        let mut bits = 0u32;
        while bits <= 1f32.to_bits() {
            let v = f32::from_bits(bits);
            assert_eq!(enc.encode(v), SrgbEncoder::exact(v), "{v:e}");
            bits += 61;
        }
        for k in 1..256 {
            let t = enc.least[k];
            for v in [
                t,
                f32::from_bits(t.to_bits() - 1),
                f32::from_bits(t.to_bits() + 1),
            ] {
                assert_eq!(enc.encode(v), SrgbEncoder::exact(v), "{v:e}");
            }
        }
        for v in [-1.0, -0.0, 1.0, 1.5, f32::INFINITY, f32::NAN] {
            assert_eq!(enc.encode(v), SrgbEncoder::exact(v), "{v}");
        }
    }

    #[test]
    fn wrap2_is_wrap_of_each() {
        for n in [1, 3, 4, 5, 8] {
            for mode in [Wrap::Periodic, Wrap::Clamp, Wrap::Black] {
                for i in -20..20 {
                    assert_eq!(
                        wrap2(i, n, mode),
                        [wrap(i, n, mode), wrap(i + 1, n, mode)],
                        "{i} {n} {mode:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn wrap_modes() {
        assert_eq!(wrap(-1, 4, Wrap::Periodic), Some(3));
        assert_eq!(wrap(9, 4, Wrap::Periodic), Some(1));
        assert_eq!(wrap(-1, 4, Wrap::Clamp), Some(0));
        assert_eq!(wrap(9, 4, Wrap::Clamp), Some(3));
        assert_eq!(wrap(-1, 4, Wrap::Black), None);
        assert_eq!(wrap(3, 4, Wrap::Black), Some(3));
    }

    #[test]
    fn pyramid_of_odd_sizes_averages_in_linear_space() {
        let l = grey(5, 3, |x, _| if x % 2 == 0 { 255 } else { 0 });
        let p = pyramid(&l, ColorSpace::Linear);
        let dims: Vec<_> = p.iter().map(|l| (l.w, l.h)).collect();
        assert_eq!(dims, vec![(5, 3), (3, 2), (2, 1), (1, 1)]);
        // Columns 0 and 1 average to ½ (linear data).
        assert_eq!(p[1].raw(0, 0, ColorSpace::Linear)[0], 128.0 / 255.0);
        // In sRGB, black and white average to linear ½, stored as sRGB 188.
        let p = pyramid(&l, ColorSpace::Srgb);
        let Texels::U8(v) = &p[1].data else { panic!() };
        assert_eq!(v[0], 188);
    }

    #[test]
    fn bilinear_interpolates_between_texel_centres() {
        let l = grey(2, 1, |x, _| if x == 0 { 0 } else { 255 });
        let c = |s: f32| l.bilinear(s, 0.5, Wrap::Clamp, Wrap::Clamp, ColorSpace::Linear)[0];
        assert!((c(0.25) - 0.0).abs() < 1e-6);
        assert!((c(0.5) - 0.5).abs() < 1e-6);
        assert!((c(0.75) - 1.0).abs() < 1e-6);
        assert_eq!(
            l.point(0.49, 0.5, Wrap::Clamp, Wrap::Clamp, ColorSpace::Linear)[0],
            0.0
        );
        assert_eq!(
            l.point(0.51, 0.5, Wrap::Clamp, Wrap::Clamp, ColorSpace::Linear)[0],
            1.0
        );
    }
}
