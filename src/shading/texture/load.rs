//! Reading texture images: PNG, JPEG, TIFF and Radiance HDR through the `image`
//! crate, OpenEXR through `exr`. 8-bit images keep their bytes (decoded from sRGB
//! at lookup when they are colour); 16-bit and float images become linear floats.
//! Only regular files are read, and decoding is capped in memory, so a hostile
//! header cannot ask for an unbounded allocation.

use std::path::Path;

use image::{DynamicImage, ImageReader, Limits};

use super::level::{Level, Texels};

/// Most bytes one texture may decode to.
pub const MAX_TEXTURE_BYTES: u64 = 1 << 31;

/// Reads `path` into level 0; `Ok((level, eight_bit))`.
pub(crate) fn read(path: &Path) -> Result<(Level, bool), String> {
    let meta = std::fs::metadata(path)
        .map_err(|e| format!("cannot read texture {}: {e}", path.display()))?;
    if !meta.is_file() {
        return Err(format!("texture {} is not a regular file", path.display()));
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if ext.as_deref() == Some("exr") {
        return read_exr(path).map(|l| (l, false));
    }
    let mut r = ImageReader::open(path)
        .map_err(|e| format!("cannot read texture {}: {e}", path.display()))?
        .with_guessed_format()
        .map_err(|e| format!("cannot read texture {}: {e}", path.display()))?;
    let mut limits = Limits::default();
    limits.max_alloc = Some(MAX_TEXTURE_BYTES);
    limits.max_image_width = Some(1 << 16);
    limits.max_image_height = Some(1 << 16);
    r.limits(limits);
    let img = r
        .decode()
        .map_err(|e| format!("cannot decode texture {}: {e}", path.display()))?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w == 0 || h == 0 {
        return Err(format!("texture {} is empty", path.display()));
    }
    let eight = matches!(
        img,
        DynamicImage::ImageLuma8(_)
            | DynamicImage::ImageLumaA8(_)
            | DynamicImage::ImageRgb8(_)
            | DynamicImage::ImageRgba8(_)
    );
    let ch = usize::from(img.color().channel_count()).clamp(1, 4);
    let data = if eight {
        Texels::U8(match ch {
            1 => img.into_luma8().into_raw(),
            2 => img.into_luma_alpha8().into_raw(),
            3 => img.into_rgb8().into_raw(),
            _ => img.into_rgba8().into_raw(),
        })
    } else {
        // 16-bit and float sources: linear floats (16-bit PNG/TIFF are taken as
        // linear data, as RenderMan's texture tools do for non-8-bit input).
        Texels::F32(match ch {
            1 | 2 => {
                let f = img.into_rgba32f();
                let mut v = Vec::with_capacity(w * h * ch);
                for p in f.pixels() {
                    v.push(p[0]);
                    if ch == 2 {
                        v.push(p[3]);
                    }
                }
                v
            }
            3 => img.into_rgb32f().into_raw(),
            _ => img.into_rgba32f().into_raw(),
        })
    };
    if let Texels::F32(v) = &data {
        if v.iter().any(|x| !x.is_finite()) {
            return Err(format!("texture {} has non-finite texels", path.display()));
        }
    }
    Ok((Level { w, h, ch, data }, eight))
}

fn read_exr(path: &Path) -> Result<Level, String> {
    use exr::prelude::*;
    let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(
            |res, _| {
                let (w, h) = (res.width(), res.height());
                (
                    w,
                    h,
                    vec![
                        0f32;
                        w.saturating_mul(h)
                            .saturating_mul(4)
                            .min(MAX_TEXTURE_BYTES as usize / 4)
                    ],
                )
            },
            |(w, _, px): &mut (usize, usize, Vec<f32>), pos, (r, g, b, a): (f32, f32, f32, f32)| {
                let k = (pos.y() * *w + pos.x()) * 4;
                if k + 3 < px.len() {
                    px[k..k + 4].copy_from_slice(&[r, g, b, a]);
                }
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| format!("cannot decode texture {}: {e}", path.display()))?;
    let (w, h, px) = image.layer_data.channel_data.pixels;
    if w == 0 || h == 0 || px.len() != w * h * 4 {
        return Err(format!(
            "texture {} is empty or too large ({} bytes on disk)",
            path.display(),
            size
        ));
    }
    if px.iter().any(|x| !x.is_finite()) {
        return Err(format!("texture {} has non-finite texels", path.display()));
    }
    Ok(Level {
        w,
        h,
        ch: 4,
        data: Texels::F32(px),
    })
}
