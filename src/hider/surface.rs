//! Shading inputs of the triangle hiders: perspective-correct attribute planes per
//! visible triangle, evaluated into a [`ShadingBatch`].
//!
//! Along a sub-scanline every attribute A of a planar polygon satisfies: A/z and 1/z
//! are affine in screen x (and y) (Heckbert & Moreton, "Interpolation for polygon
//! texture mapping and shading", 1991). Each visible triangle gets its planes once —
//! the value at vertex 0 and the two screen derivatives of 1/z, P/z, N/z and uv/z —
//! and a point costs one multiply-add per attribute plus one division. The same
//! planes give the analytic screen derivatives the shaders may ask for: with a = A/z
//! and q = 1/z, ∂A/∂x = (∂a/∂x − A·∂q/∂x) / q.
//!
//! Planes are evaluated from the triangle's own vertex 0 (never accumulated along a
//! span), so a point's attributes are a pure function of the triangle and the
//! position: tiles, strips and thread counts cannot change a bit.

use glam::{Vec2, Vec3};

use super::{raw_point, HiderContext};
use crate::shading::{Global, Needs, ShadingBatch};

/// Screen-affine functions `v0 + dx·(x − x0) + dy·(y − y0)` of up to `N` values.
/// In f64: toward a horizon 1/z falls to a small fraction of its value at the
/// vertex, and f32 planes lose that difference to cancellation (a checkerboard's
/// squares visibly shifted against the reference).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Planes<const N: usize> {
    pub v0: [f64; N],
    pub dx: [f64; N],
    pub dy: [f64; N],
}

impl<const N: usize> Planes<N> {
    /// The planes through the values `v[k]` at the screen vertices `(x[k], y[k])`.
    pub fn new(x: &[f64; 3], y: &[f64; 3], v: &[[f64; N]; 3]) -> Self {
        let area2 = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
        let (mut dx, mut dy) = ([0f64; N], [0f64; N]);
        for i in 0..N {
            let (d1, d2) = (v[1][i] - v[0][i], v[2][i] - v[0][i]);
            dx[i] = (d1 * (y[2] - y[0]) - d2 * (y[1] - y[0])) / area2;
            dy[i] = ((x[1] - x[0]) * d2 - (x[2] - x[0]) * d1) / area2;
        }
        Planes { v0: v[0], dx, dy }
    }

    #[inline]
    pub fn eval(&self, ex: f64, ey: f64) -> [f64; N] {
        std::array::from_fn(|i| self.v0[i] + self.dx[i] * ex + self.dy[i] * ey)
    }
}

/// Which inputs a batch wants, decoded once from its [`Needs`].
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Wants {
    pub p: bool,
    pub n: bool,
    pub ng: bool,
    pub uv: bool,
    pub dpduv: bool,
    pub duv: bool,
    pub dp: bool,
    pub dn: bool,
    pub duvxy: bool,
}

impl Wants {
    pub fn of(n: Needs) -> Wants {
        use Global::*;
        Wants {
            p: n.has(P),
            n: n.has(N),
            ng: n.has(Ng),
            uv: n.any(&[S, T, U, V]),
            dpduv: n.any(&[DPdu, DPdv]),
            duv: n.any(&[Du, Dv]),
            dp: n.any(&[DxP, DyP]),
            dn: n.any(&[DxN, DyN]),
            duvxy: n.any(&[DxS, DyS, DxT, DyT, DxU, DyU, DxV, DyV]),
        }
    }

    /// Whether any texture-coordinate plane is read.
    fn any_uv(&self) -> bool {
        self.uv || self.duv || self.duvxy
    }
}

/// Perspective-correct surface attributes of one triangle.
pub(crate) struct SurfacePlanes {
    x0: f64,
    y0: f64,
    q: Planes<1>,
    /// P.xyz and N.xyz, each divided by z.
    a: Planes<6>,
    /// u and v divided by z.
    t: Planes<2>,
    has_normals: bool,
    /// Unit geometric normal of the source triangle, as oriented.
    pub ng: Vec3,
    /// Surface derivatives along (u, v), constant over the triangle.
    dpdu: Vec3,
    dpdv: Vec3,
}

impl SurfacePlanes {
    pub fn new(ctx: &HiderContext, prim: u32) -> Self {
        let tri = &ctx.table.tris[prim as usize];
        let pts = tri.bary.map(|w| raw_point(ctx, tri, w));
        let q = tri.z.map(|z| 1.0 / f64::from(z));
        let v = std::array::from_fn(|k| {
            let (p, n) = (pts[k].p, pts[k].n.unwrap_or(Vec3::ZERO));
            [p.x, p.y, p.z, n.x, n.y, n.z].map(|c| f64::from(c) * q[k])
        });
        let uv = std::array::from_fn(|k| pts[k].uv.to_array().map(|c| f64::from(c) * q[k]));
        // dP/du and dP/dv from the source triangle's own vertices and (u, v).
        let src =
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]].map(|w| raw_point(ctx, tri, w));
        let (e1, e2) = (src[1].p - src[0].p, src[2].p - src[0].p);
        let (d1, d2): (Vec2, Vec2) = (src[1].uv - src[0].uv, src[2].uv - src[0].uv);
        let det = d1.x * d2.y - d2.x * d1.y;
        let (dpdu, dpdv) = if det != 0.0 && det.is_finite() {
            ((e1 * d2.y - e2 * d1.y) / det, (e2 * d1.x - e1 * d2.x) / det)
        } else {
            (e1, e2)
        };
        SurfacePlanes {
            x0: tri.x[0],
            y0: tri.y[0],
            q: Planes::new(&tri.x, &tri.y, &q.map(|q| [q])),
            a: Planes::new(&tri.x, &tri.y, &v),
            t: Planes::new(&tri.x, &tri.y, &uv),
            has_normals: pts[0].n.is_some(),
            ng: pts[0].ng.normalize_or_zero(),
            dpdu,
            dpdv,
        }
    }

    /// Writes the wanted inputs of point `i` at raster (x, y). The interpolated
    /// normal is left unnormalised (the geometric normal where the mesh has none):
    /// [`finish_normals`] completes a whole batch.
    #[inline(always)]
    pub fn fill(&self, b: &mut ShadingBatch, i: usize, x: f64, y: f64, w: &Wants) {
        let (ex, ey) = (x - self.x0, y - self.y0);
        let z = 1.0 / self.q.eval(ex, ey)[0];
        let a = self.a.eval(ex, ey).map(|c| c * z);
        if w.p {
            b.set(
                Global::P,
                i,
                Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32),
            );
        }
        if w.n {
            let n = if self.has_normals {
                Vec3::new(a[3] as f32, a[4] as f32, a[5] as f32)
            } else {
                self.ng
            };
            b.set(Global::N, i, n);
        }
        if w.ng {
            b.set(Global::Ng, i, self.ng);
        }
        if w.dpduv {
            b.set(Global::DPdu, i, self.dpdu);
            b.set(Global::DPdv, i, self.dpdv);
        }
        let (qx, qy) = (self.q.dx[0], self.q.dy[0]);
        // ∂A/∂x = (∂a/∂x − A·∂q/∂x)·z for A = a·z.
        let d = |pl: &[f64], v: f64, dq: f64| ((pl[0] - v * dq) * z) as f32;
        if w.dp {
            let dx = Vec3::new(
                d(&self.a.dx[0..], a[0], qx),
                d(&self.a.dx[1..], a[1], qx),
                d(&self.a.dx[2..], a[2], qx),
            );
            let dy = Vec3::new(
                d(&self.a.dy[0..], a[0], qy),
                d(&self.a.dy[1..], a[1], qy),
                d(&self.a.dy[2..], a[2], qy),
            );
            b.set(Global::DxP, i, dx);
            b.set(Global::DyP, i, dy);
        }
        if w.dn {
            let (dx, dy) = if self.has_normals {
                // Of the normalised normal: (dn − n̂ (n̂·dn)) / |n|.
                let n = Vec3::new(a[3] as f32, a[4] as f32, a[5] as f32);
                let len = n.length();
                let raw = |pl: &[f64; 6], dq: f64| {
                    Vec3::new(
                        d(&pl[3..], a[3], dq),
                        d(&pl[4..], a[4], dq),
                        d(&pl[5..], a[5], dq),
                    )
                };
                let unit = |dn: Vec3| {
                    if len > 0.0 {
                        let nh = n / len;
                        (dn - nh * nh.dot(dn)) / len
                    } else {
                        Vec3::ZERO
                    }
                };
                (unit(raw(&self.a.dx, qx)), unit(raw(&self.a.dy, qy)))
            } else {
                (Vec3::ZERO, Vec3::ZERO)
            };
            b.set(Global::DxN, i, dx);
            b.set(Global::DyN, i, dy);
        }
        if w.any_uv() {
            let t = self.t.eval(ex, ey).map(|c| c * z);
            if w.uv {
                let (u, v) = (t[0] as f32, t[1] as f32);
                b.set1(Global::S, i, u);
                b.set1(Global::T, i, v);
                b.set1(Global::U, i, u);
                b.set1(Global::V, i, v);
            }
            if w.duv || w.duvxy {
                let (ux, uy) = (d(&self.t.dx[0..], t[0], qx), d(&self.t.dy[0..], t[0], qy));
                let (vx, vy) = (d(&self.t.dx[1..], t[1], qx), d(&self.t.dy[1..], t[1], qy));
                if w.duvxy {
                    for (g, v) in [
                        (Global::DxS, ux),
                        (Global::DyS, uy),
                        (Global::DxU, ux),
                        (Global::DyU, uy),
                        (Global::DxT, vx),
                        (Global::DyT, vy),
                        (Global::DxV, vx),
                        (Global::DyV, vy),
                    ] {
                        b.set1(g, i, v);
                    }
                }
                if w.duv {
                    b.set1(Global::Du, i, ux.abs().max(uy.abs()));
                    b.set1(Global::Dv, i, vx.abs().max(vy.abs()));
                }
            }
        }
    }
}

/// Normalises the batch's normals in place; a zero or degenerate one becomes the
/// geometric normal of its point (batches that read N also carry Ng, see
/// [`crate::shading::ShadingContext::needs`]). A pass of
/// its own over the lanes, so the square roots vectorise.
pub(crate) fn finish_normals(b: &mut ShadingBatch) {
    if !b.has(Global::N) {
        return;
    }
    let n = b.len();
    let ng_from = |b: &ShadingBatch, i: usize| {
        if b.has(Global::Ng) {
            b.get(Global::Ng, i)
        } else {
            Vec3::ZERO
        }
    };
    let mut bad = Vec::new();
    {
        let [x, y, z] = b.lanes3_mut(Global::N);
        for i in 0..n {
            let l2 = x[i] * x[i] + y[i] * y[i] + z[i] * z[i];
            if l2 > 0.0 && l2.is_finite() {
                let inv = 1.0 / l2.sqrt();
                x[i] *= inv;
                y[i] *= inv;
                z[i] *= inv;
            } else {
                bad.push(i);
            }
        }
    }
    for i in bad {
        let g = ng_from(b, i);
        b.set(Global::N, i, g);
    }
}
