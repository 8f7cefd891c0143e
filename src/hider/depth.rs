//! The depth tie rule, shared by every hider (docs/architecture.md, "Visibility").
//!
//! Depth is a camera-space distance in f32. Two surfaces whose depths at a sample
//! lie within a relative [`TIE_EPS`] of each other are a *tie*, and a tie goes to
//! the smaller stable key — the surface listed first in the scene (object, then
//! primitive). Exactly coplanar polygons are rarely exactly coplanar in floating
//! point: their vertices are rounded to f32 and each hider interpolates depth its
//! own way (the scan-line hider's f64 planes, the reference hider's per-sample f32
//! depth, Reyes's micropolygons), so an exact-equality tie would let each hider's
//! rounding pick the winner (z-fighting, a different pattern in each hider). A band
//! wider than that rounding and far narrower than any depth difference a scene
//! means makes the result the same in every hider: 2^-20 ≈ 1 ppm, 16 f32 ulps
//! (0.01 mm at 10 m; the near/far stress test separates its planes by 0.1 %). In
//! tests/stress_depth.rs's tilted coplanar squares 2^-20 and 2^-18 both give every
//! overlap pixel to the first square in all three hiders; against exact ties the
//! wider band changed more pixels of the bundled scenes (teapot, Reyes, 512×384:
//! 78 pixels by at most 0.5 % at 2^-20, 82 by up to 2.3 % at 2^-18 — grid seams
//! and near-tangent crossings, where the key now decides instead of rounding).
//!
//! The rule in the form every hider uses: `p` (depth `zp`, key `kp`) beats `q`
//! (`zq`, `kq`) iff
//!
//! * `kp < kq` and `zp·(1 − ε) ≤ zq` (nearer, or within the band), or
//! * `kp > kq` and `zp < zq·(1 − ε)` (nearer by more than the band).
//!
//! In 1/z (`w`), as the scan-line hider's planes hold it, this is the comparison of
//! scaled planes: the surface with the larger key is scaled by `1 − ε` and the
//! larger value wins, ties going to the smaller key — [`scales`]. Both forms are
//! the same inequality, so the hiders agree except where rounding straddles the
//! band's edge: surfaces 1 ppm apart, not coplanar ones.
//!
//! Semi-transparent layers are kept by plain depth order in front of the opaque
//! surface (`z < opaque depth`): the rule is for opaque visibility.

/// The relative half-width of a depth tie (see the module notes for the choice).
pub const TIE_EPS: f32 = 1.0 / 1048576.0;

/// Does a surface at depth `z` with key `key` take a sample held at depth `cur`
/// by the surface with key `cur_key`? An empty sample (`cur` = +∞) is taken by any
/// finite depth; a NaN depth never wins.
#[inline]
pub fn depth_wins<K: Ord>(z: f32, key: K, cur: f32, cur_key: K) -> bool {
    if key < cur_key {
        z * (1.0 - TIE_EPS) <= cur
    } else {
        z < cur * (1.0 - TIE_EPS)
    }
}

/// The factors the scan-line hider scales the 1/z planes of `p` and `q` by before
/// comparing them (larger wins): `1 − ε` for the larger key, 1 for the other.
#[inline]
pub fn scales<K: Ord>(kp: K, kq: K) -> (f64, f64) {
    let s = 1.0 - f64::from(TIE_EPS);
    if kp < kq {
        (1.0, s)
    } else {
        (s, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ties_go_to_the_smaller_key_and_real_depth_differences_to_the_nearer() {
        // Within the band: the smaller key, whichever is nearer.
        let (a, b) = (10.0f32, 10.0 * (1.0 + 0.5 * TIE_EPS));
        assert!(depth_wins(b, 0u32, a, 1));
        assert!(!depth_wins(a, 1u32, b, 0));
        assert!(depth_wins(a, 0u32, b, 1));
        assert!(!depth_wins(b, 1u32, a, 0));
        // Outside it: the nearer, whichever key.
        let c = 10.0 * (1.0 + 4.0 * TIE_EPS);
        assert!(!depth_wins(c, 0u32, a, 1));
        assert!(depth_wins(a, 1u32, c, 0));
        // Empty samples and NaN.
        assert!(depth_wins(1e30, 5u32, f32::INFINITY, u32::MAX));
        assert!(depth_wins(1e30, 5u32, f32::INFINITY, 0));
        assert!(!depth_wins(f32::NAN, 0u32, 10.0, 1));
        assert!(!depth_wins(f32::NAN, 1u32, f32::INFINITY, 0));
    }

    /// The f32 rule and the scaled 1/z planes decide alike away from the band's
    /// edge (the two forms are one inequality).
    #[test]
    fn the_scaled_plane_form_is_the_same_rule() {
        for &(zp, zq) in &[
            (10.0f32, 10.00001f32),
            (10.0, 10.001),
            (7.0, 6.99999),
            (3.0, 3.0),
        ] {
            for (kp, kq) in [(0u32, 1u32), (1, 0)] {
                let (sp, sq) = scales(kp, kq);
                let (wp, wq) = (1.0 / f64::from(zp), 1.0 / f64::from(zq));
                let planes = sp * wp > sq * wq || (sp * wp == sq * wq && kp < kq);
                assert_eq!(planes, depth_wins(zp, kp, zq, kq), "{zp} {zq} {kp} {kq}");
            }
        }
    }
}
