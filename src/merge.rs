//! `merge`: band parts joined into one image, streamed part by part and strip by
//! strip into any [`Sink`], after checking from each part's metadata that the parts
//! come from one scene and settings and cover the image exactly once.
//!
//! Parts hold the renderer's float pixels exactly (float EXR), and strips are
//! handed to the sink as the one-process render hands them, so the merged file is
//! byte for byte the one-process render's, whatever its format.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::band::{Band, PartInfo};
use crate::error::{Error, Result};
use crate::film::Strip;
use crate::sink::exr::read::PartReader;
use crate::sink::{ImageInfo, Sink};

fn bad(path: &Path, what: impl std::fmt::Display) -> Error {
    Error::Usage(format!("{}: {what}", path.display()))
}

/// Reads every part's metadata and checks that together they are one image:
/// the parts, sorted by band.
pub fn check_parts(paths: &[PathBuf]) -> Result<Vec<(PathBuf, PartInfo)>> {
    if paths.is_empty() {
        return Err(Error::Usage("merge needs at least one part".into()));
    }
    let mut parts = Vec::new();
    for p in paths {
        let r = PartReader::open(p)?;
        let (w, h) = (
            r.info.window.width(),
            (r.info.rows.1 - r.info.rows.0) as usize,
        );
        if (r.width, r.height) != (w, h) {
            return Err(bad(
                p,
                format!(
                    "holds {}×{} pixels, but its metadata says {w}×{h}",
                    r.width, r.height
                ),
            ));
        }
        parts.push((p.clone(), r.info));
    }
    let (first, f) = parts[0].clone();
    for (p, i) in &parts[1..] {
        let differs = if i.fingerprint != f.fingerprint {
            Some("scene or settings")
        } else if i.image != f.image || i.window != f.window {
            Some("image size or crop window")
        } else if i.strip_height != f.strip_height {
            Some("strip height")
        } else if i.band.count != f.band.count {
            Some("number of bands")
        } else {
            None
        };
        if let Some(what) = differs {
            return Err(bad(
                p,
                format!(
                    "a part of another render than {} (its {what} differ: band {}/{} of {}x{}, \
                     fingerprint {}… vs band {}/{} of {}x{}, fingerprint {}…)",
                    first.display(),
                    i.band.index,
                    i.band.count,
                    i.image.0,
                    i.image.1,
                    &i.fingerprint.to_hex()[..12],
                    f.band.index,
                    f.band.count,
                    f.image.0,
                    f.image.1,
                    &f.fingerprint.to_hex()[..12]
                ),
            ));
        }
    }
    parts.sort_by_key(|(_, i)| i.band.index);
    for w in parts.windows(2) {
        if w[0].1.band.index == w[1].1.band.index {
            return Err(bad(
                &w[1].0,
                format!(
                    "overlap: band {}/{} is also in {}",
                    w[1].1.band.index,
                    w[1].1.band.count,
                    w[0].0.display()
                ),
            ));
        }
    }
    let n = f.band.count;
    for k in 0..n {
        let want = Band { index: k, count: n }.rect(f.window, f.strip_height)?;
        let want = (want.y0 as u32, want.y1 as u32);
        match parts.iter().find(|(_, i)| i.band.index == k) {
            None => {
                return Err(Error::Usage(format!(
                    "gap: band {k}/{n} (rows {}..{}) is missing from the parts",
                    want.0, want.1
                )))
            }
            Some((p, i)) if i.rows != want => {
                return Err(bad(
                    p,
                    format!(
                        "band {k}/{n} should hold rows {}..{}, but holds {}..{}",
                        want.0, want.1, i.rows.0, i.rows.1
                    ),
                ))
            }
            Some(_) => {}
        }
    }
    if parts.len() != n as usize {
        // Every index below n is present once, so the rest are beyond n.
        let (p, i) = parts
            .iter()
            .find(|(_, i)| i.band.index >= n)
            .expect("extra part");
        return Err(bad(
            p,
            format!("band {}/{} is out of range", i.band.index, n),
        ));
    }
    Ok(parts)
}

/// Merges the parts at `paths` into `sink` (checked first: see [`check_parts`]).
/// The sink's strip encoder runs on `threads` threads (0 = one per core), a few
/// strips at a time, as in a render.
pub fn merge(paths: &[PathBuf], sink: &mut dyn Sink, threads: usize) -> Result<()> {
    let parts = check_parts(paths)?;
    let f = parts[0].1.clone();
    let win = f.window;
    sink.begin(&ImageInfo {
        width: win.width() as u32,
        height: win.height() as u32,
        full_width: f.image.0,
        full_height: f.image.1,
        origin: (win.x0 as u32, win.y0 as u32),
    })?;
    let encoder = sink.encoder();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Render(format!("cannot start worker threads: {e}")))?;
    let batch_len = 2 * pool.current_num_threads().max(1);
    let width = win.width();
    let mut batch: Vec<Strip> = Vec::new();
    let flush = |batch: &mut Vec<Strip>, sink: &mut dyn Sink| -> Result<()> {
        if let Some(enc) = &encoder {
            pool.install(|| {
                batch.par_iter_mut().try_for_each(|s| {
                    let mut bytes = vec![0; s.rgba.len() * enc.bytes_per_pixel];
                    (enc.encode)(&s.rgba, &s.z, &mut bytes);
                    s.encoded = bytes;
                    s.rgba = Vec::new();
                    s.z = Vec::new();
                    match &enc.finish {
                        Some(f) => f(s),
                        None => Ok(()),
                    }
                })
            })?;
        }
        for s in batch.drain(..) {
            sink.write_strip(s)?;
        }
        Ok(())
    };
    for (path, info) in &parts {
        let mut r = PartReader::open(path)?;
        let mut y = info.rows.0;
        while y < info.rows.1 {
            // Strips as the one-process render makes them: strip_height rows from
            // the top of the window.
            let rows = info.strip_height.min(info.rows.1 - y);
            let n = width * rows as usize;
            let (mut rgba, mut z) = (Vec::with_capacity(n), Vec::with_capacity(n));
            for _ in 0..rows {
                r.read_row(&mut rgba, &mut z)?;
            }
            batch.push(Strip {
                y0: y - win.y0 as u32,
                width: width as u32,
                rows,
                rgba,
                z,
                encoded: Vec::new(),
            });
            if batch.len() == batch_len {
                flush(&mut batch, sink)?;
            }
            y += rows;
        }
    }
    flush(&mut batch, sink)?;
    sink.finish()
}
