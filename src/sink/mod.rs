//! Sinks receive finished strips, top to bottom, as the renderer completes them.
//!
//! The CLI's PNG and EXR writers are sinks; a library caller can implement
//! [`Sink`] to consume strips directly (e.g. to tile them into a larger canvas or send
//! them over a network). [`MemorySink`] collects a whole image, for tests and small
//! renders.

pub mod exr;
pub mod png;

use std::fs;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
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

/// A consumer of finished strips.
pub trait Sink {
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

/// Output file discipline: everything is written to `NAME.partial` beside the final
/// name and renamed only when complete, so a failed or interrupted render never
/// leaves a truncated file under the output name. Dropping without [`commit`] removes
/// the partial file.
///
/// [`commit`]: PartialFile::commit
pub struct PartialFile {
    final_path: PathBuf,
    temp_path: PathBuf,
    committed: bool,
}

impl PartialFile {
    pub fn create(final_path: &Path) -> Result<(PartialFile, fs::File)> {
        let mut name = final_path.as_os_str().to_owned();
        name.push(".partial");
        let temp_path = PathBuf::from(name);
        let file = fs::File::create(&temp_path).map_err(|e| Error::io(&temp_path, e))?;
        Ok((
            PartialFile {
                final_path: final_path.to_path_buf(),
                temp_path,
                committed: false,
            },
            file,
        ))
    }

    /// Renames the finished file into place.
    pub fn commit(mut self) -> Result<()> {
        fs::rename(&self.temp_path, &self.final_path)
            .map_err(|e| Error::io(&self.final_path, e))?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for PartialFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = fs::remove_file(&self.temp_path);
        }
    }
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
