//! Shadows in light shaders: the `shadow` node (RenderMan's `shadow()` as a
//! `shadowspot` uses it: `Cl *= 1 − shadow(name, Ps)`), looked up in a depth map
//! with percentage-closer filtering, or found by casting a ray to the light.
//!
//! * **Depth maps** (Williams, "Casting curved shadows on curved surfaces", 1978;
//!   Foley §16.4.4): the scene's depth as seen from the light, rendered by the
//!   renderer's own hider in a depth-only pass (the render module builds them; this
//!   module only looks them up). A spot light gets one perspective map covering its
//!   cone, a point light (or a spot wider than [`MAX_SPOT_HALF_ANGLE`]) six cube
//!   faces, a distant light a parallel projection fitted to the scene's bound.
//! * **Percentage-closer filtering** (Reeves, Salesin & Cook, "Rendering antialiased
//!   shadows with depth maps", SIGGRAPH 1987): the point's footprint in the map (its
//!   screen derivatives projected into the map, scaled by `width`, grown by `blur`,
//!   at least a texel) is sampled at `samples` stratified, jittered positions; each
//!   sample's depth is *compared* with the map's texel first and the binary results
//!   are then averaged, so the result is the fraction of the footprint in shadow.
//!   Each sample is compared with the receiver's own depth at that sample — the
//!   plane through the point with the depth derivatives its footprint gives (the
//!   "receiver plane" bias) — less a bias of `bias` (world units) plus `slopebias`
//!   texels' worth of that plane's slope. The jitter is a hash of the point's
//!   coordinates and the sample index: a pure function of the point, so images stay
//!   bit-identical for any thread count, strip or band.
//! * **Ray-traced** (`"raytrace"`): one ray from the point to the light against the
//!   scene's BVH ([`crate::ray`]), starting `bias` away from the point; 0 or 1.
//!
//! Maps and the BVH are built lazily, by whatever [`ShadowSource`] the renderer
//! provides, when a lookup first needs them: a light that reaches no visible point
//! builds nothing.

use std::sync::OnceLock;

use glam::{Mat4, Vec3};

use super::eval::Arg;
use super::program::Emission;
use super::texture::cube::face_of;
use crate::camera::Projection;
use crate::sampler::mix;

/// Spot lights with a cone half-angle above this get six cube faces instead of one
/// perspective map (a single map's texels grow as 1/cos² towards its edge).
pub const MAX_SPOT_HALF_ANGLE: f32 = 1.0;

/// Texels beyond the 90° of each cube face (each face is rendered a little wider,
/// so filter footprints at a face's edge stay inside it).
pub const CUBE_MARGIN: u32 = 4;

/// Largest accepted map side.
pub const MAX_RESOLUTION: u32 = 16384;

/// Where a shadow node's occlusion comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ShadowKind {
    /// The map the renderer renders from the light (`"auto"`).
    Map,
    /// A ray to the light (`"raytrace"`).
    Raytrace,
}

/// A shadow node's constant settings.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadowSpec {
    pub kind: ShadowKind,
    /// Map side in texels (each cube face's).
    pub resolution: u32,
    /// PCF samples per lookup.
    pub samples: u32,
    /// Constant bias (world units) and slope bias (texels of the receiver's depth
    /// slope).
    pub bias: f32,
    pub slope_bias: f32,
    /// Footprint growth, as a fraction of the map's side, and its scale.
    pub blur: f32,
    pub width: f32,
}

/// A `shadow` instruction: its settings and the light it belongs to.
pub struct ShadowOp {
    pub spec: ShadowSpec,
    /// The light's emission, set when its program is compiled.
    pub emission: OnceLock<Emission>,
}

impl std::fmt::Debug for ShadowOp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.spec)
    }
}

/// What the renderer provides for shadow lookups: the maps and the BVH, built on
/// first use.
pub trait ShadowSource: Sync {
    /// The depth map of `op`'s light (`None` if it cannot be had).
    fn map(&self, op: &ShadowOp) -> Option<&ShadowMap>;
    /// Whether the segment `o + t·d`, tmin < t < tmax, meets the scene.
    fn occluded(&self, o: Vec3, d: Vec3, tmin: f32, tmax: f32) -> bool;
}

/// One rendered view of a depth map: its projection (the light's camera) and the
/// depth of every texel (camera-space distance along the view axis; +∞ where no
/// surface is), row-major, `res`² of them.
pub struct DepthFace {
    pub proj: Projection,
    pub depth: Vec<f32>,
}

/// How a map sees the scene.
pub enum MapView {
    /// From the point `from`: one face (a spot light's cone) or the six cube faces
    /// +x, −x, +y, −y, +z, −z.
    Point { from: Vec3, faces: Vec<DepthFace> },
    /// Parallel rays (a distant light), rendered as the perspective view of the
    /// scene warped by [`Parallel::warp`].
    Parallel {
        warp: Parallel,
        face: Box<DepthFace>,
    },
}

/// A parallel projection as a perspective one: the eye at infinity (Foley §6.5.4's
/// perspective-to-parallel transform, the other way round). With (x, y, d) a point
/// in the light's frame (d along the light), the projective map
///   (x, y, d) ↦ (k·x, k·y, −1) / (a − d)
/// takes lines to lines and planes to planes, and a perspective camera at the origin
/// looking down −z sees the warped point at raster k·x, k·y — the parallel
/// projection — with depth 1/(a − d), increasing with d. Triangles warp exactly;
/// patches (warped by their control points) to within the second-order variation
/// of 1/(a − d), which `a` keeps at a percent over the scene.
#[derive(Clone, Copy, Debug)]
pub struct Parallel {
    /// World → the light's frame (right-handed, looking down −z: d = −z).
    pub frame: Mat4,
    pub k: f32,
    pub a: f32,
}

impl Parallel {
    /// The warped position of world point `p`.
    pub fn warp(&self, p: Vec3) -> Vec3 {
        let f = self.frame.transform_point3(p);
        let w = 1.0 / (self.a + f.z);
        Vec3::new(self.k * f.x * w, self.k * f.y * w, -w)
    }

    /// Depth d along the light of world point `p`.
    pub fn depth(&self, p: Vec3) -> f32 {
        -self.frame.transform_point3(p).z
    }

    /// The linear depth d of a warped depth 1/(a − d) (+∞ stays +∞).
    pub fn unwarp_depth(&self, z: f32) -> f32 {
        if z.is_finite() {
            self.a - 1.0 / z
        } else {
            f32::INFINITY
        }
    }
}

/// A depth map with its views.
pub struct ShadowMap {
    pub res: u32,
    pub view: MapView,
}

/// Two uniform numbers in [0, 1) from the point's bits and the sample index.
#[inline]
fn jitter(p: Vec3, k: u32) -> (f32, f32) {
    let b = |x: f32| u64::from(x.to_bits());
    let h = mix(b(p.x).wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ b(p.y).wrapping_mul(0xc2b2_ae3d_27d4_eb4f)
        ^ b(p.z).wrapping_mul(0x1656_67b1_9e37_79f9)
        ^ u64::from(k).wrapping_mul(0x27d4_eb2f_1656_67c5));
    let h = mix(h);
    let u = |x: u64| (x >> 40) as f32 * (1.0 / 16_777_216.0);
    (u(h), u(h << 24))
}

impl ShadowMap {
    /// Bytes held by the depths.
    pub fn bytes(&self) -> usize {
        let f = match &self.view {
            MapView::Point { faces, .. } => faces.len(),
            MapView::Parallel { .. } => 1,
        };
        f * (self.res as usize).pow(2) * 4
    }

    /// (face, raster u, v, linear depth) of world point `p` in face `f` (`None`
    /// when it lies behind that face's eye).
    fn project_on(&self, f: usize, p: Vec3) -> Option<(f64, f64, f32)> {
        match &self.view {
            MapView::Point { faces, .. } => {
                let face = &faces[f];
                let q = face.proj.to_camera(p);
                let d = -q.z;
                if d.is_nan() || d <= 0.0 {
                    return None;
                }
                let (u, v) = face.proj.camera_to_raster(q);
                Some((u, v, d))
            }
            MapView::Parallel { warp, face } => {
                let q = warp.warp(p);
                if q.z.is_nan() || q.z >= 0.0 {
                    return None;
                }
                let (u, v) = face.proj.camera_to_raster(q);
                Some((u, v, warp.depth(p)))
            }
        }
    }

    fn face_of(&self, p: Vec3) -> usize {
        match &self.view {
            MapView::Point { from, faces } if faces.len() == 6 => face_of(p - *from),
            _ => 0,
        }
    }

    fn depths(&self, f: usize) -> &[f32] {
        match &self.view {
            MapView::Point { faces, .. } => &faces[f].depth,
            MapView::Parallel { face, .. } => &face.depth,
        }
    }

    /// The fraction of the footprint of `p` (screen derivatives `dpdx`, `dpdy`) in
    /// shadow, by percentage-closer filtering (see the module documentation).
    pub fn occlusion(&self, spec: &ShadowSpec, p: Vec3, dpdx: Vec3, dpdy: Vec3) -> f32 {
        let f = self.face_of(p);
        let Some((u, v, d)) = self.project_on(f, p) else {
            return 0.0;
        };
        // The footprint's axes in the map and the depth's change along them.
        let axis = |dp: Vec3| -> (f64, f64, f32) {
            match self.project_on(f, p + dp) {
                Some((u1, v1, d1)) if dp != Vec3::ZERO => (u1 - u, v1 - v, d1 - d),
                _ => (0.0, 0.0, 0.0),
            }
        };
        let (ux, vx, dx) = axis(dpdx);
        let (uy, vy, dy) = axis(dpdy);
        // The receiver plane: depth gradient (per texel) with dd = gu·du + gv·dv
        // along both axes.
        let det = ux * vy - vx * uy;
        let (gu, gv) = if det.abs() > 1e-12 {
            (
                ((f64::from(dx) * vy - vx * f64::from(dy)) / det) as f32,
                ((ux * f64::from(dy) - f64::from(dx) * uy) / det) as f32,
            )
        } else {
            (0.0, 0.0)
        };
        let (gu, gv) = if gu.is_finite() && gv.is_finite() {
            (gu, gv)
        } else {
            (0.0, 0.0)
        };
        let res = f64::from(self.res);
        let grow = |e: (f64, f64), fallback: (f64, f64)| -> (f64, f64) {
            let e = (e.0 * f64::from(spec.width), e.1 * f64::from(spec.width));
            let l = e.0.hypot(e.1);
            let (e, l) = if l.is_finite() && l >= 1.0 {
                (e, l)
            } else if l.is_finite() && l > 0.0 {
                ((e.0 / l, e.1 / l), 1.0)
            } else {
                (fallback, 1.0)
            };
            let k = (l + f64::from(spec.blur) * res) / l;
            (e.0 * k, e.1 * k)
        };
        let e1 = grow((ux, vx), (1.0, 0.0));
        let e2 = grow((uy, vy), (0.0, 1.0));
        let bias = spec.bias + spec.slope_bias * (gu.abs() + gv.abs());
        let depth = self.depths(f);
        let n = spec.samples.max(1);
        let sx = (f64::from(n).sqrt().ceil() as u32).max(1);
        let sy = n.div_ceil(sx);
        let r = self.res as i64;
        let cube = matches!(&self.view, MapView::Point { faces, .. } if faces.len() == 6);
        let mut hidden = 0u32;
        for k in 0..n {
            let (ja, jb) = if n == 1 { (0.5, 0.5) } else { jitter(p, k) };
            let a = (f64::from(k % sx) + f64::from(ja)) / f64::from(sx) - 0.5;
            let b = (f64::from(k / sx) + f64::from(jb)) / f64::from(sy) - 0.5;
            let (du, dv) = (a * e1.0 + b * e2.0, a * e1.1 + b * e2.1);
            let (su, sv) = (u + du, v + dv);
            let (mut tx, mut ty) = (su.floor() as i64, sv.floor() as i64);
            if tx < 0 || ty < 0 || tx >= r || ty >= r {
                if !cube {
                    // Outside the map: beyond the light's cone or the scene.
                    continue;
                }
                tx = tx.clamp(0, r - 1);
                ty = ty.clamp(0, r - 1);
            }
            let receiver = d + gu * du as f32 + gv * dv as f32;
            if depth[(ty * r + tx) as usize] < receiver - bias {
                hidden += 1;
            }
        }
        hidden as f32 / n as f32
    }
}

/// Runs a shadow instruction over a chunk: `args` are P, ∂P/∂x, ∂P/∂y.
pub(crate) fn eval(
    op: &ShadowOp,
    a: &[Arg],
    d: &mut [&mut [f32]],
    n: usize,
    source: Option<&dyn ShadowSource>,
) {
    let out = &mut d[0][..n];
    let (Some(src), Some(em)) = (source, op.emission.get()) else {
        out.fill(0.0);
        return;
    };
    match op.spec.kind {
        ShadowKind::Map => {
            let Some(map) = src.map(op) else {
                out.fill(0.0);
                return;
            };
            for (i, o) in out.iter_mut().enumerate() {
                *o = map.occlusion(&op.spec, a[0].vec3(i), a[1].vec3(i), a[2].vec3(i));
            }
        }
        ShadowKind::Raytrace => {
            for (i, o) in out.iter_mut().enumerate() {
                let p = a[0].vec3(i);
                let bias = op.spec.bias.max(0.0);
                let hit = match *em {
                    Emission::Illuminate { from, .. } => {
                        let dir = from - p;
                        let len = dir.length();
                        len > 2.0 * bias && src.occluded(p, dir / len, bias, len - bias)
                    }
                    Emission::Solar { axis } => src.occluded(p, -axis, bias, f32::INFINITY),
                    Emission::Ambient => false,
                };
                *o = if hit { 1.0 } else { 0.0 };
            }
        }
    }
}
