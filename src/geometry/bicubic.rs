//! TEMPORARY minimal bicubic module; replaced by the full one from the `patch` branch.
use glam::{Mat4, Vec3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Basis {
    pub m: [[f64; 4]; 4],
    pub step: usize,
}

impl Basis {
    pub const BEZIER: Basis = Basis {
        m: [
            [-1.0, 3.0, -3.0, 1.0],
            [3.0, -6.0, 3.0, 0.0],
            [-3.0, 3.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
        ],
        step: 3,
    };
    pub fn by_name(name: &str) -> Option<Basis> {
        match name {
            "bezier" => Some(Self::BEZIER),
            _ => None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BezierPatch {
    pub cp: [Vec3; 16],
}

fn bern(t: f32) -> [f32; 4] {
    let s = 1.0 - t;
    [s * s * s, 3.0 * s * s * t, 3.0 * s * t * t, t * t * t]
}
fn dbern(t: f32) -> [f32; 4] {
    let s = 1.0 - t;
    [
        -3.0 * s * s,
        3.0 * s * s - 6.0 * s * t,
        6.0 * s * t - 3.0 * t * t,
        3.0 * t * t,
    ]
}

impl BezierPatch {
    pub fn from_basis(cp: &[Vec3; 16], _ub: &Basis, _vb: &Basis) -> BezierPatch {
        BezierPatch { cp: *cp }
    }
    pub fn eval(&self, s: f32, t: f32) -> Vec3 {
        let (bu, bv) = (bern(s), bern(t));
        let mut p = Vec3::ZERO;
        for v in 0..4 {
            for u in 0..4 {
                p += self.cp[4 * v + u] * (bu[u] * bv[v]);
            }
        }
        p
    }
    pub fn normal(&self, s: f32, t: f32) -> Vec3 {
        let (bu, bv, du, dv) = (bern(s), bern(t), dbern(s), dbern(t));
        let (mut ps, mut pt) = (Vec3::ZERO, Vec3::ZERO);
        for v in 0..4 {
            for u in 0..4 {
                ps += self.cp[4 * v + u] * (du[u] * bv[v]);
                pt += self.cp[4 * v + u] * (bu[u] * dv[v]);
            }
        }
        ps.cross(pt).normalize_or_zero()
    }
    pub fn transform(&self, m: &Mat4) -> BezierPatch {
        BezierPatch {
            cp: self.cp.map(|p| m.transform_point3(p)),
        }
    }
}
