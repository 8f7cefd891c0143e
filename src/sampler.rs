//! Sample positions: a pure function of (pixel x, pixel y, sample index, seed).
//!
//! `n` samples per pixel are stratified on an `sx × sy` grid (`sx·sy = n`, as square as
//! the factors of n allow: a perfect square gives √n × √n) and jittered inside each
//! stratum (Cook 1986, "Stochastic sampling in computer graphics").
//!
//! The y jitter of stratum row `iy` depends on the pixel *row* only, not on the pixel's x:
//! every pixel of an image row puts its `iy`-th samples on the same horizontal line. That
//! turns each stratum row into one *sub-scanline* across the whole image, which the
//! scan-line hider (Foley et al. §15.6) walks with one active-edge table, while the x
//! jitter stays independent per pixel. All hiders use exactly these positions, so their
//! outputs are comparable sample by sample. (The Reyes z-buffer tests them in fixed
//! point, `hider::reyes::fixed`, on a grid these offsets lie on for strata up to
//! 16 × 16; other stratum counts are snapped to it, by less than 2^−20 pixel.)
//!
//! Sample `i` of a pixel is stratum `(ix, iy) = (i % sx, i / sx)`.

use glam::{IVec4, Vec4};

/// The sampling pattern of a render.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SamplePattern {
    pub spp: u32,
    pub sx: u32,
    pub sy: u32,
    pub seed: u64,
    /// Exact horizontal coverage (scan-line hider): every "sample" is one
    /// sub-scanline's cell of a pixel, integrated exactly in x, so `sx = 1`, `sy = spp`
    /// and the x offset is the pixel centre, where the filter sees the cell.
    pub exact_x: bool,
    /// Stratum columns of the first [`LANES`] samples (`i mod sx`), and the step
    /// (`LANES mod sx`) from one group of lanes to the next: precomputed for
    /// [`pixel_offsets`](Self::pixel_offsets), which runs once per visited pixel.
    lanes_ix: [i32; LANES as usize],
    lanes_step: i32,
    /// 1 / sx, as the lanes use it (a conversion and a division per call otherwise).
    inv_sx: f32,
}

/// SplitMix64's finaliser (Steele, Lea & Flood 2014): a fast, well-mixed 64-bit hash.
#[inline]
pub(crate) fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A stream of well-mixed 64-bit values from `seed` (each the [`mix`] of the last
/// plus the golden-ratio step): test data that is the same on every run.
#[cfg(test)]
pub(crate) fn test_stream(mut z: u64) -> impl FnMut() -> u64 {
    move || {
        z = mix(z.wrapping_add(0x9e37_79b9_7f4a_7c15));
        z
    }
}

/// Hash of up to four integers and a seed to 64 well-mixed bits.
/// The inputs are spread by odd multipliers and summed, then go through two rounds
/// of the finaliser (one round alone leaves visible correlation between neighbouring
/// pixels; two pass the uniformity and independence tests below).
#[inline]
fn hash(seed: u64, a: i64, b: i64, c: u64, axis: u64) -> u64 {
    mix(mix(hash_base(seed, a, b, c, axis)))
}

/// Multiplier of the first input of [`hash`].
const HASH_A: u64 = 0xc2b2_ae3d_27d4_eb4f;

/// The pre-mix sum of [`hash`].
#[inline]
fn hash_base(seed: u64, a: i64, b: i64, c: u64, axis: u64) -> u64 {
    seed.wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add((a as u64).wrapping_mul(HASH_A))
        .wrapping_add((b as u64).wrapping_mul(0x1656_67b1_9e37_79f9))
        .wrapping_add(c.wrapping_mul(0x27d4_eb2f_1656_67c5))
        .wrapping_add(axis.wrapping_mul(0xd6e8_feb8_6659_fd93))
}

/// [`hash`] as a uniform number in [0, 1), 24 bits.
#[inline]
fn unit(seed: u64, a: i64, b: i64, c: u64, axis: u64) -> f32 {
    (hash(seed, a, b, c, axis) >> 40) as f32 * (1.0 / 16_777_216.0)
}

/// The largest f32 below 1: offsets never reach the next pixel, whatever rounding
/// a very wide stratum grid (thousands of columns) brings.
const BELOW_ONE: f32 = 1.0 - f32::EPSILON / 2.0;

/// Samples of a pixel that share one x-jitter hash (16 bits each).
pub const LANES: u32 = 4;

impl SamplePattern {
    /// `spp` ≥ 1 samples per pixel.
    pub fn new(spp: u32, seed: u64) -> Self {
        assert!(spp >= 1);
        // The largest divisor not above √spp gives the squarest grid.
        let mut sy = (f64::from(spp).sqrt().floor() as u32).max(1);
        while spp % sy != 0 {
            sy -= 1;
        }
        SamplePattern::with_grid(spp, spp / sy, sy, seed, false)
    }

    /// The pattern of exact horizontal coverage: `spp` jittered, stratified
    /// sub-scanlines per pixel row, each integrated exactly along x.
    pub fn exact_x(spp: u32, seed: u64) -> Self {
        assert!(spp >= 1);
        SamplePattern::with_grid(spp, 1, spp, seed, true)
    }

    fn with_grid(spp: u32, sx: u32, sy: u32, seed: u64, exact_x: bool) -> Self {
        SamplePattern {
            spp,
            sx,
            sy,
            seed,
            exact_x,
            lanes_ix: std::array::from_fn(|l| (l as u32 % sx) as i32),
            lanes_step: (LANES % sx) as i32,
            inv_sx: 1.0 / sx as f32,
        }
    }

    /// y offset in [0, 1) of stratum row `iy` of pixel row `py` (shared along the row).
    #[inline]
    pub fn row_offset(&self, py: i64, iy: u32) -> f32 {
        (iy as f32 + unit(self.seed, 0x5bd1_e995, py, u64::from(iy), 1)) / self.sy as f32
    }

    /// x offset in [0, 1) of sample `i` of pixel (px, py).
    #[inline]
    pub fn col_offset(&self, px: i64, py: i64, i: u32) -> f32 {
        if self.exact_x {
            return 0.5;
        }
        let h = self.pixel_hash(px, py, i / LANES);
        self.lane_offset(h, i)
    }

    /// The x offsets of all samples of the pixels (x0, py), (x0 + 1, py), …, written
    /// to `out` (`spp` per pixel); equal to [`col_offset`](Self::col_offset) for
    /// each sample, but with one hash per [`LANES`] samples and the four lanes of a
    /// hash converted as one SIMD vector (the same IEEE operations per lane, so the
    /// same bits).
    pub fn row_offsets(&self, x0: i64, py: i64, out: &mut [f32]) {
        if self.exact_x {
            out.fill(0.5);
            return;
        }
        let spp = self.spp as usize;
        let groups = spp.div_ceil(LANES as usize);
        // Stratum column of every sample, padded to whole groups.
        let ix: Vec<Vec4> = (0..groups as u32)
            .map(|g| {
                Vec4::from_array(std::array::from_fn(|l| {
                    ((g * LANES + l as u32) % self.sx) as f32
                }))
            })
            .collect();
        // `hash` is a wrapping sum of per-input products before mixing, so the part
        // that does not depend on px is summed once per row (mod 2^64 the same bits).
        let base: Vec<u64> = (0..groups as u64)
            .map(|g| hash_base(self.seed, 0, py, g, 2))
            .collect();
        let inv = Vec4::splat(self.inv_sx);
        let below = Vec4::splat(BELOW_ONE);
        for (px, pix) in (x0..).zip(out.chunks_exact_mut(spp)) {
            let hx = (px as u64).wrapping_mul(HASH_A);
            for (g, chunk) in pix.chunks_mut(LANES as usize).enumerate() {
                let h = mix(mix(base[g].wrapping_add(hx)));
                let bits = IVec4::new(
                    (h & 0xffff) as i32,
                    ((h >> 16) & 0xffff) as i32,
                    ((h >> 32) & 0xffff) as i32,
                    (h >> 48) as i32,
                );
                let o = ((ix[g] + bits.as_vec4() * (1.0 / 65_536.0)) * inv).min(below);
                if chunk.len() == LANES as usize {
                    // The common case: one 16-byte store.
                    o.write_to_slice(chunk);
                } else {
                    chunk.copy_from_slice(&o.to_array()[..chunk.len()]);
                }
            }
        }
    }

    /// The x offsets of the samples of one pixel (`out.len() == spp`), as
    /// [`row_offsets`](Self::row_offsets) computes them, without its per-row set-up.
    #[inline(always)]
    pub fn pixel_offsets(&self, px: i64, py: i64, out: &mut [f32]) {
        if self.exact_x {
            out.fill(0.5);
            return;
        }
        // `lane_offset`'s arithmetic on the four lanes of a hash at once (the same
        // IEEE operations per lane, so the same bits), with the stratum columns
        // stepped from group to group instead of divided out per sample.
        let mut ix = IVec4::from_array(self.lanes_ix);
        let (step, sxv) = (IVec4::splat(self.lanes_step), IVec4::splat(self.sx as i32));
        let inv = Vec4::splat(self.inv_sx);
        let below = Vec4::splat(BELOW_ONE);
        for (g, chunk) in out.chunks_mut(LANES as usize).enumerate() {
            let h = self.pixel_hash(px, py, g as u32);
            let bits = IVec4::new(
                (h & 0xffff) as i32,
                ((h >> 16) & 0xffff) as i32,
                ((h >> 32) & 0xffff) as i32,
                (h >> 48) as i32,
            );
            let o = ((ix.as_vec4() + bits.as_vec4() * (1.0 / 65_536.0)) * inv).min(below);
            if chunk.len() == LANES as usize {
                o.write_to_slice(chunk);
            } else {
                chunk.copy_from_slice(&o.to_array()[..chunk.len()]);
            }
            // Each lane < sx and the step < sx, so one subtraction wraps it.
            let next = ix + step;
            ix = IVec4::select(next.cmpge(sxv), next - sxv, next);
        }
    }

    /// One 64-bit hash serves [`LANES`] samples of a pixel (16 bits of jitter each:
    /// 1/65536 of a stratum, far below any filter's resolution). Hashing per sample
    /// was the single largest cost of preparing a sample buffer.
    #[inline]
    fn pixel_hash(&self, px: i64, py: i64, group: u32) -> u64 {
        hash(self.seed, px, py, u64::from(group), 2)
    }

    #[inline]
    fn lane_offset(&self, h: u64, i: u32) -> f32 {
        let ix = i % self.sx;
        let bits = (h >> (16 * (i % LANES))) & 0xffff;
        // A multiply by 1/sx, not a division (which dominated the buffer set-up);
        // still below ix + 1 for every sx, as the stratum test checks.
        ((ix as f32 + bits as f32 * (1.0 / 65_536.0)) * self.inv_sx).min(BELOW_ONE)
    }

    /// Absolute raster position of sample `i` of pixel (px, py), in f64 (exact: the
    /// offsets are f32 in [0, 1) and the pixel indices small integers).
    #[inline]
    pub fn position(&self, px: i64, py: i64, i: u32) -> (f64, f64) {
        (
            px as f64 + f64::from(self.col_offset(px, py, i)),
            py as f64 + f64::from(self.row_offset(py, i / self.sx)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_are_as_square_as_possible() {
        for (n, sx, sy) in [
            (1, 1, 1),
            (4, 2, 2),
            (16, 4, 4),
            (8, 4, 2),
            (7, 7, 1),
            (12, 4, 3),
        ] {
            let p = SamplePattern::new(n, 0);
            assert_eq!((p.sx, p.sy), (sx, sy), "n = {n}");
        }
    }

    #[test]
    fn every_sample_lies_in_its_own_stratum() {
        let p = SamplePattern::new(16, 7);
        for py in -3..5 {
            for px in -3..5 {
                for i in 0..16 {
                    let (x, y) = p.position(px, py, i);
                    let (fx, fy) = (x - px as f64, y - py as f64);
                    assert!((0.0..1.0).contains(&fx) && (0.0..1.0).contains(&fy));
                    assert_eq!((fx * 4.0) as u32, i % 4);
                    assert_eq!((fy * 4.0) as u32, i / 4);
                }
            }
        }
    }

    #[test]
    fn every_stratum_count_keeps_samples_in_their_strata() {
        for spp in [2, 3, 5, 6, 7, 9, 12, 25, 49, 100, 255, 7919] {
            let p = SamplePattern::new(spp, 9);
            for px in 0..200 {
                for i in 0..spp {
                    let o = p.col_offset(px, 3, i);
                    assert!((0.0..1.0).contains(&o), "spp {spp}: {o}");
                    if p.sx <= 256 {
                        assert_eq!((o * p.sx as f32) as u32, i % p.sx, "spp {spp} i {i}: {o}");
                    }
                }
            }
        }
    }

    #[test]
    fn batched_offsets_equal_single_ones() {
        for spp in [1, 2, 4, 5, 9, 16, 64] {
            let p = SamplePattern::new(spp, 5);
            let mut out = vec![0f32; 3 * spp as usize];
            let mut one = vec![0f32; spp as usize];
            for (px, py) in [(0, 0), (-3, 7), (1 << 20, 9)] {
                p.row_offsets(px, py, &mut out);
                for (k, &o) in out.iter().enumerate() {
                    let (dx, i) = ((k / spp as usize) as i64, (k % spp as usize) as u32);
                    assert_eq!(o, p.col_offset(px + dx, py, i), "spp {spp} i {i}");
                }
                p.pixel_offsets(px + 1, py, &mut one);
                assert_eq!(one[..], out[spp as usize..2 * spp as usize], "spp {spp}");
            }
        }
    }

    #[test]
    fn positions_are_pure_and_seeded() {
        let a = SamplePattern::new(4, 1);
        let b = SamplePattern::new(4, 2);
        assert_eq!(a.position(10, 20, 3), a.position(10, 20, 3));
        assert_ne!(a.position(10, 20, 3), b.position(10, 20, 3));
        // Rows share their y jitter; columns do not share x jitter.
        assert_eq!(a.position(10, 20, 1).1, a.position(11, 20, 1).1);
        assert_ne!(
            a.position(10, 20, 1).0 - 10.0,
            a.position(11, 20, 1).0 - 11.0
        );
    }

    #[test]
    fn neighbouring_jitters_are_uncorrelated() {
        // Correlation of the x jitter of horizontally adjacent pixels, and of two
        // sample indices in one pixel, over 10^4 pairs: |r| well below 0.05.
        let p = SamplePattern::new(4, 11);
        let corr = |f: &dyn Fn(i64, i64) -> (f32, f32)| {
            let (mut sa, mut sb, mut sab, mut saa, mut sbb, mut n) =
                (0f64, 0f64, 0f64, 0f64, 0f64, 0f64);
            for py in 0..100 {
                for px in 0..100 {
                    let (a, b) = f(px, py);
                    let (a, b) = (f64::from(a), f64::from(b));
                    sa += a;
                    sb += b;
                    sab += a * b;
                    saa += a * a;
                    sbb += b * b;
                    n += 1.0;
                }
            }
            let cov = sab / n - sa / n * sb / n;
            cov / ((saa / n - (sa / n).powi(2)) * (sbb / n - (sb / n).powi(2))).sqrt()
        };
        let r1 = corr(&|x, y| (p.col_offset(x, y, 0), p.col_offset(x + 1, y, 0)));
        let r2 = corr(&|x, y| (p.col_offset(x, y, 0), p.col_offset(x, y, 2)));
        let r3 = corr(&|x, y| (p.row_offset(y, 0), p.col_offset(x, y, 0)));
        assert!(
            r1.abs() < 0.05 && r2.abs() < 0.05 && r3.abs() < 0.05,
            "{r1} {r2} {r3}"
        );
    }

    #[test]
    fn jitter_is_roughly_uniform() {
        let p = SamplePattern::new(1, 3);
        let mut hist = [0u32; 10];
        for py in 0..100 {
            for px in 0..100 {
                hist[(p.col_offset(px, py, 0) * 10.0) as usize] += 1;
            }
        }
        assert!(hist.iter().all(|&h| (800..1200).contains(&h)), "{hist:?}");
    }
}
