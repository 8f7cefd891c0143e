//! Streaming PNG output with the `png` crate's `StreamWriter`: rows are compressed
//! and written as strips arrive; the image is never held whole.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use std::sync::Arc;

use super::{ImageInfo, OutputFile, PartialFile, Sink, SrgbQuantizer, StripEncoder};
use crate::error::{Error, Result};
use crate::film::Strip;

/// 8- or 16-bit sRGB-encoded RGB(A) PNG.
pub struct PngSink {
    path: PathBuf,
    bit_depth: u8,
    alpha: bool,
    state: Option<(
        PartialFile,
        png::StreamWriter<'static, BufWriter<OutputFile>>,
    )>,
    row: Vec<u8>,
    quant: Arc<SrgbQuantizer>,
}

impl PngSink {
    /// `bit_depth` is 8 or 16. With `alpha`, an A channel (coverage) is written.
    pub fn new(path: &Path, bit_depth: u8, alpha: bool) -> PngSink {
        assert!(bit_depth == 8 || bit_depth == 16);
        PngSink {
            path: path.to_path_buf(),
            bit_depth,
            alpha,
            state: None,
            row: Vec::new(),
            quant: Arc::new(SrgbQuantizer::new(if bit_depth == 16 {
                65535
            } else {
                255
            })),
        }
    }

    fn err(&self, e: impl std::fmt::Display) -> Error {
        Error::Render(format!("{}: PNG encoding: {e}", self.path.display()))
    }
}

impl Sink for PngSink {
    fn begin(&mut self, info: &ImageInfo) -> Result<()> {
        let (partial, file) = PartialFile::create(&self.path)?;
        let mut enc = png::Encoder::new(
            // 256 KiB: large enough for few, big writes; a bigger buffer is only
            // ever filled by big images and so grew their peak memory.
            BufWriter::with_capacity(1 << 18, file),
            info.width,
            info.height,
        );
        enc.set_color(if self.alpha {
            png::ColorType::Rgba
        } else {
            png::ColorType::Rgb
        });
        enc.set_depth(if self.bit_depth == 16 {
            png::BitDepth::Sixteen
        } else {
            png::BitDepth::Eight
        });
        enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        // fdeflate's ultra-fast mode with the Up filter: for the bunny at 4096² the
        // file is 12 % larger than with `Fast` (adaptive filters), but writing it
        // costs half the instructions, on the one thread that writes in order.
        // (Recompress with an optimiser if size matters more than render time.)
        enc.set_compression(png::Compression::Fastest);
        let writer = enc.write_header().map_err(|e| self.err(e))?;
        let stream = writer.into_stream_writer().map_err(|e| self.err(e))?;
        self.state = Some((partial, stream));
        Ok(())
    }

    fn encoder(&self) -> Option<StripEncoder> {
        let (quant, bit_depth, alpha) = (self.quant.clone(), self.bit_depth, self.alpha);
        let channels = if alpha { 4 } else { 3 };
        Some(StripEncoder {
            uses_depth: false,
            bytes_per_pixel: channels * usize::from(bit_depth / 8),
            encode: Arc::new(move |rgba: &[[f32; 4]], _z: &[f32], out: &mut [u8]| {
                encode_pixels(&quant, bit_depth, alpha, rgba, out)
            }),
        })
    }

    fn write_strip(&mut self, strip: Strip) -> Result<()> {
        let encoded = !strip.encoded.is_empty();
        let bytes = if encoded {
            strip.encoded
        } else {
            let mut row = std::mem::take(&mut self.row);
            row.clear();
            encode_rows(&self.quant, self.bit_depth, self.alpha, &strip, &mut row);
            row
        };
        let (_, stream) = self.state.as_mut().expect("begin() first");
        stream
            .write_all(&bytes)
            .map_err(|e| Error::io(&self.path, e))?;
        // Keep the buffer for the next strip only if this sink filled it; a strip
        // encoded on a worker arrives with its own, and keeping that would hold one
        // more strip-sized block for the whole render (0.8 MB at 16384 px wide).
        if !encoded {
            self.row = bytes;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        let (partial, stream) = self.state.take().expect("begin() first");
        // `finish` writes the last chunks into the BufWriter, which then flushes
        // as it is dropped; an error there is recorded by the OutputFile and makes
        // the commit fail (the BufWriter itself would discard it).
        stream.finish().map_err(|e| self.err(e))?;
        partial.commit()
    }
}

/// The PNG bytes of a whole strip (when the renderer did not encode it already).
fn encode_rows(
    quant: &SrgbQuantizer,
    bit_depth: u8,
    alpha: bool,
    strip: &Strip,
    out: &mut Vec<u8>,
) {
    let channels = if alpha { 4 } else { 3 };
    let start = out.len();
    out.resize(
        start + strip.rgba.len() * channels * usize::from(bit_depth / 8),
        0,
    );
    encode_pixels(quant, bit_depth, alpha, &strip.rgba, &mut out[start..]);
}

/// The PNG bytes of a run of pixels: sRGB-quantised colour, linear alpha, big-endian
/// for 16 bits. `out` holds exactly the run's bytes.
fn encode_pixels(
    quant: &SrgbQuantizer,
    bit_depth: u8,
    alpha: bool,
    rgba: &[[f32; 4]],
    out: &mut [u8],
) {
    // One monomorphic loop per layout: the per-channel branches on depth and alpha
    // cost as much as the table lookups.
    match (bit_depth, alpha) {
        (8, false) => encode_as::<3, 1>(quant, rgba, out),
        (8, true) => encode_as::<4, 1>(quant, rgba, out),
        (_, false) => encode_as::<3, 2>(quant, rgba, out),
        (_, true) => encode_as::<4, 2>(quant, rgba, out),
    }
}

/// `C` channels of `B` bytes each.
#[inline]
fn encode_as<const C: usize, const B: usize>(
    quant: &SrgbQuantizer,
    rgba: &[[f32; 4]],
    out: &mut [u8],
) {
    let max = if B == 2 { 65535.0 } else { 255.0 };
    let size = C * B;
    let n = rgba.len().min(out.len() / size);
    let mut i = 0;
    while i < n {
        let p = &rgba[i];
        let px = &mut out[i * size..(i + 1) * size];
        for c in 0..C {
            // Colour is sRGB-encoded; alpha is linear coverage.
            let q = if c == 3 {
                (p[3].clamp(0.0, 1.0) * max).round() as u32
            } else {
                quant.code(p[c])
            };
            if B == 2 {
                px[2 * c..2 * c + 2].copy_from_slice(&(q as u16).to_be_bytes());
            } else {
                px[c] = q as u8;
            }
        }
        // A run of equal pixels (the background, flat regions) repeats these bytes:
        // comparing four words is far cheaper than encoding, and the copy doubles.
        let bits = p.map(f32::to_bits);
        let mut j = i + 1;
        while j < n && rgba[j].map(f32::to_bits) == bits {
            j += 1;
        }
        super::repeat_head(&mut out[i * size..j * size], size);
        i = j;
    }
}
