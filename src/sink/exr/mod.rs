//! Streaming OpenEXR output: channels A, B, G, R (half or float) and Z (float,
//! camera-space depth, +∞ where nothing was hit), scan-line blocks written in
//! increasing y as strips arrive.
//!
//! Blocks are packed and compressed on the render's worker threads, strip by strip
//! (the sink's [`StripFinisher`]), with the `exr` crate's block API; the sink only
//! appends the finished chunks to the file and, at the end, writes the offset
//! table. A block that straddles strips (a strip height that is not a multiple of
//! the block's lines, e.g. PIZ's 32 with 16-row strips) is assembled and
//! compressed here, on the writing thread. With `--resume` the partial file is
//! kept and journalled (see [`super::resume`]).
//!
//! The default compression is RLE: it is the only lossless one that keeps EXR
//! output within 1.5× of the PNG time on two cores (measured in
//! `bench/exr.sh`, docs/benchmarks.md); ZIP and PIZ make smaller files for more time.

pub mod blocks;
pub mod read;

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use exr::prelude::Compression;

use super::buffers::BufferPool;
use super::resume::{journal_path, Journal};
use super::{partial_path, ImageInfo, PartialFile, Sink, StripEncoder};
use crate::band::PartInfo;
use crate::error::{Error, Result};
use crate::film::Strip;
use crate::fingerprint::Fingerprint;
use blocks::{chunk_spans, Layout};

/// EXR compression choices offered by the CLI (`--exr-compression`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ExrCompression {
    None,
    /// Run-length encoding, one scan line per block.
    #[default]
    Rle,
    /// zlib, one scan line per block.
    Zips,
    /// zlib, 16 scan lines per block.
    Zip,
    /// wavelet, 32 scan lines per block.
    Piz,
}

impl ExrCompression {
    pub const NAMES: &'static [&'static str] = &["none", "rle", "zips", "zip", "piz"];

    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "none" => ExrCompression::None,
            "rle" => ExrCompression::Rle,
            "zips" => ExrCompression::Zips,
            "zip" => ExrCompression::Zip,
            "piz" => ExrCompression::Piz,
            _ => return None,
        })
    }

    pub fn to_exr(self) -> Compression {
        match self {
            ExrCompression::None => Compression::Uncompressed,
            ExrCompression::Rle => Compression::RLE,
            ExrCompression::Zips => Compression::ZIP1,
            ExrCompression::Zip => Compression::ZIP16,
            ExrCompression::Piz => Compression::PIZ,
        }
    }
}

pub struct ExrSink {
    path: PathBuf,
    half: bool,
    compression: ExrCompression,
    part: Option<PartInfo>,
    /// With `--resume`: the fingerprint of the scene and settings.
    resume: Option<Fingerprint>,
    state: Option<Writing>,
}

/// A file being written.
struct Writing {
    layout: Arc<Layout>,
    partial: PartialFile,
    /// The partial file's name, for errors.
    temp: PathBuf,
    file: BufWriter<File>,
    /// Bytes in the file so far.
    pos: u64,
    /// Where the offset table starts.
    table_at: u64,
    /// File position of every chunk written, by block index.
    offsets: Vec<u64>,
    /// A block straddling strips, being assembled: its index and the rows so far.
    pending: Option<(usize, Vec<u8>)>,
    journal: Option<Journal>,
    /// Rows already in the file when a resumed render began.
    resumed_rows: u32,
    /// The strips' encoded buffers, recycled.
    buffers: Arc<BufferPool>,
}

impl ExrSink {
    /// With `half`, colour and alpha are 16-bit floats; Z is always 32-bit.
    pub fn new(path: &Path, half: bool, compression: ExrCompression) -> ExrSink {
        ExrSink {
            path: path.to_path_buf(),
            half,
            compression,
            part: None,
            resume: None,
            state: None,
        }
    }

    /// Marks the file as band part `part` (stored in its header, for `merge`).
    pub fn with_part(mut self, part: PartInfo) -> ExrSink {
        self.part = Some(part);
        self
    }

    /// Makes the render resumable: the partial file and a journal stay on disk
    /// until the file is complete, and a render of the same `fingerprint`
    /// continues from them.
    pub fn resumable(mut self, fingerprint: Fingerprint) -> ExrSink {
        self.resume = Some(fingerprint);
        self
    }

    fn io(&self, e: std::io::Error) -> Error {
        Error::io(&partial_path(&self.path), e)
    }
}

impl Writing {
    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.file
            .write_all(bytes)
            .map_err(|e| Error::io(&self.temp, e))?;
        if let Some(j) = &mut self.journal {
            j.wrote(bytes);
        }
        self.pos += bytes.len() as u64;
        Ok(())
    }

    /// Appends whole chunks, noting where each one starts.
    fn write_chunks(&mut self, bytes: &[u8]) -> Result<()> {
        let spans = chunk_spans(bytes)
            .ok_or_else(|| Error::Render("EXR encoding: malformed chunk bytes".into()))?;
        for (y, span) in spans {
            let b = usize::try_from(y).unwrap_or(usize::MAX) / self.layout.lines_per_block;
            match self.offsets.get_mut(b) {
                Some(o) if *o == 0 => *o = self.pos + span.start as u64,
                _ => {
                    return Err(Error::Render(format!(
                        "EXR encoding: chunk at y {y} out of order"
                    )))
                }
            }
        }
        self.write(bytes)
    }

    /// Adds output row `y` (encoded) to the block being assembled, and writes the
    /// block when it is complete (compressed here, on the writing thread).
    fn add_row(&mut self, y: usize, row: &[u8]) -> Result<()> {
        let b = y / self.layout.lines_per_block;
        let (_, data) = self.pending.get_or_insert_with(|| (b, Vec::new()));
        self.layout.pack_row(row, data);
        if y + 1 == self.layout.block_rows(b).end {
            let (b, data) = self.pending.take().expect("just filled");
            let mut chunk = Vec::new();
            self.layout.compress_block(b, data, &mut chunk)?;
            return self.write_chunks(&chunk);
        }
        Ok(())
    }
}

/// Finds the chunks a resumed partial file holds between byte `start` (after the
/// offset table) and `end` by walking their headers — `[i32 y][i32 size]`, then
/// `size` bytes — and notes each one's position in `offsets`. The journal vouched
/// for the bytes, so a header that does not follow on is damage (`Err(Ok(what))`).
fn find_chunks(
    file: &mut File,
    layout: &Layout,
    start: u64,
    end: u64,
    offsets: &mut [u64],
) -> std::result::Result<(), std::result::Result<String, std::io::Error>> {
    let mut read = std::io::BufReader::new(file);
    read.seek(SeekFrom::Start(start)).map_err(Err)?;
    let mut at = start;
    let mut k = 0;
    while at < end {
        let mut head = [0u8; 8];
        std::io::Read::read_exact(&mut read, &mut head).map_err(Err)?;
        let y = i32::from_le_bytes(head[..4].try_into().expect("4 bytes"));
        let size = i32::from_le_bytes(head[4..].try_into().expect("4 bytes"));
        let in_order =
            k < offsets.len() && usize::try_from(y).ok() == Some(layout.block_rows(k).start);
        let next = u64::try_from(size).map_or(u64::MAX, |n| at.saturating_add(8 + n));
        if !in_order || next > end {
            return Err(Ok(format!("chunk {k} at row {y}, {size} bytes")));
        }
        offsets[k] = at;
        read.seek_relative(i64::from(size)).map_err(Err)?;
        at = next;
        k += 1;
    }
    Ok(())
}

impl Sink for ExrSink {
    fn begin(&mut self, info: &ImageInfo) -> Result<()> {
        let layout = Arc::new(Layout::new(
            info.width,
            info.height,
            self.half,
            self.compression.to_exr(),
            self.part.as_ref(),
        ));
        let prefix = layout.prefix()?;
        let table_at = (prefix.len() - 8 * layout.block_count()) as u64;
        let (partial, mut file, journal, resumed) = match &self.resume {
            None => {
                let (partial, file) = PartialFile::create(&self.path)?;
                (partial, file, None, None)
            }
            Some(fp) => {
                let (partial, mut file) = PartialFile::open_resumable(&self.path)?;
                // The key: the scene and settings, the window, and the encoding
                // (which the header bytes spell out).
                let key = fp.with(&[format!("exr {info:?}").as_bytes(), &prefix].concat());
                let temp = partial_path(&self.path);
                let head = &prefix[..table_at as usize];
                let table = prefix.len() as u64 - table_at;
                let (j, at) = Journal::open(
                    &journal_path(&self.path),
                    &key,
                    &mut file,
                    &temp,
                    head,
                    table,
                )?;
                (partial, file, Some(j), (at.data_len > 0).then_some(at))
            }
        };
        let mut offsets = vec![0u64; layout.block_count()];
        let mut resumed_rows = 0;
        let mut pos = 0;
        if let Some(at) = resumed {
            find_chunks(
                &mut file,
                &layout,
                prefix.len() as u64,
                at.data_len,
                &mut offsets,
            )
            .map_err(|e| match e {
                Ok(what) => Error::Usage(format!(
                    "{}: partial output corrupt ({what}); delete it and {} to start over",
                    partial_path(&self.path).display(),
                    journal_path(&self.path).display()
                )),
                Err(e) => self.io(e),
            })?;
            resumed_rows = at.rows;
            pos = at.data_len;
            file.seek(SeekFrom::Start(pos)).map_err(|e| self.io(e))?;
        }
        let mut w = Writing {
            layout,
            partial,
            temp: partial_path(&self.path),
            // 1 MiB: few, large writes of the compressed chunks.
            file: BufWriter::with_capacity(1 << 20, file),
            pos,
            table_at,
            offsets,
            pending: None,
            journal,
            resumed_rows,
            buffers: Arc::default(),
        };
        if pos == 0 {
            // Not through `write`: the journal checks the prefix by comparison,
            // its records' checksums cover what follows.
            w.file.write_all(&prefix).map_err(|e| self.io(e))?;
            w.pos = prefix.len() as u64;
        }
        self.state = Some(w);
        Ok(())
    }

    fn encoder(&self) -> Option<StripEncoder> {
        let w = self.state.as_ref()?;
        let (layout, pool) = (w.layout.clone(), w.buffers.clone());
        let (finish, buffers) = (layout.clone(), pool.clone());
        Some(StripEncoder {
            encode_at: None,
            bytes_per_pixel: layout.pixel_bytes(),
            uses_depth: true,
            encode: Arc::new(move |rgba: &[[f32; 4]], z: &[f32], out: &mut [u8]| {
                layout.encode_pixels(rgba, z, out)
            }),
            finish: Some(Arc::new(move |strip: &mut Strip| {
                let y0 = strip.y0 as usize;
                let encoded = std::mem::take(&mut strip.encoded);
                strip.encoded =
                    finish.finish_strip(y0..y0 + strip.rows as usize, encoded, &pool)?;
                Ok(())
            })),
            buffers: Some(buffers),
        })
    }

    fn resume_rows(&self) -> u32 {
        self.state.as_ref().map_or(0, |w| w.resumed_rows)
    }

    fn write_strip(&mut self, strip: Strip) -> Result<()> {
        let path = partial_path(&self.path);
        let w = self.state.as_mut().expect("begin() first");
        let y0 = strip.y0 as usize;
        let y1 = y0 + strip.rows as usize;
        let rb = w.layout.row_bytes();
        let io = |e| Error::io(&path, e);
        // An encoded strip is its whole blocks' chunks, then its other rows
        // (`Layout::finish_strip`); a strip of floats is all rows.
        let (covered, chunks, rows) = if strip.rgba.is_empty() && !strip.encoded.is_empty() {
            let covered = w.layout.covered(y0..y1);
            let other = (y1 - y0 - covered.len()) * rb;
            let (chunks, rows) = strip.encoded.split_at(strip.encoded.len() - other);
            (covered, chunks, std::borrow::Cow::Borrowed(rows))
        } else {
            let mut rows = vec![0u8; (y1 - y0) * rb];
            w.layout.encode_pixels(&strip.rgba, &strip.z, &mut rows);
            (y1..y1, &[][..], std::borrow::Cow::Owned(rows))
        };
        // Rows before the whole blocks complete a block begun in earlier strips;
        // rows after them begin one that later strips complete.
        let other = (y0..covered.start).chain(covered.end..y1);
        let mut before = true;
        for (i, y) in other.enumerate() {
            if before && y >= covered.end && !chunks.is_empty() {
                w.write_chunks(chunks)?;
                before = false;
            }
            w.add_row(y, &rows[i * rb..(i + 1) * rb])?;
        }
        if before && !chunks.is_empty() {
            w.write_chunks(chunks)?;
        }
        w.partial.written(w.pos);
        // A resumable render checkpoints whenever the file ends on a strip boundary.
        if let (Some(j), None) = (&mut w.journal, &w.pending) {
            w.file.flush().map_err(io)?;
            j.checkpoint(y1 as u32, w.pos)?;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        let path = partial_path(&self.path);
        let mut w = self.state.take().expect("begin() first");
        if w.pending.is_some() || w.offsets.contains(&0) {
            return Err(Error::Render(format!(
                "{}: EXR encoding: the image is incomplete",
                self.path.display()
            )));
        }
        let table: Vec<u8> = w.offsets.iter().flat_map(|o| o.to_le_bytes()).collect();
        let io = |e| Error::io(&path, e);
        w.file.flush().map_err(io)?;
        let mut file = w.file.into_inner().map_err(|e| io(e.into_error()))?;
        file.seek(SeekFrom::Start(w.table_at)).map_err(io)?;
        file.write_all(&table).map_err(io)?;
        file.flush().map_err(io)?;
        drop(file);
        w.partial.commit()?;
        if let Some(j) = w.journal {
            j.remove()?;
        }
        Ok(())
    }
}
