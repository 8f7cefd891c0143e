//! The Reyes hider (`hider = "reyes"`): Cook, Carpenter & Catmull, "The Reyes Image
//! Rendering Architecture", SIGGRAPH 1987; summarised in Foley et al. §16.14.3.
//!
//! ```text
//!  scene ─▶ camera-space primitive table (patches; triangles as bilinear patches)
//!             │ per strip: the primitives whose bound meets the strip
//!             ▼
//!  bucket ─▶ bound ─▶ cull? ─▶ split ─▶ children to the buckets they start in
//!                              dice ─▶ grid ─▶ shade (whole grid, SoA) ─▶ sample
//!                                            └─▶ forwarded to later buckets it overlaps
//!  bucket z-buffer ─▶ film::filter_tile ─▶ strip
//! ```
//!
//! * [`prim`]: bounding, frustum culling, split/dice decisions and crack-free edges.
//! * [`grid`]: dicing into structure-of-arrays micropolygon grids and shading them.
//! * [`zbuffer`]: the jittered subpixel z-buffer with fragment lists and tile max-z.
//! * [`bucket`]: the per-strip bucket loop with forwarding and occlusion culling.
//!
//! Strips are rendered in parallel by the strip scheduler and must not share state,
//! so a primitive that spans several strips is split again in each of them: every
//! decision is a pure function of the primitive (never of the strip or bucket), so
//! each strip derives bit-identical micropolygons and the image does not depend on
//! threads, strip height or bucket size. Forwarding of split children and grids
//! happens between the buckets of a strip, as in the paper.

pub mod bucket;
pub mod grid;
pub mod prim;
pub mod zbuffer;

use glam::{Mat4, Vec3};

use self::grid::Source;
use self::prim::{hull_bound, Bound, Frustum, Prim, View};
use super::{Frame, Hider, HiderContext, StripPixels};
use crate::camera::Projection;
use crate::film::{Rect, SampleBuffer};
use crate::geometry::bicubic::BezierPatch;
use crate::scene::{Scene, Shape};
use crate::stats::Stats;

/// Most micropolygons per grid (RenderMan's default gridsize is 256).
pub const MAX_GRID: u32 = 256;

/// A source primitive, in camera space, with its screen bound.
pub(crate) struct TopPrim {
    pub patch: BezierPatch,
    pub src: u32,
    /// `None` when the hull reaches the eye plane (then it meets every strip).
    pub bound: Option<Bound>,
}

pub struct ReyesHider {
    pub(crate) prims: Vec<TopPrim>,
    pub(crate) sources: Vec<Source>,
    pub(crate) cam_to_world: Mat4,
    /// Source primitives culled against the render region at construction.
    pub culled: u64,
}

/// `p + (q − p)·k/3` for k = 1, 2, computed from the canonical (smaller-first) end so
/// that two triangles sharing the edge get bitwise-identical control points.
fn third(p: Vec3, q: Vec3, k: u32) -> Vec3 {
    let swap = (q.x, q.y, q.z) < (p.x, p.y, p.z);
    let (p, q, k) = if swap { (q, p, 3 - k) } else { (p, q, k) };
    if k == 1 {
        p * (2.0 / 3.0) + q * (1.0 / 3.0)
    } else {
        p * (1.0 / 3.0) + q * (2.0 / 3.0)
    }
}

/// The triangle (a, b, c) as the bilinear patch (a, b, c, c), degree-elevated to a
/// bicubic (exact: a bilinear patch is a bicubic whose control points are its values
/// on the 4×4 grid of thirds). s runs a → b, t runs from edge ab to the apex c.
pub fn triangle_patch(a: Vec3, b: Vec3, c: Vec3) -> BezierPatch {
    let mut cp = [c; 16];
    cp[0] = a;
    cp[3] = b;
    cp[1] = third(a, b, 1);
    cp[2] = third(a, b, 2);
    cp[4] = third(a, c, 1);
    cp[8] = third(a, c, 2);
    cp[7] = third(b, c, 1);
    cp[11] = third(b, c, 2);
    for j in 1..3 {
        for i in 1..3 {
            let (s, t) = (i as f32 / 3.0, j as f32 / 3.0);
            cp[4 * j + i] = (a * (1.0 - s) + b * s) * (1.0 - t) + c * t;
        }
    }
    BezierPatch { cp }
}

impl ReyesHider {
    /// Builds the camera-space primitive table, sorted by screen bound (top first),
    /// dropping what lies outside `region` (the render window plus filter margin).
    pub fn new(scene: &Scene, proj: &Projection, region: Rect) -> ReyesHider {
        let view = View {
            proj,
            eye_d: 0.5 * proj.near,
            side: f64::from(scene.render.shading_rate).sqrt(),
        };
        let frustum = Frustum::new(
            proj,
            region.x0 as f64,
            region.y0 as f64,
            region.x1 as f64,
            region.y1 as f64,
        );
        let m = proj.world_to_camera;
        let mut prims = Vec::new();
        let mut sources = Vec::new();
        let mut culled = 0;
        let mut add = |patch: BezierPatch, src: Source| {
            if frustum.outside(&patch.cp) {
                culled += 1;
                return;
            }
            let bound = hull_bound(&view, &patch.cp);
            prims.push(TopPrim {
                patch,
                src: sources.len() as u32,
                bound,
            });
            sources.push(src);
        };
        for (oi, obj) in scene.objects.iter().enumerate() {
            let object = oi as u32;
            match &obj.shape {
                Shape::Patches(ps) => {
                    for p in ps {
                        add(p.transform(&m), Source::Patch { object });
                    }
                }
                Shape::Mesh(mesh) => {
                    let cam: Vec<Vec3> =
                        mesh.positions.iter().map(|&p| proj.to_camera(p)).collect();
                    for (ti, t) in mesh.indices.iter().enumerate() {
                        let [a, b, c] = t.map(|i| cam[i as usize]);
                        add(
                            triangle_patch(a, b, c),
                            Source::Tri {
                                object,
                                tri: ti as u32,
                            },
                        );
                    }
                }
            }
        }
        let key = |p: &TopPrim| p.bound.map_or(f64::NEG_INFINITY, |b| b.y0);
        prims.sort_by(|a, b| key(a).total_cmp(&key(b)).then(a.src.cmp(&b.src)));
        ReyesHider {
            prims,
            sources,
            cam_to_world: m.inverse(),
            culled,
        }
    }

    /// Fresh primitives for the strip whose sample rows are [y0, y1].
    pub(crate) fn prims_for(&self, y0: f64, y1: f64) -> impl Iterator<Item = Prim> + '_ {
        self.prims
            .iter()
            .take_while(move |p| p.bound.map_or(true, |b| b.y0 <= y1))
            .filter(move |p| p.bound.map_or(true, |b| b.y1 >= y0))
            .map(|p| Prim::new(p.patch, p.src))
    }
}

impl Hider for ReyesHider {
    fn render_strip(
        &self,
        ctx: &HiderContext,
        frame: &Frame,
        _active: &[u32],
        out: &mut StripPixels,
        stats: &mut Stats,
    ) {
        bucket::render_strip(self, ctx, frame, out, stats);
    }

    /// One bucket covering exactly `samples.rect` (used by callers that drive tiles
    /// themselves; the strip path above is the normal one).
    fn render_tile(
        &self,
        ctx: &HiderContext,
        _prims: &[u32],
        samples: &mut SampleBuffer,
        stats: &mut Stats,
    ) {
        bucket::render_samples(self, ctx, samples, stats);
    }
}
