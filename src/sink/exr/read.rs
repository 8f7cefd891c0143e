//! Reading band parts back, a block at a time (for `merge`): the part's
//! [`PartInfo`] from its header, then its rows top to bottom, never the whole part.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use exr::block::UncompressedBlock;
use exr::meta::attribute::SampleType;
use exr::meta::MetaData;
use exr::prelude::{AttributeValue, Text};

use super::blocks::Layout;
use crate::band::{PartInfo, PART_ATTRIBUTE};
use crate::error::{Error, Result};

/// A band part open for reading.
pub struct PartReader {
    pub path: PathBuf,
    pub info: PartInfo,
    /// Rows in the file.
    pub height: usize,
    pub width: usize,
    layout: Layout,
    meta: MetaData,
    chunks: exr::block::reader::AllChunksReader<BufReader<File>>,
    /// The decompressed block rows are taken from, and the row it starts at.
    block: Vec<u8>,
    block_y: usize,
    next_row: usize,
}

fn bad(path: &Path, what: impl std::fmt::Display) -> Error {
    Error::Usage(format!("{}: {what}", path.display()))
}

impl PartReader {
    /// Opens `path` and reads its header; a file that is not a float band part
    /// written by `scanrender render --band` is an input error.
    pub fn open(path: &Path) -> Result<PartReader> {
        let file = File::open(path).map_err(|e| bad(path, format!("cannot read part: {e}")))?;
        let reader = exr::block::read(BufReader::new(file), false)
            .map_err(|e| bad(path, format!("not a readable EXR file ({e})")))?;
        let meta = reader.meta_data().clone();
        let header = match meta.headers.as_slice() {
            [h] => h,
            _ => return Err(bad(path, "not a band part (several layers)")),
        };
        let text =
            match header.own_attributes.other.get(&Text::from(PART_ATTRIBUTE)) {
                Some(AttributeValue::Text(t)) => t.to_string(),
                _ => return Err(bad(
                    path,
                    "not a band part (no scanrenderPart attribute; render parts with --band K/N)",
                )),
            };
        let info = PartInfo::from_text(&text)
            .ok_or_else(|| bad(path, format!("malformed part metadata \"{text}\"")))?;
        let names: Vec<String> = header
            .channels
            .list
            .iter()
            .map(|c| c.name.to_string())
            .collect();
        let float = header
            .channels
            .list
            .iter()
            .all(|c| c.sample_type == SampleType::F32);
        if names != ["A", "B", "G", "R", "Z"] || !float {
            return Err(bad(
                path,
                "a band part must hold float channels A, B, G, R, Z (as --band writes them)",
            ));
        }
        let (width, height) = (header.layer_size.width(), header.layer_size.height());
        let layout = Layout::new(width as u32, height as u32, false, header.compression, None);
        let chunks = reader
            .all_chunks(false)
            .map_err(|e| bad(path, format!("unreadable chunks ({e})")))?;
        Ok(PartReader {
            path: path.to_path_buf(),
            info,
            height,
            width,
            layout,
            meta,
            chunks,
            block: Vec::new(),
            block_y: 0,
            next_row: 0,
        })
    }

    /// Appends the next row's pixels to `rgba` and `z`.
    pub fn read_row(&mut self, rgba: &mut Vec<[f32; 4]>, z: &mut Vec<f32>) -> Result<()> {
        let rb = self.layout.row_bytes();
        let y = self.next_row;
        if y >= self.height {
            return Err(bad(&self.path, "read past the last row"));
        }
        if y * rb >= self.block_y * rb + self.block.len() || self.block.is_empty() {
            let chunk = self
                .chunks
                .next()
                .ok_or_else(|| bad(&self.path, format!("part truncated: no data for row {y}")))?
                .map_err(|e| bad(&self.path, format!("part corrupt at row {y} ({e})")))?;
            let block = UncompressedBlock::decompress_chunk(chunk, &self.meta, false)
                .map_err(|e| bad(&self.path, format!("part corrupt at row {y} ({e})")))?;
            if block.index.pixel_position.y() != y || block.data.len() % rb != 0 {
                return Err(bad(
                    &self.path,
                    format!("part's blocks out of order (expected row {y})"),
                ));
            }
            self.block = block.data;
            self.block_y = y;
        }
        let at = (y - self.block_y) * rb;
        self.layout.unpack_row(&self.block[at..at + rb], rgba, z);
        self.next_row += 1;
        Ok(())
    }
}
