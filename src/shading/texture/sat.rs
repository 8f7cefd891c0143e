//! Crow's summed-area table ("Summed-Area Tables for Texture Mapping", SIGGRAPH
//! 1984; Foley §17.4.3): the box average of the texture over the footprint's
//! bounding rectangle in four reads.
//!
//! Precision: entries are sums of up to w·h texels, and an average subtracts four of
//! them — in f32 a 1024² table keeps about one significant bit of a small box's
//! sum. The table is f64 (53 bits: sums of 8-bit texels stay exact integers up to
//! 2³⁵ texels), so the box average is accurate to the texel's own precision
//! whatever the box or the texture size.
//!
//! The table is read at fractional corners by bilinear interpolation, which makes the
//! box filter continuous in its position and size (Crow §4). Periodic textures extend
//! the table periodically: S(x, y) for any x, y counts whole periods in full, so a
//! box across the edge — or wider than the texture — needs no special case.

use super::level::Level;
use super::{ColorSpace, Wrap};

pub(crate) struct Sat {
    w: usize,
    h: usize,
    ch: usize,
    /// (w + 1) × (h + 1) × ch: sum over texels [0, x) × [0, y).
    s: Vec<f64>,
}

impl Sat {
    pub fn build(l: &Level, cs: ColorSpace) -> Sat {
        let (w, h, ch) = (l.w, l.h, l.ch);
        let row = (w + 1) * ch;
        let mut s = vec![0f64; row * (h + 1)];
        for y in 0..h {
            let mut run = [0f64; 4];
            for x in 0..w {
                let c = l.raw(x, y, cs);
                for i in 0..ch {
                    run[i] += f64::from(c[i]);
                    let k = (y + 1) * row + (x + 1) * ch + i;
                    s[k] = s[k - row] + run[i];
                }
            }
        }
        Sat { w, h, ch, s }
    }

    pub fn bytes(&self) -> usize {
        self.s.len() * 8
    }

    #[inline]
    fn at(&self, x: usize, y: usize, i: usize) -> f64 {
        self.s[(y * (self.w + 1) + x) * self.ch + i]
    }

    /// S at a fractional point of [0, w] × [0, h], bilinearly.
    fn frac(&self, x: f64, y: f64, i: usize) -> f64 {
        let x = x.clamp(0.0, self.w as f64);
        let y = y.clamp(0.0, self.h as f64);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.w), (y0 + 1).min(self.h));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let a = self.at(x0, y0, i) + (self.at(x1, y0, i) - self.at(x0, y0, i)) * fx;
        let b = self.at(x0, y1, i) + (self.at(x1, y1, i) - self.at(x0, y1, i)) * fx;
        a + (b - a) * fy
    }

    /// S over [0, x) × [0, y) with the texture repeated periodically in a direction
    /// whose wrap is periodic (whole periods counted in full), clamped otherwise.
    fn ext(&self, x: f64, y: f64, sw: Wrap, tw: Wrap, i: usize) -> f64 {
        let (w, h) = (self.w as f64, self.h as f64);
        let split = |v: f64, n: f64, periodic: bool| {
            if periodic {
                let q = (v / n).floor();
                (q, v - q * n)
            } else {
                (0.0, v.clamp(0.0, n))
            }
        };
        let (qx, rx) = split(x, w, sw == Wrap::Periodic);
        let (qy, ry) = split(y, h, tw == Wrap::Periodic);
        let total = self.at(self.w, self.h, i);
        qx * qy * total + qx * self.frac(w, ry, i) + qy * self.frac(rx, h, i) + self.frac(rx, ry, i)
    }

    /// The mean over the box [x0, x1] × [y0, y1] (texel units of this level), as
    /// stored channels. Outside a clamped direction the box is cut to the texture
    /// (the mean of what lies inside); outside a black one, the rest counts as 0.
    pub fn box_mean(&self, x0: f64, y0: f64, x1: f64, y1: f64, sw: Wrap, tw: Wrap) -> [f32; 4] {
        let (w, h) = (self.w as f64, self.h as f64);
        let cut = |a: f64, b: f64, n: f64, mode: Wrap| match mode {
            Wrap::Clamp => {
                // At least a texel's width inside, so a box wholly outside reads the
                // edge.
                let (a, b) = (a.clamp(0.0, n), b.clamp(0.0, n));
                if b - a < 1.0 {
                    let m = (0.5 * (a + b)).clamp(0.5, n - 0.5);
                    (m - 0.5, m + 0.5, 1.0)
                } else {
                    (a, b, b - a)
                }
            }
            Wrap::Black => (a.clamp(0.0, n), b.clamp(0.0, n), b - a),
            Wrap::Periodic => (a, b, b - a),
        };
        let (x0, x1, ax) = cut(x0, x1, w, sw);
        let (y0, y1, ay) = cut(y0, y1, h, tw);
        let area = ax * ay;
        let mut out = [0f32; 4];
        if area <= 0.0 {
            return out;
        }
        for (i, o) in out.iter_mut().enumerate().take(self.ch) {
            let sum = self.ext(x1, y1, sw, tw, i)
                - self.ext(x0, y1, sw, tw, i)
                - self.ext(x1, y0, sw, tw, i)
                + self.ext(x0, y0, sw, tw, i);
            *o = (sum / area) as f32;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::super::level::Texels;
    use super::*;

    #[test]
    fn box_means_match_brute_force_including_across_the_edge() {
        let (w, h) = (7, 5);
        let v: Vec<u8> = (0..w * h).map(|k| ((k * 37) % 251) as u8).collect();
        let l = Level {
            w,
            h,
            ch: 1,
            data: Texels::U8(v.clone()),
        };
        let sat = Sat::build(&l, ColorSpace::Linear);
        let brute = |x0: i64, y0: i64, x1: i64, y1: i64| {
            let mut s = 0.0;
            for y in y0..y1 {
                for x in x0..x1 {
                    let (xx, yy) = (
                        x.rem_euclid(w as i64) as usize,
                        y.rem_euclid(h as i64) as usize,
                    );
                    s += f64::from(v[yy * w + xx]) / 255.0;
                }
            }
            s / ((x1 - x0) * (y1 - y0)) as f64
        };
        for (x0, y0, x1, y1) in [(0, 0, 7, 5), (1, 1, 3, 4), (-2, -1, 3, 2), (5, 3, 16, 12)] {
            let m = sat.box_mean(
                x0 as f64,
                y0 as f64,
                x1 as f64,
                y1 as f64,
                Wrap::Periodic,
                Wrap::Periodic,
            )[0];
            let b = brute(x0, y0, x1, y1);
            assert!(
                (f64::from(m) - b).abs() < 1e-6,
                "{x0},{y0},{x1},{y1}: {m} vs {b}"
            );
        }
    }
}
