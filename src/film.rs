//! Samples in, pixels out: the per-tile sample buffer and the reconstruction filter.
//!
//! A hider fills a [`SampleBuffer`] for a rectangle of pixels *plus the filter margin*
//! around it. [`filter_tile`] then computes each pixel of the rectangle as the
//! filter-weighted mean of the samples around it, visiting them in a fixed order
//! (rows, then pixels, then sample index). Since sample positions and values are pure
//! functions of their pixel and index, a pixel gets the same bits whichever tile or
//! strip computes it: margins are recomputed by neighbours instead of exchanged, which
//! keeps tiles independent (and parallel) without a seam.

use glam::{Vec3, Vec4};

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
    /// The pixels [x0, x1) × [y0, y1).
    pub const fn new(x0: i64, y0: i64, x1: i64, y1: i64) -> Rect {
        Rect { x0, y0, x1, y1 }
    }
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

/// The x offset of a sample whose position has not been computed yet: a NaN with
/// all bits set, so that filling with it is a memset.
#[inline]
fn not_computed() -> f32 {
    f32::from_bits(u32::MAX)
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
    /// Colour premultiplied by coverage, *without* the background: a sample that
    /// sees nothing holds zero, one fully covered by an opaque surface its colour.
    /// The filter composites `(1 − alpha) · background` in once per pixel, so
    /// clearing a buffer is a plain memset.
    pub color: Vec<Vec3>,
    pub alpha: Vec<f32>,
    /// What shows where alpha < 1.
    pub background: Vec3,
    /// The pattern the positions come from (for offsets computed lazily).
    pub pattern: SamplePattern,
    /// Camera-space depth; +∞ where nothing was hit.
    pub depth: Vec<f32>,
    /// Per pixel row of `rect`, the columns `[lo, hi)` (relative to `rect.x0`) whose
    /// samples may have been written since the last reset; every sample outside them
    /// is *clear* (colour 0, alpha 0, depth +∞, x offset not computed). A reset then
    /// clears only these ranges, and the width-1 box filter emits the background for
    /// the columns outside without reading a sample: at typical coverage most of a
    /// tile is background. Writers mark through [`touch`](Self::touch) (the
    /// scan-line fill does so in [`ensure_pixel_offsets`](Self::ensure_pixel_offsets));
    /// a full [`reset`](Self::reset) marks every row whole.
    dirty: Vec<(u32, u32)>,
}

impl SampleBuffer {
    /// A buffer for `rect` with every sample's position filled in and nothing seen
    /// yet (colour 0, alpha 0, depth +∞; `background` shows through).
    pub fn new(rect: Rect, pattern: &SamplePattern, background: Vec3) -> Self {
        let mut b = SampleBuffer {
            rect,
            spp: pattern.spp as usize,
            ox: Vec::new(),
            oy: Vec::new(),
            sx: pattern.sx as usize,
            color: Vec::new(),
            alpha: Vec::new(),
            background,
            pattern: *pattern,
            depth: Vec::new(),
            dirty: Vec::new(),
        };
        b.reset(rect, pattern, background);
        b
    }

    /// Re-targets the buffer at `rect`, keeping its allocations (hiders reuse one
    /// buffer per thread across tiles: fresh multi-megabyte buffers per tile cost
    /// more in page faults than the filter costs in arithmetic).
    pub fn reset(&mut self, rect: Rect, pattern: &SamplePattern, background: Vec3) {
        self.reset_lazy(rect, pattern, background);
        self.ensure_offsets();
    }

    /// [`reset`](Self::reset) without computing the x offsets: they are marked
    /// missing (NaN) and filled in pixel by pixel by
    /// [`ensure_pixel_offsets`](Self::ensure_pixel_offsets), or all at once by
    /// [`ensure_offsets`](Self::ensure_offsets). For a hider that skips background
    /// pixels without reading their samples' positions (the scan-line fill), most
    /// offsets are then never computed: the filter visits only pixels within its
    /// margin of written ones (see [`live_columns`]) and computes the few unvisited
    /// ones' offsets itself. Only the columns written since the last reset are
    /// cleared (see [`touch`](Self::touch)); the rest are clear already.
    pub fn reset_lazy(&mut self, rect: Rect, pattern: &SamplePattern, background: Vec3) {
        // Clear what the last use may have written; everything else is clear already,
        // whatever layout (rect, spp) it had, so the buffer is then clear throughout.
        let (ow, ospp) = (self.rect.width(), self.spp);
        for (r, &(lo, hi)) in self.dirty.iter().enumerate() {
            if lo < hi {
                let a = (r * ow + lo as usize) * ospp;
                let b = (r * ow + hi as usize) * ospp;
                // As bytes where the value is one repeated byte, so that these are
                // memsets (a float fill compiles to a scalar loop).
                bytemuck::cast_slice_mut::<Vec3, u8>(&mut self.color[a..b]).fill(0);
                bytemuck::cast_slice_mut::<f32, u8>(&mut self.alpha[a..b]).fill(0);
                bytemuck::cast_slice_mut::<f32, u8>(&mut self.ox[a..b]).fill(0xff);
                self.depth[a..b].fill(f32::INFINITY);
            }
        }
        let spp = pattern.spp as usize;
        let n = rect.width() * rect.height() * spp;
        self.rect = rect;
        self.spp = spp;
        self.sx = pattern.sx as usize;
        self.pattern = *pattern;
        // Growing fills with clear values; shrinking drops clear ones.
        self.ox.resize(n, not_computed());
        self.oy.clear();
        for py in rect.y0..rect.y1 {
            for iy in 0..pattern.sy {
                self.oy.push(pattern.row_offset(py, iy));
            }
        }
        self.color.resize(n, Vec3::ZERO);
        self.background = background;
        self.alpha.resize(n, 0.0);
        self.depth.resize(n, f32::INFINITY);
        self.dirty.clear();
        self.dirty.resize(rect.height(), (rect.width() as u32, 0));
    }

    /// Marks pixel column `col` (relative to `rect.x0`) of buffer row `row` as
    /// possibly written (see the `dirty` field). Every write to a sample must be
    /// covered by a mark made before the next reset.
    #[inline]
    pub fn touch(&mut self, row: usize, col: usize) {
        let d = &mut self.dirty[row];
        d.0 = d.0.min(col as u32);
        d.1 = d.1.max(col as u32 + 1);
    }

    /// Marks the whole buffer as possibly written.
    pub fn touch_all(&mut self) {
        let w = self.rect.width() as u32;
        self.dirty.fill((0, w));
    }

    /// The columns `[lo, hi)` of buffer row `row` that may hold written samples;
    /// all others are clear.
    #[inline]
    pub fn dirty_columns(&self, row: usize) -> (usize, usize) {
        let (lo, hi) = self.dirty[row];
        (lo as usize, hi.max(lo) as usize)
    }

    pub fn len(&self) -> usize {
        self.color.len()
    }

    /// Makes sure the x offsets of the pixel whose first sample is `base` (at
    /// raster (px, py)) are there, computing them if [`reset_lazy`](Self::reset_lazy)
    /// left them missing.
    #[inline]
    pub fn ensure_pixel_offsets(&mut self, base: usize, px: i64, py: i64) {
        self.touch((py - self.rect.y0) as usize, (px - self.rect.x0) as usize);
        self.offsets_of_touched(base, px, py);
    }

    /// [`ensure_pixel_offsets`](Self::ensure_pixel_offsets) for a pixel the caller
    /// has already [`touch`](Self::touch)ed (a run of pixels is marked by its ends).
    #[inline]
    pub fn offsets_of_touched(&mut self, base: usize, px: i64, py: i64) {
        let pix = &mut self.ox[base..base + self.spp];
        if pix[0].is_nan() {
            self.pattern.pixel_offsets(px, py, pix);
        }
    }

    /// Computes every x offset still missing (see [`reset_lazy`](Self::reset_lazy)).
    pub fn ensure_offsets(&mut self) {
        self.touch_all();
        let (w, spp) = (self.rect.width(), self.spp);
        for (r, py) in (self.rect.y0..self.rect.y1).enumerate() {
            let row = &mut self.ox[r * w * spp..(r + 1) * w * spp];
            if row.iter().step_by(spp).all(|o| !o.is_nan()) {
                continue;
            }
            if row.iter().step_by(spp).all(|o| o.is_nan()) {
                self.pattern.row_offsets(self.rect.x0, py, row);
                continue;
            }
            for (px, pix) in (self.rect.x0..).zip(row.chunks_exact_mut(spp)) {
                if pix[0].is_nan() {
                    self.pattern.pixel_offsets(px, py, pix);
                }
            }
        }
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
    /// The sink's own encoding of the strip, made tile by tile on the worker thread
    /// that rendered it when the sink provides a [`crate::sink::StripEncoder`]; `rgba`
    /// and `z` are then empty, and the strip never existed as floats in full.
    pub encoded: Vec<u8>,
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
/// Both passes add their terms in a fixed order (source column, then sample index;
/// source row, then stratum row), so a pixel's bits do not depend on the tile it is
/// computed in.
pub fn filter_tile(
    filter: &Filter,
    samples: &SampleBuffer,
    tile: Rect,
    out_origin: (i64, i64),
    out_stride: usize,
    rgba: &mut [[f32; 4]],
    z: &mut [f32],
) {
    let dest = Dest::new(out_origin, out_stride, rgba, z, true, true);
    filter_tile_into(filter, samples, tile, dest)
}

/// [`filter_tile`], except that the pixels outside each row's
/// [`live_columns`] are left untouched (they are [`empty_pixel`]s, depth +∞): for
/// a caller that encodes those runs itself. Without `depth`, `z` is left
/// untouched too (for a sink that does not read it).
#[allow(clippy::too_many_arguments)]
pub fn filter_tile_live(
    filter: &Filter,
    samples: &SampleBuffer,
    tile: Rect,
    out_origin: (i64, i64),
    out_stride: usize,
    rgba: &mut [[f32; 4]],
    z: &mut [f32],
    depth: bool,
) {
    let dest = Dest::new(out_origin, out_stride, rgba, z, false, depth);
    filter_tile_into(filter, samples, tile, dest)
}

/// The columns `[lo, hi)` of row `py` of `tile` (relative to `tile.x0`) whose
/// filtered pixels can differ from [`empty_pixel`]: those within the filter's
/// margin of a column written in one of the rows its support reaches. Every other
/// pixel's support holds only clear samples, which filter to exactly the empty
/// pixel: for the width-1 box (margin 0) they are the row's written columns.
pub fn live_columns(
    filter: &Filter,
    samples: &SampleBuffer,
    tile: Rect,
    py: i64,
) -> (usize, usize) {
    let tw = tile.width() as i64;
    let r = samples.rect;
    let m = filter.margin();
    let (mut lo, mut hi) = (usize::MAX, 0);
    for qy in py - m..=py + m {
        let (a, b) = samples.dirty_columns((qy - r.y0) as usize);
        if a < b {
            lo = lo.min(a);
            hi = hi.max(b);
        }
    }
    if lo >= hi {
        return (0, 0);
    }
    let t0 = tile.x0 - r.x0;
    let lo = (lo as i64 - m - t0).clamp(0, tw);
    let hi = (hi as i64 + m - t0).clamp(lo, tw);
    (lo as usize, hi as usize)
}

/// The filtered value of a pixel whose samples all saw nothing: the background,
/// alpha 0 (its depth is +∞).
pub fn empty_pixel(samples: &SampleBuffer) -> [f32; 4] {
    over_background(Vec4::ZERO, samples.background)
}

/// Where a tile's filtered pixels go: pixel (0, 0) of `rgba` and `z` is raster
/// pixel `origin`, and rows are `stride` pixels long. With `fill_empty` the pixels
/// outside each row's [`live_columns`] are written too (the empty pixel, z = +∞);
/// without, they are left for the caller.
struct Dest<'a> {
    origin: (i64, i64),
    stride: usize,
    rgba: &'a mut [[f32; 4]],
    z: &'a mut [f32],
    fill_empty: bool,
    /// Whether `z` is wanted; without, it is left untouched.
    depth: bool,
}

impl<'a> Dest<'a> {
    fn new(
        origin: (i64, i64),
        stride: usize,
        rgba: &'a mut [[f32; 4]],
        z: &'a mut [f32],
        fill_empty: bool,
        depth: bool,
    ) -> Self {
        Dest {
            origin,
            stride,
            rgba,
            z,
            fill_empty,
            depth,
        }
    }
}

fn filter_tile_into(filter: &Filter, samples: &SampleBuffer, tile: Rect, dest: Dest) {
    if !filter.reads_offsets() {
        box1(filter, samples, tile, dest);
        return;
    }
    thread_local! {
        static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
    }
    SCRATCH.with(|h| filter_with(filter, samples, tile, dest, &mut h.borrow_mut()))
}

/// The width-1 box filter (what MSAA resolves with): every sample lies inside its
/// own pixel's support and no other's, so a pixel is the plain mean of its samples.
fn box1(filter: &Filter, samples: &SampleBuffer, tile: Rect, dest: Dest) {
    let Dest {
        origin: out_origin,
        stride: out_stride,
        rgba,
        z,
        fill_empty,
        // The mean's loop finds the depth alongside at no extra cost.
        depth: _,
    } = dest;
    let spp = samples.spp;
    let n = spp as f32;
    let (pow2, inv) = (spp.is_power_of_two(), 1.0 / n);
    let tw = tile.width();
    let empty = empty_pixel(samples);
    for py in tile.y0..tile.y1 {
        let orow = (py - out_origin.1) as usize * out_stride + (tile.x0 - out_origin.0) as usize;
        let (orgba, oz) = (&mut rgba[orow..orow + tw], &mut z[orow..orow + tw]);
        // Columns outside the row's written range hold clear samples: their mean is
        // exactly zero, which comes out as the background (the same bits as the
        // arithmetic below would give, without reading the samples).
        let (lo, hi) = live_columns(filter, samples, tile, py);
        if fill_empty {
            orgba[..lo].fill(empty);
            oz[..lo].fill(f32::INFINITY);
            orgba[hi..].fill(empty);
            oz[hi..].fill(f32::INFINITY);
        }
        let own = samples.pixel_index(tile.x0 + lo as i64, py);
        let run = own..own + (hi - lo) * spp;
        // Whole rows as exact chunks of `spp`: no per-sample bounds checks, and the
        // channels summed in plain lanes (the same additions in the same order).
        let pixels = samples.color[run.clone()]
            .chunks_exact(spp)
            .zip(samples.alpha[run.clone()].chunks_exact(spp))
            .zip(samples.depth[run].chunks_exact(spp));
        for (((col, alpha), depth), (o, zo)) in
            pixels.zip(orgba[lo..hi].iter_mut().zip(oz[lo..hi].iter_mut()))
        {
            let mut acc = Vec3::ZERO;
            let mut a = 0f32;
            let mut zmin = f32::INFINITY;
            for ((c, al), d) in col.iter().zip(alpha).zip(depth) {
                acc += *c;
                a += al;
                // Depths are never NaN, so this is `f32::min`.
                zmin = if *d < zmin { *d } else { zmin };
            }
            let acc = acc.extend(a);
            // Divide, so a constant colour stays exact (see filter_with); for a
            // power-of-two count the reciprocal is exact and the product identical.
            let mean = if pow2 {
                acc * inv
            } else {
                Vec4::new(acc.x / n, acc.y / n, acc.z / n, acc.w / n)
            };
            *o = over_background(mean, samples.background);
            *zo = zmin;
        }
    }
}

/// A filtered premultiplied colour and coverage, over the background: fully covered
/// and fully empty pixels come out exactly (the colour; the background).
///
/// Every output pixel passes here, so this is where pixels are kept finite: inputs
/// are finite f32 (the scene parser sees to it), but products of them — a light of
/// intensity 1e30 on a colour of 1e30, or a filter summing several values near
/// f32::MAX — can still overflow. Such a channel is clamped to ±f32::MAX, and NaN
/// (inf − inf, 0 · inf) becomes 0, so no sink ever receives inf or NaN. For finite
/// values this is the identity.
#[inline]
fn over_background(mean: Vec4, background: Vec3) -> [f32; 4] {
    let rgb = mean.truncate() + background * (1.0 - mean.w);
    [rgb.x, rgb.y, rgb.z, mean.w].map(finite)
}

/// `v` itself when finite; ±f32::MAX for ±inf; 0 for NaN.
#[inline]
fn finite(v: f32) -> f32 {
    if v.is_nan() {
        0.0
    } else {
        v.clamp(-f32::MAX, f32::MAX)
    }
}

/// Exact floor of a small float as an integer, without `f32::floor` (a library
/// call on baseline x86-64): truncate, then step down where truncation rounded up.
#[inline]
fn floor_i(x: f32) -> i64 {
    let t = x as i64;
    t - i64::from((t as f32) > x)
}

/// The samples of one stratum row of a source pixel, for the horizontal pass.
struct Source<'a> {
    ox: &'a [f32],
    col: &'a [Vec3],
    alpha: &'a [f32],
}

/// One stratum row of a run of source pixels: pixel `p` of the run has its samples
/// at `p·spp + iy·sx ..` (`sx` of them) in `ox`, `col` and `alpha`.
struct RowSource<'a> {
    ox: &'a [f32],
    col: &'a [Vec3],
    alpha: &'a [f32],
    spp: usize,
    sx: usize,
    iy: usize,
}

impl<'a> RowSource<'a> {
    fn pixels(&self) -> usize {
        self.col.len() / self.spp
    }

    #[inline(always)]
    fn pixel(&self, p: usize) -> Source<'a> {
        let k = p * self.spp + self.iy * self.sx;
        Source {
            ox: &self.ox[k..k + self.sx],
            col: &self.col[k..k + self.sx],
            alpha: &self.alpha[k..k + self.sx],
        }
    }
}

/// Horizontal sums of one stratum row, structure-of-arrays: `rgba[x]` and `w[x]`
/// are Σ w·(r, g, b, a) and Σ w over the samples reaching tile column x.
struct HRow<'a> {
    rgba: &'a mut [Vec4],
    w: &'a mut [f32],
}

/// The horizontal pass for one stratum row of the source pixel at tile column `q`
/// (may lie in the margin), whose samples reach the `T = 2m + 1` columns
/// `q − m ..= q + m`: their weighted sums are formed in registers, then added to
/// the targets inside the tile.
#[inline(always)]
fn hpass_pixel<const T: usize>(filter: &Filter, src: &Source, q: i64, m: i64, h: &mut HRow) {
    let mut acc = [(Vec4::ZERO, 0f32); T];
    for ((&ox, c), &a) in src.ox.iter().zip(src.col).zip(src.alpha) {
        // (r, g, b, a) as one SIMD vector: four lanes of the scalar arithmetic.
        let c = c.extend(a);
        // dx = (qx + ox) − (px + ½) = ox − ½ − dj for px = qx + dj. Outside the
        // support the weight is exactly 0 and the term is dropped (selected, not
        // branched on: which side a jittered sample falls is a coin toss), so an
        // overflowed (infinite) colour reaches only the pixels its support does.
        let e = ox - 0.5;
        for (t, acc) in acc.iter_mut().enumerate() {
            let w = filter.weight(e - (t as i64 - m) as f32);
            let wv = Vec4::splat(w);
            acc.0 += Vec4::select(wv.cmpne(Vec4::ZERO), c * wv, Vec4::ZERO);
            acc.1 += w;
        }
    }
    let tw = h.w.len() as i64;
    for (t, acc) in acc.iter().enumerate() {
        let x = q + t as i64 - m;
        if (0..tw).contains(&x) {
            h.rgba[x as usize] += acc.0;
            h.w[x as usize] += acc.1;
        }
    }
}

/// `c·w`, or exactly 0 where `w` is 0 (so that an infinite colour reaches only
/// the pixels inside its support; see [`hpass_pixel`]).
#[inline(always)]
fn term(c: Vec4, w: f32) -> Vec4 {
    let wv = Vec4::splat(w);
    Vec4::select(wv.cmpne(Vec4::ZERO), c * wv, Vec4::ZERO)
}

/// The sums [`hpass_pixel::<3>`] forms for one source pixel's stratum row when
/// the support is no wider than 2 pixels (radius ≤ 1, the RenderMan default
/// Gaussian 2 × 2): (Σ w·c, Σ w) for the left neighbour, the pixel itself and the
/// right neighbour. A sample at `e = ox − ½ ∈ [−½, ½)` reaches its own column and
/// at most one neighbour, the left one (`d = e + 1 < r` needs `e < 0`) or the right
/// one (`d = e − 1 ≥ −r` needs `e ≥ 0`), so two weights per sample are computed,
/// four samples at a time ([`Filter::weight4`]), instead of three, and the term
/// for the third (exactly 0) is not added.
///
/// The same nonzero terms in the same order as [`hpass_pixel::<3>`], so the same
/// sums: a dropped term is a zero, and adding ±0 to a nonzero sum leaves it alone,
/// while a zero sum's sign is lost when the vertical pass adds it to its
/// accumulator (which starts at +0, and so is never −0).
#[inline(always)]
fn two_tap_sums(filter: &Filter, src: &Source) -> ([Vec4; 3], Vec4) {
    let mut acc = [Vec4::ZERO; 3];
    // Σ w for (left, own, right, -).
    let mut wsum = Vec4::ZERO;
    let n = src.ox.len();
    let mut k0 = 0;
    while k0 < n {
        let lanes = (n - k0).min(4);
        let mut ox = [0.5f32; 4];
        ox[..lanes].copy_from_slice(&src.ox[k0..k0 + lanes]);
        let e = Vec4::from_array(ox) - Vec4::splat(0.5);
        let wc = filter.weight4(e);
        let left = e.cmplt(Vec4::ZERO);
        let wn = filter.weight4(Vec4::select(left, e + Vec4::ONE, e - Vec4::ONE));
        let c = |l: usize| src.col[k0 + l].extend(src.alpha[k0 + l]);
        if lanes == 4 && left.bitmask() == 0b0011 {
            // Stratified samples of four columns: the first two always lie left of
            // the centre, the others right of it, so which neighbour each sample
            // feeds is known without a per-lane select.
            let col: &[Vec3; 4] = src.col[k0..k0 + 4].try_into().expect("4 lanes");
            let f: &[f32; 12] = bytemuck::cast_ref(col);
            let a: &[f32; 4] = src.alpha[k0..k0 + 4].try_into().expect("4 lanes");
            let c0 = Vec4::new(f[0], f[1], f[2], a[0]);
            let c1 = Vec4::new(f[3], f[4], f[5], a[1]);
            let c2 = Vec4::new(f[6], f[7], f[8], a[2]);
            let c3 = Vec4::new(f[9], f[10], f[11], a[3]);
            acc[0] = acc[0] + term(c0, wn.x) + term(c1, wn.y);
            acc[1] = acc[1] + term(c0, wc.x) + term(c1, wc.y) + term(c2, wc.z) + term(c3, wc.w);
            acc[2] = acc[2] + term(c2, wn.z) + term(c3, wn.w);
            wsum = wsum
                + Vec4::new(wn.x, wc.x, 0.0, 0.0)
                + Vec4::new(wn.y, wc.y, 0.0, 0.0)
                + Vec4::new(0.0, wc.z, wn.z, 0.0)
                + Vec4::new(0.0, wc.w, wn.w, 0.0);
        } else {
            let lm = left.bitmask();
            for l in 0..lanes {
                let c = c(l);
                let (t, side) = if lm & (1 << l) != 0 {
                    (0, 0.0)
                } else {
                    (2, 1.0)
                };
                acc[1] += term(c, wc[l]);
                acc[t] += term(c, wn[l]);
                // (wn, wc, 0) for a left sample, (0, wc, wn) for a right one.
                wsum += Vec4::new(wn[l] * (1.0 - side), wc[l], wn[l] * side, 0.0);
            }
        }
        k0 += lanes;
    }
    (acc, wsum)
}

/// The horizontal pass of one stratum row of the source pixels `q0 + p`
/// (tile columns; `p` over the run in `src`) for a support no wider than 2 pixels:
/// [`two_tap_sums`] per source pixel, and each target column's three sums added
/// in source order (left neighbour's, own, right neighbour's) as
/// [`hpass_pixel::<3>`] adds them, into `h` — which it *writes*: a target column
/// any source of the run reaches gets the sum of their terms (the others are left
/// alone), so the row needs no clearing first.
fn hpass_row_two(filter: &Filter, src: &RowSource, q0: i64, h: &mut HRow) {
    let tw = h.w.len() as i64;
    // Target x − 1 has all but the term of source x; target x only that of x − 1.
    let (mut pend0, mut pend0w) = (Vec4::ZERO, 0f32);
    let (mut pend1, mut pend1w) = (Vec4::ZERO, 0f32);
    let mut x = q0;
    for p in 0..src.pixels() {
        let ([l, c, r], w) = two_tap_sums(filter, &src.pixel(p));
        if (1..=tw).contains(&x) {
            h.rgba[x as usize - 1] = pend0 + l;
            h.w[x as usize - 1] = pend0w + w.x;
        }
        (pend0, pend0w) = (pend1 + c, pend1w + w.y);
        (pend1, pend1w) = (r, w.z);
        x += 1;
    }
    // The last source's own column and its right neighbour.
    for (x, (v, w)) in [(x - 1, (pend0, pend0w)), (x, (pend1, pend1w))] {
        if (0..tw).contains(&x) {
            h.rgba[x as usize] = v;
            h.w[x as usize] = w;
        }
    }
}

/// The horizontal pass of one stratum row of a run of source pixels (as
/// [`hpass_row_two`]) by `pass`, which adds each pixel's terms to `h`: the target
/// columns the run reaches are cleared first.
fn hpass_row_adding(
    filter: &Filter,
    src: &RowSource,
    q0: i64,
    m: i64,
    h: &mut HRow,
    pass: fn(&Filter, &Source, i64, i64, &mut HRow),
) {
    let tw = h.w.len() as i64;
    let n = src.pixels() as i64;
    let (a, b) = (
        (q0 - m).clamp(0, tw) as usize,
        (q0 + n + m).clamp(0, tw) as usize,
    );
    h.rgba[a..b].fill(Vec4::ZERO);
    h.w[a..b].fill(0.0);
    for p in 0..src.pixels() {
        pass(filter, &src.pixel(p), q0 + p as i64, m, h);
    }
}

/// [`hpass_pixel`] for margins past 3 (filters wider than 6 pixels): the terms go
/// straight to the targets their support reaches.
fn hpass_pixel_wide(filter: &Filter, src: &Source, q: i64, m: i64, h: &mut HRow) {
    let _ = m;
    let radius = filter.radius();
    let tw = h.w.len() as i64;
    for ((&ox, c), &a) in src.ox.iter().zip(src.col).zip(src.alpha) {
        let c = c.extend(a);
        // The support [−r, r) holds dj ∈ (ox − ½ − r, ox − ½ + r].
        let e = ox - 0.5;
        let lo = (floor_i(e - radius) + 1).max(-q);
        let hi = floor_i(e + radius).min(tw - 1 - q);
        for dj in lo..=hi {
            let w = filter.weight(e - dj as f32);
            let x = (q + dj) as usize;
            h.rgba[x] += c * w;
            h.w[x] += w;
        }
    }
}

/// Per-thread buffers of [`filter_with`], kept across tiles.
#[derive(Default)]
struct Scratch {
    /// Horizontal sums of the 2m + 1 source rows the current output row reads, a
    /// ring: source row qy's stratum row iy is row `slot(qy)·sy + iy`, `tw` long.
    h_rgba: Vec<Vec4>,
    h_w: Vec<f32>,
    /// The vertical pass's accumulator of one output row.
    acc_rgba: Vec<Vec4>,
    acc_w: Vec<f32>,
    /// The x offsets of one source row where some were never computed.
    row_ox: Vec<f32>,
}

fn filter_with(
    filter: &Filter,
    samples: &SampleBuffer,
    tile: Rect,
    dest: Dest,
    scratch: &mut Scratch,
) {
    let Dest {
        origin: out_origin,
        stride: out_stride,
        rgba,
        z,
        fill_empty,
        depth,
    } = dest;
    let m = filter.margin();
    let r = samples.rect;
    debug_assert!(r.x0 <= tile.x0 - m && r.x1 >= tile.x1 + m);
    debug_assert!(r.y0 <= tile.y0 - m && r.y1 >= tile.y1 + m);
    let spp = samples.spp;
    let sx = samples.sx;
    let sy = spp / sx;
    let tw = tile.width();
    let rw = r.width();
    // Only the live columns of each output row are filtered (the others are the
    // empty pixel, see `live_columns`), so each source row is read only where it can
    // reach one: a lazily reset buffer's background is never visited.
    let live: Vec<(usize, usize)> = (tile.y0..tile.y1)
        .map(|py| live_columns(filter, samples, tile, py))
        .collect();
    // Horizontal pass, a source row at a time as the vertical pass needs it: every
    // sample of a stratum row adds w·(r, g, b, a, 1) to the target columns within
    // the filter's radius. The 2m + 1 targets a source pixel can reach are summed
    // in registers over its samples (in sample order), then added to the targets
    // (in increasing source column): the same order whatever the tile, and
    // whatever part of the row is live. (Adding straight into the targets made
    // every sample's terms wait on the previous sample's store to the same
    // target.) Only the 2m + 1 source rows an output row reads are kept, so the
    // sums stay in the first-level cache.
    let ring = 2 * m as usize + 1;
    let Scratch {
        h_rgba,
        h_w,
        acc_rgba,
        acc_w,
        row_ox,
    } = scratch;
    h_rgba.resize(ring * sy * tw, Vec4::ZERO);
    h_w.resize(ring * sy * tw, 0.0);
    enum Pass {
        Two,
        Adding(fn(&Filter, &Source, i64, i64, &mut HRow)),
    }
    let pass = match m {
        0 => Pass::Adding(hpass_pixel::<1>),
        1 if filter.radius() <= 1.0 => Pass::Two,
        1 => Pass::Adding(hpass_pixel::<3>),
        2 => Pass::Adding(hpass_pixel::<5>),
        3 => Pass::Adding(hpass_pixel::<7>),
        _ => Pass::Adding(hpass_pixel_wide),
    };
    let slot = |qy: i64| (qy - (tile.y0 - m)) as usize % ring;
    let horizontal = |qy: i64, h_rgba: &mut [Vec4], h_w: &mut [f32], row_ox: &mut Vec<f32>| {
        // The targets this row feeds: the live columns of the output rows within
        // the margin, and so the sources within the margin of those.
        let (mut tlo, mut thi) = (usize::MAX, 0);
        for py in (qy - m).max(tile.y0)..(qy + m + 1).min(tile.y1) {
            let (a, b) = live[(py - tile.y0) as usize];
            if a < b {
                tlo = tlo.min(a);
                thi = thi.max(b);
            }
        }
        if tlo >= thi {
            return;
        }
        let q0 = (tile.x0 + tlo as i64 - m).max(tile.x0 - m);
        let q1 = (tile.x0 + thi as i64 + m).min(tile.x1 + m);
        let first = ((qy - r.y0) as usize * rw + (q0 - r.x0) as usize) * spp;
        let run = first..first + (q1 - q0) as usize * spp;
        // A pixel the hider never visited is clear, and its offsets were never
        // computed: its samples add weight only, at the positions they would have.
        let mut ox = &samples.ox[run.clone()];
        if ox.iter().step_by(spp).any(|o| o.is_nan()) {
            row_ox.clear();
            row_ox.extend_from_slice(ox);
            for (qx, pix) in (q0..).zip(row_ox.chunks_exact_mut(spp)) {
                if pix[0].is_nan() {
                    samples.pattern.pixel_offsets(qx, qy, pix);
                }
            }
            ox = &row_ox[..];
        }
        let s = slot(qy) * sy;
        for iy in 0..sy {
            let src = RowSource {
                ox,
                col: &samples.color[run.clone()],
                alpha: &samples.alpha[run.clone()],
                spp,
                sx,
                iy,
            };
            let rows = (s + iy) * tw..(s + iy + 1) * tw;
            let mut h = HRow {
                rgba: &mut h_rgba[rows.clone()],
                w: &mut h_w[rows],
            };
            match pass {
                Pass::Two => hpass_row_two(filter, &src, q0 - tile.x0, &mut h),
                Pass::Adding(f) => hpass_row_adding(filter, &src, q0 - tile.x0, m, &mut h, f),
            }
        }
    };
    // Vertical pass, a row at a time: for each contributing stratum row (in source
    // order), add w_y times its horizontal sums to the row accumulator.
    let empty = empty_pixel(samples);
    acc_rgba.resize(tw, Vec4::ZERO);
    acc_w.resize(tw, 0.0);
    let mut next_source = tile.y0 - m;
    for py in tile.y0..tile.y1 {
        while next_source <= py + m {
            horizontal(next_source, h_rgba, h_w, row_ox);
            next_source += 1;
        }
        let orow = (py - out_origin.1) as usize * out_stride;
        let (lo, hi) = live[(py - tile.y0) as usize];
        if fill_empty {
            let o = orow + (tile.x0 - out_origin.0) as usize;
            for range in [o..o + lo, o + hi..o + tw] {
                rgba[range.clone()].fill(empty);
                z[range].fill(f32::INFINITY);
            }
        }
        if lo >= hi {
            continue;
        }
        let (arow, awrow) = (&mut acc_rgba[lo..hi], &mut acc_w[lo..hi]);
        arow.fill(Vec4::ZERO);
        awrow.fill(0.0);
        for qy in py - m..=py + m {
            let s = slot(qy) * sy;
            let oy = &samples.oy[(qy - r.y0) as usize * sy..(qy - r.y0) as usize * sy + sy];
            for iy in 0..sy {
                let w = filter.weight(oy[iy] - 0.5 - (py - qy) as f32);
                if w != 0.0 {
                    let row = (s + iy) * tw;
                    for (a, hv) in arow.iter_mut().zip(&h_rgba[row + lo..row + hi]) {
                        *a += *hv * w;
                    }
                    for (a, hv) in awrow.iter_mut().zip(&h_w[row + lo..row + hi]) {
                        *a += *hv * w;
                    }
                }
            }
        }
        for ((&a4, &aw), px) in arow.iter().zip(awrow.iter()).zip(tile.x0 + lo as i64..) {
            let mut acc = [a4.x, a4.y, a4.z, a4.w, aw];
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
            let o = orow + (px - out_origin.0) as usize;
            if depth {
                z[o] = samples.depth[own..own + spp]
                    .iter()
                    .copied()
                    .fold(f32::INFINITY, f32::min);
            }
            // Divide (not multiply by a reciprocal) so that a constant colour comes
            // out bit-exact: x / x == 1 but x · (1/x) need not be.
            let mean = Vec4::new(acc[0] / wsum, acc[1] / wsum, acc[2] / wsum, acc[3] / wsum);
            rgba[o] = over_background(mean, samples.background);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::FilterKind;

    /// The filtered pixels (RGBA, z) of `tile`, row-major, from `s`.
    fn filtered(f: &Filter, s: &SampleBuffer, tile: Rect) -> (Vec<[f32; 4]>, Vec<f32>) {
        let n = tile.width() * tile.height();
        let (mut rgba, mut z) = (vec![[0.0; 4]; n], vec![0.0; n]);
        filter_tile(
            f,
            s,
            tile,
            (tile.x0, tile.y0),
            tile.width(),
            &mut rgba,
            &mut z,
        );
        (rgba, z)
    }

    /// Writes a recognisable value into every sample of pixel (`col`, `row`) of the
    /// buffer and marks it.
    fn write_pixel(s: &mut SampleBuffer, row: usize, col: usize, v: f32) {
        let k = (row * s.rect.width() + col) * s.spp;
        s.touch(row, col);
        for i in k..k + s.spp {
            s.color[i] = Vec3::splat(v);
            s.alpha[i] = 1.0;
            s.depth[i] = v;
            s.ox[i] = 0.25;
        }
    }

    #[test]
    fn a_lazy_reset_clears_exactly_what_was_written_whatever_the_next_layout() {
        let p = SamplePattern::new(4, 3);
        let bg = Vec3::new(0.1, 0.2, 0.3);
        let r = Rect::new(0, 0, 40, 6);
        let mut s = SampleBuffer::new(r, &p, bg);
        s.reset_lazy(r, &p, bg);
        for (row, col) in [(0, 0), (0, 39), (2, 17), (5, 3), (5, 4)] {
            write_pixel(&mut s, row, col, 2.0);
        }
        // A different rectangle and sample count: the buffer is reused, and every
        // sample must come out clear.
        let r2 = Rect::new(5, 2, 30, 11);
        let p2 = SamplePattern::new(9, 3);
        s.reset_lazy(r2, &p2, bg);
        assert_eq!(s.len(), r2.width() * r2.height() * 9);
        assert!(s.color.iter().all(|c| *c == Vec3::ZERO));
        assert!(s.alpha.iter().all(|a| *a == 0.0));
        assert!(s.depth.iter().all(|d| *d == f32::INFINITY));
        assert!(s.ox.iter().all(|o| o.to_bits() == u32::MAX));
        for row in 0..r2.height() {
            assert_eq!(s.dirty_columns(row), (r2.width(), r2.width()));
        }
        // A full reset marks everything written.
        s.reset(r2, &p2, bg);
        assert_eq!(s.dirty_columns(3), (0, r2.width()));
    }

    #[test]
    fn the_width_1_box_skips_unwritten_columns_with_the_same_result() {
        let p = SamplePattern::new(4, 11);
        let bg = Vec3::new(0.5, 0.25, 0.125);
        let tile = Rect::new(2, 1, 26, 5);
        let f = Filter::new(FilterKind::Box, 1.0);
        let mut lazy = SampleBuffer::new(tile, &p, bg);
        lazy.reset_lazy(tile, &p, bg);
        for (row, col, v) in [(0, 3, 0.7), (0, 9, 0.2), (2, 0, 0.9), (3, 23, 0.4)] {
            write_pixel(&mut lazy, row, col, v);
        }
        let mut full = lazy.clone();
        full.touch_all();
        let (a, za) = filtered(&f, &lazy, tile);
        let (b, zb) = filtered(&f, &full, tile);
        assert_eq!(a, b);
        assert_eq!(za, zb);
        // The live columns of each row are the written ones; outside them the pixels
        // are the empty pixel.
        assert_eq!(live_columns(&f, &lazy, tile, 1), (3, 10));
        let (lo, hi) = live_columns(&f, &lazy, tile, 2);
        assert_eq!(lo, hi, "row 2 has nothing written");
        assert_eq!(a[1], empty_pixel(&lazy));
        assert_eq!(a[1], [bg.x, bg.y, bg.z, 0.0]);
    }

    #[test]
    fn wide_filters_skip_what_only_clear_samples_reach_with_the_same_result() {
        let p = SamplePattern::new(4, 5);
        let bg = Vec3::new(0.25, 0.5, 0.75);
        let tile = Rect::new(4, 2, 40, 9);
        for (kind, width) in [
            (FilterKind::Gaussian, 2.0),
            (FilterKind::Mitchell, 4.0),
            (FilterKind::Box, 1.5),
            (FilterKind::Triangle, 1.0),
        ] {
            let f = Filter::new(kind, width);
            let m = f.margin();
            let region = tile.grow(m);
            let mut lazy = SampleBuffer::new(region, &p, bg);
            lazy.reset_lazy(region, &p, bg);
            // Written pixels (buffer row, column): near the tile's left edge, in the
            // margin rows above and below it, and one alone in the middle.
            let last_row = region.height() - 1;
            for (row, col, v) in [(0, 12, 0.7), (3, 1, 0.2), (5, 20, 0.9), (last_row, 30, 0.4)] {
                write_pixel(&mut lazy, row, col, v);
            }
            // The same samples with every pixel counted as written and every offset
            // computed: the full filter.
            let mut full = lazy.clone();
            full.ensure_offsets();
            let (a, za) = filtered(&f, &lazy, tile);
            let (b, zb) = filtered(&f, &full, tile);
            assert_eq!(a, b, "{kind:?} {width}");
            assert_eq!(za, zb, "{kind:?} {width}");
            // Live: within the margin of a column written in a row the support
            // reaches. Buffer column c is tile column c − m, so it reaches tile
            // columns c − 2m ..= c.
            let m = m as usize;
            for py in tile.y0..tile.y1 {
                let (lo, hi) = live_columns(&f, &lazy, tile, py);
                let row = (py - region.y0) as usize;
                let cols: Vec<usize> = [(0, 12), (3, 1), (5, 20), (last_row, 30)]
                    .iter()
                    .filter(|&&(r, _)| r + m >= row && r <= row + m)
                    .map(|&(_, c)| c)
                    .collect();
                if cols.is_empty() {
                    assert_eq!(lo, hi, "{kind:?} row {py}");
                    continue;
                }
                let want_lo = cols.iter().min().unwrap().saturating_sub(2 * m);
                let want_hi = (cols.iter().max().unwrap() + 1).min(tile.width());
                assert_eq!((lo, hi), (want_lo, want_hi), "{kind:?} row {py}");
                for (x, px) in a[(py - tile.y0) as usize * tile.width()..][..tile.width()]
                    .iter()
                    .enumerate()
                {
                    if x < lo || x >= hi {
                        assert_eq!(*px, empty_pixel(&lazy), "{kind:?} ({x}, {py})");
                    }
                }
            }
        }
    }

    #[test]
    fn the_two_tap_pass_is_the_three_tap_pass_bit_for_bit() {
        let mut bits = crate::sampler::test_stream(3);
        let mut next = || (bits() >> 40) as f32 / (1u64 << 24) as f32;
        let tw = 6usize;
        for width in [2.0, 1.6, 1.2] {
            let f = Filter::new(FilterKind::Gaussian, width);
            // Stratum rows of 4 (the stratified fast path), 3, 5 and 8 samples;
            // runs of source pixels starting left of the row, inside it and
            // ending past it.
            for (sx, sy) in [(4usize, 2usize), (3, 1), (5, 2), (8, 1), (4, 1)] {
                for (q0, pixels) in [(-1i64, 8usize), (0, 3), (2, 1), (4, 3), (-1, 1)] {
                    let spp = sx * sy;
                    let n = pixels * spp;
                    let ox: Vec<f32> = (0..n)
                        .map(|k| {
                            let ix = (k % sx) as f32;
                            // Stratified as the sampler does, and sometimes exactly
                            // at a pixel centre (e = 0) or anywhere in the pixel.
                            match k % 11 {
                                0 => 0.5,
                                1 => next().min(0.999),
                                _ => ((ix + next()) / sx as f32).min(0.999),
                            }
                        })
                        .collect();
                    let col: Vec<Vec3> = (0..n).map(|_| Vec3::new(next(), -next(), 2.0)).collect();
                    let alpha: Vec<f32> = (0..n).map(|_| next()).collect();
                    for iy in 0..sy {
                        let src = RowSource {
                            ox: &ox,
                            col: &col,
                            alpha: &alpha,
                            spp,
                            sx,
                            iy,
                        };
                        let (mut ra, mut wa) = (vec![Vec4::splat(0.25); tw], vec![0.5f32; tw]);
                        let (mut rb, mut wb) = (ra.clone(), wa.clone());
                        let mut a = HRow {
                            rgba: &mut ra,
                            w: &mut wa,
                        };
                        hpass_row_adding(&f, &src, q0, 1, &mut a, hpass_pixel::<3>);
                        let mut b = HRow {
                            rgba: &mut rb,
                            w: &mut wb,
                        };
                        hpass_row_two(&f, &src, q0, &mut b);
                        for x in 0..tw {
                            assert_eq!(
                                ra[x].to_array().map(f32::to_bits),
                                rb[x].to_array().map(f32::to_bits),
                                "{width} {sx} {q0} {pixels} column {x}"
                            );
                            assert_eq!(wa[x].to_bits(), wb[x].to_bits());
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn constant_samples_filter_to_the_same_constant_exactly() {
        let p = SamplePattern::new(4, 9);
        let tile = Rect::new(3, 5, 9, 8);
        for kind in [FilterKind::Box, FilterKind::Gaussian, FilterKind::Mitchell] {
            let f = Filter::new(kind, 3.0);
            let mut s = SampleBuffer::new(tile.grow(f.margin()), &p, Vec3::ONE);
            s.color.fill(Vec3::ONE);
            s.alpha.fill(1.0);
            let (rgba, z) = filtered(&f, &s, tile);
            assert!(rgba.iter().all(|p| *p == [1.0; 4]), "{kind:?}: {rgba:?}");
            assert!(z.iter().all(|z| z.is_infinite()));
        }
    }

    #[test]
    fn empty_samples_filter_to_the_background_exactly() {
        let p = SamplePattern::new(4, 2);
        let tile = Rect::new(0, 0, 5, 3);
        let bg = Vec3::new(0.3, 0.7, 0.1);
        for kind in [FilterKind::Box, FilterKind::Gaussian, FilterKind::Mitchell] {
            for width in [1.0, 2.0, 3.5] {
                let f = Filter::new(kind, width);
                let s = SampleBuffer::new(tile.grow(f.margin()), &p, bg);
                let (rgba, _) = filtered(&f, &s, tile);
                assert!(
                    rgba.iter().all(|p| *p == [bg.x, bg.y, bg.z, 0.0]),
                    "{kind:?} {width}: {rgba:?}"
                );
            }
        }
    }

    #[test]
    fn box_width_one_averages_the_pixels_own_samples() {
        let p = SamplePattern::new(4, 1);
        let tile = Rect::new(0, 0, 2, 1);
        let f = Filter::new(FilterKind::Box, 1.0);
        let mut s = SampleBuffer::new(tile, &p, Vec3::ZERO);
        s.color[0] = Vec3::splat(1.0); // one of the four samples of pixel 0
        let (rgba, _) = filtered(&f, &s, tile);
        assert_eq!(rgba[0][0], 0.25);
        assert_eq!(rgba[1][0], 0.0);
    }

    #[test]
    fn separable_passes_equal_the_direct_weighted_mean() {
        let p = SamplePattern::new(6, 4);
        let tile = Rect::new(-2, 3, 5, 7);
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
            let (rgba, _) = filtered(&f, &s, tile);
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
