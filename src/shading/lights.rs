//! Light sources: compiled light shaders, evaluated for the points of a chunk
//! (Foley §16.1; RenderMan `illuminate`, `solar` and ambient lights).
//!
//! A light's program computes Cl from Ps (the point being lit) and L (the vector
//! from the light to Ps, or the light's direction). The runtime then gives the
//! surface's illumination nodes the unit vector *towards* the light and Cl, after
//! cutting Cl off outside the light's cone (`illuminate(from, axis, angle)`) and
//! outside Warn's flaps (§16.1.6).
//!
//! Before evaluating a light for a chunk the runtime tests whether it can reach the
//! chunk at all: the chunk's bounding box against the flaps' box, and its bounding
//! sphere against the cone. A light that cannot is skipped — neither its program
//! nor the surface's loops over lights see it — and counted as skipped in
//! `--stats`.

use std::sync::Arc;

use glam::Vec3;

use super::eval::{self, Arg, Frame, Inputs, Lane, LitLight, Spaces, CHUNK};
use super::program::{Emission, Global, Program};
use super::shadow::ShadowSource;
use super::ShadingStats;

/// A light source.
#[derive(Clone, Debug)]
pub struct Light {
    /// For statistics and messages (`light0 (distant)`).
    pub name: String,
    pub program: Arc<Program>,
}

impl Light {
    /// Whether the light can reach some point of the box [lo, hi] (conservative:
    /// false only when it provably cannot).
    pub fn reaches(&self, lo: Vec3, hi: Vec3) -> bool {
        if !(lo.is_finite() && hi.is_finite()) {
            return true;
        }
        if let Some(f) = &self.program.flaps {
            if hi.cmplt(f.min).any() || lo.cmpgt(f.max).any() {
                return false;
            }
        }
        if let Emission::Illuminate {
            from,
            cone: Some((axis, angle)),
        } = self.program.emission
        {
            // The box's bounding sphere against the cone: outside iff the angle
            // between the axis and the sphere's centre exceeds the cone's angle by
            // more than the sphere's angular radius.
            let c = (lo + hi) * 0.5;
            let r = (hi - lo).length() * 0.5;
            let v = c - from;
            let d = v.length();
            if d <= r || d == 0.0 {
                return true;
            }
            let phi = (v.dot(axis) / d).clamp(-1.0, 1.0).acos();
            let slack = (r / d).clamp(0.0, 1.0).asin();
            if phi > angle + slack + 1e-5 {
                return false;
            }
        }
        true
    }

    pub fn is_ambient(&self) -> bool {
        self.program.emission == Emission::Ambient
    }

    /// Whether [`reaches`](Self::reaches) can ever be false (the light has flaps or
    /// a cone).
    pub fn bounded(&self) -> bool {
        self.program.flaps.is_some()
            || matches!(
                self.program.emission,
                Emission::Illuminate { cone: Some(_), .. }
            )
    }
}

/// Per-thread storage for evaluating lights.
#[derive(Default)]
pub(crate) struct LightScratch {
    frames: Vec<Frame>,
    pub lit: Vec<LitLight>,
    /// Per light: L = Ps − from of a light that illuminates from a point.
    raw: Vec<[Vec<f32>; 3]>,
}

/// Evaluates every light for the chunk of `n` points whose surface inputs are
/// `chunk` (P and, for shadow lookups, P's screen derivatives), seen from `eye`, into `sc.lit`
/// (one entry per light, in scene order).
#[allow(clippy::too_many_arguments)] // the chunk, its lights and their scratch
pub(crate) fn evaluate(
    lights: &[Light],
    chunk: &Inputs,
    n: usize,
    eye: Vec3,
    spaces: &Spaces,
    shadows: Option<&dyn ShadowSource>,
    sc: &mut LightScratch,
    stats: &mut ShadingStats,
) {
    let p = chunk.get(Global::P).unwrap_or(Arg::uniform3(Vec3::ZERO));
    if sc.lit.len() < lights.len() {
        sc.lit.resize_with(lights.len(), LitLight::default);
        sc.frames.resize_with(lights.len(), Frame::default);
        sc.raw.resize_with(lights.len(), Default::default);
    }
    let pv: [&[f32]; 3] = std::array::from_fn(|k| match p.lane(k) {
        Lane::V(v) => v,
        Lane::U(_) => &[][..],
    });
    let p_at = |i: usize| match p.lane(0) {
        Lane::V(_) => Vec3::new(pv[0][i], pv[1][i], pv[2][i]),
        Lane::U(_) => p.vec3(0),
    };
    // The chunk's bound, for the reach tests (only lights with flaps or a cone
    // can fail them).
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    if lights.iter().any(Light::bounded) {
        for i in 0..n {
            let q = p_at(i);
            lo = lo.min(q);
            hi = hi.max(q);
        }
    }
    // Which lights reach the chunk, and the vectors from the point lights.
    for (k, light) in lights.iter().enumerate() {
        let lit = &mut sc.lit[k];
        lit.ambient = light.is_ambient();
        lit.off = light.bounded() && !light.reaches(lo, hi);
        stats.light(k, light, !lit.off);
        if let (false, Emission::Illuminate { from, .. }) = (lit.off, light.program.emission) {
            let raw = &mut sc.raw[k];
            for r in raw.iter_mut() {
                r.resize(CHUNK, 0.0);
            }
            for i in 0..n {
                let l = p_at(i) - from;
                (raw[0][i], raw[1][i], raw[2][i]) = (l.x, l.y, l.z);
            }
        }
    }
    // What every light reads; L is set per light.
    let mut inputs = Inputs::default();
    inputs.set(Global::Ps, p);
    inputs.set(Global::E, Arg::uniform3(eye));
    for g in [Global::DxP, Global::DyP] {
        if let Some(a) = chunk.get(g) {
            inputs.set(g, a);
        }
    }
    for (k, light) in lights.iter().enumerate() {
        let prog = &*light.program;
        let lit = &mut sc.lit[k];
        if lit.off {
            continue;
        }
        let raw: [&[f32]; 3] = std::array::from_fn(|c| &sc.raw[k][c][..]);
        inputs.g[Global::L as usize] = match prog.emission {
            Emission::Illuminate { .. } => Some(Arg::varying3(raw.map(|r| &r[..n]))),
            Emission::Solar { axis } => Some(Arg::uniform3(axis)),
            Emission::Ambient => None,
        };
        let frame = &mut sc.frames[k];
        eval::run(prog, &inputs, spaces, &[], shadows, n, frame);
        let cl = eval::output(prog, 0, &inputs, frame, n);
        // The direction towards the light.
        match prog.emission {
            Emission::Illuminate { .. } => {
                lit.l_varying = true;
                for v in lit.l_v.iter_mut() {
                    v.resize(CHUNK, 0.0);
                }
                let [a, b, c] = &mut lit.l_v;
                eval::normalize_into([&mut a[..], &mut b[..], &mut c[..]], raw, n);
                for v in lit.l_v.iter_mut() {
                    v[..n].iter_mut().for_each(|x| *x = -*x);
                }
            }
            Emission::Solar { axis } => {
                lit.l_varying = false;
                lit.l_u = -axis;
            }
            Emission::Ambient => {
                lit.l_varying = false;
                lit.l_u = Vec3::ZERO;
            }
        }
        let cone = match prog.emission {
            Emission::Illuminate { cone, .. } => cone,
            _ => None,
        };
        let masked = cone.is_some() || prog.flaps.is_some();
        if cl.is_uniform() && !masked {
            lit.cl_varying = false;
            lit.cl_u = cl.vec3(0);
            continue;
        }
        lit.cl_varying = true;
        for (c, v) in lit.cl_v.iter_mut().enumerate() {
            v.resize(CHUNK, 0.0);
            for i in 0..n {
                v[i] = cl.at(c, i);
            }
        }
        if let Some((axis, angle)) = cone {
            let cos_cone = angle.cos();
            for i in 0..n {
                let l = Vec3::new(raw[0][i], raw[1][i], raw[2][i]);
                let len = l.length();
                if len > 0.0 && l.dot(axis) < cos_cone * len {
                    for c in 0..3 {
                        lit.cl_v[c][i] = 0.0;
                    }
                }
            }
        }
        if let Some(f) = prog.flaps {
            for i in 0..n {
                let q = p_at(i);
                if q.cmplt(f.min).any() || q.cmpgt(f.max).any() {
                    for c in 0..3 {
                        lit.cl_v[c][i] = 0.0;
                    }
                }
            }
        }
    }
}
