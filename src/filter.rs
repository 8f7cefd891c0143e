//! Reconstruction filters (the RenderMan set: box, triangle, gaussian, catmull-rom,
//! mitchell), all separable: `w(dx, dy) = f(dx)·f(dy)`.
//!
//! Each pixel's value is the weighted mean of the samples within the filter's support
//! around its centre (pbrt-v4 §8.8 "Film and Imaging", gathering form). Weights are
//! looked up in a table with linear interpolation, which is deterministic and cheap;
//! the table error is below 1e-6 of the peak.

use glam::Vec4;

/// Filter shapes. Widths are the full support in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterKind {
    Box,
    Triangle,
    Gaussian,
    CatmullRom,
    Mitchell,
}

impl FilterKind {
    pub const NAMES: &'static [&'static str] =
        &["box", "triangle", "gaussian", "catmull-rom", "mitchell"];

    /// The scene-file name of the filter (inverse of [`FilterKind::from_name`]).
    pub fn name(self) -> &'static str {
        match self {
            FilterKind::Box => "box",
            FilterKind::Triangle => "triangle",
            FilterKind::Gaussian => "gaussian",
            FilterKind::CatmullRom => "catmull-rom",
            FilterKind::Mitchell => "mitchell",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "box" => FilterKind::Box,
            "triangle" => FilterKind::Triangle,
            "gaussian" => FilterKind::Gaussian,
            "catmull-rom" => FilterKind::CatmullRom,
            "mitchell" => FilterKind::Mitchell,
            _ => return None,
        })
    }

    /// The 1-D profile at `x` measured in units of the half-width (|x| ≤ 1 inside).
    fn profile(self, x: f64) -> f64 {
        let x = x.abs();
        if x > 1.0 {
            return 0.0;
        }
        match self {
            FilterKind::Box => 1.0,
            FilterKind::Triangle => 1.0 - x,
            // RenderMan's RiGaussianFilter: exp(-2 (2x/width)^2) with x in pixels.
            FilterKind::Gaussian => (-2.0 * (2.0 * x) * (2.0 * x)).exp(),
            // Cubic filters have natural support [-2, 2]; stretch to the width.
            FilterKind::CatmullRom => cubic(2.0 * x, 0.0, 0.5),
            FilterKind::Mitchell => cubic(2.0 * x, 1.0 / 3.0, 1.0 / 3.0),
        }
    }
}

/// Mitchell & Netravali (1988) two-parameter cubic on [-2, 2].
fn cubic(x: f64, b: f64, c: f64) -> f64 {
    let x = x.abs();
    let v = if x < 1.0 {
        (12.0 - 9.0 * b - 6.0 * c) * x * x * x
            + (-18.0 + 12.0 * b + 6.0 * c) * x * x
            + (6.0 - 2.0 * b)
    } else if x < 2.0 {
        (-b - 6.0 * c) * x * x * x
            + (6.0 * b + 30.0 * c) * x * x
            + (-12.0 * b - 48.0 * c) * x
            + (8.0 * b + 24.0 * c)
    } else {
        0.0
    };
    v / 6.0
}

const TABLE: usize = 1024;
/// Entries stored: a power of two above TABLE + 1, so that an index masked by
/// `LEN − 1` is in bounds without a check (the entries past TABLE + 1 are never
/// read: indices are at most TABLE, and TABLE + 1 for the interpolation's right end).
const LEN: usize = 2 * TABLE;

/// A filter of a given width with its lookup table.
#[derive(Clone, Debug)]
pub struct Filter {
    pub kind: FilterKind,
    pub width: f32,
    radius: f32,
    inv_radius: f32,
    table: Box<[f32; LEN]>,
}

impl Filter {
    /// `width` > 0 pixels.
    pub fn new(kind: FilterKind, width: f32) -> Self {
        assert!(width > 0.0 && width.is_finite());
        let mut table = Box::new([0f32; LEN]);
        for (i, t) in table.iter_mut().enumerate().take(TABLE + 1) {
            *t = kind.profile(i as f64 / TABLE as f64) as f32;
        }
        // Guard entry so that the interpolation at x = 1 reads in bounds.
        table[TABLE + 1] = table[TABLE];
        Filter {
            kind,
            width,
            radius: width * 0.5,
            inv_radius: 2.0 / width,
            table,
        }
    }

    pub fn radius(&self) -> f32 {
        self.radius
    }

    /// How many pixels beyond its own a pixel's filter reaches: samples of pixel q
    /// lie in [q, q+1), so they can touch pixel p's centre region iff
    /// |q − p| < radius + ½.
    pub fn margin(&self) -> i64 {
        Self::margin_for(self.width)
    }

    /// The margin of a filter of full width `width` (without building its table).
    pub fn margin_for(width: f32) -> i64 {
        ((f64::from(width) * 0.5 + 0.5).ceil() as i64 - 1).max(0)
    }

    /// Whether filtering needs the samples' x offsets: a width-1 box gives every
    /// sample to its own pixel whatever its position (`film` resolves it as a plain
    /// mean), so it does not.
    pub fn reads_offsets(&self) -> bool {
        !(self.kind == FilterKind::Box && self.width == 1.0)
    }

    /// 1-D weight at signed distance `d` pixels from a pixel centre.
    ///
    /// The support is half-open, [−radius, radius): a width-1 box then gives every
    /// sample to exactly one pixel. Written without data-dependent branches — the
    /// filter loop calls this for every sample/pixel pair, and whether a jittered
    /// sample falls inside the support is a coin toss the branch predictor loses.
    #[inline]
    pub fn weight(&self, d: f32) -> f32 {
        let x = (d.abs() * self.inv_radius).min(1.0);
        let f = x * TABLE as f32;
        let i = (f as usize).min(TABLE);
        let t = f - i as f32;
        let (a, b) = (self.table[i & (LEN - 1)], self.table[(i + 1) & (LEN - 1)]);
        let v = a + (b - a) * t;
        let inside = (d >= -self.radius) & (d < self.radius);
        if inside {
            v
        } else {
            0.0
        }
    }
}

impl Filter {
    /// [`weight`](Self::weight) of four distances at once: lane for lane the same
    /// IEEE operations in the same order (the table read per lane), so the same bits.
    #[inline]
    pub fn weight4(&self, d: Vec4) -> Vec4 {
        // 0 ≤ x ≤ 1 (a NaN distance gives 1: `min` takes its second operand then),
        // so f ∈ [0, TABLE] and truncation needs neither saturation nor the clamp
        // to TABLE: packed conversions, not glam's lane-by-lane `as` casts.
        let x = (d.abs() * self.inv_radius).min(Vec4::ONE);
        let f = x * TABLE as f32;
        let (i, fi) = trunc4(f);
        let t = f - fi;
        let a = Vec4::from_array(i.map(|k| self.table[k as usize & (LEN - 1)]));
        let b = Vec4::from_array(i.map(|k| self.table[(k as usize + 1) & (LEN - 1)]));
        let v = a + (b - a) * t;
        let inside = d.cmpge(Vec4::splat(-self.radius)) & d.cmplt(Vec4::splat(self.radius));
        Vec4::select(inside, v, Vec4::ZERO)
    }
}

/// The lanes of `f` (each in [0, 2^31)) truncated to integers, and those
/// integers as floats: `(f as i32, f as i32 as f32)` lane by lane.
#[inline(always)]
pub(crate) fn trunc4(f: Vec4) -> ([i32; 4], Vec4) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{__m128i, _mm_cvtepi32_ps, _mm_cvttps_epi32};
        // SAFETY: SSE2 is part of x86-64; the casts are between same-size plain
        // data. (The intrinsics are safe to call from Rust 1.87 on.)
        #[allow(unused_unsafe)]
        unsafe {
            let i = _mm_cvttps_epi32(f.into());
            (
                std::mem::transmute::<__m128i, [i32; 4]>(i),
                _mm_cvtepi32_ps(i).into(),
            )
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let i = f.as_ivec4();
        (i.to_array(), i.as_vec4())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weight4_is_weight_per_lane() {
        for (kind, width) in [
            (FilterKind::Gaussian, 2.0),
            (FilterKind::Mitchell, 4.0),
            (FilterKind::Box, 1.5),
            (FilterKind::Triangle, 3.3),
        ] {
            let f = Filter::new(kind, width);
            for i in 0..10_000 {
                let d = Vec4::from_array(std::array::from_fn(|l| {
                    (i * 4 + l) as f32 / 10_000.0 * 2.0 * width - width
                }));
                let w = f.weight4(d);
                for l in 0..4 {
                    assert_eq!(
                        w[l].to_bits(),
                        f.weight(d[l]).to_bits(),
                        "{kind:?} {}",
                        d[l]
                    );
                }
            }
            // Exactly at the support's ends.
            let r = f.radius();
            let d = Vec4::new(-r, r, 0.0, -0.0);
            let w = f.weight4(d);
            for l in 0..4 {
                assert_eq!(w[l].to_bits(), f.weight(d[l]).to_bits());
            }
        }
    }

    #[test]
    fn margins() {
        assert_eq!(Filter::new(FilterKind::Box, 1.0).margin(), 0);
        assert_eq!(Filter::new(FilterKind::Gaussian, 2.0).margin(), 1);
        assert_eq!(Filter::new(FilterKind::Mitchell, 4.0).margin(), 2);
        assert_eq!(Filter::new(FilterKind::Triangle, 2.5).margin(), 1);
    }

    #[test]
    fn profiles_are_normalised_at_zero_and_vanish_at_the_edge() {
        for &k in &[
            FilterKind::Box,
            FilterKind::Triangle,
            FilterKind::Gaussian,
            FilterKind::CatmullRom,
            FilterKind::Mitchell,
        ] {
            let f = Filter::new(k, 2.0);
            assert!(f.weight(0.0) > 0.0);
            assert_eq!(f.weight(1.0001), 0.0);
        }
        let cr = Filter::new(FilterKind::CatmullRom, 4.0);
        assert!((cr.weight(0.0) - 1.0).abs() < 1e-6);
        assert!(cr.weight(1.0).abs() < 1e-5);
        assert!(cr.weight(1.5) < 0.0, "catmull-rom has a negative lobe");
    }

    #[test]
    fn table_matches_profile() {
        let f = Filter::new(FilterKind::Gaussian, 2.0);
        for i in 0..1000 {
            let d = i as f32 / 1000.0;
            let exact = FilterKind::Gaussian.profile(f64::from(d)) as f32;
            assert!((f.weight(d) - exact).abs() < 1e-5);
        }
    }
}
