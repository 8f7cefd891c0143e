//! Sinks receive finished strips, top to bottom, as the renderer completes them.
//!
//! The CLI's PNG and EXR writers are sinks; a library caller can implement
//! [`Sink`] to consume strips directly (e.g. to tile them into a larger canvas or send
//! them over a network). [`MemorySink`] collects a whole image, for tests and small
//! renders.

pub mod buffers;
pub mod exr;
pub mod partial;
pub mod png;
pub mod resume;

pub use partial::{install_signal_cleanup, partial_path, OutputFile, PartialFile};

use std::sync::Arc;

use glam::Vec4;

use crate::error::Result;
use crate::film::Strip;

/// What a sink learns before the first strip.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ImageInfo {
    /// Size of the output (the crop window, or the whole image).
    pub width: u32,
    pub height: u32,
    /// Size of the full image the output is a window of.
    pub full_width: u32,
    pub full_height: u32,
    /// Top-left pixel of the output within the full image.
    pub origin: (u32, u32),
}

/// Converts finished pixels into a sink's bytes, a run of pixels at a time: linear
/// RGBA and depth in, `bytes_per_pixel` bytes per pixel out. Runs on the worker
/// threads as tiles finish, so per-pixel encoding work (quantising, sRGB) scales with
/// the render, and a strip in flight holds only its encoded bytes (3 B a pixel for
/// 8-bit RGB instead of 20 B of floats). Encoding must be a pure function of each
/// pixel (the renderer encodes one empty pixel and repeats its bytes for runs of
/// them).
#[derive(Clone)]
pub struct StripEncoder {
    pub bytes_per_pixel: usize,
    /// Whether `encode` reads the depth argument. When it does not (and the sink
    /// has no other use for the strip's floats), hiders may skip computing depth
    /// for the samples beyond what visibility itself needs.
    pub uses_depth: bool,
    #[allow(clippy::type_complexity)]
    pub encode: Arc<dyn Fn(&[[f32; 4]], &[f32], &mut [u8]) + Send + Sync>,
    /// Work on the whole strip once all its pixels are encoded, also on the worker
    /// (the EXR sink compresses its blocks here).
    pub finish: Option<StripFinisher>,
    /// Where the strips' `encoded` buffers come from, when the sink recycles them.
    pub buffers: Option<Arc<buffers::BufferPool>>,
    /// A position-dependent encoding (dithered quantisation, RenderMan `Quantize`):
    /// when given, it encodes every row of a tile in place of `encode`, and runs of
    /// empty pixels are not repeated from one encoded pixel.
    pub encode_at: Option<PositionalEncode>,
}

/// Encodes a run of one row's pixels whose first pixel is at full-image
/// coordinates (x, y): `(rgba, out, x, y)`.
pub type PositionalEncode = Arc<dyn Fn(&[[f32; 4]], &mut [u8], i64, i64) + Send + Sync>;

/// Work a sink wants done on each encoded strip on the worker thread that rendered
/// it, before the strip is handed to [`Sink::write_strip`] (the EXR sink compresses
/// its blocks here, so that compression scales with the render instead of running
/// on the one thread that writes). It may replace [`Strip::encoded`] with bytes of
/// the sink's own; the sink that made it knows what it did.
pub type StripFinisher = Arc<dyn Fn(&mut Strip) -> Result<()> + Send + Sync>;

/// A consumer of finished strips.
pub trait Sink {
    /// An encoder to run on the worker threads (called once, after `begin`). When
    /// given, every strip arrives with [`Strip::encoded`] filled in (and passed
    /// through the encoder's `finish`) and its pixels dropped.
    fn encoder(&self) -> Option<StripEncoder> {
        None
    }

    /// Rows at the top of the output that the sink holds already, from an
    /// interrupted render it resumes (asked once, after `begin`): the renderer
    /// starts below them. Always a whole number of strips from the top.
    fn resume_rows(&self) -> u32 {
        0
    }

    /// Called once before any strip.
    fn begin(&mut self, info: &ImageInfo) -> Result<()>;
    /// Called for each strip, in order from the top; strips tile the output exactly.
    /// The strip is handed over, so a sink may keep or forward it without copying.
    fn write_strip(&mut self, strip: Strip) -> Result<()>;
    /// Called once after the last strip.
    fn finish(&mut self) -> Result<()>;
}

/// Collects the whole image in memory (linear RGBA and depth).
#[derive(Clone, Debug, Default)]
pub struct MemorySink {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<[f32; 4]>,
    pub z: Vec<f32>,
    /// The strips' row ranges as they arrived, to check the order.
    pub strips: Vec<(u32, u32)>,
}

impl Sink for MemorySink {
    fn begin(&mut self, info: &ImageInfo) -> Result<()> {
        self.width = info.width;
        self.height = info.height;
        self.rgba.clear();
        self.z.clear();
        self.strips.clear();
        Ok(())
    }

    fn write_strip(&mut self, strip: Strip) -> Result<()> {
        self.strips.push((strip.y0, strip.rows));
        self.rgba.extend_from_slice(&strip.rgba);
        self.z.extend_from_slice(&strip.z);
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        Ok(())
    }
}

/// Fills `dst` (a whole number of `n`-byte pixels) with copies of its first `n`
/// bytes, doubling the filled part with each copy: a run of equal encoded pixels.
pub(crate) fn repeat_head(dst: &mut [u8], n: usize) {
    let mut filled = n;
    while filled < dst.len() {
        let m = filled.min(dst.len() - filled);
        dst.copy_within(0..m, filled);
        filled += m;
    }
}

/// How linear values become code values before quantising.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Transfer {
    /// The sRGB transfer function (IEC 61966-2-1): the default.
    Srgb,
    /// RenderMan's `Exposure gain gamma`: (gain·v)^(1/gamma) (a gamma of 1 is
    /// linear).
    Gamma { gain: f32, gamma: f32 },
}

impl Transfer {
    /// Linear `v` → [0, 1] (clamped).
    #[inline]
    pub fn encode(self, v: f32) -> f32 {
        match self {
            Transfer::Srgb => srgb_encode(v),
            Transfer::Gamma { gain, gamma } => {
                let x = (gain * v).clamp(0.0, 1.0);
                if gamma == 1.0 {
                    x
                } else {
                    x.powf(1.0 / gamma)
                }
            }
        }
    }
}

/// Linear → quantised code values, by table: the thresholds in linear space
/// where the code steps up, so that encoding a value is a binary search (no `powf`
/// per channel in the writer thread, which is the one serial stage of a render).
/// Code `k` covers the linear values whose encoding rounds to `k`.
pub struct Quantizer {
    /// `thresholds[k]` is the smallest linear value encoded as code `k + 1`.
    thresholds: Vec<f32>,
    /// For 8-bit output, a direct table over [0, 1] in `BUCKETS` equal buckets: the
    /// code at the bucket's start, and the one threshold inside it (thresholds are
    /// further apart than a bucket), so a code is two loads and a compare.
    /// (threshold, code) per bucket, side by side so a lookup is one load.
    buckets: Vec<(f32, u32)>,
    /// For 8-bit output, brackets of the scaled encoding `encode(v)·max` over
    /// [`DITHER_OCTAVES`] octaves below 1, each cut into 2^[`DITHER_BITS`] buckets
    /// by the leading mantissa bits of `v`: (lower, upper) bound, widened by
    /// [`DITHER_SLACK`]. See [`code_dithered`](Self::code_dithered).
    dither: Vec<(f32, f32)>,
    max: u32,
    transfer: Transfer,
}

/// Octaves of linear values below 1 the dither table covers (down to 2^−24); values
/// below fall back to the transfer function.
const DITHER_OCTAVES: u32 = 24;
/// Leading mantissa bits that select a dither-table bucket within an octave.
const DITHER_BITS: u32 = 10;
/// Codes by which a dither bucket's bounds are widened: more than the encoding can
/// fall back by within a bucket (the sRGB curve steps down by 0.0047 codes of 255
/// where its linear and power pieces meet; `powf` wavers by an ulp).
const DITHER_SLACK: f32 = 0.01;

/// `x.round().clamp(0, max)` for the rounding of [`Quantizer::code_dithered`], without
/// `roundf` (a library call on baseline x86-64): truncate, then round the exact
/// fraction half away from zero. Everything at or below 0 (and NaN) is 0.
#[inline]
pub(crate) fn round_code(x: f32, max: u32) -> u32 {
    // Clamped without a branch (`f32::max` takes NaN to 0 too): below a dark value
    // whether a dither takes it under 0 is a coin toss.
    let x = x.max(0.0).min(max as f32);
    let t = x as u32;
    // x − t is exact for 0 ≤ x < 2^23.
    (t + u32::from(x - t as f32 >= 0.5)).min(max)
}

/// [`round_code`] of four lanes.
#[inline(always)]
fn round_codes(x: Vec4, max: u32) -> [u32; 4] {
    // `max(0)` first: glam's (SSE) max returns its second operand, 0, for NaN.
    let x = x.max(Vec4::ZERO).min(Vec4::splat(max as f32));
    let (t, tf) = crate::filter::trunc4(x);
    let up = (x - tf).cmpge(Vec4::splat(0.5)).bitmask();
    std::array::from_fn(|k| t[k] as u32 + ((up >> k) & 1))
}

/// The quantizer of the default (sRGB) encoding.
pub type SrgbQuantizer = Quantizer;

const BUCKETS: usize = 1 << 12;

impl Quantizer {
    /// sRGB-encoded codes 0 ..= `max` (255 or 65535).
    pub fn new(max: u32) -> Self {
        Quantizer::with_transfer(max, Transfer::Srgb)
    }

    /// Codes 0 ..= `max` of `transfer`'s encoding.
    pub fn with_transfer(max: u32, transfer: Transfer) -> Self {
        let code = |v: f32| (transfer.encode(v) * max as f32).round() as u32;
        let thresholds = (0..max)
            .map(|k| {
                // The smallest f32 ≥ 0 that encodes to more than k: the encoding is
                // monotone, and so are the bit patterns of non-negative floats.
                let (mut lo, mut hi) = (0u32, 1.0f32.to_bits() + 1);
                while lo < hi {
                    let mid = lo + (hi - lo) / 2;
                    if code(f32::from_bits(mid)) > k {
                        hi = mid;
                    } else {
                        lo = mid + 1;
                    }
                }
                f32::from_bits(lo)
            })
            .collect::<Vec<f32>>();
        let mut q = Quantizer {
            thresholds,
            buckets: Vec::new(),
            dither: Vec::new(),
            max,
            transfer,
        };
        if max == 255 {
            // The encoding is monotone, so over a bucket it lies between its values
            // at the bucket's ends (up to the slack).
            let scaled = |bits: u32| transfer.encode(f32::from_bits(bits)) * max as f32;
            let base = dither_base();
            let step = 1u32 << (23 - DITHER_BITS);
            q.dither = (0..DITHER_OCTAVES << DITHER_BITS)
                .map(|b| {
                    let lo = scaled(base + b * step) - DITHER_SLACK;
                    let hi = scaled(base + (b + 1) * step) + DITHER_SLACK;
                    (lo, hi)
                })
                .collect();
        }
        // Two thresholds in one bucket would break the table; 8-bit sRGB codes are at
        // least 1/3300 apart in linear terms, 16-bit ones (and steep gammas) not.
        let spaced = q
            .thresholds
            .windows(2)
            .all(|w| w[1] - w[0] > 1.0 / BUCKETS as f32);
        if spaced {
            for b in 0..BUCKETS {
                let lo = b as f32 / BUCKETS as f32;
                let hi = (b + 1) as f32 / BUCKETS as f32;
                let code = q.search(lo);

                let next = q
                    .thresholds
                    .get(code as usize)
                    .copied()
                    .unwrap_or(f32::INFINITY);
                q.buckets
                    .push((if next < hi { next } else { f32::INFINITY }, code));
            }
        }
        q
    }

    fn search(&self, v: f32) -> u32 {
        self.thresholds.partition_point(|&t| t <= v) as u32
    }

    /// The code of linear value `v` (clamped to [0, 1]; NaN → 0).
    #[inline]
    pub fn code(&self, v: f32) -> u32 {
        if self.buckets.is_empty() {
            // NaN compares false everywhere: code 0.
            return if v > 0.0 { self.search(v) } else { 0 };
        }
        // NaN fails `v > 0` and becomes 0 (code 0). Written so the clamp and the
        // in-range conversion compile to plain min/convert instructions: this runs
        // three times per output pixel.
        let c = if v > 0.0 { v.min(1.0) } else { 0.0 };
        let b = ((c * BUCKETS as f32) as i32).min(BUCKETS as i32 - 1) as usize;
        let (step, code) = self.buckets[b & (BUCKETS - 1)];
        code + u32::from(c >= step)
    }

    /// The code of `v` with `dither` (in codes, from −½ to ½ times the amplitude)
    /// added before rounding (RenderMan `Quantize`'s dither): the rounding of
    /// `encode(v)·max + dither`, exactly as the transfer function gives it.
    ///
    /// For 8-bit output most values are settled by the dither table: `v`'s bucket
    /// brackets `encode(v)·max` (see [`Quantizer::dither`]), the sum and the
    /// rounding are monotone, so when both ends of the bracket round to the same
    /// code that is the code. Otherwise (a rounding boundary inside the bracket:
    /// ≈ 3 % of values) the transfer function decides.
    #[inline]
    pub fn code_dithered(&self, v: f32, dither: f32) -> u32 {
        if !self.dither.is_empty() && v > 0.0 {
            let b = v.to_bits().wrapping_sub(dither_base()) >> (23 - DITHER_BITS);
            if let Some(&(lo, hi)) = self.dither.get(b as usize) {
                let c = round_code(lo + dither, self.max);
                if c == round_code(hi + dither, self.max) {
                    return c;
                }
            }
        }
        self.code_dithered_exact(v, dither)
    }

    /// A bracket `(lo, hi)` of `encode(v)·max` such that [`code_dithered`]
    /// (Self::code_dithered) gives `round(lo + d)` whenever that equals
    /// `round(hi + d)`: the dither table's for `v > 0` inside it, (0, 0) for v ≤ 0
    /// and NaN (encoded as 0 + d exactly). `None`: the transfer function decides.
    #[inline(always)]
    fn dither_bracket(&self, v: f32) -> Option<(f32, f32)> {
        if v > 0.0 {
            let b = v.to_bits().wrapping_sub(dither_base()) >> (23 - DITHER_BITS);
            self.dither.get(b as usize).copied()
        } else {
            Some((0.0, 0.0))
        }
    }

    /// [`code_dithered`](Self::code_dithered) of three channels at once, and
    /// `round_code(a, max)` of a fourth value `a` ≥ 0 (the alpha code): the
    /// brackets' ends rounded as two 4-lane vectors, the same IEEE operations
    /// as [`round_code`] lane by lane, so the same codes.
    #[inline(always)]
    pub fn codes_dithered(&self, v: [f32; 3], d: [f32; 3], a: f32) -> [u32; 4] {
        let (b0, b1, b2) = (
            self.dither_bracket(v[0]),
            self.dither_bracket(v[1]),
            self.dither_bracket(v[2]),
        );
        let (lo, hi) = match (b0, b1, b2) {
            (Some(b0), Some(b1), Some(b2)) => (
                Vec4::new(b0.0 + d[0], b1.0 + d[1], b2.0 + d[2], a),
                Vec4::new(b0.1 + d[0], b1.1 + d[1], b2.1 + d[2], a),
            ),
            _ => {
                let c = |k: usize| self.code_dithered(v[k], d[k]);
                return [c(0), c(1), c(2), round_code(a, self.max)];
            }
        };
        let (cl, ch) = (round_codes(lo, self.max), round_codes(hi, self.max));
        let mut out = cl;
        for k in 0..3 {
            if cl[k] != ch[k] {
                out[k] = self.code_dithered_exact(v[k], d[k]);
            }
        }
        out
    }

    /// The code [`code_dithered`](Self::code_dithered) gives `v` for *every*
    /// dither in `[dlo, dhi]`, if it is one and the same: most of an 8-bit image's
    /// values lie far enough from a rounding boundary that a dither of amplitude
    /// ≤ 1 cannot move them (all of a black background does), and then the
    /// per-pixel dither hash need not be computed. `None` when the dither can
    /// decide, or the table does not cover `v`.
    ///
    /// Exact: `code_dithered` rounds `lo + d` and `hi + d` (table) or `0 + d` (for
    /// v ≤ 0), and addition and rounding are monotone, so equal codes at both ends
    /// of the range are the code of every dither inside it.
    #[inline]
    pub fn code_undithered(&self, v: f32, dlo: f32, dhi: f32) -> Option<u32> {
        let (lo, hi) = if v > 0.0 {
            let b = v.to_bits().wrapping_sub(dither_base()) >> (23 - DITHER_BITS);
            *self.dither.get(b as usize)?
        } else {
            // NaN too: `code_dithered_exact` encodes it (and v ≤ 0) as 0 + d.
            (0.0, 0.0)
        };
        let c = round_code(lo + dlo, self.max);
        (c == round_code(hi + dhi, self.max)).then_some(c)
    }

    /// [`code_dithered`](Self::code_dithered) by the transfer function alone.
    #[inline]
    pub fn code_dithered_exact(&self, v: f32, dither: f32) -> u32 {
        let e = if v > 0.0 {
            self.transfer.encode(v)
        } else {
            0.0
        };
        // `(x).round().clamp(0, max)`, without the `roundf` call.
        round_code(e * self.max as f32 + dither, self.max)
    }

    pub fn max(&self) -> u32 {
        self.max
    }
}

/// The bit pattern of 2^−[`DITHER_OCTAVES`], the dither table's first value.
#[inline]
const fn dither_base() -> u32 {
    (127 - DITHER_OCTAVES) << 23
}

/// Linear → sRGB transfer function (IEC 61966-2-1).
#[inline]
pub fn srgb_encode(v: f32) -> f32 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gamma_quantizer_matches_its_transfer_function() {
        for (max, gain, gamma) in [(255u32, 1.0f32, 2.2f32), (255, 0.7, 1.0), (65535, 1.3, 1.8)] {
            let t = Transfer::Gamma { gain, gamma };
            let q = Quantizer::with_transfer(max, t);
            for i in 0..=20_000 {
                let v = i as f32 / 20_000.0;
                assert_eq!(
                    q.code(v),
                    (t.encode(v) * max as f32).round() as u32,
                    "{max} {v}"
                );
                assert_eq!(q.code_dithered(v, 0.0), q.code(v));
            }
            assert_eq!(q.code(-1.0), 0);
            assert_eq!(q.code(f32::NAN), 0);
        }
    }

    #[test]
    fn the_dither_table_gives_the_transfer_functions_codes() {
        let mut next = crate::sampler::test_stream(1);
        for t in [
            Transfer::Srgb,
            Transfer::Gamma {
                gain: 1.0,
                gamma: 2.2,
            },
            Transfer::Gamma {
                gain: 1.7,
                gamma: 1.0,
            },
        ] {
            let q = Quantizer::with_transfer(255, t);
            assert!(!q.dither.is_empty());
            let mut fast = 0;
            for i in 0..400_000u32 {
                // Values over all the table's octaves and beyond it, the sRGB
                // pieces' meeting point, dithers over [−½, ½) at amplitude 1 and 2.
                let h = next();
                let v = match i % 4 {
                    0 => (h >> 40) as f32 / (1u64 << 24) as f32,
                    1 => f32::from_bits(((h >> 8) as u32) % 0x3f90_0000),
                    2 => {
                        0.003_130_8 * (1.0 + ((h >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 1e-4)
                    }
                    _ => (i as f32 / 400_000.0).powi(3),
                };
                let d = ((h & 0xff_ffff) as f32 / (1 << 24) as f32 - 0.5)
                    * if i % 2 == 0 { 1.0 } else { 2.0 };
                assert_eq!(
                    q.code_dithered(v, d),
                    q.code_dithered_exact(v, d),
                    "{t:?} {v} {d}"
                );
                let b = v.to_bits().wrapping_sub(dither_base()) >> (23 - DITHER_BITS);
                if let Some(&(lo, hi)) = q.dither.get(b as usize) {
                    fast += u32::from(round_code(lo + d, 255) == round_code(hi + d, 255));
                }
            }
            // Most values are settled by the table.
            assert!(fast > 300_000, "{t:?}: {fast}");
        }
        for x in [
            -1.0,
            -0.5,
            0.0,
            0.49999997,
            0.5,
            1.5,
            2.5,
            254.5,
            254.49998,
            300.0,
            f32::NAN,
        ] {
            assert_eq!(
                round_code(x, 255),
                x.round().clamp(0.0, 255.0) as u32,
                "{x}"
            );
        }
    }

    #[test]
    fn quantizer_matches_the_transfer_function() {
        for max in [255u32, 65535] {
            let q = SrgbQuantizer::new(max);
            let direct = |v: f32| (srgb_encode(v) * max as f32).round() as u32;
            for i in 0..=20_000 {
                let v = i as f32 / 20_000.0;
                assert_eq!(q.code(v), direct(v), "max {max}, v {v}");
            }
            assert_eq!(q.code(1.0), max);
            assert_eq!(q.code(2.0), max);
            assert_eq!(q.code(0.0), 0);
            assert_eq!(q.code(-1.0), 0);
            assert_eq!(q.code(f32::NAN), 0);
        }
    }
}
