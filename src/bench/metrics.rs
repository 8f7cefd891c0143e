//! Error of a render against its reference: RMSE, PSNR and SSIM.
//!
//! RMSE and PSNR are taken over the sRGB-encoded RGB values in [0, 1] of the
//! 16-bit PNGs the renders write (what a viewer shows, and what the peer comparison
//! script `compare.py` and the older tables in docs/benchmarks.md measure);
//! PSNR = 10 log10(1 / MSE). SSIM (Wang, Bovik, Sheikh & Simoncelli 2004) is the
//! `image-compare` crate's mean SSIM over 8 × 8 windows of the 8-bit luma image.

use std::path::Path;

use crate::error::{Error, Result};

/// A decoded render: sRGB-encoded RGB in [0, 1], row-major.
pub struct Picture {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[f32; 3]>,
    luma: image::GrayImage,
}

impl Picture {
    /// Reads a PNG (any bit depth) written by a render.
    pub fn load(path: &Path) -> Result<Picture> {
        let img = image::open(path)
            .map_err(|e| Error::Render(format!("{}: cannot read: {e}", path.display())))?;
        let luma = img.to_luma8();
        let rgb16 = img.into_rgb16();
        let (width, height) = rgb16.dimensions();
        let rgb = rgb16
            .pixels()
            .map(|p| p.0.map(|c| f32::from(c) / 65535.0))
            .collect();
        Ok(Picture {
            width,
            height,
            rgb,
            luma,
        })
    }
}

/// The error of one picture against a reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Error3 {
    pub rmse: f64,
    /// Decibels; infinite for identical pictures.
    pub psnr: f64,
    /// Mean SSIM of the luma, 1 for identical pictures.
    pub ssim: f64,
}

/// RMSE, PSNR and SSIM of `p` against `reference` (same size).
pub fn compare(p: &Picture, reference: &Picture) -> Result<Error3> {
    if (p.width, p.height) != (reference.width, reference.height) {
        return Err(Error::Render(format!(
            "bench: a {}×{} render against a {}×{} reference",
            p.width, p.height, reference.width, reference.height
        )));
    }
    let mse = mse(&p.rgb, &reference.rgb);
    let ssim = image_compare::gray_similarity_structure(
        &image_compare::Algorithm::MSSIMSimple,
        &p.luma,
        &reference.luma,
    )
    .map_err(|e| Error::Render(format!("bench: SSIM: {e}")))?
    .score;
    Ok(Error3 {
        rmse: mse.sqrt(),
        psnr: psnr_of_mse(mse),
        ssim,
    })
}

/// Mean squared difference over the three channels.
pub fn mse(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    let se: f64 = a
        .iter()
        .zip(b)
        .map(|(p, q)| {
            (0..3)
                .map(|c| (f64::from(p[c]) - f64::from(q[c])).powi(2))
                .sum::<f64>()
        })
        .sum();
    se / (3 * a.len().max(1)) as f64
}

/// PSNR in dB for a peak of 1.
pub fn psnr_of_mse(mse: f64) -> f64 {
    if mse > 0.0 {
        10.0 * (1.0 / mse).log10()
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn psnr_of_a_known_difference() {
        let a = vec![[0.5f32; 3]; 4];
        let mut b = a.clone();
        // One channel of one pixel off by 0.1: MSE = 0.01 / 12.
        b[2][1] = 0.6;
        let m = mse(&a, &b);
        // (0.6 − 0.5 in f32 is 0.1 to 2.4e-7.)
        assert!((m / (0.01 / 12.0) - 1.0).abs() < 1e-5, "{m}");
        assert!((psnr_of_mse(m) - 10.0 * (1200.0f64).log10()).abs() < 1e-4);
        assert_eq!(psnr_of_mse(mse(&a, &a)), f64::INFINITY);
    }
}
