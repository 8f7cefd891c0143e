//! The layout of the EXR files scanrender writes, and the making of their chunks.
//!
//! A scan-line EXR file (OpenEXR "Technical Introduction", file layout) is the
//! magic number and version, the header's attributes, an offset table with one
//! `u64` file position per chunk, then the chunks: each a block of
//! `lines_per_block` scan lines, as `[i32 y][i32 size][size bytes]`. The `exr`
//! crate encodes the header and compresses a block into a chunk (its block API);
//! this module packs rows of pixels into blocks and serialises chunks to bytes,
//! which lets the compression run on the render's worker threads, strip by strip,
//! and the file be written by plain appends (and so resumed).

use std::ops::Range;

use exr::block::{chunk::Chunk, BlockIndex, UncompressedBlock};
use exr::meta::attribute::{ChannelDescription, LineOrder, SampleType};
use exr::meta::header::Header;
use exr::meta::{BlockDescription, Headers, MetaData};
use exr::prelude::{f16, AttributeValue, Compression, SmallVec, Text, Vec2};

use crate::band::{PartInfo, PART_ATTRIBUTE};
use crate::error::{Error, Result};
use crate::sink::buffers::BufferPool;

/// Everything about a file's encoding that its blocks need.
pub struct Layout {
    pub headers: Headers,
    pub width: usize,
    pub height: usize,
    pub lines_per_block: usize,
    pub half: bool,
}

fn exr_error(e: impl std::fmt::Display) -> Error {
    Error::Render(format!("EXR encoding: {e}"))
}

impl Layout {
    /// Channels A, B, G, R (half or float) and Z (float), scan-line blocks in
    /// increasing y; a band part also carries its [`PartInfo`].
    pub fn new(
        width: u32,
        height: u32,
        half: bool,
        compression: Compression,
        part: Option<&PartInfo>,
    ) -> Layout {
        let ty = if half {
            SampleType::F16
        } else {
            SampleType::F32
        };
        // Channels must be sorted by name.
        let channels: SmallVec<[ChannelDescription; 5]> = SmallVec::from_vec(vec![
            ChannelDescription::new("A", ty, true),
            ChannelDescription::new("B", ty, true),
            ChannelDescription::new("G", ty, true),
            ChannelDescription::new("R", ty, true),
            ChannelDescription::new("Z", SampleType::F32, false),
        ]);
        let size = (width as usize, height as usize);
        let mut header = Header::new(Text::from("rgba"), size, channels).with_encoding(
            compression,
            BlockDescription::ScanLines,
            LineOrder::Increasing,
        );
        if let Some(p) = part {
            // One custom attribute only: the crate keeps them in a hash map, and
            // more than one would be written in an arbitrary order.
            header.own_attributes.other.insert(
                Text::from(PART_ATTRIBUTE),
                AttributeValue::Text(Text::from(p.to_text().as_str())),
            );
        }
        Layout {
            headers: SmallVec::from_vec(vec![header]),
            width: size.0,
            height: size.1,
            lines_per_block: compression.scan_lines_per_block(),
            half,
        }
    }

    /// The bytes before the first chunk: magic number, version, header, and the
    /// offset table zeroed (it is filled in when the file is complete).
    pub fn prefix(&self) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        let req = MetaData::validate(&self.headers, true).map_err(exr_error)?;
        exr::meta::magic_number::write(&mut out).map_err(exr_error)?;
        req.write(&mut out).map_err(exr_error)?;
        Header::write_all(&self.headers, &mut out, req.has_multiple_layers).map_err(exr_error)?;
        out.resize(out.len() + 8 * self.block_count(), 0);
        Ok(out)
    }

    pub fn block_count(&self) -> usize {
        self.height.div_ceil(self.lines_per_block)
    }

    /// The rows of block `b`.
    pub fn block_rows(&self, b: usize) -> Range<usize> {
        let y0 = b * self.lines_per_block;
        y0..(y0 + self.lines_per_block).min(self.height)
    }

    /// The blocks lying wholly within rows `rows`.
    pub fn blocks_within(&self, rows: Range<usize>) -> Range<usize> {
        let l = self.lines_per_block;
        let first = rows.start.div_ceil(l);
        let end = if rows.end >= self.height {
            self.block_count()
        } else {
            rows.end / l
        };
        first..end.max(first)
    }

    /// Bytes of one pixel as [`encode_pixels`](Self::encode_pixels) writes it.
    pub fn pixel_bytes(&self) -> usize {
        if self.half {
            12
        } else {
            20
        }
    }

    /// Bytes of one row of pixels (encoded, or packed into a block).
    pub fn row_bytes(&self) -> usize {
        self.width * self.pixel_bytes()
    }

    /// Encodes pixels as the channels A, B, G, R, Z side by side (native-endian,
    /// colour as half or float): the strip encoder run on the workers, a pure
    /// function of each pixel.
    pub fn encode_pixels(&self, rgba: &[[f32; 4]], z: &[f32], out: &mut [u8]) {
        let n = self.pixel_bytes();
        for ((p, z), o) in rgba.iter().zip(z).zip(out.chunks_exact_mut(n)) {
            let (colour, depth) = o.split_at_mut(n - 4);
            if self.half {
                for (d, c) in colour.chunks_exact_mut(2).zip([3, 2, 1, 0]) {
                    d.copy_from_slice(&f16::from_f32(p[c]).to_ne_bytes());
                }
            } else {
                for (d, c) in colour.chunks_exact_mut(4).zip([3, 2, 1, 0]) {
                    d.copy_from_slice(&p[c].to_ne_bytes());
                }
            }
            depth.copy_from_slice(&z.to_ne_bytes());
        }
    }

    /// Appends one encoded row to a block's data, in the crate's layout: per scan
    /// line, each channel's samples in turn (A, B, G, R, Z).
    pub fn pack_row(&self, row: &[u8], out: &mut Vec<u8>) {
        debug_assert_eq!(row.len(), self.row_bytes());
        let start = out.len();
        out.resize(start + row.len(), 0);
        // Fixed sample sizes, so that each copy is a move, not a call.
        if self.half {
            transpose::<2>(row, &mut out[start..]);
        } else {
            transpose::<4>(row, &mut out[start..]);
        }
    }

    /// Compresses block `b`, whose rows `data` holds (packed by `pack_row`), and
    /// appends the chunk's file bytes to `out`.
    pub fn compress_block(&self, b: usize, data: Vec<u8>, out: &mut Vec<u8>) -> Result<()> {
        let rows = self.block_rows(b);
        let block = UncompressedBlock {
            index: BlockIndex {
                layer: 0,
                pixel_position: Vec2(0, rows.start),
                pixel_size: Vec2(self.width, rows.len()),
                level: Vec2(0, 0),
            },
            data,
        };
        let chunk: Chunk = block.compress_to_chunk(&self.headers).map_err(exr_error)?;
        chunk.write(out, 1).map_err(exr_error)
    }

    /// The rows of the blocks lying wholly within rows `rows` (`rows.end..rows.end`
    /// when there are none).
    pub fn covered(&self, rows: Range<usize>) -> Range<usize> {
        let b = self.blocks_within(rows.clone());
        if b.is_empty() {
            rows.end..rows.end
        } else {
            self.block_rows(b.start).start..self.block_rows(b.end - 1).end
        }
    }

    /// The work on one strip of encoded rows (`rows` of the output) on its worker:
    /// the chunks of the blocks lying wholly within it, followed by the encoded
    /// rows outside them (those above, then those below), which the sink adds to
    /// the blocks they share with the neighbouring strips.
    ///
    /// A block equal to the one before it (rows of background above and below the
    /// subject, the commonest case) reuses its compressed bytes.
    ///
    /// `encoded` goes back to `pool` for a later strip. (The chunks are a fresh
    /// buffer: recycled, it would keep the pages of its largest use resident.)
    pub fn finish_strip(
        &self,
        rows: Range<usize>,
        encoded: Vec<u8>,
        pool: &BufferPool,
    ) -> Result<Vec<u8>> {
        let rb = self.row_bytes();
        let y0 = rows.start;
        let bytes = |r: Range<usize>| &encoded[(r.start - y0) * rb..(r.end - y0) * rb];
        let blocks = self.blocks_within(rows.clone());
        let mut out = Vec::new();
        // The previous block's encoded rows and its chunk's place in `out`.
        let mut last: Option<(Range<usize>, Range<usize>)> = None;
        for b in blocks {
            let r = self.block_rows(b);
            let start = out.len();
            match last {
                Some((prev, chunk))
                    if prev.len() == r.len() && bytes(prev.clone()) == bytes(r.clone()) =>
                {
                    // [i32 y][i32 size][size bytes]: the same size and bytes, at this y.
                    out.extend_from_slice(&(r.start as i32).to_le_bytes());
                    out.extend_from_within(chunk.start + 4..chunk.end);
                }
                _ => {
                    let mut data = Vec::with_capacity(r.len() * rb);
                    for y in r.clone() {
                        self.pack_row(bytes(y..y + 1), &mut data);
                    }
                    self.compress_block(b, data, &mut out)?;
                }
            }
            last = Some((r, start..out.len()));
        }
        let covered = self.covered(rows.clone());
        out.extend_from_slice(bytes(y0..covered.start));
        out.extend_from_slice(bytes(covered.end..rows.end));
        pool.give(encoded);
        Ok(out)
    }

    /// Unpacks one row of a decompressed block (as `pack_row` wrote it, float
    /// colour only) into pixels.
    pub fn unpack_row(&self, line: &[u8], rgba: &mut Vec<[f32; 4]>, z: &mut Vec<f32>) {
        let w = self.width;
        let f = |ch: usize, x: usize| {
            let at = (ch * w + x) * 4;
            f32::from_ne_bytes(line[at..at + 4].try_into().expect("4 bytes"))
        };
        rgba.extend((0..w).map(|x| [f(3, x), f(2, x), f(1, x), f(0, x)]));
        z.extend((0..w).map(|x| f(4, x)));
    }
}

/// Pixels of four `C`-byte colour samples and a 4-byte depth, side by side, to the
/// same as five planes (one per channel).
fn transpose<const C: usize>(row: &[u8], out: &mut [u8]) {
    let w = row.len() / (4 * C + 4);
    let (colour, depth) = out.split_at_mut(4 * C * w);
    let (a, rest) = colour.split_at_mut(C * w);
    let (b, rest) = rest.split_at_mut(C * w);
    let (g, r) = rest.split_at_mut(C * w);
    let planes = [
        a.chunks_exact_mut(C),
        b.chunks_exact_mut(C),
        g.chunks_exact_mut(C),
        r.chunks_exact_mut(C),
    ];
    let [mut a, mut b, mut g, mut r] = planes;
    for (px, z) in row.chunks_exact(4 * C + 4).zip(depth.chunks_exact_mut(4)) {
        for (plane, ch) in [&mut a, &mut b, &mut g, &mut r].into_iter().zip(0..) {
            plane
                .next()
                .expect("one sample a pixel")
                .copy_from_slice(&px[ch * C..(ch + 1) * C]);
        }
        z.copy_from_slice(&px[4 * C..]);
    }
}

/// The (y, length) of each chunk in `bytes`, a run of whole single-part scan-line
/// chunks; `None` if they are not.
pub fn chunk_spans(bytes: &[u8]) -> Option<Vec<(i32, Range<usize>)>> {
    let mut spans = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let head = bytes.get(at..at + 8)?;
        let y = i32::from_le_bytes(head[..4].try_into().ok()?);
        let n = i32::from_le_bytes(head[4..].try_into().ok()?);
        let end = (at + 8).checked_add(usize::try_from(n).ok()?)?;
        if end > bytes.len() {
            return None;
        }
        spans.push((y, at..end));
        at = end;
    }
    Some(spans)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file made of `prefix` and chunks from `compress_block` is byte for byte
    /// what the crate's own writer makes of the same pixels.
    #[test]
    fn files_match_the_crates_writer() {
        for (half, compression) in [
            (false, Compression::ZIP1),
            (true, Compression::ZIP16),
            (false, Compression::RLE),
            (false, Compression::PIZ),
            (false, Compression::Uncompressed),
        ] {
            let (w, h) = (19usize, 37usize);
            let px = |x: usize, y: usize| {
                let v = ((x * 7 + y * 3) % 11) as f32 / 10.0;
                (
                    [v, 1.0 - v, v * v, 1.0],
                    if x < 9 { v } else { f32::INFINITY },
                )
            };
            let layout = Layout::new(w as u32, h as u32, half, compression, None);
            let mut ours = layout.prefix().unwrap();
            let table = ours.len() - 8 * layout.block_count();
            let mut offsets = Vec::new();
            for b in 0..layout.block_count() {
                let mut data = Vec::new();
                for y in layout.block_rows(b) {
                    let (rgba, z): (Vec<_>, Vec<_>) = (0..w).map(|x| px(x, y)).unzip();
                    let mut row = vec![0; layout.row_bytes()];
                    layout.encode_pixels(&rgba, &z, &mut row);
                    layout.pack_row(&row, &mut data);
                }
                offsets.push(ours.len() as u64);
                layout.compress_block(b, data, &mut ours).unwrap();
            }
            for (i, o) in offsets.iter().enumerate() {
                ours[table + 8 * i..table + 8 * i + 8].copy_from_slice(&o.to_le_bytes());
            }
            let spans = chunk_spans(&ours[table + 8 * offsets.len()..]).unwrap();
            assert_eq!(spans.len(), layout.block_count());

            // The crate writing the same image through its block writer.
            let mut theirs = std::io::Cursor::new(Vec::new());
            exr::block::write(&mut theirs, layout.headers.clone(), true, |meta, writer| {
                use exr::block::writer::ChunksWriter;
                let blocks: Vec<_> =
                    exr::block::enumerate_ordered_header_block_indices(&meta.headers).collect();
                let mut c = writer.sequential_blocks_compressor(&meta);
                for (index, block) in blocks {
                    let b = UncompressedBlock::from_lines(&meta.headers[0].channels, block, |l| {
                        let y = l.location.position.y();
                        let ch = l.location.channel;
                        if ch == 4 {
                            l.write_samples(|x| px(x, y).1).unwrap();
                        } else if half {
                            l.write_samples(|x| f16::from_f32(px(x, y).0[3 - ch]))
                                .unwrap();
                        } else {
                            l.write_samples(|x| px(x, y).0[3 - ch]).unwrap();
                        }
                    });
                    c.compress_block(index, b).unwrap();
                }
                Ok(())
            })
            .unwrap();
            assert!(ours == theirs.into_inner(), "{compression:?} half {half}");
        }
    }

    #[test]
    fn blocks_within_rows() {
        let l = Layout::new(4, 100, false, Compression::ZIP16, None);
        assert_eq!(l.blocks_within(0..16), 0..1);
        assert_eq!(l.blocks_within(8..40), 1..2);
        assert_eq!(l.blocks_within(8..20), 1..1);
        assert_eq!(l.blocks_within(96..100), 6..7);
        assert_eq!(l.block_rows(6), 96..100);
    }
}
