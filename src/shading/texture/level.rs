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
        self.decode(
            (y * self.w + x) * self.ch,
            srgb_lut(),
            cs == ColorSpace::Srgb,
        )
    }

    /// Linear RGBA of the texel whose first channel is at `k`: 8-bit channels through
    /// the sRGB table `lut` when `srgb` (alpha, the last of 2 or 4 channels, is always
    /// linear), expanded to RGBA (grey replicated; alpha 1 when absent).
    #[inline(always)]
    fn decode(&self, k: usize, lut: &[f32; 256], srgb: bool) -> [f32; 4] {
        match &self.data {
            Texels::U8(v) => {
                let f = |i: usize, alpha: bool| {
                    let b = v[k + i];
                    if srgb && !alpha {
                        lut[b as usize]
                    } else {
                        f32::from(b) * (1.0 / 255.0)
                    }
                };
                match self.ch {
                    1 => {
                        let g = f(0, false);
                        [g, g, g, 1.0]
                    }
                    2 => {
                        let g = f(0, false);
                        [g, g, g, f(1, true)]
                    }
                    3 => [f(0, false), f(1, false), f(2, false), 1.0],
                    _ => [f(0, false), f(1, false), f(2, false), f(3, true)],
                }
            }
            Texels::F32(v) => match self.ch {
                1 => [v[k], v[k], v[k], 1.0],
                2 => [v[k], v[k], v[k], v[k + 1]],
                3 => [v[k], v[k + 1], v[k + 2], 1.0],
                _ => [v[k], v[k + 1], v[k + 2], v[k + 3]],
            },
        }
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
    pub fn bilinear(&self, s: f32, t: f32, sw: Wrap, tw: Wrap, cs: ColorSpace) -> [f32; 4] {
        let x = f64::from(s) * self.w as f64 - 0.5;
        let y = f64::from(t) * self.h as f64 - 0.5;
        let (x0, y0) = (floor(x), floor(y));
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        // Each coordinate wrapped once, the table fetched once (this is the inner
        // loop of trilinear and EWA).
        let (lut, srgb) = (srgb_lut(), cs == ColorSpace::Srgb);
        let xs = [wrap(x0, self.w, sw), wrap(x0 + 1, self.w, sw)];
        let ys = [wrap(y0, self.h, tw), wrap(y0 + 1, self.h, tw)];
        let at = |x: Option<usize>, y: Option<usize>| match (x, y) {
            (Some(x), Some(y)) => self.decode((y * self.w + x) * self.ch, lut, srgb),
            _ => [0.0; 4],
        };
        let a = at(xs[0], ys[0]);
        let b = at(xs[1], ys[0]);
        let c = at(xs[0], ys[1]);
        let d = at(xs[1], ys[1]);
        std::array::from_fn(|i| {
            let top = a[i] + (b[i] - a[i]) * fx;
            let bot = c[i] + (d[i] - c[i]) * fx;
            top + (bot - top) * fy
        })
    }

    /// The next coarser level: each texel the mean of (up to) 2 × 2 texels, averaged
    /// in linear space and stored back in this level's form.
    pub fn downsample(&self, cs: ColorSpace) -> Level {
        let (w, h) = (self.w.div_ceil(2).max(1), self.h.div_ceil(2).max(1));
        let ch = self.ch;
        let mut lin = vec![0f32; w * h * ch];
        for y in 0..h {
            for x in 0..w {
                let mut sum = [0f32; 4];
                let mut n = 0.0;
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let (sx, sy) = (2 * x + dx, 2 * y + dy);
                    if sx < self.w && sy < self.h {
                        let c = self.raw(sx, sy, cs);
                        for i in 0..ch {
                            sum[i] += c[i];
                        }
                        n += 1.0;
                    }
                }
                for i in 0..ch {
                    lin[(y * w + x) * ch + i] = sum[i] / n;
                }
            }
        }
        let data = match self.data {
            Texels::F32(_) => Texels::F32(lin),
            Texels::U8(_) => Texels::U8(
                lin.iter()
                    .enumerate()
                    .map(|(k, &v)| {
                        let alpha = ch % 2 == 0 && k % ch == ch - 1;
                        let e = if cs == ColorSpace::Srgb && !alpha {
                            linear_to_srgb(v)
                        } else {
                            v.clamp(0.0, 1.0)
                        };
                        (e * 255.0).round() as u8
                    })
                    .collect(),
            ),
        };
        Level { w, h, ch, data }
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
