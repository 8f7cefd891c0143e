//! RenderMan bicubic patch meshes (RenderMan Interface Specification 3.2,
//! §5.3 "PatchMesh"), expanded to independent Bezier patches.
//!
//! Why expand eagerly: every downstream operation (bounding, splitting,
//! flatness) wants Bezier control points, and the expansion is exact (see
//! [`BezierPatch::from_basis`]).

// Index loops mirror the matrix formulas they implement.
#![allow(clippy::needless_range_loop)]

use glam::{DVec3, Vec3};

use super::bicubic::{convert_g, Basis, BezierPatch};

/// Number of patches along one direction of a mesh with `n` control points.
/// RISpec 3.2 §5.3: nonperiodic `(n − 4)/step + 1`, periodic `n/step`.
fn patch_count(n: usize, step: usize, wrap: bool, dir: &str) -> Result<usize, String> {
    if step == 0 {
        return Err(format!("PatchMesh: {dir}step must be at least 1"));
    }
    if wrap {
        // Indices wrap modulo n, so any positive multiple of step is usable
        // (n < 4 just reuses control points within one patch).
        if n == 0 || n % step != 0 {
            return Err(format!(
                "PatchMesh: periodic n{dir} = {n} must be a positive multiple of {dir}step = {step}"
            ));
        }
        Ok(n / step)
    } else {
        if n < 4 || (n - 4) % step != 0 {
            return Err(format!(
                "PatchMesh: nonperiodic n{dir} = {n} must be 4 + k*{dir}step \
                 (k >= 0, {dir}step = {step})"
            ));
        }
        Ok((n - 4) / step + 1)
    }
}

/// A patch mesh (RenderMan `PatchMesh "bicubic"`): `nu x nv` control points
/// (row-major, u fastest: `cp[v*nu + u]`), per-direction basis and periodic
/// flag, expanded to its sub-patches in Bezier form.
///
/// Patches per direction: nonperiodic `(n − 4)/step + 1`, periodic `n/step`
/// (control point indices wrap modulo n). The result is row-major too: patch
/// `(pu, pv)` is at index `pv * npu + pu` and uses control points starting at
/// `(pu*ustep, pv*vstep)`.
///
/// Adjacent patches of the standard bases (and of any basis whose mesh is
/// continuous) get bitwise-identical shared edges: every patch is converted by
/// the same fixed-order arithmetic from snapped coefficients (see
/// [`Basis::to_bezier_matrix`]), so the shared edge is the same sum of the same
/// products. That is what lets a dicer split both sides identically.
pub fn patch_mesh(
    cp: &[Vec3],
    nu: usize,
    nv: usize,
    ub: &Basis,
    vb: &Basis,
    uwrap: bool,
    vwrap: bool,
) -> Result<Vec<BezierPatch>, String> {
    let expected = nu
        .checked_mul(nv)
        .ok_or_else(|| format!("PatchMesh: nu*nv overflows ({nu} x {nv})"))?;
    if cp.len() != expected {
        return Err(format!(
            "PatchMesh: expected nu*nv = {nu}*{nv} = {expected} control points, got {}",
            cp.len()
        ));
    }
    let npu = patch_count(nu, ub.step, uwrap, "u")?;
    let npv = patch_count(nv, vb.step, vwrap, "v")?;
    let cu = ub.to_bezier_matrix();
    let cv = vb.to_bezier_matrix();
    let mut out = Vec::with_capacity(npu * npv);
    for pv in 0..npv {
        for pu in 0..npu {
            let mut g = [[DVec3::ZERO; 4]; 4];
            for (l, gl) in (0..4).map(|l| (l, (pv * vb.step + l) % nv)) {
                for k in 0..4 {
                    let u = (pu * ub.step + k) % nu;
                    g[k][l] = cp[gl * nu + u].as_dvec3();
                }
            }
            out.push(convert_g(&g, &cu, &cv));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::bicubic::eval_basis;

    fn grid(nu: usize, nv: usize, seed: u64) -> Vec<Vec3> {
        let mut x = seed;
        let mut r = move || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        };
        (0..nu * nv)
            .map(|k| {
                Vec3::new(
                    (k % nu) as f32 + 0.3 * r(),
                    (k / nu) as f32 + 0.3 * r(),
                    r(),
                )
            })
            .collect()
    }

    /// Check shared edges of a npu x npv result are bitwise equal.
    fn assert_watertight(p: &[BezierPatch], npu: usize, npv: usize, uwrap: bool, vwrap: bool) {
        for pv in 0..npv {
            for pu in 0..npu {
                let a = &p[pv * npu + pu];
                if pu + 1 < npu || uwrap {
                    let b = &p[pv * npu + (pu + 1) % npu];
                    assert_eq!(a.col(3), b.col(0), "u edge after ({pu},{pv})");
                }
                if pv + 1 < npv || vwrap {
                    let b = &p[((pv + 1) % npv) * npu + pu];
                    assert_eq!(a.row(3), b.row(0), "v edge after ({pu},{pv})");
                }
            }
        }
    }

    #[test]
    fn bspline_7x7_gives_4x4_watertight_patches() {
        let cp = grid(7, 7, 1);
        let b = Basis::BSPLINE;
        let p = patch_mesh(&cp, 7, 7, &b, &b, false, false).unwrap();
        assert_eq!(p.len(), 16);
        assert_watertight(&p, 4, 4, false, false);
        // Each sub-patch is the right 16-point window.
        for pv in 0..4 {
            for pu in 0..4 {
                let win: [Vec3; 16] = std::array::from_fn(|k| cp[(pv + k / 4) * 7 + pu + k % 4]);
                for &(s, t) in &[(0.0, 0.0), (0.3, 0.8), (1.0, 0.5)] {
                    let want = eval_basis(&win, &b, &b, s, t);
                    let got = p[pv * 4 + pu].eval(s as f32, t as f32).as_dvec3();
                    assert!((want - got).length() < 1e-5, "patch ({pu},{pv})");
                }
            }
        }
    }

    #[test]
    fn other_bases_and_mixed_meshes_are_watertight() {
        let cases = [
            (Basis::CATMULL_ROM, 6, 3),
            (Basis::HERMITE, 8, 3),
            (Basis::BEZIER, 10, 3),
        ];
        for (b, n, np) in cases {
            let cp = grid(n, 7, 3);
            let p = patch_mesh(&cp, n, 7, &b, &Basis::BSPLINE, false, false).unwrap();
            assert_eq!(p.len(), np * 4, "{b:?}");
            assert_watertight(&p, np, 4, false, false);
        }
    }

    /// Custom bases whose f64 change-of-basis product carries last-bit noise
    /// (B-spline written as k/6.0; a cardinal spline, tension 0.3). Without the
    /// coefficient snapping in `Basis::to_bezier_matrix` the shared edges
    /// differ in the last bit (this test fails).
    #[test]
    fn custom_continuous_bases_are_bitwise_watertight() {
        let d = |k: f64| k / 6.0;
        let bs = Basis::custom(
            [
                [d(-1.0), d(3.0), d(-3.0), d(1.0)],
                [d(3.0), d(-6.0), d(3.0), 0.0],
                [d(-3.0), 0.0, d(3.0), 0.0],
                [d(1.0), d(4.0), d(1.0), 0.0],
            ],
            1,
        );
        let a = 0.3;
        let card = Basis::custom(
            [
                [-a, 2.0 - a, a - 2.0, a],
                [2.0 * a, a - 3.0, 3.0 - 2.0 * a, -a],
                [-a, 0.0, a, 0.0],
                [0.0, 1.0, 0.0, 0.0],
            ],
            1,
        );
        let cp = grid(7, 7, 11);
        for (ub, vb) in [(bs, bs), (card, card), (bs, card)] {
            let p = patch_mesh(&cp, 7, 7, &ub, &vb, false, false).unwrap();
            assert_watertight(&p, 4, 4, false, false);
        }
    }

    #[test]
    fn periodic_mesh_closes() {
        // A B-spline tube: 8 points around (u, periodic) x 5 along (v).
        let (nu, nv) = (8, 5);
        let cp: Vec<Vec3> = (0..nu * nv)
            .map(|k| {
                let a = (k % nu) as f32 * std::f32::consts::TAU / nu as f32;
                Vec3::new(a.cos(), a.sin(), (k / nu) as f32)
            })
            .collect();
        let b = Basis::BSPLINE;
        let p = patch_mesh(&cp, nu, nv, &b, &b, true, false).unwrap();
        assert_eq!(p.len(), 8 * 2);
        assert_watertight(&p, 8, 2, true, false);
        for pv in 0..2 {
            let last = p[pv * 8 + 7].eval(1.0, 0.4);
            let first = p[pv * 8].eval(0.0, 0.4);
            assert!(
                (last - first).length() < 1e-6,
                "seam open: {last} vs {first}"
            );
        }
        // Periodic in both directions (a torus-like net).
        let p = patch_mesh(&cp, nu, nv, &b, &b, true, true).unwrap();
        assert_eq!(p.len(), 8 * 5);
        assert_watertight(&p, 8, 5, true, true);
        // Periodic Bezier: 6 points / step 3 = 2 patches, closed.
        let cp6 = grid(6, 4, 9);
        let p = patch_mesh(&cp6, 6, 4, &Basis::BEZIER, &Basis::BEZIER, true, false).unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p[1].col(3), p[0].col(0));
    }

    #[test]
    fn bad_counts_are_rejected_with_messages() {
        let b = Basis::BSPLINE;
        let z = Basis::BEZIER;
        let err = |r: Result<Vec<BezierPatch>, String>| r.unwrap_err();
        let cp = grid(5, 4, 2);
        assert!(err(patch_mesh(&cp, 5, 4, &z, &z, false, false)).contains("nonperiodic nu = 5"));
        assert!(err(patch_mesh(&cp, 4, 4, &b, &b, false, false)).contains("expected"));
        assert!(err(patch_mesh(&cp[..12], 3, 4, &b, &b, false, false)).contains("nu = 3"));
        let cp4 = grid(4, 4, 2);
        assert!(err(patch_mesh(&cp4, 4, 4, &z, &b, true, false)).contains("periodic nu = 4"));
        let zero = Basis::custom(Basis::BSPLINE.m, 0);
        assert!(err(patch_mesh(&cp4, 4, 4, &b, &zero, false, false)).contains("vstep"));
        assert!(err(patch_mesh(&[], 0, 0, &b, &b, true, true)).contains("periodic nu = 0"));
        // The minimal legal mesh is one patch.
        assert_eq!(
            patch_mesh(&cp4, 4, 4, &b, &b, false, false).unwrap().len(),
            1
        );
    }
}
