//! Samples in, pixels out: the per-tile sample buffer and the reconstruction filter.
//!
//! A hider fills a [`SampleBuffer`] for a rectangle of pixels *plus the filter margin*
//! around it. [`filter_tile`] then computes each pixel of the rectangle as the
//! filter-weighted mean of the samples around it, visiting them in a fixed order
//! (rows, then pixels, then sample index). Since sample positions and values are pure
//! functions of their pixel and index, a pixel gets the same bits whichever tile or
//! strip computes it: margins are recomputed by neighbours instead of exchanged, which
//! keeps tiles independent (and parallel) without a seam.

use glam::Vec3;

use crate::filter::Filter;
use crate::sampler::SamplePattern;

/// A rectangle of pixels [x0, x1) × [y0, y1) in full-image raster coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    pub x0: i64,
    pub y0: i64,
    pub x1: i64,
    pub y1: i64,
}

impl Rect {
    pub fn width(&self) -> usize {
        (self.x1 - self.x0).max(0) as usize
    }
    pub fn height(&self) -> usize {
        (self.y1 - self.y0).max(0) as usize
    }
    pub fn grow(&self, m: i64) -> Rect {
        Rect {
            x0: self.x0 - m,
            y0: self.y0 - m,
            x1: self.x1 + m,
            y1: self.y1 + m,
        }
    }
}

/// Samples of a rectangle of pixels, structure-of-arrays, indexed
/// `((py − y0)·w + (px − x0))·spp + i`.
#[derive(Clone, Debug)]
pub struct SampleBuffer {
    pub rect: Rect,
    pub spp: usize,
    /// x offset within its pixel of every sample.
    pub ox: Vec<f32>,
    /// y offset of stratum row iy of pixel row py: `oy[(py − y0)·sy + iy]`.
    pub oy: Vec<f32>,
    pub sx: usize,
    pub color: Vec<Vec3>,
    pub alpha: Vec<f32>,
    /// Camera-space depth; +∞ where nothing was hit.
    pub depth: Vec<f32>,
}

impl SampleBuffer {
    /// A buffer for `rect` with every sample's position filled in and its value set
    /// to `background` (alpha 0, depth +∞).
    pub fn new(rect: Rect, pattern: &SamplePattern, background: Vec3) -> Self {
        let spp = pattern.spp as usize;
        let n = rect.width() * rect.height() * spp;
        let mut ox = Vec::with_capacity(n);
        let mut oy = Vec::with_capacity(rect.height() * pattern.sy as usize);
        for py in rect.y0..rect.y1 {
            for iy in 0..pattern.sy {
                oy.push(pattern.row_offset(py, iy));
            }
            for px in rect.x0..rect.x1 {
                for i in 0..pattern.spp {
                    ox.push(pattern.col_offset(px, py, i));
                }
            }
        }
        SampleBuffer {
            rect,
            spp,
            ox,
            oy,
            sx: pattern.sx as usize,
            color: vec![background; n],
            alpha: vec![0.0; n],
            depth: vec![f32::INFINITY; n],
        }
    }

    pub fn len(&self) -> usize {
        self.color.len()
    }

    pub fn is_empty(&self) -> bool {
        self.color.is_empty()
    }

    /// Index of the first sample of pixel (px, py).
    #[inline]
    pub fn pixel_index(&self, px: i64, py: i64) -> usize {
        (((py - self.rect.y0) as usize) * self.rect.width() + (px - self.rect.x0) as usize)
            * self.spp
    }

    /// Absolute raster position of sample `k` (a buffer index).
    #[inline]
    pub fn position(&self, k: usize) -> (f64, f64) {
        let pix = k / self.spp;
        let i = k % self.spp;
        let w = self.rect.width();
        let row = pix / w;
        let px = self.rect.x0 + (pix % w) as i64;
        let py = self.rect.y0 + row as i64;
        let sy = self.spp / self.sx;
        (
            px as f64 + f64::from(self.ox[k]),
            py as f64 + f64::from(self.oy[row * sy + i / self.sx]),
        )
    }
}

/// Finished pixels of one strip (or a crop of it), ready for a sink.
#[derive(Clone, Debug, PartialEq)]
pub struct Strip {
    /// First row of the strip in the *output* image (0 = top of the output window).
    pub y0: u32,
    pub width: u32,
    pub rows: u32,
    /// Linear RGBA, colour not premultiplied by the background (background is
    /// composited in where alpha < 1).
    pub rgba: Vec<[f32; 4]>,
    /// Camera-space depth of the nearest sample in each pixel, +∞ if none hit.
    pub z: Vec<f32>,
}

/// Filters the pixels of `tile` (which `samples` covers with `margin` to spare)
/// into `out`, whose pixel (0, 0) is raster pixel `out_origin` and whose rows are
/// `out_stride` pixels long.
///
/// The filter is separable and every stratum row of a pixel row shares one y (see
/// [`crate::sampler`]), so the weighted sum factors exactly into a horizontal pass
/// per stratum row followed by a vertical pass:
/// `Σ_s wx(s)·wy(s)·c(s) = Σ_rows wy(row) · Σ_{s in row} wx(s)·c(s)`.
/// That costs (2m+1)·(spp + sy) multiply-adds per pixel instead of (2m+1)²·spp.
/// Both passes visit their terms in a fixed order, so a pixel's bits do not depend
/// on the tile it is computed in.
pub fn filter_tile(
    filter: &Filter,
    samples: &SampleBuffer,
    tile: Rect,
    out_origin: (i64, i64),
    out_stride: usize,
    rgba: &mut [[f32; 4]],
    z: &mut [f32],
) {
    let m = filter.margin();
    let r = samples.rect;
    debug_assert!(r.x0 <= tile.x0 - m && r.x1 >= tile.x1 + m);
    debug_assert!(r.y0 <= tile.y0 - m && r.y1 >= tile.y1 + m);
    let spp = samples.spp;
    let sx = samples.sx;
    let sy = spp / sx;
    let k = (2 * m + 1) as usize;
    let tw = tile.width();
    // Horizontal pass: for each stratum row of the pixel rows tile.y0−m .. tile.y1+m
    // and each target column, Σ wx·(r, g, b, a, 1) over the row's samples in the
    // columns px−m ..= px+m.
    let hrows = (tile.height() + 2 * m as usize) * sy;
    let mut h = vec![[0f32; 5]; hrows * tw];
    // x weights of one sample for its k possible target columns, computed once per
    // sample: wx[j] is for target px = qx + j − m, dx = ox − ½ − (j − m).
    let mut wx = vec![0f32; samples.len() * k];
    for (s, &ox) in samples.ox.iter().enumerate() {
        for j in 0..k {
            wx[s * k + j] = filter.weight(ox - 0.5 - (j as i64 - m) as f32);
        }
    }
    for (ri, qy) in (tile.y0 - m..tile.y1 + m).enumerate() {
        for iy in 0..sy {
            let hrow = &mut h[(ri * sy + iy) * tw..(ri * sy + iy + 1) * tw];
            for (col, px) in (tile.x0..tile.x1).enumerate() {
                let mut acc = [0f32; 5];
                for qx in px - m..=px + m {
                    let j = (px - qx + m) as usize;
                    let base = samples.pixel_index(qx, qy) + iy * sx;
                    for s in base..base + sx {
                        let w = wx[s * k + j];
                        if w != 0.0 {
                            let c = samples.color[s];
                            acc[0] += w * c.x;
                            acc[1] += w * c.y;
                            acc[2] += w * c.z;
                            acc[3] += w * samples.alpha[s];
                            acc[4] += w;
                        }
                    }
                }
                hrow[col] = acc;
            }
        }
    }
    // y weights of each stratum row of the region for its k target rows.
    let mut wy = vec![0f32; samples.oy.len() * k];
    for (s, &oy) in samples.oy.iter().enumerate() {
        for j in 0..k {
            wy[s * k + j] = filter.weight(oy - 0.5 - (j as i64 - m) as f32);
        }
    }
    // Vertical pass.
    for py in tile.y0..tile.y1 {
        for (col, px) in (tile.x0..tile.x1).enumerate() {
            let mut acc = [0f32; 5];
            for qy in py - m..=py + m {
                let j = (py - qy + m) as usize;
                let ri = (qy - (tile.y0 - m)) as usize;
                let orow = (qy - r.y0) as usize * sy;
                for iy in 0..sy {
                    let w = wy[(orow + iy) * k + j];
                    if w != 0.0 {
                        let hv = &h[(ri * sy + iy) * tw + col];
                        for c in 0..5 {
                            acc[c] += w * hv[c];
                        }
                    }
                }
            }
            let own = samples.pixel_index(px, py);
            let mut wsum = acc[4];
            if wsum.abs() < 1e-6 {
                // A filter narrower than the sample spacing can miss every sample:
                // fall back to the plain mean of the pixel's own samples.
                acc = [0.0; 5];
                for s in own..own + spp {
                    let c = samples.color[s];
                    acc[0] += c.x;
                    acc[1] += c.y;
                    acc[2] += c.z;
                    acc[3] += samples.alpha[s];
                }
                wsum = spp as f32;
            }
            let zmin = samples.depth[own..own + spp]
                .iter()
                .copied()
                .fold(f32::INFINITY, f32::min);
            let o = (py - out_origin.1) as usize * out_stride + (px - out_origin.0) as usize;
            // Divide (not multiply by a reciprocal) so that a constant colour comes
            // out bit-exact: x / x == 1 but x · (1/x) need not be.
            rgba[o] = [acc[0] / wsum, acc[1] / wsum, acc[2] / wsum, acc[3] / wsum];
            z[o] = zmin;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::FilterKind;

    #[test]
    fn constant_samples_filter_to_the_same_constant_exactly() {
        let p = SamplePattern::new(4, 9);
        let tile = Rect {
            x0: 3,
            y0: 5,
            x1: 9,
            y1: 8,
        };
        for kind in [FilterKind::Box, FilterKind::Gaussian, FilterKind::Mitchell] {
            let f = Filter::new(kind, 3.0);
            let mut s = SampleBuffer::new(tile.grow(f.margin()), &p, Vec3::ONE);
            s.alpha.fill(1.0);
            let mut rgba = vec![[0.0; 4]; 18];
            let mut z = vec![0.0; 18];
            filter_tile(&f, &s, tile, (3, 5), 6, &mut rgba, &mut z);
            assert!(rgba.iter().all(|p| *p == [1.0; 4]), "{kind:?}: {rgba:?}");
            assert!(z.iter().all(|z| z.is_infinite()));
        }
    }

    #[test]
    fn box_width_one_averages_the_pixels_own_samples() {
        let p = SamplePattern::new(4, 1);
        let tile = Rect {
            x0: 0,
            y0: 0,
            x1: 2,
            y1: 1,
        };
        let f = Filter::new(FilterKind::Box, 1.0);
        let mut s = SampleBuffer::new(tile, &p, Vec3::ZERO);
        s.color[0] = Vec3::splat(1.0); // one of the four samples of pixel 0
        let mut rgba = vec![[0.0; 4]; 2];
        let mut z = vec![0.0; 2];
        filter_tile(&f, &s, tile, (0, 0), 2, &mut rgba, &mut z);
        assert_eq!(rgba[0][0], 0.25);
        assert_eq!(rgba[1][0], 0.0);
    }

    #[test]
    fn separable_passes_equal_the_direct_weighted_mean() {
        let p = SamplePattern::new(6, 4);
        let tile = Rect {
            x0: -2,
            y0: 3,
            x1: 5,
            y1: 7,
        };
        for kind in [
            FilterKind::Gaussian,
            FilterKind::CatmullRom,
            FilterKind::Triangle,
        ] {
            let f = Filter::new(kind, 3.3);
            let mut s = SampleBuffer::new(tile.grow(f.margin()), &p, Vec3::ZERO);
            for k in 0..s.len() {
                let v = ((k * 7919) % 101) as f32 / 100.0;
                s.color[k] = Vec3::new(v, 1.0 - v, v * v);
                s.alpha[k] = v;
            }
            let mut rgba = vec![[0.0; 4]; 28];
            let mut z = vec![0.0; 28];
            filter_tile(&f, &s, tile, (-2, 3), 7, &mut rgba, &mut z);
            for py in tile.y0..tile.y1 {
                for px in tile.x0..tile.x1 {
                    let (mut acc, mut wsum) = ([0f64; 4], 0f64);
                    for k in 0..s.len() {
                        let (x, y) = s.position(k);
                        let w = f64::from(f.weight((x - px as f64 - 0.5) as f32))
                            * f64::from(f.weight((y - py as f64 - 0.5) as f32));
                        let c = s.color[k];
                        for (a, v) in acc.iter_mut().zip([c.x, c.y, c.z, s.alpha[k]]) {
                            *a += w * f64::from(v);
                        }
                        wsum += w;
                    }
                    let got = rgba[((py - 3) * 7 + px + 2) as usize];
                    for c in 0..4 {
                        let want = acc[c] / wsum;
                        assert!(
                            (f64::from(got[c]) - want).abs() < 1e-4,
                            "{kind:?} ({px},{py}) {c}: {} vs {want}",
                            got[c]
                        );
                    }
                }
            }
        }
    }
}
