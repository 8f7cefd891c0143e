//! Streaming OpenEXR output: channels A, B, G, R (half or float) and Z (float,
//! camera-space depth, +∞ where nothing was hit), scan-line blocks of 16 rows with
//! ZIP compression, written in increasing y as strips arrive.
//!
//! The `exr` crate's block writer (`exr::block::write`) drives writing from inside a
//! closure, so the sink runs it on its own thread and feeds it strips through a
//! bounded channel; only the rows of the block being compressed are held.

use std::collections::VecDeque;
use std::fs::File;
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

use super::{ImageInfo, PartialFile, Sink};
use crate::error::{Error, Result};
use crate::film::Strip;

pub struct ExrSink {
    path: PathBuf,
    half: bool,
    partial: Option<PartialFile>,
    tx: Option<SyncSender<Strip>>,
    worker: Option<JoinHandle<Result<(), String>>>,
}

impl ExrSink {
    /// With `half`, colour and alpha are 16-bit floats; Z is always 32-bit.
    pub fn new(path: &Path, half: bool) -> ExrSink {
        ExrSink {
            path: path.to_path_buf(),
            half,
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

/// Rows received but not yet written: linear RGBA and depth per pixel.
struct Rows {
    rx: Receiver<Strip>,
    first: usize,
    rgba: VecDeque<Vec<[f32; 4]>>,
    z: VecDeque<Vec<f32>>,
}

impl Rows {
    /// Makes sure rows up to `end` (exclusive) are buffered.
    fn fill_to(&mut self, end: usize) -> Result<(), String> {
        while self.first + self.rgba.len() < end {
            let s = self
                .rx
                .recv()
                .map_err(|_| "the renderer stopped early".to_string())?;
            let w = s.width as usize;
            for r in 0..s.rows as usize {
                self.rgba.push_back(s.rgba[r * w..(r + 1) * w].to_vec());
                self.z.push_back(s.z[r * w..(r + 1) * w].to_vec());
            }
        }
        Ok(())
    }

    /// Drops rows before `y`.
    fn release_to(&mut self, y: usize) {
        while self.first < y && !self.rgba.is_empty() {
            self.rgba.pop_front();
            self.z.pop_front();
            self.first += 1;
        }
    }
}

fn write_exr(file: File, info: ImageInfo, half: bool, rx: Receiver<Strip>) -> Result<(), String> {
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
        Compression::ZIP16,
        BlockDescription::ScanLines,
        LineOrder::Increasing,
    );
    let mut rows = Rows {
        rx,
        first: 0,
        rgba: VecDeque::new(),
        z: VecDeque::new(),
    };
    exr::block::write(
        BufWriter::with_capacity(1 << 20, file),
        SmallVec::from_vec(vec![header]),
        true,
        |meta, writer| {
            let blocks: Vec<_> =
                exr::block::enumerate_ordered_header_block_indices(&meta.headers).collect();
            let mut compressor = writer.sequential_blocks_compressor(&meta);
            for (index, block) in blocks {
                let y0 = block.pixel_position.y();
                let y1 = y0 + block.pixel_size.height();
                rows.fill_to(y1)
                    .map_err(|e| exr::error::Error::Invalid(e.into()))?;
                let x0 = block.pixel_position.x();
                let data =
                    UncompressedBlock::from_lines(&meta.headers[0].channels, block, |line| {
                        let y = line.location.position.y() - rows.first;
                        let n = line.location.sample_count;
                        let ch = line.location.channel;
                        if ch == 4 {
                            let z = &rows.z[y][x0..x0 + n];
                            line.write_samples(|i| z[i]).expect("line size matches");
                        } else {
                            // A, B, G, R ← rgba[3], rgba[2], rgba[1], rgba[0]
                            let c = 3 - ch;
                            let px = &rows.rgba[y][x0..x0 + n];
                            if half {
                                line.write_samples(|i| f16::from_f32(px[i][c]))
                                    .expect("line size matches");
                            } else {
                                line.write_samples(|i| px[i][c]).expect("line size matches");
                            }
                        }
                    });
                compressor.compress_block(index, data)?;
                rows.release_to(y1);
            }
            Ok(())
        },
    )
    .map_err(|e| e.to_string())
}

impl Sink for ExrSink {
    fn begin(&mut self, info: &ImageInfo) -> Result<()> {
        let (partial, file) = PartialFile::create(&self.path)?;
        let (tx, rx) = sync_channel::<Strip>(2);
        let half = self.half;
        let info = info.clone();
        let worker = std::thread::Builder::new()
            .name("scanrender-exr".into())
            .spawn(move || write_exr(file, info, half, rx))
            .map_err(|e| Error::Render(format!("cannot start the EXR writer: {e}")))?;
        self.partial = Some(partial);
        self.tx = Some(tx);
        self.worker = Some(worker);
        Ok(())
    }

    fn write_strip(&mut self, strip: &Strip) -> Result<()> {
        let tx = self.tx.as_ref().expect("begin() first");
        if tx.send(strip.clone()).is_err() {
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
