//! Bicubic patches: basis matrices, exact conversion to Bezier form, evaluation,
//! normals (including degenerate boundaries), de Casteljau splitting and
//! screen-space flatness.
//!
//! This module is pure geometry: it knows nothing of hiders, scenes or file
//! formats. The caller projects control points to raster space before asking
//! about flatness, and decides what to do with the answer.
//!
//! # Conventions
//!
//! * A bicubic surface in an arbitrary basis is
//!   `P(s,t) = S · Mu · G · Mvᵀ · Tᵀ`, with `S = [s³ s² s 1]`,
//!   `T = [t³ t² t 1]` (Foley, van Dam, Feiner & Hughes, *Computer Graphics:
//!   Principles and Practice*, 2nd ed., §11.3, Eq. 11.73ff). The matrix layout
//!   is the one of RenderMan's `RtBasis` (RenderMan Interface Specification
//!   3.2, §5.3 "Basis"): `m[row][col]`, row 0 multiplies `s³`.
//! * Control points are row-major, `cp[4*v + u]`: `u` (columns) runs along the
//!   `s` parameter, `v` (rows) along `t`, exactly as RenderMan `Patch`/
//!   `PatchMesh` lists them (u varies fastest). In the matrix formula the
//!   geometry matrix is therefore `G[u][v] = cp[4*v + u]`.
//! * All patches are stored in Bezier form. Every other basis is converted once,
//!   exactly (in f64), because Bezier control points give us the convex-hull
//!   property (cheap bounds), de Casteljau splitting, and flatness tests on the
//!   control net — none of which hold for, e.g., B-spline control points.

// Index loops mirror the matrix/tensor formulas they implement.
#![allow(clippy::needless_range_loop)]

use glam::{DVec3, Mat4, Vec2, Vec3};

pub use super::patchmesh::patch_mesh;

/// The lattice parameter i/n of a diced grid's vertex, as the hiders compute it.
#[inline]
pub fn lattice_param(i: usize, n: usize) -> f32 {
    i as f32 / n as f32
}

/// The positions of a patch over the regular lattice (sᵢ, tⱼ) = (i/nu, j/nv) — the
/// vertices of a diced grid — evaluated separably. The tensor product
/// P(s, t) = Σⱼ Bⱼ(t) (Σᵢ Bᵢ(s) Pᵢⱼ) lets the inner sums of a column (one per row
/// of the control net) be formed once and shared by every lattice point of that
/// column, so a point costs 4 multiply-adds instead of 16 — the economy Cook,
/// Carpenter & Catmull (SIGGRAPH 1987, §4) take from forward differencing, without
/// its accumulated rounding. Each point is bitwise [`BezierPatch::eval`] at the
/// same (s, t): the same terms summed in the same order, only computed once.
#[derive(Clone, Debug, Default)]
pub struct LatticePoints {
    c0: Vec3,
    cp: [Vec3; 16],
    /// Per column i: the control column if sᵢ is a domain edge (for `eval`'s exact
    /// corners), and per control row the offset row sum Σ Bᵢ(sᵢ) (Pᵢⱼ − P₀₀).
    su: Vec<Option<u8>>,
    rows: Vec<[Vec3; 4]>,
    /// Per row j: the control row if tⱼ is a domain edge, and B(tⱼ).
    tv: Vec<Option<u8>>,
    bv: Vec<[f32; 4]>,
}

/// The control row or column of parameter x if it is a domain edge (as
/// `BezierPatch::corner`).
#[inline]
fn domain_edge(x: f32) -> Option<u8> {
    match x {
        0.0 => Some(0),
        1.0 => Some(3),
        _ => None,
    }
}

impl LatticePoints {
    /// Prepares the (nu + 1) × (nv + 1) lattice of `patch`.
    pub fn prepare(&mut self, patch: &BezierPatch, nu: usize, nv: usize) {
        let c = &patch.cp;
        let c0 = c[0];
        (self.c0, self.cp) = (c0, *c);
        let d: [Vec3; 16] = c.map(|p| p - c0);
        self.su.clear();
        self.rows.clear();
        for i in 0..=nu {
            let s = lattice_param(i, nu);
            let bu = bern3(s);
            self.su.push(domain_edge(s));
            self.rows.push(std::array::from_fn(|j| {
                let r = &d[4 * j..4 * j + 4];
                r[0] * bu[0] + r[1] * bu[1] + r[2] * bu[2] + r[3] * bu[3]
            }));
        }
        self.tv.clear();
        self.bv.clear();
        for j in 0..=nv {
            let t = lattice_param(j, nv);
            self.tv.push(domain_edge(t));
            self.bv.push(bern3(t));
        }
    }

    /// `eval(i/nu, j/nv)`, bit for bit.
    #[inline]
    pub fn point(&self, i: usize, j: usize) -> Vec3 {
        if let (Some(ks), Some(kt)) = (self.su[i], self.tv[j]) {
            return self.cp[4 * usize::from(kt) + usize::from(ks)];
        }
        let (rows, bv) = (&self.rows[i], &self.bv[j]);
        let mut p = Vec3::ZERO;
        for k in 0..4 {
            p += rows[k] * bv[k];
        }
        self.c0 + p
    }
}

/// The tangents ∂P/∂s, ∂P/∂t of a patch over the lattice (i/nu, j/nv), separably
/// as [`LatticePoints`]: ∂P/∂s = 3 Σⱼ Bⱼ(t) (Σᵢ B²ᵢ(s) (Pᵢ₊₁ⱼ − Pᵢⱼ)) with the inner
/// sums per column, ∂P/∂t likewise with the inner sums per row. Bitwise the
/// tangents of [`BezierPatch::eval_derivs`] at the same (s, t).
#[derive(Clone, Debug, Default)]
pub struct LatticeTangents {
    /// Per column i: B(sᵢ) and per control row Σ B²ᵢ(sᵢ) (Pᵢ₊₁ⱼ − Pᵢⱼ).
    bu: Vec<[f32; 4]>,
    drows: Vec<[Vec3; 4]>,
    /// Per row j: B(tⱼ) and per control column Σ B²ⱼ(tⱼ) (Pᵢⱼ₊₁ − Pᵢⱼ).
    bv: Vec<[f32; 4]>,
    dcols: Vec<[Vec3; 4]>,
}

impl LatticeTangents {
    /// Prepares the (nu + 1) × (nv + 1) lattice of `patch`.
    pub fn prepare(&mut self, patch: &BezierPatch, nu: usize, nv: usize) {
        let c = &patch.cp;
        // The control-net differences along s (row j, i = 0..3) and along t
        // (rows j, j + 1, column i), as eval_derivs forms them.
        let ds: [Vec3; 12] = std::array::from_fn(|k| {
            let (j, i) = (k / 3, k % 3);
            c[4 * j + i + 1] - c[4 * j + i]
        });
        let dt: [Vec3; 12] = std::array::from_fn(|k| {
            let (j, i) = (k / 4, k % 4);
            c[4 * (j + 1) + i] - c[4 * j + i]
        });
        self.bu.clear();
        self.drows.clear();
        for i in 0..=nu {
            let s = lattice_param(i, nu);
            let du = bern2(s);
            self.bu.push(bern3(s));
            self.drows.push(std::array::from_fn(|j| {
                let mut drow = Vec3::ZERO;
                for i in 0..3 {
                    drow += ds[3 * j + i] * du[i];
                }
                drow
            }));
        }
        self.bv.clear();
        self.dcols.clear();
        for j in 0..=nv {
            let t = lattice_param(j, nv);
            let dv = bern2(t);
            self.bv.push(bern3(t));
            self.dcols.push(std::array::from_fn(|i| {
                let mut dcol = Vec3::ZERO;
                for j in 0..3 {
                    dcol += dt[4 * j + i] * dv[j];
                }
                dcol
            }));
        }
    }

    /// `(∂P/∂s, ∂P/∂t)` of `eval_derivs(i/nu, j/nv)`, bit for bit.
    #[inline]
    pub fn tangents(&self, i: usize, j: usize) -> (Vec3, Vec3) {
        let (bu, drows) = (&self.bu[i], &self.drows[i]);
        let (bv, dcols) = (&self.bv[j], &self.dcols[j]);
        let (mut ps, mut pt) = (Vec3::ZERO, Vec3::ZERO);
        for k in 0..4 {
            ps += drows[k] * bv[k];
        }
        for k in 0..4 {
            pt += dcols[k] * bu[k];
        }
        (ps * 3.0, pt * 3.0)
    }
}

/// A 4x4 basis matrix with its RenderMan step (3 Bezier, 1 B-spline,
/// 1 Catmull-Rom, 2 Hermite).
///
/// `m` uses the `RtBasis` layout (RISpec 3.2 §5.3): `P(s) = [s³ s² s 1] · m · G`.
/// `step` is how many control points a `PatchMesh` advances between adjacent
/// patches (RISpec 3.2 §5.3 "Basis", the `ustep`/`vstep` arguments).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Basis {
    pub m: [[f64; 4]; 4],
    pub step: usize,
}

const SIXTH: f64 = 1.0 / 6.0;

impl Basis {
    /// Bezier basis (Foley §11.2; RISpec 3.2 §5.3 `RiBezierBasis`).
    pub const BEZIER: Basis = Basis {
        m: [
            [-1.0, 3.0, -3.0, 1.0],
            [3.0, -6.0, 3.0, 0.0],
            [-3.0, 3.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
        ],
        step: 3,
    };
    /// Uniform cubic B-spline basis (Foley §11.2; RISpec 3.2 §5.3 `RiBSplineBasis`).
    pub const BSPLINE: Basis = Basis {
        m: [
            [-SIXTH, 3.0 * SIXTH, -3.0 * SIXTH, SIXTH],
            [3.0 * SIXTH, -6.0 * SIXTH, 3.0 * SIXTH, 0.0],
            [-3.0 * SIXTH, 0.0, 3.0 * SIXTH, 0.0],
            [SIXTH, 4.0 * SIXTH, SIXTH, 0.0],
        ],
        step: 1,
    };
    /// Catmull-Rom basis (Foley §11.2; RISpec 3.2 §5.3 `RiCatmullRomBasis`).
    pub const CATMULL_ROM: Basis = Basis {
        m: [
            [-0.5, 1.5, -1.5, 0.5],
            [1.0, -2.5, 2.0, -0.5],
            [-0.5, 0.0, 0.5, 0.0],
            [0.0, 1.0, 0.0, 0.0],
        ],
        step: 1,
    };
    /// Hermite basis in RenderMan's geometry order `(P1, R1, P2, R2)`
    /// (RISpec `RiHermiteBasis`). Note this is *not* Foley's (§11.2) Hermite order
    /// `(P1, P4, R1, R4)`: RenderMan interleaves points and tangents so that a
    /// step of 2 makes neighbouring patches share a point/tangent pair.
    pub const HERMITE: Basis = Basis {
        m: [
            [2.0, 1.0, -2.0, 1.0],
            [-3.0, -2.0, 3.0, -1.0],
            [0.0, 1.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
        ],
        step: 2,
    };

    /// Power basis (identity matrix; RISpec 3.2 §5.3 `RiPowerBasis`): the
    /// "control points" are the polynomial coefficients `[a b c d]`.
    pub const POWER: Basis = Basis {
        m: [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
        step: 4,
    };

    /// Look up a standard basis by its RenderMan name (case-insensitive):
    /// `"bezier"`, `"b-spline"`/`"bspline"`, `"catmull-rom"`/`"catmullrom"`,
    /// `"hermite"`, `"power"`. Each comes with its standard step.
    pub fn by_name(name: &str) -> Option<Basis> {
        match name.to_ascii_lowercase().as_str() {
            "bezier" => Some(Self::BEZIER),
            "b-spline" | "bspline" => Some(Self::BSPLINE),
            "catmull-rom" | "catmullrom" => Some(Self::CATMULL_ROM),
            "hermite" => Some(Self::HERMITE),
            "power" => Some(Self::POWER),
            _ => None,
        }
    }

    /// A user basis (RISpec `RiBasis` with an explicit matrix). No validation:
    /// any matrix converts exactly to Bezier form. A `step` of 0 is rejected
    /// later by [`patch_mesh`], which is the only consumer of `step`.
    pub fn custom(m: [[f64; 4]; 4], step: usize) -> Basis {
        Basis { m, step }
    }

    /// The per-direction change-of-basis matrix `C = M_bez⁻¹ · M`, so that the
    /// Bezier control polygon of a curve with geometry `G` in this basis is
    /// `C · G` (Foley §11.2: converting between cubic bases).
    ///
    /// Entries are snapped to multiples of 2⁻⁴⁰. Why: for every standard basis
    /// the exact entries are rationals with tiny denominators (1/6, 2/3, …),
    /// but the f64 product leaves last-bit noise that differs between entries
    /// that are mathematically equal (e.g. `C[3][1]` and `C[0][0]` of the
    /// B-spline). Adjacent mesh patches compute their shared edge from those
    /// two entries, so noise there would make the shared Bezier edge differ in
    /// the last f32 bit and later split/flatness decisions could diverge —
    /// a source of cracks. Snapping costs ~1e-12 relative error, far below f32.
    pub fn to_bezier_matrix(&self) -> [[f64; 4]; 4] {
        // Inverse of the Bezier basis matrix (rows are the Bezier control
        // points expressed in the power basis coefficients [a b c d]).
        const T: f64 = 1.0 / 3.0;
        const BEZ_INV: [[f64; 4]; 4] = [
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, T, 1.0],
            [0.0, T, 2.0 * T, 1.0],
            [1.0, 1.0, 1.0, 1.0],
        ];
        const GRID: f64 = (1u64 << 40) as f64;
        let mut c = [[0.0f64; 4]; 4];
        for (i, row) in c.iter_mut().enumerate() {
            for (j, cij) in row.iter_mut().enumerate() {
                let mut acc = 0.0;
                for (k, bik) in BEZ_INV[i].iter().enumerate() {
                    acc += bik * self.m[k][j];
                }
                *cij = (acc * GRID).round() / GRID;
            }
        }
        c
    }
}

/// Direct evaluation `P(s,t) = S · Mu · G · Mvᵀ · Tᵀ` of a 16-point patch in
/// bases `(ub, vb)`, in f64 (Foley §11.3, Eq. 11.73ff). This is the reference the Bezier
/// conversion is tested against; renderers should convert once and use
/// [`BezierPatch`] instead.
pub fn eval_basis(cp: &[Vec3; 16], ub: &Basis, vb: &Basis, s: f64, t: f64) -> DVec3 {
    let sv = [s * s * s, s * s, s, 1.0];
    let tv = [t * t * t, t * t, t, 1.0];
    // Weights w_u[k] = (S · Mu)[k], w_v[l] = (T · Mv)[l].
    let mut wu = [0.0f64; 4];
    let mut wv = [0.0f64; 4];
    for k in 0..4 {
        for r in 0..4 {
            wu[k] += sv[r] * ub.m[r][k];
            wv[k] += tv[r] * vb.m[r][k];
        }
    }
    let mut p = DVec3::ZERO;
    for l in 0..4 {
        for k in 0..4 {
            p += cp[4 * l + k].as_dvec3() * (wu[k] * wv[l]);
        }
    }
    p
}

/// A bicubic Bezier patch: control points row-major, `cp[4*v + u]`
/// (`u` = s direction, columns; `v` = t direction, rows).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BezierPatch {
    pub cp: [Vec3; 16],
}

#[inline]
fn bern3(t: f32) -> [f32; 4] {
    let u = 1.0 - t;
    [u * u * u, 3.0 * u * u * t, 3.0 * u * t * t, t * t * t]
}

#[inline]
fn bern2(t: f32) -> [f32; 3] {
    let u = 1.0 - t;
    [u * u, 2.0 * u * t, t * t]
}

#[inline]
fn bern3_d(t: f64) -> [f64; 4] {
    let u = 1.0 - t;
    [u * u * u, 3.0 * u * u * t, 3.0 * u * t * t, t * t * t]
}

#[inline]
fn bern2_d(t: f64) -> [f64; 3] {
    let u = 1.0 - t;
    [u * u, 2.0 * u * t, t * t]
}

#[inline]
fn bern1_d(t: f64) -> [f64; 2] {
    [1.0 - t, t]
}

/// de Casteljau split of a cubic at 1/2. `(a + b) * 0.5` is commutative in
/// IEEE arithmetic, so splitting a curve and splitting its reversal give
/// bitwise-identical points: two patches that share an edge with opposite
/// orientation still produce the same edge pieces (no cracks from rounding).
#[inline]
pub fn split_curve(p: [Vec3; 4]) -> ([Vec3; 4], [Vec3; 4]) {
    let p01 = (p[0] + p[1]) * 0.5;
    let p12 = (p[1] + p[2]) * 0.5;
    let p23 = (p[2] + p[3]) * 0.5;
    let p012 = (p01 + p12) * 0.5;
    let p123 = (p12 + p23) * 0.5;
    let m = (p012 + p123) * 0.5;
    ([p[0], p01, p012, m], [m, p123, p23, p[3]])
}

/// [`BezierPatch::try_normal`] for one patch at many points: the control points
/// in f64 and the tangent-length floor, found once.
pub struct NormalFrame<'a> {
    patch: &'a BezierPatch,
    c: [DVec3; 16],
    floor: f64,
    degenerate: bool,
}

impl NormalFrame<'_> {
    /// [`BezierPatch::try_normal`] at `(s, t)`: the same steps and bits. The
    /// first step needs only the two tangents, so the second derivatives are
    /// computed only when it fails (at degenerate points: a collapsed row).
    pub fn try_normal(&self, s: f32, t: f32) -> Option<Vec3> {
        let (s, t) = (s as f64, t as f64);
        if self.degenerate {
            return None;
        }
        let floor = self.floor;
        const REL: f64 = 1e-9;

        let (ps, pt) = tangents_f64(&self.c, s, t);
        let (ls, lt) = (ps.length(), pt.length());
        if ls > floor && lt > floor {
            if let Some(n) = accept(ps.cross(pt), ls * lt, REL) {
                return Some(n);
            }
        }

        // `derivs_f64` makes the same `ps` and `pt` (the same sums in the same
        // order), so `ls` and `lt` stand.
        let d = self.patch.derivs_f64(s, t);
        // Direction into the patch. At the exact centre there is no boundary
        // to step away from; any direction is "inside", pick the diagonal.
        let mut dir = (0.5 - s, 0.5 - t);
        if dir.0.abs() + dir.1.abs() < 1e-9 {
            dir = (0.5, 0.5);
        }
        let ns = d.pss.cross(d.pt) + d.ps.cross(d.pst);
        let nt = d.pst.cross(d.pt) + d.ps.cross(d.ptt);
        let g = ns * dir.0 + nt * dir.1;
        let mag = (d.pss.length() * lt + ls * d.pst.length()) * dir.0.abs()
            + (d.pst.length() * lt + ls * d.ptt.length()) * dir.1.abs();
        if mag > floor * floor {
            if let Some(n) = accept(g, mag, 1e-6) {
                return Some(n);
            }
        }

        for h in [1e-4, 1e-3, 1e-2, 0.1, 0.5] {
            let (s2, t2) = (s + h * dir.0, t + h * dir.1);
            let d2 = self.patch.derivs_f64(s2, t2);
            let (l2s, l2t) = (d2.ps.length(), d2.pt.length());
            if l2s > floor && l2t > floor {
                if let Some(n) = accept(d2.ps.cross(d2.pt), l2s * l2t, 1e-6) {
                    return Some(n);
                }
            }
        }
        None
    }

    /// [`BezierPatch::normal`] at `(s, t)`.
    pub fn normal(&self, s: f32, t: f32) -> Vec3 {
        self.try_normal(s, t).unwrap_or(Vec3::Z)
    }
}

/// ∂P/∂s and ∂P/∂t of the net `c` (row-major, f64): the sums of
/// [`BezierPatch::derivs_f64`]'s first two, term for term in the same order, so
/// the same bits.
fn tangents_f64(c: &[DVec3; 16], s: f64, t: f64) -> (DVec3, DVec3) {
    let at = |i: usize, j: usize| c[4 * j + i];
    let (b3s, b3t) = (bern3_d(s), bern3_d(t));
    let (b2s, b2t) = (bern2_d(s), bern2_d(t));
    let (mut ps, mut pt) = (DVec3::ZERO, DVec3::ZERO);
    for j in 0..4 {
        for i in 0..3 {
            let ds = at(i + 1, j) - at(i, j);
            ps += ds * (b2s[i] * b3t[j]);
            let dt = at(j, i + 1) - at(j, i);
            pt += dt * (b3s[j] * b2t[i]);
        }
    }
    (ps * 3.0, pt * 3.0)
}

/// Derivatives of the surface in f64, used by [`BezierPatch::normal`].
struct Derivs {
    ps: DVec3,
    pt: DVec3,
    pss: DVec3,
    pst: DVec3,
    ptt: DVec3,
}

/// Returns `n` normalised if it is a trustworthy direction: its length must
/// exceed `rel` times `mag` (the product of the magnitudes of the vectors it
/// was computed from, i.e. the rounding-error scale of a cross product).
#[inline]
fn accept(n: DVec3, mag: f64, rel: f64) -> Option<Vec3> {
    let len = n.length();
    if len.is_finite() && len > 0.0 && len > rel * mag {
        Some((n / len).as_vec3())
    } else {
        None
    }
}

impl BezierPatch {
    /// Exact conversion of a 16-point patch in basis `(ub, vb)` to Bezier form:
    /// `G_bez = M_bez⁻¹ Mu G Mvᵀ M_bez⁻ᵀ` (Foley §11.3, Eq. 11.73ff),
    /// computed in f64 and rounded once to f32.
    pub fn from_basis(cp: &[Vec3; 16], ub: &Basis, vb: &Basis) -> BezierPatch {
        let mut g = [[DVec3::ZERO; 4]; 4];
        for (v, row) in cp.chunks_exact(4).enumerate() {
            for (u, p) in row.iter().enumerate() {
                g[u][v] = p.as_dvec3();
            }
        }
        convert_g(&g, &ub.to_bezier_matrix(), &vb.to_bezier_matrix())
    }

    /// Row `v` (a cubic in s) of the control net.
    #[inline]
    pub fn row(&self, v: usize) -> [Vec3; 4] {
        [
            self.cp[4 * v],
            self.cp[4 * v + 1],
            self.cp[4 * v + 2],
            self.cp[4 * v + 3],
        ]
    }

    /// Column `u` (a cubic in t) of the control net.
    #[inline]
    pub fn col(&self, u: usize) -> [Vec3; 4] {
        [self.cp[u], self.cp[4 + u], self.cp[8 + u], self.cp[12 + u]]
    }

    /// Surface point (tensor-product Bernstein form), as the offset from the first
    /// control point: `P₀₀ + Σ Bᵢ(s) Bⱼ(t) (Pᵢⱼ − P₀₀)`. Equal to the plain sum in
    /// exact arithmetic, but a coordinate all control points share (a
    /// fronto-parallel polygon's depth) comes out exactly, whatever (s, t) — so
    /// coplanar surfaces tie exactly and the tie rule decides, as in the triangle
    /// hiders (tests/stress_depth.rs).
    pub fn eval(&self, s: f32, t: f32) -> Vec3 {
        let bu = bern3(s);
        let bv = bern3(t);
        let c0 = self.cp[0];
        if let Some(c) = self.corner(s, t) {
            return c;
        }
        let mut p = Vec3::ZERO;
        for (j, bvj) in bv.iter().enumerate() {
            let r = &self.cp[4 * j..4 * j + 4];
            let row = (r[0] - c0) * bu[0]
                + (r[1] - c0) * bu[1]
                + (r[2] - c0) * bu[2]
                + (r[3] - c0) * bu[3];
            p += row * *bvj;
        }
        c0 + p
    }

    /// The control point at (s, t) if that is a corner of the domain (the offset
    /// form of [`eval`](Self::eval) is not exact there).
    #[inline]
    fn corner(&self, s: f32, t: f32) -> Option<Vec3> {
        let k = |x: f32| match x {
            0.0 => Some(0),
            1.0 => Some(3),
            _ => None,
        };
        Some(self.cp[4 * k(t)? + k(s)?])
    }

    /// `(P, ∂P/∂s, ∂P/∂t)`. Derivatives use the difference form
    /// `∂P/∂s = 3 Σ B²ᵢ(s) Bʲ(t) (P_{i+1,j} − P_{i,j})`, so a collapsed row
    /// (identical control points) yields an *exactly* zero tangent rather than
    /// rounding noise with a random direction.
    pub fn eval_derivs(&self, s: f32, t: f32) -> (Vec3, Vec3, Vec3) {
        let bu = bern3(s);
        let bv = bern3(t);
        let du = bern2(s);
        let dv = bern2(t);
        let c = &self.cp;
        let c0 = c[0];
        let mut p = Vec3::ZERO;
        let mut ps = Vec3::ZERO;
        let mut pt = Vec3::ZERO;
        for j in 0..4 {
            let mut row = Vec3::ZERO;
            let mut drow = Vec3::ZERO;
            for i in 0..4 {
                // The offset form of `eval`, bit for bit.
                row += (c[4 * j + i] - c0) * bu[i];
                if i < 3 {
                    drow += (c[4 * j + i + 1] - c[4 * j + i]) * du[i];
                }
            }
            p += row * bv[j];
            ps += drow * bv[j];
        }
        for i in 0..4 {
            let mut dcol = Vec3::ZERO;
            for j in 0..3 {
                dcol += (c[4 * (j + 1) + i] - c[4 * j + i]) * dv[j];
            }
            pt += dcol * bu[i];
        }
        (self.corner(s, t).unwrap_or(c0 + p), ps * 3.0, pt * 3.0)
    }

    /// First and second derivatives in f64 (difference form, see
    /// [`eval_derivs`](Self::eval_derivs)).
    fn derivs_f64(&self, s: f64, t: f64) -> Derivs {
        let c: [DVec3; 16] = self.cp.map(|p| p.as_dvec3());
        let at = |i: usize, j: usize| c[4 * j + i];
        let (b3s, b3t) = (bern3_d(s), bern3_d(t));
        let (b2s, b2t) = (bern2_d(s), bern2_d(t));
        let (b1s, b1t) = (bern1_d(s), bern1_d(t));
        let mut d = Derivs {
            ps: DVec3::ZERO,
            pt: DVec3::ZERO,
            pss: DVec3::ZERO,
            pst: DVec3::ZERO,
            ptt: DVec3::ZERO,
        };
        for j in 0..4 {
            for i in 0..3 {
                let ds = at(i + 1, j) - at(i, j);
                d.ps += ds * (b2s[i] * b3t[j]);
                let dt = at(j, i + 1) - at(j, i); // column j, step i
                d.pt += dt * (b3s[j] * b2t[i]);
            }
            for i in 0..2 {
                let dss = at(i + 2, j) - at(i + 1, j) * 2.0 + at(i, j);
                d.pss += dss * (b1s[i] * b3t[j]);
                let dtt = at(j, i + 2) - at(j, i + 1) * 2.0 + at(j, i);
                d.ptt += dtt * (b3s[j] * b1t[i]);
            }
        }
        for j in 0..3 {
            for i in 0..3 {
                let dst = at(i + 1, j + 1) - at(i, j + 1) - at(i + 1, j) + at(i, j);
                d.pst += dst * (b2s[i] * b2t[j]);
            }
        }
        d.ps *= 3.0;
        d.pt *= 3.0;
        d.pss *= 6.0;
        d.ptt *= 6.0;
        d.pst *= 9.0;
        d
    }

    /// Unit normal, or `None` when the patch has no tangent plane anywhere
    /// near `(s, t)` (zero-area patch: all control points on a line or a point).
    ///
    /// Orientation: `N = ∂P/∂s × ∂P/∂t` (right-hand rule on the coordinates as
    /// given). RenderMan orientation/handedness flips are the caller's business.
    /// For the Newell teapot data this points outward.
    ///
    /// Why the fallbacks: where a boundary row collapses to a point (teapot lid
    /// and bottom: row 0 is one vertex four times) `∂P/∂s ≡ 0` along `t = 0`
    /// and the cross product vanishes. The normal is still well defined as a
    /// limit from inside the patch. We take, in order:
    /// 1. `Ps × Pt` if both tangents are non-negligible and not parallel;
    /// 2. the first-order Taylor term of `N(s,t) = Ps × Pt` in the direction
    ///    `d` pointing into the patch (towards its centre):
    ///    `N(p + h d) ≈ h (d_s ∂N/∂s + d_t ∂N/∂t)` with
    ///    `∂N/∂s = Pss × Pt + Ps × Pst`, `∂N/∂t = Pst × Pt + Ps × Ptt`.
    ///    On a collapsed `t = 0` row this reduces to `Pst × Pt`, the exact
    ///    limit normal (the derivative of the neighbouring iso-curve);
    /// 3. `Ps × Pt` evaluated slightly inside, at growing distances, for
    ///    higher-order degeneracies (e.g. two collapsed rows meeting).
    ///
    /// Computed in f64 because near a degenerate edge both tangents are tiny
    /// and f32 cancellation would dominate the direction.
    pub fn try_normal(&self, s: f32, t: f32) -> Option<Vec3> {
        self.normal_frame().try_normal(s, t)
    }

    /// The per-patch part of [`try_normal`](Self::try_normal), for evaluating
    /// normals at several points of one patch (a flat piece's four corners).
    pub fn normal_frame(&self) -> NormalFrame<'_> {
        // Tangent lengths below this are indistinguishable from f32 rounding
        // of the control points (relative to the patch size and its distance
        // from the origin), so their direction is meaningless.
        let (lo, hi) = self.bound();
        let diag = (hi - lo).as_dvec3().length();
        let far = lo.abs().max(hi.abs()).max_element() as f64;
        // A plain loop, not `array::map` (whose closure was not inlined): a
        // frame is made for every quad a patch scan emits.
        let mut c = [DVec3::ZERO; 16];
        for (q, p) in c.iter_mut().zip(&self.cp) {
            *q = p.as_dvec3();
        }
        NormalFrame {
            patch: self,
            c,
            floor: 1e-6 * (diag + far),
            degenerate: !diag.is_finite() || diag <= 0.0,
        }
    }

    /// Unit surface normal `normalize(∂P/∂s × ∂P/∂t)` with the limit-normal
    /// fallbacks of [`try_normal`](Self::try_normal). Always finite and unit
    /// length: for a truly degenerate (zero-area) patch, which has no normal,
    /// it returns `+Z` so downstream `normalize`/dot products never see NaN;
    /// use `try_normal` to detect that case.
    pub fn normal(&self, s: f32, t: f32) -> Vec3 {
        self.try_normal(s, t).unwrap_or(Vec3::Z)
    }

    /// de Casteljau split at s = 1/2 into (left: s∈ \[0,½\], right: s∈ \[½,1\]).
    /// Each half is reparameterised to \[0,1\]. The shared column is bitwise
    /// identical in both halves.
    pub fn split_s(&self) -> (BezierPatch, BezierPatch) {
        let mut a = [Vec3::ZERO; 16];
        let mut b = [Vec3::ZERO; 16];
        for j in 0..4 {
            let (l, r) = split_curve(self.row(j));
            a[4 * j..4 * j + 4].copy_from_slice(&l);
            b[4 * j..4 * j + 4].copy_from_slice(&r);
        }
        (BezierPatch { cp: a }, BezierPatch { cp: b })
    }

    /// de Casteljau split at t = 1/2 into (bottom: t∈ \[0,½\], top: t∈ \[½,1\]).
    pub fn split_t(&self) -> (BezierPatch, BezierPatch) {
        let mut a = [Vec3::ZERO; 16];
        let mut b = [Vec3::ZERO; 16];
        for i in 0..4 {
            let (l, r) = split_curve(self.col(i));
            for j in 0..4 {
                a[4 * j + i] = l[j];
                b[4 * j + i] = r[j];
            }
        }
        (BezierPatch { cp: a }, BezierPatch { cp: b })
    }

    /// Transform the control points with `m.transform_point3` (affine part plus
    /// translation; no perspective divide). Bezier patches are affinely
    /// invariant, so this transforms the surface exactly for affine `m`. For a
    /// projective `m` the caller must divide by w itself (and the image of a
    /// polynomial patch is then rational; only the control net is mapped).
    pub fn transform(&self, m: &Mat4) -> BezierPatch {
        BezierPatch {
            cp: self.cp.map(|p| m.transform_point3(p)),
        }
    }

    /// The control points mapped by `m` in f64 and stored relative to `origin`
    /// (`m·p − origin`, rounded to f32 once; see `TriangleMesh::transform_about`).
    pub fn transform_about(&self, m: &glam::DMat4, origin: glam::DVec3) -> BezierPatch {
        // A plain loop: `array::map` of this closure was not inlined (every
        // patch of a file and of a Reyes strip goes through here).
        let mut cp = [Vec3::ZERO; 16];
        for (q, p) in cp.iter_mut().zip(&self.cp) {
            *q = (m.transform_point3(p.as_dvec3()) - origin).as_vec3();
        }
        BezierPatch { cp }
    }

    /// Axis-aligned bound of the control hull. By the convex-hull property of
    /// Bernstein polynomials (Foley §11.2) the surface lies inside it.
    pub fn bound(&self) -> (Vec3, Vec3) {
        let mut lo = self.cp[0];
        let mut hi = self.cp[0];
        for p in &self.cp[1..] {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        (lo, hi)
    }
}

/// `G_bez = Cu · G · Cvᵀ` with `g[u][v]`, done as two passes (first u, then v)
/// in a fixed order. Why the fixed order matters: for adjacent mesh patches the
/// zero coefficients of `Cu`/`Cv` make the shared edge a sum of the *same*
/// products in the *same* order (adding exact zeros), hence bitwise-identical
/// edges. [`patch_mesh`] relies on this.
pub(crate) fn convert_g(
    g: &[[DVec3; 4]; 4],
    cu: &[[f64; 4]; 4],
    cv: &[[f64; 4]; 4],
) -> BezierPatch {
    // h[i][l] = Σ_k cu[i][k] g[k][l]
    let mut h = [[DVec3::ZERO; 4]; 4];
    for i in 0..4 {
        for l in 0..4 {
            let mut acc = DVec3::ZERO;
            for k in 0..4 {
                acc += g[k][l] * cu[i][k];
            }
            h[i][l] = acc;
        }
    }
    let mut cp = [Vec3::ZERO; 16];
    for j in 0..4 {
        for i in 0..4 {
            let mut acc = DVec3::ZERO;
            for l in 0..4 {
                acc += h[i][l] * cv[j][l];
            }
            cp[4 * j + i] = acc.as_vec3();
        }
    }
    BezierPatch { cp }
}

/// Which parametric directions of a projected patch are flat enough.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Flatness {
    pub s_flat: bool,
    pub t_flat: bool,
}

impl Flatness {
    #[inline]
    pub fn both(&self) -> bool {
        self.s_flat && self.t_flat
    }
}

/// Largest distance of a cubic's interior control points from the *uniform*
/// linear interpolation of its ends, i.e. from where they would be if the
/// curve were the straight, uniformly parameterised chord.
#[inline]
fn linear_dev_sq(p0: Vec2, p1: Vec2, p2: Vec2, p3: Vec2) -> f32 {
    // (2a + b) / 3 rather than a + (b - a) * (1/3): correctly rounded for
    // integer coordinates, so exactly bilinear nets test exactly flat.
    let q1 = (p0 * 2.0 + p3) / 3.0;
    let q2 = (p0 + p3 * 2.0) / 3.0;
    (p1 - q1).length_squared().max((p2 - q2).length_squared())
}

/// Flatness errors `(e_s, e_t)` in pixels: `e_s` is the largest deviation of
/// any row's interior control points from their uniform positions on the row's
/// chord, `e_t` the same for columns. See [`flatness_2d`].
pub fn flatness_error_2d(cp: &[Vec2; 16]) -> (f32, f32) {
    let mut es = 0.0f32;
    let mut et = 0.0f32;
    for k in 0..4 {
        es = es.max(linear_dev_sq(
            cp[4 * k],
            cp[4 * k + 1],
            cp[4 * k + 2],
            cp[4 * k + 3],
        ));
        et = et.max(linear_dev_sq(cp[k], cp[4 + k], cp[8 + k], cp[12 + k]));
    }
    (es.sqrt(), et.sqrt())
}

/// Screen-space flatness for Lane–Carpenter subdivision (Lane, Carpenter,
/// Whitted & Blinn, "Scan line methods for displaying parametrically defined
/// surfaces", CACM 23(1), 1980; Foley §15.9): given the 16 control points
/// already projected to raster coordinates, report which directions fail
/// tolerance `tol` (pixels).
///
/// Criterion (slightly stronger than "boundary control points near their
/// chords, interior ones near the bilinear surface at 1/3, 2/3", and it
/// implies that one): with `e_s`, `e_t` from [`flatness_error_2d`],
/// `s_flat ⇔ e_s ≤ tol/2`, `t_flat ⇔ e_t ≤ tol/2`. Why this form:
/// * Soundness. Let `b_ij` be the bilinear quad of the corners at `(i/3, j/3)`
///   (its exact Bezier net, by linear precision). Each control point satisfies
///   `|P_ij − b_ij| ≤ e_s + e_t` (row deviation, plus the deviation of the two
///   boundary columns it interpolates between), and
///   `P(s,t) − Q(s,t) = Σ Bᵢ(s)Bⱼ(t)(P_ij − b_ij)` is a convex combination, so
///   both flat ⇒ `|P(s,t) − Q(s,t)| ≤ tol` *pointwise*, for every `(s,t)`.
///   (A chord-distance test on the boundary ignores the tangential position of
///   boundary control points, so it cannot bound the pointwise error.)
/// * Direction. Splitting in s shrinks `e_s` by at least 3/4 per split
///   (second differences quarter under de Casteljau halving) and never grows
///   `e_t` (the children's columns are convex combinations of the parent's, and
///   the deviation is linear in them); symmetrically for t. So splitting only
///   the failing direction always terminates.
pub fn flatness_2d(cp: &[Vec2; 16], tol: f32) -> Flatness {
    let (es, et) = flatness_error_2d(cp);
    let half = 0.5 * tol;
    Flatness {
        s_flat: es <= half,
        t_flat: et <= half,
    }
}

/// Squared distance from `p` to the segment `a–b` (handles `a == b`).
#[inline]
fn seg_dist_sq(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let len2 = ab.length_squared();
    let h = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * h)).length_squared()
}

/// Whether a projected boundary cubic lies within `tol` pixels of its chord:
/// both interior control points within `tol` of the chord *segment*, which by
/// the convex-hull property bounds the whole curve (the tol-neighbourhood of a
/// segment is convex). This is a geometric test (parameterisation ignored),
/// which is what crack prevention needs.
///
/// The answer is independent of the curve's direction, bit for bit (the points
/// are put in a canonical order first), so two patches sharing an edge with
/// opposite orientation always agree.
pub fn curve_flat_2d(p: [Vec2; 4], tol: f32) -> bool {
    let rev = (p[3].x, p[3].y) < (p[0].x, p[0].y)
        || ((p[3].x, p[3].y) == (p[0].x, p[0].y) && (p[2].x, p[2].y) < (p[1].x, p[1].y));
    let [a, p1, p2, b] = if rev { [p[3], p[2], p[1], p[0]] } else { p };
    let t2 = tol * tol;
    seg_dist_sq(p1, a, b) <= t2 && seg_dist_sq(p2, a, b) <= t2
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;
    use proptest::prelude::*;

    /// Small deterministic generator (xorshift64*), so failures reproduce.
    struct Rng(u64);
    impl Rng {
        fn next_f64(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f32, hi: f32) -> f32 {
            lo + (hi - lo) * self.next_f64() as f32
        }
        fn vec3(&mut self, lo: f32, hi: f32) -> Vec3 {
            Vec3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
        }
        fn cps(&mut self) -> [Vec3; 16] {
            std::array::from_fn(|_| self.vec3(-10.0, 10.0))
        }
    }

    fn bbox_size(cp: &[Vec3]) -> f32 {
        let mut lo = cp[0];
        let mut hi = cp[0];
        for p in cp {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        (hi - lo).length()
    }

    fn custom_basis() -> Basis {
        // Deliberately asymmetric, not a standard spline; any matrix must work.
        Basis::custom(
            [
                [0.3, -1.2, 2.5, 0.1],
                [-0.7, 0.4, 1.1, -2.0],
                [1.5, 0.25, -0.5, 0.9],
                [0.2, 0.6, 0.1, 0.1],
            ],
            1,
        )
    }

    #[test]
    fn each_basis_converts_exactly_to_bezier() {
        let bases = [
            ("bezier", Basis::BEZIER),
            ("b-spline", Basis::BSPLINE),
            ("catmull-rom", Basis::CATMULL_ROM),
            ("hermite", Basis::HERMITE),
            ("power", Basis::POWER),
            ("custom", custom_basis()),
        ];
        let mut rng = Rng(0x1234_5678_9abc_def1);
        // Same basis both ways, and every mixed pair (u and v are independent).
        for (un, ub) in &bases {
            for (vn, vb) in &bases {
                for _ in 0..3 {
                    let cp = rng.cps();
                    let bez = BezierPatch::from_basis(&cp, ub, vb);
                    let size = bbox_size(&cp) as f64;
                    let mut worst = 0.0f64;
                    for a in 0..=10 {
                        for b in 0..=10 {
                            let (s, t) = (a as f64 / 10.0, b as f64 / 10.0);
                            let want = eval_basis(&cp, ub, vb, s, t);
                            let got = bez.eval(s as f32, t as f32).as_dvec3();
                            worst = worst.max((want - got).length() / size);
                        }
                    }
                    assert!(worst <= 1e-5, "{un} x {vn}: relative error {worst:e}");
                }
            }
        }
    }

    #[test]
    fn bezier_conversion_is_identity_and_names_resolve() {
        let c = Basis::BEZIER.to_bezier_matrix();
        for (i, row) in c.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert_eq!(*v, if i == j { 1.0 } else { 0.0 });
            }
        }
        let cp = Rng(7).cps();
        assert_eq!(
            BezierPatch::from_basis(&cp, &Basis::BEZIER, &Basis::BEZIER).cp,
            cp
        );
        assert_eq!(Basis::by_name("bezier"), Some(Basis::BEZIER));
        assert_eq!(Basis::by_name("b-spline"), Some(Basis::BSPLINE));
        assert_eq!(Basis::by_name("BSpline"), Some(Basis::BSPLINE));
        assert_eq!(Basis::by_name("catmull-rom"), Some(Basis::CATMULL_ROM));
        assert_eq!(Basis::by_name("catmullrom"), Some(Basis::CATMULL_ROM));
        assert_eq!(Basis::by_name("hermite"), Some(Basis::HERMITE));
        assert_eq!(Basis::by_name("power"), Some(Basis::POWER));
        assert_eq!(Basis::by_name("nurbs"), None);
        assert_eq!(Basis::BEZIER.step, 3);
        assert_eq!(Basis::BSPLINE.step, 1);
        assert_eq!(Basis::CATMULL_ROM.step, 1);
        assert_eq!(Basis::HERMITE.step, 2);
    }

    #[test]
    fn standard_bases_interpolate_as_specified() {
        // Known end conditions pin the matrices down independently of the
        // conversion code: B-spline starts at (P0+4P1+P2)/6, Catmull-Rom at
        // P1, Hermite at P1 with tangent R1 (RenderMan's (P1,R1,P2,R2) order).
        let g = [1.0, 5.0, -2.0, 7.0];
        let curve = |b: &Basis, s: f64| -> f64 {
            let sv = [s * s * s, s * s, s, 1.0];
            (0..4)
                .map(|k| (0..4).map(|r| sv[r] * b.m[r][k]).sum::<f64>() * g[k])
                .sum()
        };
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(curve(&Basis::BSPLINE, 0.0), (1.0 + 20.0 - 2.0) / 6.0));
        assert!(close(curve(&Basis::BSPLINE, 1.0), (5.0 - 8.0 + 7.0) / 6.0));
        assert!(close(curve(&Basis::CATMULL_ROM, 0.0), 5.0));
        assert!(close(curve(&Basis::CATMULL_ROM, 1.0), -2.0));
        assert!(close(curve(&Basis::HERMITE, 0.0), 1.0));
        assert!(close(curve(&Basis::HERMITE, 1.0), -2.0));
        let h = 1e-6;
        let d0 = (curve(&Basis::HERMITE, h) - curve(&Basis::HERMITE, 0.0)) / h;
        assert!((d0 - 5.0).abs() < 1e-4, "hermite start tangent {d0}");
    }

    /// The separable lattice evaluators give the bits of `eval` and `eval_derivs`
    /// at every lattice point: general nets, a collapsed row (a pole) and a flat
    /// net (a zero coordinate everywhere, where signed zeros could differ).
    #[test]
    fn lattice_is_bitwise_eval() {
        let bits = |v: Vec3| v.to_array().map(f32::to_bits);
        let mut nets: Vec<[Vec3; 16]> = (0..6)
            .map(|n| {
                std::array::from_fn(|k| {
                    let f = (k + 17 * n) as f32;
                    Vec3::new(
                        (f * 0.37).sin() * 3.1,
                        (f * 1.7).cos() - 0.2,
                        -4.0 - (f * 0.91).sin() * 1e-3 * n as f32,
                    )
                })
            })
            .collect();
        let mut pole = nets[1];
        for k in 0..4 {
            pole[k] = pole[0];
        }
        nets.push(pole);
        nets.push(std::array::from_fn(|k| {
            Vec3::new((k % 4) as f32 - 1.5, (k / 4) as f32 * -0.5, 0.0)
        }));
        let (mut lp, mut lt) = (LatticePoints::default(), LatticeTangents::default());
        for cp in nets {
            let patch = BezierPatch { cp };
            for (nu, nv) in [(1, 1), (2, 7), (13, 17), (16, 16), (3, 64)] {
                lp.prepare(&patch, nu, nv);
                lt.prepare(&patch, nu, nv);
                for j in 0..=nv {
                    for i in 0..=nu {
                        let (s, t) = (lattice_param(i, nu), lattice_param(j, nv));
                        let (_, ps, pt) = patch.eval_derivs(s, t);
                        let (ls, lt_) = lt.tangents(i, j);
                        assert_eq!(bits(lp.point(i, j)), bits(patch.eval(s, t)), "{s} {t}");
                        assert_eq!((bits(ls), bits(lt_)), (bits(ps), bits(pt)), "{s} {t}");
                    }
                }
            }
        }
    }

    #[test]
    fn eval_derivs_match_finite_differences() {
        let p = BezierPatch { cp: Rng(99).cps() };
        let h = 1e-3f32;
        for &(s, t) in &[(0.2f32, 0.7f32), (0.5, 0.5), (0.9, 0.1)] {
            let (pp, ps, pt) = p.eval_derivs(s, t);
            assert!((pp - p.eval(s, t)).length() < 1e-4);
            let fs = (p.eval(s + h, t) - p.eval(s - h, t)) / (2.0 * h);
            let ft = (p.eval(s, t + h) - p.eval(s, t - h)) / (2.0 * h);
            assert!(
                (ps - fs).length() < 1e-2 * ps.length().max(1.0),
                "{ps} {fs}"
            );
            assert!(
                (pt - ft).length() < 1e-2 * pt.length().max(1.0),
                "{pt} {ft}"
            );
        }
    }

    #[test]
    fn split_halves_match_original() {
        let mut rng = Rng(42);
        for _ in 0..5 {
            let p = BezierPatch { cp: rng.cps() };
            let tol = 1e-5 * bbox_size(&p.cp);
            let (l, r) = p.split_s();
            let (b, t) = p.split_t();
            for a in 0..=10 {
                for c in 0..=10 {
                    let (u, v) = (a as f32 / 10.0, c as f32 / 10.0);
                    assert!((l.eval(u, v) - p.eval(0.5 * u, v)).length() <= tol);
                    assert!((r.eval(u, v) - p.eval(0.5 + 0.5 * u, v)).length() <= tol);
                    assert!((b.eval(u, v) - p.eval(u, 0.5 * v)).length() <= tol);
                    assert!((t.eval(u, v) - p.eval(u, 0.5 + 0.5 * v)).length() <= tol);
                }
            }
            // Shared edges bitwise identical.
            assert_eq!(l.col(3), r.col(0));
            assert_eq!(b.row(3), t.row(0));
            // Reversal symmetry of the split (crack safety).
            let rev = BezierPatch {
                cp: std::array::from_fn(|k| p.cp[4 * (k / 4) + 3 - k % 4]),
            };
            let (rl, rr) = rev.split_s();
            assert_eq!(rl.col(3), r.col(0));
            assert_eq!(rr.col(0), l.col(3));
        }
    }

    #[test]
    fn transform_and_bound() {
        let p = BezierPatch { cp: Rng(5).cps() };
        let m = Mat4::from_scale_rotation_translation(
            Vec3::new(2.0, 0.5, 1.5),
            glam::Quat::from_rotation_y(0.7),
            Vec3::new(3.0, -1.0, 4.0),
        );
        let q = p.transform(&m);
        let (lo, hi) = q.bound();
        for a in 0..=8 {
            for c in 0..=8 {
                let (u, v) = (a as f32 / 8.0, c as f32 / 8.0);
                let want = m.transform_point3(p.eval(u, v));
                let got = q.eval(u, v);
                assert!((want - got).length() < 1e-4, "{want} {got}");
                assert!(got.cmpge(lo - 1e-5).all() && got.cmple(hi + 1e-5).all());
            }
        }
    }

    // ---- Normals -------------------------------------------------------

    /// Newell teapot (teaset file `teapot`), patch 29 of 32: the bottom.
    /// Row 0 is vertex 270 = (0,0,0) four times (the collapsed centre);
    /// rows 1..3 are vertices 279-282, 275-278, 271-274. Data is z-up.
    fn teapot_patch_29() -> BezierPatch {
        let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        BezierPatch {
            cp: [
                v(0.0, 0.0, 0.0),
                v(0.0, 0.0, 0.0),
                v(0.0, 0.0, 0.0),
                v(0.0, 0.0, 0.0),
                v(1.425, 0.0, 0.0),
                v(1.425, 0.798, 0.0),
                v(0.798, 1.425, 0.0),
                v(0.0, 1.425, 0.0),
                v(1.5, 0.0, 0.075),
                v(1.5, 0.84, 0.075),
                v(0.84, 1.5, 0.075),
                v(0.0, 1.5, 0.075),
                v(1.5, 0.0, 0.15),
                v(1.5, 0.84, 0.15),
                v(0.84, 1.5, 0.15),
                v(0.0, 1.5, 0.15),
            ],
        }
    }

    /// Newell teapot patch 21 of 32: the top of the lid knob. Row 0 is vertex
    /// 204 = (0,0,3.15) four times, and row 2 is also collapsed (vertex 211),
    /// which stresses the second-derivative fallback.
    fn teapot_patch_21() -> BezierPatch {
        let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        let apex = v(0.0, 0.0, 3.15);
        let mid = v(0.0, 0.0, 2.85);
        BezierPatch {
            cp: [
                apex,
                apex,
                apex,
                apex,
                v(0.8, 0.0, 3.15),
                v(0.8, -0.45, 3.15),
                v(0.45, -0.8, 3.15),
                v(0.0, -0.8, 3.15),
                mid,
                mid,
                mid,
                mid,
                v(0.2, 0.0, 2.7),
                v(0.2, -0.112, 2.7),
                v(0.112, -0.2, 2.7),
                v(0.0, -0.2, 2.7),
            ],
        }
    }

    fn assert_unit(n: Vec3, what: &str) {
        assert!(n.is_finite(), "{what}: non-finite normal {n}");
        assert!(
            (n.length() - 1.0).abs() < 1e-5,
            "{what}: |n| = {}",
            n.length()
        );
    }

    #[test]
    fn teapot_degenerate_patch_normals_point_outward() {
        for (name, p, outward) in [
            ("bottom (29)", teapot_patch_29(), -Vec3::Z),
            ("lid knob (21)", teapot_patch_21(), Vec3::Z),
        ] {
            // At the collapsed corner row the raw cross product is exactly 0...
            let (_, ps, pt) = p.eval_derivs(0.3, 0.0);
            assert_eq!(ps, Vec3::ZERO, "{name}: test premise");
            assert!(pt.length() > 0.1);
            // ...yet the normal is the limit normal: the apex is flat (row 1 is
            // coplanar with the apex), so it is exactly the axis.
            for a in 0..=20 {
                let s = a as f32 / 20.0;
                let n = p.normal(s, 0.0);
                assert_unit(n, name);
                assert!(n.dot(outward) > 0.9999, "{name}: s={s} n={n}");
                // Continuous with the interior.
                let inside = p.normal(s, 1e-3);
                assert!(n.dot(inside) > 0.999, "{name}: {n} vs {inside}");
            }
            // Everywhere else: finite, unit, and agreeing with the raw cross
            // product wherever that is well defined.
            for a in 0..=10 {
                for b in 0..=10 {
                    let (s, t) = (a as f32 / 10.0, b as f32 / 10.0);
                    let n = p.normal(s, t);
                    assert_unit(n, name);
                    let (_, ps, pt) = p.eval_derivs(s, t);
                    let c = ps.cross(pt);
                    if c.length() > 1e-3 {
                        assert!(n.dot(c.normalize()) > 0.9999, "{name} ({s},{t})");
                    }
                }
            }
        }
    }

    #[test]
    fn collapsed_column_and_far_row_are_handled_too() {
        // Transposing swaps s and t, so the collapsed row becomes column 0 and
        // the orientation flips; mirroring rows puts the apex at t = 1.
        let p = teapot_patch_29();
        let tr = BezierPatch {
            cp: std::array::from_fn(|k| p.cp[4 * (k % 4) + k / 4]),
        };
        let fl = BezierPatch {
            cp: std::array::from_fn(|k| p.cp[4 * (3 - k / 4) + k % 4]),
        };
        for a in 0..=10 {
            let x = a as f32 / 10.0;
            let n = tr.normal(0.0, x);
            assert_unit(n, "transposed");
            assert!(n.dot(Vec3::Z) > 0.9999, "transposed: {n}");
            let n = fl.normal(x, 1.0);
            assert_unit(n, "flipped");
            assert!(n.dot(Vec3::Z) > 0.9999, "flipped: {n}");
        }
    }

    /// A ruled "cone" cap P(s,t) = A + t (C(s) − A): apex A, base curve C
    /// (a cubic quarter-circle approximation, lowered by the cone height).
    /// Analytically N(s,t) = t C'(s) × (C(s) − A), so the limit normal at the
    /// apex along the generator through C(s) is normalize(C'(s) × (C(s) − A)),
    /// which depends on s: the apex is a genuine cone point.
    #[test]
    fn synthetic_cone_apex_normal_matches_analytic_limit() {
        let apex = Vec3::new(0.0, 0.0, 2.0);
        let k = 0.552_284_8f32;
        // Clockwise seen from +z so that ∂P/∂s × ∂P/∂t points outward, as for
        // the teapot (the analytic check below is orientation-exact anyway).
        let base = [
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(k, 1.0, 0.0),
            Vec3::new(1.0, k, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
        ];
        let cp: [Vec3; 16] = std::array::from_fn(|idx| {
            let (i, j) = (idx % 4, idx / 4);
            apex + (base[i] - apex) * (j as f32 / 3.0)
        });
        let p = BezierPatch { cp };
        let bez = |s: f64| -> (DVec3, DVec3) {
            let b = base.map(|v| v.as_dvec3());
            let u = 1.0 - s;
            let c = b[0] * (u * u * u)
                + b[1] * (3.0 * u * u * s)
                + b[2] * (3.0 * u * s * s)
                + b[3] * (s * s * s);
            let d =
                ((b[1] - b[0]) * (u * u) + (b[2] - b[1]) * (2.0 * u * s) + (b[3] - b[2]) * (s * s))
                    * 3.0;
            (c, d)
        };
        for a in 0..=10 {
            let s = a as f32 / 10.0;
            let (c, dc) = bez(s as f64);
            let want = dc.cross(c - apex.as_dvec3()).normalize().as_vec3();
            let n = p.normal(s, 0.0);
            assert_unit(n, "cone");
            assert!(n.dot(want) > 0.99999, "s={s}: {n} vs {want}");
            // Outward (away from the axis, upward).
            assert!(n.z > 0.0 && n.truncate().dot(c.truncate().as_vec2()) > 0.0);
        }
    }

    #[test]
    fn truly_degenerate_patch_has_no_normal_but_stays_finite() {
        let point = BezierPatch {
            cp: [Vec3::ONE; 16],
        };
        assert_eq!(point.try_normal(0.5, 0.5), None);
        assert_eq!(point.normal(0.5, 0.5), Vec3::Z);
        let line = BezierPatch {
            cp: std::array::from_fn(|k| Vec3::new(k as f32, 2.0 * k as f32, 0.0)),
        };
        for &(s, t) in &[(0.0, 0.0), (0.5, 0.5), (1.0, 0.3)] {
            assert_eq!(line.try_normal(s, t), None);
            assert_unit(line.normal(s, t), "line");
        }
        // A flat, non-degenerate patch is never rejected, even at its centre.
        let flat = BezierPatch {
            cp: std::array::from_fn(|k| Vec3::new((k % 4) as f32, (k / 4) as f32, 0.0)),
        };
        assert_eq!(flat.try_normal(0.5, 0.5), Some(Vec3::Z));
    }

    // ---- Flatness ------------------------------------------------------

    fn eval2(cp: &[Vec2; 16], s: f64, t: f64) -> DVec2 {
        let bs = bern3_d(s);
        let bt = bern3_d(t);
        let mut p = DVec2::ZERO;
        for j in 0..4 {
            for i in 0..4 {
                p += cp[4 * j + i].as_dvec2() * (bs[i] * bt[j]);
            }
        }
        p
    }

    /// Max pointwise distance between the patch and the bilinear quad of its
    /// corners, by dense sampling (pointwise ≥ distance to the quad as a set).
    fn bilinear_error(cp: &[Vec2; 16]) -> f64 {
        let c = [cp[0], cp[3], cp[12], cp[15]].map(|p| p.as_dvec2());
        let mut worst = 0.0f64;
        for a in 0..=32 {
            for b in 0..=32 {
                let (s, t) = (a as f64 / 32.0, b as f64 / 32.0);
                let q =
                    (c[0] * (1.0 - s) + c[1] * s) * (1.0 - t) + (c[2] * (1.0 - s) + c[3] * s) * t;
                worst = worst.max((eval2(cp, s, t) - q).length());
            }
        }
        worst
    }

    fn split2_s(cp: &[Vec2; 16]) -> ([Vec2; 16], [Vec2; 16]) {
        let p = BezierPatch {
            cp: cp.map(|v| v.extend(0.0)),
        };
        let (a, b) = p.split_s();
        (a.cp.map(|v| v.truncate()), b.cp.map(|v| v.truncate()))
    }

    fn split2_t(cp: &[Vec2; 16]) -> ([Vec2; 16], [Vec2; 16]) {
        let p = BezierPatch {
            cp: cp.map(|v| v.extend(0.0)),
        };
        let (a, b) = p.split_t();
        (a.cp.map(|v| v.truncate()), b.cp.map(|v| v.truncate()))
    }

    #[test]
    fn planar_bilinear_patch_is_flat_at_any_tol() {
        // Exact Bezier net of a (non-parallelogram) bilinear quad with integer
        // corners that are multiples of 9, so every net point is an integer.
        let c = [
            Vec2::new(0.0, 0.0),
            Vec2::new(900.0, 90.0),
            Vec2::new(-90.0, 630.0),
            Vec2::new(1080.0, 810.0),
        ];
        let cp: [Vec2; 16] = std::array::from_fn(|k| {
            let (i, j) = ((k % 4) as f32, (k / 4) as f32);
            let (a, b) = (c[0] * (3.0 - i) + c[1] * i, c[2] * (3.0 - i) + c[3] * i);
            (a * (3.0 - j) + b * j) / 9.0
        });
        for tol in [0.0, 1e-3, 0.5, 1.0, 1e6] {
            assert!(flatness_2d(&cp, tol).both(), "tol {tol}");
        }
        // And a generic planar-grid net (non-integer): flat down to rounding.
        let off = Vec2::new(123.456, 78.9);
        let cp2 = cp.map(|p| p * 0.37 + off);
        assert!(flatness_2d(&cp2, 1e-3).both());
        for k in 0..4 {
            assert!(curve_flat_2d(
                [cp[k], cp[4 + k], cp[8 + k], cp[12 + k]],
                0.0
            ));
        }
    }

    #[test]
    fn curvature_in_one_direction_fails_only_that_direction() {
        // Rows bulge by 60 px (curved in s); columns are straight and uniform.
        let cp: [Vec2; 16] = std::array::from_fn(|k| {
            let (i, j) = (k % 4, k / 4);
            let bulge = if i == 1 || i == 2 { 60.0 } else { 0.0 };
            Vec2::new(100.0 * i as f32, 40.0 * j as f32 + bulge)
        });
        let f = flatness_2d(&cp, 0.5);
        assert_eq!(
            f,
            Flatness {
                s_flat: false,
                t_flat: true
            }
        );
        assert!(!curve_flat_2d([cp[0], cp[1], cp[2], cp[3]], 0.5));
        assert!(curve_flat_2d([cp[0], cp[4], cp[8], cp[12]], 0.5));
        // Transposed net: now t fails and s is flat.
        let tr: [Vec2; 16] = std::array::from_fn(|k| cp[4 * (k % 4) + k / 4]);
        assert_eq!(
            flatness_2d(&tr, 0.5),
            Flatness {
                s_flat: true,
                t_flat: false
            }
        );
        // A generous tolerance accepts it.
        assert!(flatness_2d(&cp, 2.0 * 60.0 + 1e-3).both());
    }

    #[test]
    fn curve_flat_is_symmetric_and_geometric() {
        let p = [
            Vec2::new(0.0, 0.0),
            Vec2::new(10.0, 0.4),
            Vec2::new(90.0, -0.4),
            Vec2::new(100.0, 0.0),
        ];
        assert!(curve_flat_2d(p, 0.5));
        assert!(!curve_flat_2d(p, 0.3));
        let r = [p[3], p[2], p[1], p[0]];
        for tol in [0.3, 0.4, 0.400001, 0.5] {
            assert_eq!(curve_flat_2d(p, tol), curve_flat_2d(r, tol));
        }
        // Interior point beyond the endpoint is measured to the segment, not the line.
        let over = [
            Vec2::ZERO,
            Vec2::new(-5.0, 0.0),
            Vec2::new(5.0, 0.0),
            Vec2::new(10.0, 0.0),
        ];
        assert!(!curve_flat_2d(over, 1.0));
        // Closed chord (coincident ends).
        let loop_ = [
            Vec2::ZERO,
            Vec2::new(0.2, 0.0),
            Vec2::new(0.0, 0.2),
            Vec2::ZERO,
        ];
        assert!(curve_flat_2d(loop_, 0.25));
        assert!(!curve_flat_2d(loop_, 0.1));
    }

    fn random_net(rng: &mut Rng, size: f32) -> [Vec2; 16] {
        std::array::from_fn(|_| Vec2::new(rng.range(0.0, size), rng.range(0.0, size)))
    }

    /// Split only failing directions until flat; check each leaf against the
    /// dense-sampled bilinear error. Returns the number of leaves.
    fn subdivide_check(cp: &[Vec2; 16], tol: f32, depth: u32) -> usize {
        assert!(depth < 40, "subdivision did not terminate");
        let f = flatness_2d(cp, tol);
        let (es, et) = flatness_error_2d(cp);
        if f.both() {
            let err = bilinear_error(cp);
            assert!(
                err <= tol as f64 * (1.0 + 1e-4) + 1e-4,
                "leaf error {err} > tol {tol}"
            );
            for e in 0..4 {
                let edge = match e {
                    0 => [cp[0], cp[1], cp[2], cp[3]],
                    1 => [cp[12], cp[13], cp[14], cp[15]],
                    2 => [cp[0], cp[4], cp[8], cp[12]],
                    _ => [cp[3], cp[7], cp[11], cp[15]],
                };
                assert!(curve_flat_2d(edge, tol));
            }
            return 1;
        }
        let eps = 1e-4 * (1.0 + es.max(et));
        let mut n = 0;
        if !f.s_flat {
            let (a, b) = split2_s(cp);
            for h in [a, b] {
                let (hs, ht) = flatness_error_2d(&h);
                assert!(
                    hs <= 0.75 * es + eps,
                    "s error did not shrink: {es} -> {hs}"
                );
                assert!(ht <= et + eps, "t error grew under s split: {et} -> {ht}");
                n += subdivide_check(&h, tol, depth + 1);
            }
        } else {
            let (a, b) = split2_t(cp);
            for h in [a, b] {
                let (hs, ht) = flatness_error_2d(&h);
                assert!(
                    ht <= 0.75 * et + eps,
                    "t error did not shrink: {et} -> {ht}"
                );
                assert!(hs <= es + eps, "s error grew under t split: {es} -> {hs}");
                n += subdivide_check(&h, tol, depth + 1);
            }
        }
        n
    }

    #[test]
    fn repeated_splitting_makes_every_piece_flat() {
        let mut rng = Rng(2024);
        for _ in 0..4 {
            let cp = random_net(&mut rng, 400.0);
            let leaves = subdivide_check(&cp, 1.0, 0);
            assert!(leaves > 1);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

        /// Soundness: whenever both directions pass, the dense-sampled surface
        /// is within tol of the bilinear quad of its corners. Nets are a random
        /// bilinear quad plus perturbations of the order of tol, so both
        /// outcomes occur often.
        #[test]
        fn flat_verdict_bounds_distance_to_bilinear_quad(
            corners in prop::array::uniform4((0.0f32..500.0, 0.0f32..500.0)),
            noise in prop::array::uniform16((-1.0f32..1.0, -1.0f32..1.0)),
            amp in 0.0f32..1.5,
            tol in 0.1f32..4.0,
        ) {
            let c = corners.map(|(x, y)| Vec2::new(x, y));
            let cp: [Vec2; 16] = std::array::from_fn(|k| {
                let (i, j) = ((k % 4) as f32 / 3.0, (k / 4) as f32 / 3.0);
                let base = (c[0] * (1.0 - i) + c[1] * i) * (1.0 - j) + (c[2] * (1.0 - i) + c[3] * i) * j;
                let corner = matches!(k, 0 | 3 | 12 | 15);
                let (nx, ny) = noise[k];
                if corner { base } else { base + Vec2::new(nx, ny) * (amp * tol) }
            });
            if flatness_2d(&cp, tol).both() {
                let err = bilinear_error(&cp);
                prop_assert!(err <= tol as f64 * (1.0 + 1e-4) + 1e-3, "err {} tol {}", err, tol);
            }
        }

        /// Same property when boundary control points slide *along* their
        /// (straight) edges: the edges stay on their chords, yet the surface
        /// moves away from the bilinear quad pointwise. A chord-distance-only
        /// boundary test would call these flat and fail here.
        #[test]
        fn flat_verdict_bounds_distance_with_tangential_boundary_slide(
            corners in prop::array::uniform4((0.0f32..500.0, 0.0f32..500.0)),
            slide in prop::array::uniform8(-2.0f32..2.0),
            tol in 0.1f32..4.0,
        ) {
            let c = corners.map(|(x, y)| Vec2::new(x, y));
            let bil = |u: f32, v: f32| (c[0] * (1.0 - u) + c[1] * u) * (1.0 - v) + (c[2] * (1.0 - u) + c[3] * u) * v;
            // The 8 non-corner boundary points with their edge direction.
            let movers = [(1, c[1] - c[0]), (2, c[1] - c[0]), (13, c[3] - c[2]), (14, c[3] - c[2]),
                (4, c[2] - c[0]), (8, c[2] - c[0]), (7, c[3] - c[1]), (11, c[3] - c[1])];
            let mut cp: [Vec2; 16] = std::array::from_fn(|k| bil((k % 4) as f32 / 3.0, (k / 4) as f32 / 3.0));
            for (m, (k, dir)) in movers.iter().enumerate() {
                cp[*k] += dir.normalize_or_zero() * (slide[m] * tol);
            }
            if flatness_2d(&cp, tol).both() {
                let err = bilinear_error(&cp);
                prop_assert!(err <= tol as f64 * (1.0 + 1e-4) + 1e-3, "err {} tol {}", err, tol);
            }
        }
    }
}
