//! Streaming OpenEXR output: channels A, B, G, R (half or float) and Z (float,
//! camera-space depth, +∞ where nothing was hit), scan-line blocks written in
//! increasing y as strips arrive.
//!
//! The `exr` crate's block writer (`exr::block::write`) drives writing from inside a
//! closure, so the sink runs it on its own thread and feeds it strips through a
//! bounded channel; only the rows of the blocks being compressed are held. Blocks
//! are compressed in parallel by the crate's block compressor. The default
//! compression, ZIPS (zlib, one scan line per block), keeps the blocks in flight small
//! for very wide images; ZIP (16 lines) compresses a little better.

use std::collections::VecDeque;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;

use exr::block::writer::ChunksWriter;
use exr::block::UncompressedBlock;
use exr::meta::attribute::{ChannelDescription, LineOrder, SampleType};
use exr::meta::header::Header;
use exr::meta::BlockDescription;
use exr::prelude::{f16, Compression, SmallVec, Text};

use super::{ImageInfo, OutputFile, PartialFile, Sink};
use crate::error::{Error, Result};
use crate::film::Strip;

/// EXR compression choices offered by the CLI (`--exr-compression`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ExrCompression {
    None,
    Rle,
    /// zlib, one scan line per block.
    #[default]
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

    fn to_exr(self) -> Compression {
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
    partial: Option<PartialFile>,
    tx: Option<SyncSender<Strip>>,
    worker: Option<JoinHandle<Result<(), String>>>,
}

impl ExrSink {
    /// With `half`, colour and alpha are 16-bit floats; Z is always 32-bit.
    pub fn new(path: &Path, half: bool, compression: ExrCompression) -> ExrSink {
        ExrSink {
            path: path.to_path_buf(),
            half,
            compression,
            partial: None,
            tx: None,
            worker: None,
        }
    }

    fn worker_error(&mut self) -> Error {
        self.tx = None;
        let msg = match self.worker.take().map(|w| w.join()) {
            Some(Ok(Err(e))) => e,
            Some(Err(_)) => "the EXR writer thread panicked".into(),
            _ => "the EXR writer stopped".into(),
        };
        Error::Render(format!("{}: EXR encoding: {msg}", self.path.display()))
    }
}

/// Strips received but not yet completely written, oldest first.
struct Rows {
    rx: Receiver<Strip>,
    strips: VecDeque<Strip>,
}

impl Rows {
    /// Output row one past the last buffered one.
    fn end(&self) -> usize {
        self.strips.back().map_or(0, |s| (s.y0 + s.rows) as usize)
    }

    /// Makes sure rows up to `end` (exclusive) are buffered.
    fn fill_to(&mut self, end: usize) -> Result<(), String> {
        while self.end() < end {
            let s = self
                .rx
                .recv()
                .map_err(|_| "the renderer stopped early".to_string())?;
            self.strips.push_back(s);
        }
        Ok(())
    }

    /// Row `y` of the output: its RGBA and depth pixels.
    fn row(&self, y: usize) -> (&[[f32; 4]], &[f32]) {
        let s = self
            .strips
            .iter()
            .find(|s| (s.y0 as usize..(s.y0 + s.rows) as usize).contains(&y))
            .expect("row buffered");
        let w = s.width as usize;
        let r = y - s.y0 as usize;
        (&s.rgba[r * w..(r + 1) * w], &s.z[r * w..(r + 1) * w])
    }

    /// Drops strips that end at or before row `y`.
    fn release_to(&mut self, y: usize) {
        while self
            .strips
            .front()
            .is_some_and(|s| ((s.y0 + s.rows) as usize) <= y)
        {
            self.strips.pop_front();
        }
    }
}

fn write_exr(
    file: OutputFile,
    info: ImageInfo,
    half: bool,
    compression: ExrCompression,
    rx: Receiver<Strip>,
) -> Result<(), String> {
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
    let size = (info.width as usize, info.height as usize);
    let header = Header::new(Text::from("rgba"), size, channels).with_encoding(
        compression.to_exr(),
        BlockDescription::ScanLines,
        LineOrder::Increasing,
    );
    let mut rows = Rows {
        rx,
        strips: VecDeque::new(),
    };
    exr::block::write(
        BufWriter::with_capacity(1 << 20, file),
        SmallVec::from_vec(vec![header]),
        true,
        |meta, writer| {
            let blocks: Vec<_> =
                exr::block::enumerate_ordered_header_block_indices(&meta.headers).collect();
            let mut compressor = Compressor::new(&meta, writer);
            for (index, block) in blocks {
                let y0 = block.pixel_position.y();
                let y1 = y0 + block.pixel_size.height();
                rows.fill_to(y1)
                    .map_err(|e| exr::error::Error::Invalid(e.into()))?;
                let x0 = block.pixel_position.x();
                let data =
                    UncompressedBlock::from_lines(&meta.headers[0].channels, block, |line| {
                        let (rgba, z) = rows.row(line.location.position.y());
                        let n = line.location.sample_count;
                        let ch = line.location.channel;
                        if ch == 4 {
                            let z = &z[x0..x0 + n];
                            line.write_samples(|i| z[i]).expect("line size matches");
                        } else {
                            // A, B, G, R ← rgba[3], rgba[2], rgba[1], rgba[0]
                            let c = 3 - ch;
                            let px = &rgba[x0..x0 + n];
                            if half {
                                line.write_samples(|i| f16::from_f32(px[i][c]))
                                    .expect("line size matches");
                            } else {
                                line.write_samples(|i| px[i][c]).expect("line size matches");
                            }
                        }
                    });
                compressor.add(index, data)?;
                rows.release_to(y1);
            }
            compressor.flush()
        },
    )
    .map_err(|e| e.to_string())
}

/// The crate's parallel block compressor, or its sequential one where it declines.
enum Compressor<'w, W: ChunksWriter> {
    Parallel(exr::block::writer::ParallelBlocksCompressor<'w, W>),
    Sequential(exr::block::writer::SequentialBlocksCompressor<'w, W>),
}

impl<'w, W: ChunksWriter> Compressor<'w, W> {
    fn new(meta: &'w exr::meta::MetaData, writer: &'w mut W) -> Self {
        let parallel = meta
            .headers
            .iter()
            .all(|h| h.compression != Compression::Uncompressed);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .thread_name(|i| format!("scanrender-exr-{i}"))
            .build();
        match pool {
            Ok(pool) if parallel => Compressor::Parallel(
                exr::block::writer::ParallelBlocksCompressor::new_with_thread_pool(
                    meta,
                    writer,
                    move || Ok(pool),
                )
                .expect("declines only uncompressed files or a failed pool, both excluded"),
            ),
            _ => Compressor::Sequential(writer.sequential_blocks_compressor(meta)),
        }
    }

    fn add(&mut self, index: usize, block: UncompressedBlock) -> exr::error::UnitResult {
        match self {
            Compressor::Parallel(p) => p.add_block_to_compression_queue(index, block),
            Compressor::Sequential(s) => s.compress_block(index, block),
        }
    }

    fn flush(&mut self) -> exr::error::UnitResult {
        match self {
            Compressor::Parallel(p) => p.write_all_queued_chunks(),
            Compressor::Sequential(_) => Ok(()),
        }
    }
}

impl Sink for ExrSink {
    fn begin(&mut self, info: &ImageInfo) -> Result<()> {
        let (partial, file) = PartialFile::create(&self.path)?;
        let (tx, rx) = sync_channel::<Strip>(0);
        let (half, compression) = (self.half, self.compression);
        let info = info.clone();
        let worker = std::thread::Builder::new()
            .name("scanrender-exr".into())
            .spawn(move || write_exr(file, info, half, compression, rx))
            .map_err(|e| Error::Render(format!("cannot start the EXR writer: {e}")))?;
        self.partial = Some(partial);
        self.tx = Some(tx);
        self.worker = Some(worker);
        Ok(())
    }

    fn write_strip(&mut self, strip: Strip) -> Result<()> {
        let tx = self.tx.as_ref().expect("begin() first");
        if tx.send(strip).is_err() {
            return Err(self.worker_error());
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        self.tx = None;
        match self.worker.take().map(|w| w.join()) {
            Some(Ok(Ok(()))) => {}
            Some(Ok(Err(e))) => {
                return Err(Error::Render(format!(
                    "{}: EXR encoding: {e}",
                    self.path.display()
                )))
            }
            _ => return Err(Error::Render("the EXR writer thread failed".into())),
        }
        self.partial.take().expect("begin() first").commit()
    }
}
