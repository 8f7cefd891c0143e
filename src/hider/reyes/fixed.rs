//! Exact micropolygon coverage in fixed point: the edge functions of Pineda (1988) on
//! vertices snapped to a sub-pixel grid and evaluated in integers, the classic
//! hardware rasteriser set-up (Direct3D/OpenGL; for micropolygons, Fatahalian et al.,
//! "Data-parallel rasterization of micropolygons", HPG 2009, §3: fixed-point edge
//! equations tested at every sample of the micropolygon's bound).
//!
//! Raster x is snapped to multiples of 2^−[`FX`] pixels and y to 2^−[`FY`]
//! (`floor(v · 2^F)`), vertices and samples alike. In integers an edge function is
//! *exact*: two triangles sharing an edge compute the same number with opposite
//! signs whichever endpoint they start from, so the top-left rule gives a sample on
//! the edge to exactly one of them — the guarantee [`crate::raster`] buys in f64 with
//! canonical endpoint order, here without it, and also for values stepped along a
//! stratum row. The grids are fine enough that the sampler's positions are not moved
//! at all for the usual strata: x offsets are `(ix + k/2^16)/sx` (multiples of
//! 2^−20 for sx ≤ 16) and y offsets `(iy + k/2^24)/sy` (multiples of 2^−28 for
//! sy ≤ 16, see [`crate::sampler`]); other strata move by less than 2^−20 pixels.
//! Vertices move by less than 2^−20 pixels.
//!
//! Values are kept in i64 when a bound shows they fit (micropolygons of up to ≈ 60²
//! pixels, [`fits_i64`]), else in i128: the same exact numbers either way, so the choice cannot
//! change a bit of the image. Vertices farther than [`LIMIT`] pixels from the raster
//! origin are not snapped (their products would not fit); the z-buffer samples such
//! triangles with [`crate::raster`]'s f64 edge functions.

use std::ops::{Add, BitOr, Mul, Sub};

/// Fractional bits of fixed-point raster x.
pub const FX: u32 = 20;
/// Fractional bits of fixed-point raster y.
pub const FY: u32 = 28;
/// Largest |x|, |y| (pixels) snapped: |y|·2^FY stays below 2^61, so differences of
/// two coordinates fit an i64 and products of two differences an i128.
pub const LIMIT: f64 = (1u64 << 33) as f64;

const SCALE_X: f64 = (1u64 << FX) as f64;
const SCALE_Y: f64 = (1u64 << FY) as f64;

/// `floor(v)` for |v| < 2^62 without a library call (truncate, then step down where
/// truncation rounded up).
#[inline]
fn floor_i(v: f64) -> i64 {
    let t = v as i64;
    t - i64::from((t as f64) > v)
}

/// The fixed-point position of a raster point, or `None` if it is not finite or
/// lies beyond [`LIMIT`]. Scaling by a power of two is exact, so this is the floor of
/// the exact scaled value.
#[inline]
pub fn snap(x: f64, y: f64) -> Option<(i64, i64)> {
    (x.abs() < LIMIT && y.abs() < LIMIT).then(|| (floor_i(x * SCALE_X), floor_i(y * SCALE_Y)))
}

/// Fixed-point x of a sample at offset `ox` ∈ [0, 1) in pixel column `px`: the same
/// snapping as [`snap`] (`px` is an integer, so `floor((px + ox)·2^FX) = px·2^FX +
/// floor(ox·2^FX)`).
#[inline]
pub fn sample_x(px: i64, ox: f32) -> i64 {
    (px << FX) + (ox * SCALE_X as f32) as i64
}

/// Fixed-point y of a sample at offset `oy` ∈ [0, 1) in pixel row `py`.
#[inline]
pub fn sample_y(py: i64, oy: f32) -> i64 {
    (py << FY) + (f64::from(oy) * SCALE_Y) as i64
}

/// Raster x of a fixed-point x (exact below 2^53 units).
#[inline]
pub fn to_raster_x(x: i64) -> f64 {
    x as f64 / SCALE_X
}

/// Would the edge values of a triangle whose vertices span `w` × `h` fixed-point
/// units, tested at samples of the pixels its bound touches, fit an i64? They are at
/// most 4·(w + 2^(FX+1))·(h + 2^(FY+1)) in magnitude (see [`TriEdges::new`]); the
/// test asks for 2^62, half of i64's range, so the f64 estimate's rounding cannot
/// matter. Micropolygons up to ≈ 60 × 60 pixels pass.
#[inline]
pub fn fits_i64(w: i64, h: i64) -> bool {
    let ex = (w as f64) + 2.0 * SCALE_X;
    let ey = (h as f64) + 2.0 * SCALE_Y;
    ex * ey < (1u64 << 60) as f64
}

/// The integer types edge functions are evaluated in.
pub trait Exact:
    Copy + Ord + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + BitOr<Output = Self>
{
    const ZERO: Self;
    const ONE: Self;
    fn from_i64(v: i64) -> Self;
    fn to_f64(self) -> f64;
}

impl Exact for i64 {
    const ZERO: i64 = 0;
    const ONE: i64 = 1;
    #[inline]
    fn from_i64(v: i64) -> i64 {
        v
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
}

impl Exact for i128 {
    const ZERO: i128 = 0;
    const ONE: i128 = 1;
    #[inline]
    fn from_i64(v: i64) -> i128 {
        i128::from(v)
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
}

/// A triangle's three edge functions, relative to an origin `(X0, Y0)`:
/// `e_k(X, Y) = a_k·(X − X0) + b_k·(Y − Y0) + c_k`, positive inside, with the
/// top-left rule folded into `c_k` (a non-inclusive edge's constant is one less, so
/// that "inside" is `e ≥ 0` for every edge and a sample is covered when the OR of
/// its three values is non-negative). Edge k runs from vertex k to vertex k + 1; its
/// value over twice the area is the barycentric coordinate of vertex k + 2 (the one
/// unit of the bias is 2^−48 of a pixel², immaterial to interpolation).
#[derive(Clone, Copy, Debug)]
pub struct TriEdges<T> {
    pub a: [T; 3],
    pub b: [T; 3],
    pub c: [T; 3],
    /// 1 / |twice the area| in fixed-point units.
    pub inv_area: f64,
}

impl<T: Exact> TriEdges<T> {
    /// `None` for a triangle of zero area (after snapping), which covers nothing.
    ///
    /// With the vertices within `w` × `h` units of each other, the origin at the
    /// corner of a pixel their bound touches and samples in those pixels,
    /// |a| ≤ h, |b| ≤ w and |X − X0|, |X0 − Xk| ≤ ex = w + 2^(FX+1) (likewise in
    /// y), so |c| ≤ 2·ex·ey and every partial sum stays below 4·ex·ey
    /// ([`fits_i64`]).
    #[inline]
    pub fn new(x: [i64; 3], y: [i64; 3], x0: i64, y0: i64) -> Option<TriEdges<T>> {
        let (x, y) = (x.map(T::from_i64), y.map(T::from_i64));
        let (ox, oy) = (T::from_i64(x0), T::from_i64(y0));
        let area2 = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
        if area2 == T::ZERO {
            return None;
        }
        let pos = area2 > T::ZERO;
        let mut e = TriEdges {
            a: [T::ZERO; 3],
            b: [T::ZERO; 3],
            c: [T::ZERO; 3],
            inv_area: 1.0 / area2.to_f64().abs(),
        };
        for k in 0..3 {
            let (p, q) = (k, (k + 1) % 3);
            let (dx, dy) = (x[q] - x[p], y[q] - y[p]);
            // e = s·(dx·(Y − py) − dy·(X − px)), s the orientation: positive inside.
            let (a, b) = if pos {
                (T::ZERO - dy, dx)
            } else {
                (dy, T::ZERO - dx)
            };
            let c = a * (ox - x[p]) + b * (oy - y[p]);
            // Left edge (inside to its right: a > 0) or top edge (horizontal, inside
            // below it: b > 0; raster y grows downwards) keep e = 0 inside.
            let inclusive = a > T::ZERO || (a == T::ZERO && b > T::ZERO);
            e.a[k] = a;
            e.b[k] = b;
            e.c[k] = if inclusive { c } else { c - T::ONE };
        }
        Some(e)
    }

    /// The edge values along the stratum row `dy = Y − Y0` at `dx = 0`.
    #[inline]
    pub fn row(&self, dy: T) -> [T; 3] {
        [
            self.c[0] + self.b[0] * dy,
            self.c[1] + self.b[1] * dy,
            self.c[2] + self.b[2] * dy,
        ]
    }

    /// The edge values at `dx = X − X0` on the row `row` ([`row`](Self::row)).
    #[inline]
    pub fn at(&self, row: &[T; 3], dx: T) -> [T; 3] {
        [
            row[0] + self.a[0] * dx,
            row[1] + self.a[1] * dx,
            row[2] + self.a[2] * dx,
        ]
    }

    /// Is the point with edge values `e` inside (top-left rule on the edges)?
    #[inline]
    pub fn inside(e: &[T; 3]) -> bool {
        (e[0] | e[1] | e[2]) >= T::ZERO
    }

    /// Screen-space barycentrics (λ0, λ1, λ2) from the edge values.
    #[inline]
    pub fn bary(&self, e: &[T; 3]) -> [f64; 3] {
        [
            e[1].to_f64() * self.inv_area,
            e[2].to_f64() * self.inv_area,
            e[0].to_f64() * self.inv_area,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::raster::TriSetup;

    /// A small deterministic generator (SplitMix64) for the randomised tests.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            (crate::sampler::mix({
                self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
                self.0
            }) >> 11) as f64
                / (1u64 << 53) as f64
        }
    }

    /// Coverage of the sample at raster (sx, sy) by the triangle (x, y), in `T`.
    fn covers<T: Exact>(x: [f64; 3], y: [f64; 3], sx: f64, sy: f64) -> Option<bool> {
        let v = [0, 1, 2].map(|k| snap(x[k], y[k]).unwrap());
        let (fx, fy) = (v.map(|p| p.0), v.map(|p| p.1));
        let (x0, y0) = (
            fx.iter().min().unwrap() >> FX << FX,
            fy.iter().min().unwrap() >> FY << FY,
        );
        let t = TriEdges::<T>::new(fx, fy, x0, y0)?;
        let (qx, qy) = snap(sx, sy).unwrap();
        let row = t.row(T::from_i64(qy - y0));
        Some(TriEdges::inside(&t.at(&row, T::from_i64(qx - x0))))
    }

    #[test]
    fn agrees_with_the_f64_edge_functions_away_from_edges_in_i64_and_i128() {
        let mut r = Rng(7);
        let mut tested = 0;
        for _ in 0..20_000 {
            let base = (r.next() * 4000.0, r.next() * 4000.0);
            let x = [0, 1, 2].map(|_| base.0 + r.next() * 3.0);
            let y = [0, 1, 2].map(|_| base.1 + r.next() * 3.0);
            let (sx, sy) = (base.0 + r.next() * 3.0, base.1 + r.next() * 3.0);
            let f = TriSetup::new(&x, &y, &[1.0; 3]).unwrap();
            let e = f.edge_values(sx, sy);
            // Only where every edge value is well away from zero can snapping not
            // change the answer.
            if e.iter().any(|v| v.abs() < 1e-4) {
                continue;
            }
            let a = covers::<i64>(x, y, sx, sy).unwrap();
            let b = covers::<i128>(x, y, sx, sy).unwrap();
            assert_eq!(a, b);
            assert_eq!(a, f.covers(sx, sy), "{x:?} {y:?} at ({sx}, {sy})");
            tested += 1;
        }
        assert!(tested > 15_000, "{tested}");
    }

    #[test]
    fn a_fan_of_arbitrary_triangles_covers_every_sample_once() {
        // Triangles around a shared centre, tested at points exactly on the shared
        // spokes (their fixed-point coordinates are built on the lines), at the
        // centre itself and at random points inside: each is covered exactly once.
        let mut r = Rng(11);
        let unit = |u: u32| (1i64 << u) as f64;
        for round in 0..300 {
            let c = snap(10.0 + r.next(), 10.0 + r.next()).unwrap();
            // Every other fan has horizontal and vertical spokes (the top-left
            // rule's two cases), the others five spokes at random angles.
            let axes = round % 2 == 1;
            let n = if axes { 4 } else { 5 };
            // Spoke vectors that are multiples of 4 units, so that ¼, ½ and ¾ of
            // them land on the grid.
            let ring: Vec<(i64, i64)> = (0..n)
                .map(|k| {
                    let jitter = if axes { 0.0 } else { 0.3 * r.next() };
                    let a = std::f64::consts::TAU * (k as f64 + jitter) / n as f64;
                    let d = 2.0 + r.next();
                    let dx = (d * a.cos() * unit(FX) / 4.0) as i64 * 4;
                    let dy = (d * a.sin() * unit(FY) / 4.0) as i64 * 4;
                    (c.0 + dx, c.1 + dy)
                })
                .collect();
            let raster = |p: (i64, i64)| (p.0 as f64 / unit(FX), p.1 as f64 / unit(FY));
            let mut pts = vec![raster(c)];
            for &q in &ring {
                for t in 1..4 {
                    pts.push(raster((
                        c.0 + (q.0 - c.0) / 4 * t,
                        c.1 + (q.1 - c.1) / 4 * t,
                    )));
                }
            }
            for _ in 0..8 {
                let (u, v) = (r.next() * 1.8 - 0.9, r.next() * 1.8 - 0.9);
                let (x, y) = raster(c);
                pts.push((x + u, y + v));
            }
            let cf = raster(c);
            for &(sx, sy) in &pts {
                let mut count = 0;
                for k in 0..n {
                    let (p, q) = (raster(ring[k]), raster(ring[(k + 1) % n]));
                    let x = [cf.0, p.0, q.0];
                    let y = [cf.1, p.1, q.1];
                    let a = covers::<i64>(x, y, sx, sy);
                    assert_eq!(a, covers::<i128>(x, y, sx, sy));
                    count += u32::from(a == Some(true));
                }
                assert_eq!(count, 1, "({sx}, {sy}) around {cf:?}");
            }
        }
    }

    #[test]
    fn far_vertices_are_not_snapped() {
        assert!(snap(LIMIT, 0.0).is_none());
        assert!(snap(0.0, -LIMIT).is_none());
        assert!(snap(f64::NAN, 0.0).is_none());
        assert_eq!(snap(-0.5, 1.5), Some((-(1 << (FX - 1)), 3 << (FY - 1))));
        assert!(fits_i64(60 << FX, 60 << FY));
        assert!(!fits_i64(100 << FX, 100 << FY));
    }
}
