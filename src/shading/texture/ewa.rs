//! Heckbert's elliptical weighted average ("Fundamentals of Texture Mapping and
//! Image Warping", 1989; Foley §17.4.3): a Gaussian over the ellipse the pixel's
//! footprint maps to in the texture, evaluated on the MIP level of the ellipse's minor
//! axis — so a thin, long footprint (a plane seen edge-on) is filtered along its
//! length instead of blurred across it as an isotropic MIP lookup must.
//!
//! As in pbrt (Pharr, Jakob & Humphreys, §10.4.5): the ellipse is widened by one texel
//! (the reconstruction filter), its eccentricity is clamped to [`MAX_ANISOTROPY`] —
//! which bounds the texels visited, about 4·MAX_ANISOTROPY per level — and the results
//! of the two levels around the minor axis's are blended.

use std::sync::OnceLock;

use super::level::Level;
use super::{ColorSpace, Wrap};

/// Largest ratio of the ellipse's axes kept (longer ones shrink towards this).
pub const MAX_ANISOTROPY: f32 = 8.0;

const LUT_SIZE: usize = 128;

/// e^{−α r²} − e^{−α}, α = 2, for r² ∈ [0, 1).
fn weights() -> &'static [f32; LUT_SIZE] {
    static LUT: OnceLock<[f32; LUT_SIZE]> = OnceLock::new();
    LUT.get_or_init(|| {
        std::array::from_fn(|i| {
            let r2 = i as f32 / (LUT_SIZE - 1) as f32;
            (-2.0 * r2).exp() - (-2.0f32).exp()
        })
    })
}

/// The EWA-filtered RGBA at (s, t) for the footprint axes d0 = (∂s/∂x, ∂t/∂x) and
/// d1 = (∂s/∂y, ∂t/∂y), over `levels` (finest first).
#[allow(clippy::too_many_arguments)]
pub(crate) fn lookup(
    levels: &[Level],
    s: f32,
    t: f32,
    d0: [f32; 2],
    d1: [f32; 2],
    sw: Wrap,
    tw: Wrap,
    cs: ColorSpace,
) -> [f32; 4] {
    let (w0, h0) = (levels[0].w as f32, levels[0].h as f32);
    // In texels of level 0.
    let (mut a, mut b) = ([d0[0] * w0, d0[1] * h0], [d1[0] * w0, d1[1] * h0]);
    let len = |v: [f32; 2]| (v[0] * v[0] + v[1] * v[1]).sqrt();
    if len(a) < len(b) {
        std::mem::swap(&mut a, &mut b);
    }
    let (major, mut minor) = (len(a), len(b));
    if !(major.is_finite() && minor.is_finite()) || major == 0.0 {
        return levels[0].bilinear(s, t, sw, tw, cs);
    }
    if minor * MAX_ANISOTROPY < major {
        // Keep the minor axis (perpendicular to the major one) at major / MAX.
        let target = major / MAX_ANISOTROPY;
        if minor > 0.0 {
            let k = target / minor;
            b = [b[0] * k, b[1] * k];
        } else {
            b = [-a[1] / major * target, a[0] / major * target];
        }
        minor = target;
    }
    let lod = minor.max(1e-8).log2().max(0.0);
    let top = (levels.len() - 1) as f32;
    if lod >= top {
        return levels[levels.len() - 1].texel(0, 0, cs);
    }
    let il = lod.floor() as usize;
    let f = lod - il as f32;
    let c0 = ewa(&levels[il], s, t, a, b, sw, tw, cs, w0, h0);
    if f == 0.0 {
        return c0;
    }
    let c1 = ewa(&levels[il + 1], s, t, a, b, sw, tw, cs, w0, h0);
    std::array::from_fn(|i| c0[i] + (c1[i] - c0[i]) * f)
}

/// The Gaussian-weighted mean over the ellipse on one level; `a`, `b` are the axes
/// in level-0 texels (of a w0 × h0 texture).
#[allow(clippy::too_many_arguments)]
fn ewa(
    l: &Level,
    s: f32,
    t: f32,
    a: [f32; 2],
    b: [f32; 2],
    sw: Wrap,
    tw: Wrap,
    cs: ColorSpace,
    w0: f32,
    h0: f32,
) -> [f32; 4] {
    let (sx, sy) = (l.w as f32 / w0, l.h as f32 / h0);
    let (a, b) = ([a[0] * sx, a[1] * sy], [b[0] * sx, b[1] * sy]);
    let (cx, cy) = (s * l.w as f32 - 0.5, t * l.h as f32 - 0.5);
    // Implicit ellipse A x² + B x y + C y² = F, widened by the unit reconstruction
    // filter, normalised to F = 1.
    let mut ea = a[1] * a[1] + b[1] * b[1] + 1.0;
    let mut eb = -2.0 * (a[0] * a[1] + b[0] * b[1]);
    let mut ec = a[0] * a[0] + b[0] * b[0] + 1.0;
    let inv_f = 1.0 / (ea * ec - eb * eb * 0.25);
    ea *= inv_f;
    eb *= inv_f;
    ec *= inv_f;
    let det = -eb * eb + 4.0 * ea * ec;
    let inv_det = 1.0 / det;
    let (us, vs) = ((det * ec).sqrt(), (ea * det).sqrt());
    let (s0, s1) = (
        (cx - 2.0 * inv_det * us).ceil() as i64,
        (cx + 2.0 * inv_det * us).floor() as i64,
    );
    let (t0, t1) = (
        (cy - 2.0 * inv_det * vs).ceil() as i64,
        (cy + 2.0 * inv_det * vs).floor() as i64,
    );
    let lut = weights();
    let mut sum = [0f32; 4];
    let mut wsum = 0.0;
    for it in t0..=t1 {
        let tt = it as f32 - cy;
        for is in s0..=s1 {
            let ss = is as f32 - cx;
            let r2 = ea * ss * ss + eb * ss * tt + ec * tt * tt;
            if r2 < 1.0 {
                let wgt = lut[((r2 * (LUT_SIZE - 1) as f32) as usize).min(LUT_SIZE - 1)];
                let c = l.fetch(is, it, sw, tw, cs);
                for i in 0..4 {
                    sum[i] += c[i] * wgt;
                }
                wsum += wgt;
            }
        }
    }
    if wsum > 0.0 {
        sum.map(|v| v / wsum)
    } else {
        l.bilinear(s, t, sw, tw, cs)
    }
}
