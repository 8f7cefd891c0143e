//! Streaming PNG output with the `png` crate's `StreamWriter`: rows are compressed
//! and written as strips arrive; the image is never held whole.
//!
//! A resumable render (`--resume`) cannot keep its PNG: a deflate stream cut off by
//! a kill cannot be continued. It keeps the encoded rows in a side file
//! (`NAME.rows`, journalled: see [`super::resume`]) instead and compresses them into
//! the PNG once the last strip is in, through the same stream writer, so the file
//! is the one an uninterrupted render writes.

use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use std::sync::Arc;

use super::resume::{journal_path, Journal};
use super::{ImageInfo, OutputFile, PartialFile, Quantizer, Sink, StripEncoder, Transfer};
use crate::error::{Error, Result};
use crate::film::Strip;
use crate::fingerprint::Fingerprint;

/// Where the rows go.
enum State {
    /// (Boxed: the stream writer is 400 bytes, the side file a quarter of that.)
    Stream(
        Box<(
            PartialFile,
            png::StreamWriter<'static, BufWriter<OutputFile>>,
        )>,
    ),
    /// A resumable render's side file of encoded rows.
    Rows(RowsFile),
}

struct RowsFile {
    path: PathBuf,
    file: BufWriter<File>,
    /// Bytes in the file.
    pos: u64,
    journal: Journal,
    /// Rows the file held when the render began.
    resumed_rows: u32,
}

/// 8- or 16-bit RGB(A) PNG, sRGB-encoded (or by another [`Transfer`]).
pub struct PngSink {
    path: PathBuf,
    bit_depth: u8,
    alpha: bool,
    resume: Option<Fingerprint>,
    info: Option<ImageInfo>,
    state: Option<State>,
    row: Vec<u8>,
    quant: Arc<Quantizer>,
    transfer: Transfer,
    /// Dither amplitude in code values (RenderMan `Quantize`); 0: none.
    dither: f32,
}

impl PngSink {
    /// `bit_depth` is 8 or 16. With `alpha`, an A channel (coverage) is written.
    pub fn new(path: &Path, bit_depth: u8, alpha: bool) -> PngSink {
        assert!(bit_depth == 8 || bit_depth == 16);
        PngSink {
            path: path.to_path_buf(),
            bit_depth,
            alpha,
            resume: None,
            info: None,
            state: None,
            row: Vec::new(),
            quant: Arc::new(Quantizer::new(if bit_depth == 16 { 65535 } else { 255 })),
            transfer: Transfer::Srgb,
            dither: 0.0,
        }
    }

    /// Encodes colour by `transfer` instead of sRGB (RenderMan `Exposure`); the
    /// file then carries the matching gamma (gAMA) instead of the sRGB chunk.
    pub fn with_transfer(mut self, transfer: Transfer) -> PngSink {
        let max = if self.bit_depth == 16 { 65535 } else { 255 };
        self.quant = Arc::new(Quantizer::with_transfer(max, transfer));
        self.transfer = transfer;
        self
    }

    /// Adds dither of `amplitude` code values before rounding (RenderMan
    /// `Quantize`): a uniform value in [−amplitude/2, amplitude/2) per pixel and
    /// channel, a pure function of the pixel's position, so renders stay
    /// bit-identical for any threads, strips and crops.
    pub fn with_dither(mut self, amplitude: f32) -> PngSink {
        self.dither = amplitude.max(0.0);
        self
    }

    /// Makes the render resumable: rows are kept in a journalled side file until
    /// the last strip, and a render of the same `fingerprint` continues from them.
    pub fn resumable(mut self, fingerprint: Fingerprint) -> PngSink {
        self.resume = Some(fingerprint);
        self
    }

    fn err(&self, e: impl std::fmt::Display) -> Error {
        Error::Render(format!("{}: PNG encoding: {e}", self.path.display()))
    }

    /// `NAME.rows`, the side file of a resumable render.
    fn rows_path(&self) -> PathBuf {
        let mut name = self.path.as_os_str().to_owned();
        name.push(".rows");
        PathBuf::from(name)
    }

    /// Opens (or continues) the side file of a resumable render.
    fn open_rows(&self, info: &ImageInfo, fp: &Fingerprint) -> Result<RowsFile> {
        let path = self.rows_path();
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        let key = fp
            .with(format!("png {info:?} bits {} alpha {}", self.bit_depth, self.alpha).as_bytes());
        let (journal, at) =
            Journal::open(&journal_path(&self.path), &key, &mut file, &path, &[], 0)?;
        file.seek(SeekFrom::Start(at.data_len))
            .map_err(|e| Error::io(&path, e))?;
        Ok(RowsFile {
            path,
            file: BufWriter::with_capacity(1 << 18, file),
            pos: at.data_len,
            journal,
            resumed_rows: at.rows,
        })
    }

    /// The PNG file with its header written, ready for rows.
    fn start_png(
        &self,
        info: &ImageInfo,
    ) -> Result<(
        PartialFile,
        png::StreamWriter<'static, BufWriter<OutputFile>>,
    )> {
        // Through an OutputFile: the BufWriter's flush when the stream writer drops
        // it after `finish` reports no error, so the file keeps it for the commit.
        let (partial, file) = PartialFile::create_checked(&self.path)?;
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
        match self.transfer {
            Transfer::Srgb => enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual),
            Transfer::Gamma { gamma, .. } => {
                enc.set_source_gamma(png::ScaledFloat::new(1.0 / gamma.max(1e-3)))
            }
        }
        // fdeflate's ultra-fast mode with the Up filter: for the bunny at 4096² the
        // file is 12 % larger than with `Fast` (adaptive filters), but writing it
        // costs half the instructions, on the one thread that writes in order.
        // (Recompress with an optimiser if size matters more than render time.)
        enc.set_compression(png::Compression::Fastest);
        let writer = enc.write_header().map_err(|e| self.err(e))?;
        let stream = writer.into_stream_writer().map_err(|e| self.err(e))?;
        Ok((partial, stream))
    }
}

impl Sink for PngSink {
    fn begin(&mut self, info: &ImageInfo) -> Result<()> {
        self.info = Some(info.clone());
        self.state = Some(match &self.resume {
            None => State::Stream(Box::new(self.start_png(info)?)),
            Some(fp) => State::Rows(self.open_rows(info, fp)?),
        });
        Ok(())
    }

    fn resume_rows(&self) -> u32 {
        match &self.state {
            Some(State::Rows(r)) => r.resumed_rows,
            _ => 0,
        }
    }

    fn encoder(&self) -> Option<StripEncoder> {
        let (quant, bit_depth, alpha) = (self.quant.clone(), self.bit_depth, self.alpha);
        let channels = if alpha { 4 } else { 3 };
        let encode_at: Option<super::PositionalEncode> = (self.dither > 0.0).then(|| {
            let (q, amp) = (self.quant.clone(), self.dither);
            Arc::new(move |rgba: &[[f32; 4]], out: &mut [u8], x: i64, y: i64| {
                encode_dithered(&q, bit_depth, alpha, amp, rgba, out, x, y)
            }) as super::PositionalEncode
        });
        Some(StripEncoder {
            uses_depth: false,
            finish: None,
            buffers: None,
            encode_at,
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
        match self.state.as_mut().expect("begin() first") {
            State::Stream(s) => {
                s.1.write_all(&bytes)
                    .map_err(|e| Error::io(&self.path, e))?
            }
            State::Rows(r) => {
                let io = |e| Error::io(&r.path, e);
                r.file.write_all(&bytes).map_err(io)?;
                r.file.flush().map_err(io)?;
                r.journal.wrote(&bytes);
                r.pos += bytes.len() as u64;
                r.journal.checkpoint(strip.y0 + strip.rows, r.pos)?;
            }
        }
        // Keep the buffer for the next strip only if this sink filled it; a strip
        // encoded on a worker arrives with its own, and keeping that would hold one
        // more strip-sized block for the whole render (0.8 MB at 16384 px wide).
        if !encoded {
            self.row = bytes;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        let (partial, stream, rows) = match self.state.take().expect("begin() first") {
            State::Stream(s) => {
                let (partial, stream) = *s;
                (partial, stream, None)
            }
            State::Rows(r) => {
                // Every row is in the side file: compress it into the PNG.
                let info = self.info.clone().expect("begin() first");
                let (partial, mut stream) = self.start_png(&info)?;
                let io = |e| Error::io(&r.path, e);
                let mut file = r.file.into_inner().map_err(|e| io(e.into_error()))?;
                file.seek(SeekFrom::Start(0)).map_err(io)?;
                let mut buf = vec![0u8; 1 << 20];
                loop {
                    let n = file.read(&mut buf).map_err(io)?;
                    if n == 0 {
                        break;
                    }
                    stream
                        .write_all(&buf[..n])
                        .map_err(|e| Error::io(&self.path, e))?;
                }
                (partial, stream, Some((r.path, r.journal)))
            }
        };
        stream.finish().map_err(|e| self.err(e))?;
        partial.commit()?;
        if let Some((path, journal)) = rows {
            std::fs::remove_file(&path).map_err(|e| Error::io(&path, e))?;
            journal.remove()?;
        }
        Ok(())
    }
}

/// The PNG bytes of a whole strip (when the renderer did not encode it already).
fn encode_rows(quant: &Quantizer, bit_depth: u8, alpha: bool, strip: &Strip, out: &mut Vec<u8>) {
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
fn encode_pixels(quant: &Quantizer, bit_depth: u8, alpha: bool, rgba: &[[f32; 4]], out: &mut [u8]) {
    // One monomorphic loop per layout: the per-channel branches on depth and alpha
    // cost as much as the table lookups.
    match (bit_depth, alpha) {
        (8, false) => encode_as::<3, 1>(quant, rgba, out),
        (8, true) => encode_as::<4, 1>(quant, rgba, out),
        (_, false) => encode_as::<3, 2>(quant, rgba, out),
        (_, true) => encode_as::<4, 2>(quant, rgba, out),
    }
}

/// The PNG bytes of a run of one row's pixels starting at (x, y), with dither of
/// amplitude `amp` codes: u = hash(x, y, channel) uniform in [0, 1), added as
/// (u − ½)·amp before rounding.
///
/// A run of equal pixels (the background around a covered region: most of a
/// typical row) whose codes the dither cannot move (see
/// [`Quantizer::code_undithered`]; all of a black background's) is encoded once,
/// without a hash, and its bytes repeated. The bytes are those of dithering every
/// pixel.
#[allow(clippy::too_many_arguments)]
fn encode_dithered(
    quant: &Quantizer,
    bit_depth: u8,
    alpha: bool,
    amp: f32,
    rgba: &[[f32; 4]],
    out: &mut [u8],
    x: i64,
    y: i64,
) {
    match (bit_depth, alpha) {
        (8, false) => dithered_as::<3, 1>(quant, amp, rgba, out, x, y),
        (8, true) => dithered_as::<4, 1>(quant, amp, rgba, out, x, y),
        (_, false) => dithered_as::<3, 2>(quant, amp, rgba, out, x, y),
        (_, true) => dithered_as::<4, 2>(quant, amp, rgba, out, x, y),
    }
}

/// [`encode_dithered`] for `C` channels of `B` bytes each.
fn dithered_as<const C: usize, const B: usize>(
    quant: &Quantizer,
    amp: f32,
    rgba: &[[f32; 4]],
    out: &mut [u8],
    x: i64,
    y: i64,
) {
    let size = C * B;
    let max = if B == 2 { 65535.0 } else { 255.0 };
    // The dither's whole range, as `(u − ½)·amp` computes its ends (multiplying by
    // amp ≥ 0 is monotone, so every dither lies between them).
    let (dlo, dhi) = ((0.0 - 0.5) * amp, (DITHER_UNIT_MAX - 0.5) * amp);
    let put = |px: &mut [u8], c: usize, q: u32| {
        if B == 2 {
            px[2 * c..2 * c + 2].copy_from_slice(&(q as u16).to_be_bytes());
        } else {
            px[c] = q as u8;
        }
    };
    // `(a·max).round()`, without the `roundf` call.
    let alpha_code = |a: f32| super::round_code(a.clamp(0.0, 1.0) * max, max as u32);
    let n = rgba.len().min(out.len() / size);
    let mut i = 0;
    while i < n {
        let p = &rgba[i];
        let bits = p.map(f32::to_bits);
        let mut j = i + 1;
        while j < n && rgba[j].map(f32::to_bits) == bits {
            j += 1;
        }
        if j > i + 1 {
            let codes: [Option<u32>; C] = std::array::from_fn(|c| {
                if c == 3 {
                    Some(alpha_code(p[3]))
                } else {
                    quant.code_undithered(p[c], dlo, dhi)
                }
            });
            if codes.iter().all(Option::is_some) {
                let px = &mut out[i * size..(i + 1) * size];
                for (c, q) in codes.iter().enumerate() {
                    put(px, c, q.unwrap_or(0));
                }
                super::repeat_head(&mut out[i * size..j * size], size);
                i = j;
                continue;
            }
        }
        // Pixels that vary (or a run the dither can move): each by its hash. (Not
        // checked channel by channel whether the dither matters: for varying
        // values that is a coin toss the branch predictor loses, and costs more
        // than the hash it would save.)
        for k in i..j {
            let p = &rgba[k];
            let px = &mut out[k * size..(k + 1) * size];
            let d = |c: u64| (dither_unit(x + k as i64, y, c) - 0.5) * amp;
            let a = p[3].clamp(0.0, 1.0) * max;
            let q = quant.codes_dithered([p[0], p[1], p[2]], [d(0), d(1), d(2)], a);
            for (c, &q) in q.iter().enumerate().take(C) {
                put(px, c, q);
            }
        }
        i = j;
    }
}

/// The largest value of [`dither_unit`].
const DITHER_UNIT_MAX: f32 = ((1u32 << 24) - 1) as f32 / (1u32 << 24) as f32;

/// A uniform value in [0, 1) from a pixel position and channel (splitmix64).
#[inline]
fn dither_unit(x: i64, y: i64, c: u64) -> f32 {
    let mut z = (x as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
        .wrapping_add(c.wrapping_mul(0x1656_67B1_9E37_79F9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 24) as f32
}

/// `C` channels of `B` bytes each.
#[inline]
fn encode_as<const C: usize, const B: usize>(quant: &Quantizer, rgba: &[[f32; 4]], out: &mut [u8]) {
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
                // `(a·max).round()`, without the `roundf` call.
                super::round_code(p[3].clamp(0.0, 1.0) * max, max as u32)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Every pixel dithered by its hash, channel by channel: what
    /// [`encode_dithered`] must equal byte for byte.
    fn dithered_reference(
        quant: &Quantizer,
        bit_depth: u8,
        alpha: bool,
        amp: f32,
        rgba: &[[f32; 4]],
        x: i64,
        y: i64,
    ) -> Vec<u8> {
        let channels = if alpha { 4 } else { 3 };
        let max = if bit_depth == 16 { 65535.0 } else { 255.0 };
        let mut out = Vec::new();
        for (i, p) in rgba.iter().enumerate() {
            for c in 0..channels {
                let q = if c == 3 {
                    (p[3].clamp(0.0, 1.0) * max).round() as u32
                } else {
                    let u = dither_unit(x + i as i64, y, c as u64);
                    quant.code_dithered_exact(p[c], (u - 0.5) * amp)
                };
                if bit_depth == 16 {
                    out.extend_from_slice(&(q as u16).to_be_bytes());
                } else {
                    out.push(q as u8);
                }
            }
        }
        out
    }

    #[test]
    fn dithering_skips_no_code_the_dither_could_change() {
        let mut bits = crate::sampler::test_stream(7);
        let mut next = || (bits() >> 40) as f32 / (1u64 << 24) as f32;
        // Runs of equal pixels (backgrounds of 0 and of a grey), values near code
        // boundaries, beyond [0, 1], NaN and tiny ones.
        let mut row: Vec<[f32; 4]> = Vec::new();
        for k in 0..3000 {
            let p = match k % 7 {
                0 => [0.0; 4],
                1 => [0.2, 0.2, 0.2, 0.0],
                2 => [next(), next(), next(), next()],
                3 => [(k as f32 / 3000.0).powi(3), 1.5, -0.25, 1.0],
                4 => [f32::NAN, 1e-30, 0.003_130_8, 0.5],
                _ => [next() * 1e-3, next(), 2.0 * next(), 1.0],
            };
            let run = 1 + (next() * 9.0) as usize;
            row.extend(std::iter::repeat(p).take(run));
        }
        let transfers = [
            Transfer::Srgb,
            Transfer::Gamma {
                gain: 1.0,
                gamma: 2.2,
            },
        ];
        for t in transfers {
            for (bits, alpha) in [(8u8, true), (8, false), (16, true)] {
                let max = if bits == 16 { 65535 } else { 255 };
                let q = Quantizer::with_transfer(max, t);
                for amp in [0.5f32, 1.0, 2.0, 0.01] {
                    let size = (if alpha { 4 } else { 3 }) * usize::from(bits / 8);
                    let mut out = vec![0u8; row.len() * size];
                    encode_dithered(&q, bits, alpha, amp, &row, &mut out, -3, 17);
                    let want = dithered_reference(&q, bits, alpha, amp, &row, -3, 17);
                    assert!(out == want, "{t:?} {bits} {alpha} {amp}");
                }
            }
        }
    }
}
